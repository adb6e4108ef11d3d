"""dualarm-sim: the command line (also ``python -m dualarm_drake``).

Exit status: 0 the run completed with the grasp held and every distributor
step feasible and certified; 1 it completed with infeasible or uncertified
steps or a lost grasp, or it stopped or failed (the summary says why), or
run --animate could not write its animation (stderr says why);
2 bad input (one line on stderr, nothing simulated); 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

EXIT_OK, EXIT_PROBLEM, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The subcommands each module adds (add_arguments) and runs (main).
COMMANDS = {"compare": "dualarm_drake.experiments.compare",
            "stability": "dualarm_drake.experiments.stability",
            "envelope": "dualarm_drake.experiments.envelope",
            "sweep": "dualarm_drake.experiments.sweep",
            "bench": "dualarm_drake.experiments.bench",
            "animate": "dualarm_drake.report.animate"}


def _scenario_args(p, default="paper_ramp", duration=True):
    p.add_argument("scenario", nargs="?", default=default,
                   help="a shipped scenario name or a YAML file (default: %(default)s)")
    if duration:
        p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    else:
        p.set_defaults(duration=None)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field by its dotted path, e.g. object.mass=3")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("dualarm_drake")
    except PackageNotFoundError:
        return "(not installed)"


def _parser():
    parser = argparse.ArgumentParser(
        prog="dualarm-sim",
        description="Robust control of a planar dual-arm cooperative manipulator (Drake).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one scenario and write its logs and figures")
    _scenario_args(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in --out")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--animate", action="store_true", help="also write animation.gif (dualarm-sim animate)")

    p = sub.add_parser("diagram", help="write the diagram's Graphviz source (and PNG/SVG)")
    _scenario_args(p, duration=False)
    p.add_argument("--out", type=Path, required=True, help="output folder")

    p = sub.add_parser("scenarios", help="list the shipped scenarios")

    for name, module in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=mod.__doc__.strip().splitlines()[0])
        mod.add_arguments(p, _scenario_args)
    return parser


def _run(args) -> int:
    from dualarm_drake.scenario.config import load_scenario
    from dualarm_drake.simulation.simulate import simulate
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    run = simulate(scenario=scenario, out_dir=args.out, overwrite=args.overwrite,
                   progress=True, figures=not args.no_figures)
    s = run.summary
    print(json.dumps({k: s[k] for k in (
        "status", "reason", "final_position_error", "cross_track_error_max", "slip_max",
        "grasp_held", "infeasible_steps", "kkt_residual_max", "realtime_factor")}, indent=2))
    print(f"wrote {args.out}/", file=sys.stderr)
    if args.animate:
        from dualarm_drake.report.animate import animate
        try:
            animate(args.out)
        except Exception as e:  # the run's files are written; say so and exit 1
            print(f"dualarm-sim: animation failed: {type(e).__name__}: {e}", file=sys.stderr)
            return max(run_exit_status(s), EXIT_PROBLEM)
    return run_exit_status(s)


def run_exit_status(summary) -> int:
    if summary["status"] == "interrupted":
        return EXIT_INTERRUPTED
    ok = (summary["status"] == "completed" and summary["grasp_held"]
          and summary["infeasible_steps"] == 0 and summary["uncertified_steps"] == 0)
    return EXIT_OK if ok else EXIT_PROBLEM


def _diagram(args) -> int:
    import shutil
    import subprocess
    from dualarm_drake.simulation.diagram import build_diagram
    from dualarm_drake.report.files import writable_dir
    from dualarm_drake.scenario.config import load_scenario
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    handles = build_diagram(scenario)
    writable_dir(args.out)
    dot = args.out / "diagram.dot"
    dot.write_text(handles.diagram.GetGraphvizString(max_depth=1))
    written = [dot]
    if shutil.which("dot"):
        for fmt in ("png", "svg"):
            target = args.out / f"diagram.{fmt}"
            subprocess.run(["dot", f"-T{fmt}", str(dot), "-o", str(target)], check=True)
            written.append(target)
    else:
        print("graphviz 'dot' not found: wrote the .dot source only", file=sys.stderr)
    for w in written:
        print(w)
    return EXIT_OK


def main(argv=None) -> int:
    from dualarm_drake.scenario.config import ScenarioError, shipped_scenarios
    args = _parser().parse_args(argv)
    from dualarm_drake.report.progress import set_quiet
    set_quiet(getattr(args, "quiet", False))
    import warnings
    from dualarm_drake.scenario.validation import IgnoredSetting

    def one_line(message, category, *_, **__):
        if issubclass(category, IgnoredSetting):
            print(f"dualarm-sim: warning: {message}", file=sys.stderr)
        else:
            _default_show(message, category, *_, **__)
    _default_show = warnings.showwarning
    warnings.showwarning = one_line
    warnings.simplefilter("always", IgnoredSetting)   # every run says it, not the first
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "diagram":
            return _diagram(args)
        if args.command == "scenarios":
            print("\n".join(shipped_scenarios()))
            return EXIT_OK
        mod = importlib.import_module(COMMANDS[args.command])
        return mod.main(args)
    except ScenarioError as e:
        print(f"dualarm-sim: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("dualarm-sim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
