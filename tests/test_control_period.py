"""A controller slower than the plant: the station holds its readings one
control period, and the controller predicts them by that period."""

import numpy as np
import pytest

from dualarm_drake.controller.controller import measurement_predictor
from dualarm_drake.monitoring.metrics import steady_mask
from dualarm_drake.scenario.config import load_scenario
from dualarm_drake.simulation.diagram import build_diagram
from dualarm_drake.simulation.simulate import simulate


def test_the_predictor_by_hand():
    D, y0 = measurement_predictor(4, 0.005)
    x = np.array([1.0, -2.0, 0.3, 0.4])
    np.testing.assert_array_equal(D @ x + y0, [1.0 + 0.005 * 0.3, -2.0 + 0.005 * 0.4, 0.3, 0.4])


def test_no_predictor_at_the_plant_step():
    """At T = h the controller reads the plant's state of t_k: nothing to
    predict, and no block in the loop."""
    h = build_diagram(load_scenario("paper_ramp"))
    assert h.design.measurement_delay == 0.0
    assert not any(k.endswith("_predictor") for k in h.controller.systems)


@pytest.mark.slow
def test_a_5ms_controller_tracks_its_tirt_in_steady_motion():
    """paper_ramp at control_period = 5 ms: without the prediction the box
    ran v T = 5.0 mm per axis ahead of the TIRT in steady motion; with it,
    |x_t - x| stays below 0.5 mm per axis (measured 0.013 and 0.061 mm),
    and 1.4 mm over the whole run (the start and the corner)."""
    s = load_scenario("paper_ramp", ["controller.control_period=0.005"])
    run = simulate(scenario=s, figures=False)
    assert run.status == "completed" and run.summary["grasp_held"]
    assert run.handles.design.measurement_delay == 0.005
    L = run.logs
    steady = steady_mask(L["t"], run.handles.path)
    error = np.abs(L["x_t"] - L["x_obj"])
    assert np.all(np.max(error[steady], axis=0) < 0.5e-3), np.max(error[steady], axis=0)
    assert np.max(error) < 2e-3
    assert run.summary["final_position_error"] < 0.2e-3  # measured 0.115 mm
