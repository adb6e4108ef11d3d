"""dualarm-sim: the command line (also ``python -m dualarm_drake``).

Exit status: 0 the run completed with the grasp held and every distributor
step feasible and certified; 1 it completed with infeasible or uncertified
steps or a lost grasp, or it stopped or failed (the summary says why), or
run --animate could not write its animation (stderr says why);
2 bad input (one line on stderr, nothing simulated); 130 interrupted.
"""

from __future__ import annotations

import importlib
import json
import signal
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_PROBLEM, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The subcommands each module adds (add_arguments) and runs (main).
COMMANDS = {"compare": "dualarm_drake.experiments.compare",
            "stability": "dualarm_drake.experiments.stability",
            "envelope": "dualarm_drake.experiments.envelope",
            "sweep": "dualarm_drake.experiments.sweep",
            "bench": "dualarm_drake.experiments.bench",
            "animate": "dualarm_drake.report.animate",
            "lcm-hub": "dualarm_drake.bus.hub"}


def _scenario_args(p, default="paper_ramp", duration=True):
    p.add_argument("scenario", nargs="?", default=default,
                   help="a shipped scenario name or a YAML file (default: %(default)s)")
    if duration:
        p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    else:
        p.set_defaults(duration=None)
    p.add_argument("--quiet", action="store_true",
                   help="nothing on stderr but warnings and errors (results still on stdout)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field by its dotted path, e.g. object.mass=3")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("dualarm_drake")
    except PackageNotFoundError:
        return "(not installed)"


def _parser():
    from dualarm_drake.scenario.cli_types import DEPTH, OneLineParser   # errors: one line, exit 2
    parser = OneLineParser(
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
    p.add_argument("--csv", action="store_true",
                   help="also write log.csv (log.npz's signals, units in its header)")

    p = sub.add_parser("diagram", help="write the diagram's Graphviz source (and PNG/SVG)")
    _scenario_args(p, duration=False)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--depth", type=DEPTH, default=DIAGRAM_DEPTH,
                   help="how many levels of subsystems to draw: 1 the station and the "
                        "controller, 2 the systems inside them (default), more their parts")

    p = sub.add_parser("scenarios", help="list the shipped scenarios, each with what it is")
    p.add_argument("--show", metavar="NAME", default=None,
                   help="print scenario NAME's YAML (a shipped name or a file)")

    for name, module in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=mod.__doc__.strip().splitlines()[0])
        mod.add_arguments(p, _scenario_args)
    return parser


def _run(args) -> int:
    from dualarm_drake.report.progress import note
    from dualarm_drake.scenario.config import load_scenario
    from dualarm_drake.simulation.simulate import simulate
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    started = time.time()
    try:
        from dualarm_drake.report.files import HeldSigint
        with HeldSigint():   # a Ctrl-C while the run is built ends it at t = 0, logs written
            run = simulate(scenario=scenario, out_dir=args.out, overwrite=args.overwrite,
                           progress=True, figures=not args.no_figures, csv=args.csv)
    except KeyboardInterrupt:   # while it was built, or a second one while its files were written
        print(interrupted_line(args.out, since=started), file=sys.stderr)
        return EXIT_INTERRUPTED
    s = run.summary
    print(json.dumps({k: s[k] for k in (
        "status", "reason", "final_position_error", "cross_track_error_max", "slip_max",
        "grasp_held", "infeasible_steps", "kkt_residual_max", "realtime_factor")}, indent=2))
    if s["status"] == "interrupted":
        print(interrupted_line(args.out, s), file=sys.stderr)
        return EXIT_INTERRUPTED
    note(f"wrote {args.out}/")
    if args.animate:
        from dualarm_drake.report.animate import animate
        try:
            animate(args.out)
        except Exception as e:  # the run's files are written; say so and exit 1
            print(f"dualarm-sim: animation failed: {type(e).__name__}: {e}", file=sys.stderr)
            return max(run_exit_status(s), EXIT_PROBLEM)
    return run_exit_status(s)


def interrupted_line(out: Path, summary=None, since: float = 0.0) -> str:
    """The one line a run ended by Ctrl-C prints: where it stopped and what
    it left in ``out`` (its summary, read from summary.json when not given,
    if written at or after ``since``, a time.time(): an earlier run's is not
    this one's)."""
    if summary is None:
        path = Path(out) / "summary.json"
        try:
            if path.stat().st_mtime < since - 1.0:   # (the file clock's coarser tick)
                raise OSError
            summary = json.loads(path.read_text())
        except (OSError, ValueError):
            return "dualarm-sim: interrupted before the run began; nothing new written"
    stop = summary.get("stop_time")
    when = f" at t = {stop:.2f} s" if isinstance(stop, (int, float)) else ""
    files = summary.get("files")
    left = ("its summary" if files in ("none", "summary") else "logs and summary")
    return f"dualarm-sim: interrupted{when}; {left} in {out}/"


def run_exit_status(summary) -> int:
    if summary["status"] == "interrupted":
        return EXIT_INTERRUPTED
    ok = (summary["status"] == "completed" and summary["grasp_held"]
          and summary["infeasible_steps"] == 0 and summary["uncertified_steps"] == 0)
    return EXIT_OK if ok else EXIT_PROBLEM


#: diagram's default --depth: the systems inside the station and the
#: controller (the reference, the estimator, the sliding controller, the
#: object law, the load distributor, the arm laws, the plant).
DIAGRAM_DEPTH = 2


def _diagram(args) -> int:
    import shutil
    import subprocess
    from dualarm_drake.simulation.diagram import build_diagram
    from dualarm_drake.report.files import write_text, writable_dir
    from dualarm_drake.scenario.config import load_scenario
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    handles = build_diagram(scenario)
    writable_dir(args.out)
    dot = args.out / "diagram.dot"
    write_text(dot, handles.diagram.GetGraphvizString(max_depth=args.depth))
    written = [dot]
    if shutil.which("dot"):
        for fmt in ("png", "svg"):
            target = args.out / f"diagram.{fmt}"
            subprocess.run(["dot", f"-T{fmt}", str(dot), "-o", str(target)], check=True)
            written.append(target)
    else:
        print("dualarm-sim: warning: graphviz 'dot' not found: wrote the .dot source only",
              file=sys.stderr)
    for w in written:
        print(w)
    return EXIT_OK


def scenario_description(text: str, limit: int = 110) -> str:
    """What a scenario is, in one line: its YAML's leading comment's first
    sentence, cut after ``limit`` characters at its last comma or bracket
    outside brackets before them; "" without a comment."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    words = " ".join(w for w in lines if w)
    depth, cut = 0, len(words)
    for i, c in enumerate(words):
        depth += (c == "(") - (c == ")")
        ends = c == "." and (i + 1 == len(words) or (words[i + 1] == " " and i + 2 < len(words)
                                                    and words[i + 2].isupper()))
        if depth == 0 and ends:
            cut = i + (c == ".")
            break
    first = words[:cut].rstrip()
    if len(first) > limit:   # at the last top-level comma or bracket before the limit
        depth, stop = 0, 0
        for i, c in enumerate(first[:limit]):
            if depth == 0 and (c == "," or c == "("):
                stop = i
            depth += (c == "(") - (c == ")")
            if depth == 0 and c == ")":
                stop = i + 1
        first = (first[:stop] if stop else first[:limit]).rstrip(" ,") + " ..."
    return first


def _scenarios(args) -> int:
    from dualarm_drake.scenario.config import _resolve, shipped_scenarios
    if args.show is not None:
        sys.stdout.write(_resolve(args.show).read_text())
        return EXIT_OK
    names = shipped_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {scenario_description(_resolve(name).read_text())}")
    return EXIT_OK


def main(argv=None) -> int:
    # A Ctrl-C while the modules load (pydrake's import turns it into an
    # ImportError) waits until they have: then it ends the command as
    # anywhere else, exit 130 (unblocked below, in the try).
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        from dualarm_drake.scenario.config import ScenarioError
        args = _parser().parse_args(argv)
    except BaseException as e:
        try:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        except KeyboardInterrupt:
            print("dualarm-sim: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(e, SystemExit):   # --help, --version, or a bad argument (its line printed)
            return e.code
        raise
    from dualarm_drake.report.progress import set_quiet
    set_quiet(getattr(args, "quiet", False))
    import logging   # Drake's INFO lines (a solver's NumericalError) are not the command's:
    logging.getLogger("drake").setLevel(logging.WARNING)   # a refusal stays one line
    import warnings
    from dualarm_drake.scenario.validation import IgnoredSetting

    def one_line(message, category, filename="", lineno=0, *_, **__):
        if issubclass(category, IgnoredSetting):
            print(f"dualarm-sim: warning: {message}", file=sys.stderr)
        else:   # (numpy's overflow on a refused input's absurd magnitudes: one line too)
            print(f"dualarm-sim: warning: {category.__name__}: {message} "
                  f"({Path(filename).name}:{lineno})", file=sys.stderr)
    warnings.showwarning = one_line
    warnings.simplefilter("always", IgnoredSetting)   # every run says it, not the first
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        if args.command == "run":
            return _run(args)
        if args.command == "diagram":
            return _diagram(args)
        if args.command == "scenarios":
            return _scenarios(args)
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
