"""The boundary layer's break frequency under the paper's arm law and under
the augmented object (dualarm_drake.experiments.break_frequency).

Usage: python scripts/break_frequency.py [SCENARIO]   (default robust_ramp)
"""

from __future__ import annotations

import sys

from dualarm_drake.experiments.break_frequency import break_frequencies
from dualarm_drake.scenario.config import load_scenario


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "robust_ramp"
    result = break_frequencies(load_scenario(name))
    print(f"{name}: the box at rest, a 0.3 N step force on each axis at 0.5 s")
    print("| arm law | kappa [x, y] | kappa omega_max [1/s] | measured rate of s [1/s] |")
    print("|---|---|---|---|")
    for law, r in result.items():
        print(f"| {law} | {r['kappa'][0]:.3f}, {r['kappa'][1]:.3f} | "
              f"{r['predicted'][0]:.1f}, {r['predicted'][1]:.1f} | "
              f"{r['measured'][0]:.1f}, {r['measured'][1]:.1f} |")


if __name__ == "__main__":
    main()
