"""The box starting off the path's first waypoint: the TIRT of
eq. (83) starts at the measured object state and absorbs the initial error
while the grasp holds."""

import numpy as np
import pytest

from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate


@pytest.fixture(scope="module")
def offset_run():
    """paper_ramp with the box at (0.3, -0.2) instead of (0, 0), for 4 s."""
    s = load_scenario("paper_ramp", ["object.initial_position=[0.3,-0.2]"])
    return simulate(scenario=replace(s, duration=4.0), figures=False)


def test_initial_error_decays_and_the_grasp_holds(offset_run):
    s = offset_run.summary
    assert s["status"] == "completed"
    assert s["grasp_held"] and s["contact_lost_samples"] == 0
    assert s["slip_max"] < 5e-5                      # measured 2.5e-5
    assert s["infeasible_steps"] == 0 and s["uncertified_steps"] == 0

    L = offset_run.logs
    t, e = L["t"], L["tracking_error"]               # |x_r - x_obj|
    assert e[0] == pytest.approx(np.hypot(0.3, 0.2), abs=1e-12)  # 0.36 m, measured 6e-17 off
    # The box follows the TIRT through the transient (measured 1.4e-4 m)...
    assert s["tirt_error_max"] < 2.5e-4
    assert s["kkt_residual_max"] <= 1e-14                 # measured 7.0e-16
    # ...and the TIRT (Kp = 25, Kv = 10: critically damped at 5 rad/s)
    # carries it onto the path: 4.4 % of the error left at 1 s, the ramp's
    # steady lag (2.7e-5 m, 7.6e-5 of it) in the last 0.5 s.
    assert e[np.searchsorted(t, 1.0)] < 0.07 * e[0]
    assert np.max(e[t >= 3.5]) < 1.6e-4 * e[0]
