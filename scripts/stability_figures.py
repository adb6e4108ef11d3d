"""The README's spectrum, root locus and impulse figures of merit: free_ramp
held at rest with the moment balance and without (docs/stability_free_ramp.png),
the impulse checks at 0.002 and 0.02 N m, and a root locus over controller.kp
(docs/root_locus_kp.png). Prints the numbers the README quotes."""

import json
import sys
from pathlib import Path

import numpy as np

from dualarm_drake.experiments.stability import (at_rest, impulse_decay, linearize,
                                                 plot_spectrum, root_locus)
from dualarm_drake.scenario.config import load_scenario

DOCS = Path(__file__).resolve().parent.parent / "docs"


def main() -> int:
    results, rows = [], {}
    for mb in ("true", "false"):
        s = at_rest(load_scenario("free_ramp", [f"distributor.moment_balance={mb}"], duration=2.0))
        r = linearize(s, 1.0)
        results.append(r)
        rows[mb] = {"slowest_theta_mode": r["slowest_theta_mode"], "counts": r["counts"],
                    "largest_rate": r["largest_rate"], "step_agreement": r["step_agreement"],
                    "autodiff_vs_differences": r["autodiff_vs_differences"],
                    "linearisation_wall_time_s": r["linearisation_wall_time_s"],
                    "impulse": {}}
        for torque in (0.002, 0.02):
            imp = impulse_decay(s, torque=torque)
            rows[mb]["impulse"][torque] = {k: imp[k] for k in ("rate", "frequency",
                                                               "fit_residual", "peak_tilt")}
    plot_spectrum(results, DOCS / "stability_free_ramp.png",
                  titles=["free_ramp at rest, moment balance", "free_ramp at rest, force balance"])
    s = at_rest(load_scenario("free_ramp", duration=2.0))
    locus = root_locus(s, "controller.kp", np.linspace(10, 100, 7), 1.0, Path("/tmp"),
                       workers=2)
    (Path("/tmp") / "root_locus.png").replace(DOCS / "root_locus_kp.png")
    rows["locus"] = [(p["value"], p["slowest_theta_mode"]["rate"] if p["slowest_theta_mode"]
                      else None, [round(m["rate"], 2) for m in p["leading"][:4]])
                     for p in locus["points"]]
    print(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
