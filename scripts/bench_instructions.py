"""Instructions per plant step, counted by valgrind's callgrind: the
closed loop against the physics alone, free of this shared machine's noise.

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
  - closed_loop: the scenario as the product runs it (logging included).

Usage: python scripts/bench_instructions.py [SCENARIO] [--duration 0.3]
(about a minute per case; valgrind must be installed).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CASE = r"""
import sys
from dualarm_drake.bench import physics_only_us_per_step
from dualarm_drake.replay import replay_actuation
from dualarm_drake.scenario import load_scenario, replace
from dualarm_drake.simulate import simulate
case, name, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = replace(load_scenario(name), duration=duration)
if case == "physics_only":
    physics_only_us_per_step(s, duration)
else:
    run = simulate(scenario=s, figures=False)
    if case == "physics_replay":
        replay_actuation(run)
"""


def count(case: str, scenario: str, duration: float, work: Path) -> int:
    """Instructions inside Simulator::AdvanceTo for one case."""
    script = work / "case.py"
    script.write_text(CASE)
    out = subprocess.run(
        ["valgrind", "--tool=callgrind", "--collect-atstart=no",
         "--toggle-collect=drake::systems::Simulator<double>::AdvanceTo*",
         f"--callgrind-out-file={work / (case + '.out')}",
         sys.executable, str(script), case, scenario, str(duration)],
        capture_output=True, text=True, check=True)
    match = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
    if match is None:
        raise RuntimeError(f"callgrind printed no count for {case}:\n{out.stderr[-2000:]}")
    return int(match.group(1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper_ramp")
    parser.add_argument("--duration", type=float, default=0.3, help="simulated seconds per case")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (apt-get install valgrind)", file=sys.stderr)
        return 2
    from dualarm_drake.scenario import load_scenario
    steps = round(args.duration / load_scenario(args.scenario).plant.time_step)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        total = {c: count(c, args.scenario, args.duration, work)
                 for c in ("physics_only", "physics_replay", "closed_loop")}
    # physics_replay's process runs the closed loop first, then the replay.
    per_step = {"physics_only": total["physics_only"] / steps,
                "physics_replay": (total["physics_replay"] - total["closed_loop"]) / steps,
                "closed_loop": total["closed_loop"] / steps}
    result = {
        "scenario": args.scenario, "steps": steps,
        "instructions_per_step": per_step,
        "control_stack_instructions_per_step": per_step["closed_loop"] - per_step["physics_replay"],
        "closed_loop_over_physics": per_step["physics_only"] / per_step["closed_loop"],
        "closed_loop_over_replay": per_step["physics_replay"] / per_step["closed_loop"],
    }
    for key, value in result.items():
        print(f"{key:<36} {json.dumps(value)}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
