#!/usr/bin/env python3
"""The paper's experiment (Fig. 5): the ramp from (0, 0) to (10, 10).

    python scripts/run_paper_ramp.py [--out out/paper_ramp] [--set KEY=VALUE ...]

Writes log.npz, summary.json, scenario.yaml, fig5_trajectories.png,
time_histories.png and joints.png; the same as `dualarm-sim run paper_ramp --out DIR`.
"""

import argparse
import json
import sys
from pathlib import Path

from dualarm_drake.cli import run_exit_status
from dualarm_drake.scenario.config import ScenarioError, load_scenario
from dualarm_drake.simulation.simulate import simulate


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/paper_ramp"))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    try:
        scenario = load_scenario("paper_ramp", args.overrides)
        run = simulate(scenario=scenario, out_dir=args.out, overwrite=args.overwrite, progress=True)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(run.summary, indent=2))
    print(f"Fig. 5: {args.out / 'fig5_trajectories.png'}", file=sys.stderr)
    return run_exit_status(run.summary)


if __name__ == "__main__":
    sys.exit(main())
