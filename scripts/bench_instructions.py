"""Instructions per plant step, counted by valgrind's callgrind: the
closed loop against the physics alone, and what each controller block
costs, free of this shared machine's noise.

CPU-time ratios (`dualarm-sim bench`) move with the other tenants of the
host; instruction counts do not (the same binary, inputs and environment
give the same count). They do not weigh cache misses or branch
mispredictions, which the Python systems have more of than SAP, so the
CPU-time ratio is the one the performance target reads; this one says where
the instructions go, and whether a change removed any.

Each case runs in its own process under callgrind, counting only inside
Simulator.AdvanceTo, for --duration simulated seconds:
  - physics_only: the plant with constant actuation (bench.physics_only_us_per_step);
  - physics_replay: the plant replaying the closed loop's logged actuation
    (replay.py), the physics of the closed loop's own motion;
  - closed_loop: the scenario as the product runs it (logging included);
  - with --ablations, the closed loop with one block replaced by a C++
    replay of its logged outputs (bench.per_system_us's ablations; the
    replay retraces the motion bit for bit, its own cost stays in), and
    with its logger sampling once a run ("logging"): each block's cost is
    the difference to closed_loop.

Usage: python scripts/bench_instructions.py [SCENARIO] [--duration 0.3]
       [--ablations] [--jobs 2] [--json FILE]
(about a minute and a half per case; valgrind must be installed).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CASE = r"""
import sys
import numpy as np
from dualarm_drake.experiments.bench import (_replace_by_replay, _timed_loop,
                                 physics_only_us_per_step)
from dualarm_drake.simulation.diagram import design_for
from dualarm_drake.simulation.replay import replay_actuation
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate
case, name, duration, record = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
s = replace(load_scenario(name), duration=duration)
if case == "physics_only":
    physics_only_us_per_step(s, duration)
elif case in ("closed_loop", "physics_replay"):
    run = simulate(scenario=s, figures=False)
    if case == "physics_replay":
        replay_actuation(run)
else:  # the per-block cases: the record's loop, one block replayed
    s = replace(s, **{"logging.period": None})
    d = design_for(s)
    if case == "record":
        us, log, x, h = _timed_loop(s, d)
        np.savez(record, times=log.sample_times(), data=log.data(),
                 **{"rows_" + k: [v.start, v.stop] for k, v in h.log_layout.items()})
    else:
        r = np.load(record)
        layout = {k[5:]: slice(*r[k]) for k in r.files if k.startswith("rows_")}
        x0 = r["data"][layout["x_measured"], 0]
        if case == "ablated_full":
            _timed_loop(s, d, x_measured=x0)
        elif case == "ablated_logging":
            _timed_loop(replace(s, **{"logging.period": duration}), d, x_measured=x0)
        else:
            _timed_loop(s, d, _replace_by_replay(case[len("ablated_"):], r["times"], r["data"],
                                                 layout), x0)
"""


def count(case: str, scenario: str, duration: float, work: Path) -> int:
    """Instructions inside Simulator::AdvanceTo for one case."""
    script = work / "case.py"
    out = subprocess.run(
        ["valgrind", "--tool=callgrind", "--collect-atstart=no",
         "--toggle-collect=drake::systems::Simulator<double>::AdvanceTo*",
         f"--callgrind-out-file={work / (case + '.out')}",
         sys.executable, str(script), case, scenario, str(duration), str(work / "record.npz")],
        capture_output=True, text=True, check=True)
    match = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
    if match is None:
        raise RuntimeError(f"callgrind printed no count for {case}:\n{out.stderr[-2000:]}")
    return int(match.group(1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper_ramp")
    parser.add_argument("--duration", type=float, default=0.3, help="simulated seconds per case")
    parser.add_argument("--ablations", action="store_true", help="also each block's cost")
    parser.add_argument("--jobs", type=int, default=2, help="cases counted at once")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (apt-get install valgrind)", file=sys.stderr)
        return 2
    from dualarm_drake.experiments.bench import LOGGED_OUTPUTS
    from dualarm_drake.scenario.config import load_scenario
    steps = round(args.duration / load_scenario(args.scenario).plant.time_step)
    cases = ["physics_only", "physics_replay", "closed_loop"]
    blocks = list(LOGGED_OUTPUTS) + ["logging"]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "case.py").write_text(CASE)
        if args.ablations:
            subprocess.run([sys.executable, str(work / "case.py"), "record", args.scenario,
                            str(args.duration), str(work / "record.npz")], check=True)
            cases += ["ablated_full"] + [f"ablated_{b}" for b in blocks]
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            total = dict(zip(cases, pool.map(
                lambda c: count(c, args.scenario, args.duration, work), cases)))
    # physics_replay's process runs the closed loop first, then the replay.
    per_step = {"physics_only": total["physics_only"] / steps,
                "physics_replay": (total["physics_replay"] - total["closed_loop"]) / steps,
                "closed_loop": total["closed_loop"] / steps}
    result = {
        "scenario": args.scenario, "steps": steps,
        "instructions_per_step": per_step,
        "control_stack_instructions_per_step": per_step["closed_loop"] - per_step["physics_replay"],
        # (numerator over denominator, as bench's keys)
        "physics_over_closed_loop": per_step["physics_only"] / per_step["closed_loop"],
        "replay_over_closed_loop": per_step["physics_replay"] / per_step["closed_loop"],
    }
    if args.ablations:
        full = total["ablated_full"] / steps
        result["per_block_instructions_per_step"] = {
            b: full - total[f"ablated_{b}"] / steps for b in blocks if f"ablated_{b}" in total}
    for key, value in result.items():
        print(f"{key:<36} {json.dumps(value)}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
