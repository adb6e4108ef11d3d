"""The figures of merit (dualarm_drake.monitoring.metrics) against hand computation
on small synthetic arrays, and the realised perturbation u~ and the final
error against a real run."""

import math

import numpy as np
import pytest

from dualarm_drake.controller.laws.reference import PiecewiseLinearPath
from dualarm_drake.monitoring.metrics import (CONTACT_SETTLE_TIME, chatter_index, force_step_times,
                                   friction_margin, realized_perturbation, steady_mask,
                                   u_tilde_counted)
from dualarm_drake.scenario.config import DisturbanceConfig, dump_scenario, load_scenario, replace
from dualarm_drake.simulation.simulate import simulate
from dualarm_drake.experiments.sweep import aggregate, run_sample

EXACT = dict(rtol=0, atol=1e-12)


# ------------------------------------------------------------- synthetic


def test_steady_mask_by_hand():
    """>= settle after the latest corner or the start; corners at 0 and 2 s."""
    path = PiecewiseLinearPath([[0, 0], [2, 2]], [2.0])
    t = np.array([0.0, 0.5, 0.999, 1.0, 1.5, 2.0, 2.5, 2.999, 3.0, 3.5])
    np.testing.assert_array_equal(
        steady_mask(t, path), [0, 0, 0, 1, 1, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(steady_mask(t, path, settle=0.5),
                                  [0, 1, 1, 1, 1, 0, 1, 1, 1, 1])
    assert steady_mask(np.zeros(0), path).shape == (0,)
    np.testing.assert_array_equal(steady_mask(np.array([0.0]), path), [False])


def test_steady_mask_counts_the_start_before_a_late_first_corner():
    """A path that waits 3 s: t in [1, 3) is 1 s after the start and
    before the motion, so steady; t in [3, 4) follows the first corner."""
    path = PiecewiseLinearPath([[0, 0], [1, 0]], [1.0], start_time=3.0)
    t = np.array([0.0, 0.5, 1.0, 2.9, 3.0, 3.9, 4.0, 4.5, 5.0])
    np.testing.assert_array_equal(steady_mask(t, path), [0, 0, 1, 1, 0, 0, 0, 0, 1])


def test_chatter_index_by_hand():
    """sum_j sum_k |du_j| / (t_end - t_0)."""
    t = np.array([0.0, 0.5, 2.0])
    u = np.array([[0.0, 0.0], [1.0, -1.0], [0.0, 1.5]])
    # x: 1 + 1, y: 1 + 2.5 -> 5.5 over 2 s
    np.testing.assert_allclose(chatter_index(t, u), 2.75, **EXACT)
    np.testing.assert_allclose(chatter_index(t, np.ones((3, 2))), 0.0, **EXACT)
    # A sign switch every sample of a period T: 2 |u| / T per axis.
    T = 1e-3
    tt = np.arange(1001) * T
    uu = np.column_stack([0.3 * (-1.0) ** np.arange(1001), np.zeros(1001)])
    np.testing.assert_allclose(chatter_index(tt, uu), 2 * 0.3 / T, rtol=1e-12)


def test_chatter_index_undefined_is_nan_not_zero():
    assert math.isnan(chatter_index(np.zeros(0), np.zeros((0, 2))))
    assert math.isnan(chatter_index(np.array([0.0]), np.array([[1.0, 2.0]])))
    assert math.isnan(chatter_index(np.array([1.0, 1.0]), np.array([[0.0, 0.0], [1.0, 1.0]])))


def test_friction_margin_by_hand():
    """1 - |f_t| / (mu f_n) where f_n > 0; a fingertip out of contact
    (f_n = 0, or pulling) is NaN, not 0 (0 would read as 'on the cone's
    edge')."""
    f = np.array([[10.0, 2.0], [4.0, -3.0], [2.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1e-7, 0.0]])
    fn, margin = friction_margin(f, 0.5)
    np.testing.assert_array_equal(fn, f[:, 0])
    np.testing.assert_allclose(margin[:3], [1 - 2 / 5, 1 - 3 / 2, 1.0], **EXACT)
    assert np.all(np.isnan(margin[3:]))
    fn, margin = friction_margin(np.zeros((0, 2)), 0.5)
    assert fn.shape == margin.shape == (0,)
    # mu = 0 in contact: all tangential load is outside the cone.
    _, margin = friction_margin(np.array([[5.0, 0.0], [5.0, 1.0]]), 0.0)
    assert margin[0] == 1.0 and margin[1] < 0.0


def test_realized_perturbation_by_hand():
    """u~_k = f_d,k / m^0 - g - (xd_k+1 - xd_k) / dt; the last row and a
    gap wider than the control period are NaN."""
    T = 1e-3
    t = np.array([0.0, 1e-3, 2e-3, 4e-3, 5e-3])
    xd = np.array([[0.0, 0.0], [0.002, -0.001], [0.003, 0.0], [0.0, 0.0], [0.001, 0.001]])
    f_d = np.array([[1.0, 10.0], [0.5, 9.0], [0.0, 0.0], [2.0, 2.0], [7.0, 7.0]])
    m0, g = 2.0, 10.0
    ut = realized_perturbation(t, xd, f_d, m0, g, T)
    expected = np.array([
        [0.5 - 2.0, 5.0 - 10.0 + 1.0],
        [0.25 - 1.0, 4.5 - 10.0 - 1.0],
        [np.nan, np.nan],          # 2 ms to the next sample
        [1.0 - 1.0, 1.0 - 10.0 - 1.0],
        [np.nan, np.nan]])         # no next state
    np.testing.assert_allclose(ut, expected, **EXACT)
    assert realized_perturbation(t[:1], xd[:1], f_d[:1], m0, g, T).shape == (1, 2)
    assert np.all(np.isnan(realized_perturbation(t[:1], xd[:1], f_d[:1], m0, g, T)))
    assert realized_perturbation(t[:0], xd[:0], f_d[:0], m0, g, T).shape == (0, 2)
    # A coarser log (every 2 control periods): nothing is observable.
    assert np.all(np.isnan(realized_perturbation(t[[0, 2]], xd[[0, 2]], f_d[[0, 2]], m0, g, T)))


def test_u_tilde_counted_by_hand():
    """Not within CONTACT_SETTLE_TIME of a force step (t = 0, the corners,
    a step's edges), and per axis the disturbance within its bound."""
    path = PiecewiseLinearPath([[0, 0], [1, 1]], [0.05])
    dist = DisturbanceConfig(kind="impulse", force=[2.0, 0.1], start_time=0.1, duration=0.01)
    np.testing.assert_allclose(force_step_times(path, dist), [0.0, 0.05, 0.1, 0.11], **EXACT)
    assert force_step_times(path, DisturbanceConfig(kind="sinusoid", start_time=0.1)).tolist() == [0.0, 0.05]
    t = np.array([0.0, 0.019, 0.02, 0.05, 0.069, 0.07, 0.1, 0.105, 0.11, 0.129, 0.13])
    f = np.zeros((len(t), 2))
    f[6:8] = [2.0, 0.1]
    counted = u_tilde_counted(t, force_step_times(path, dist), f, [1.0, 0.1])
    assert CONTACT_SETTLE_TIME == 0.02
    np.testing.assert_array_equal(counted[:, 0], [0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(counted[:, 1], [0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 1])
    # Only the bound: the y component (0.1 <= 0.1) counts, x (2 > 1) not.
    counted = u_tilde_counted(t, [], f, [1.0, 0.1])
    assert not counted[6:8, 0].any() and counted[:, 1].all() and counted[[0, 5, 8], 0].all()


def test_sweep_aggregates_the_worst_ratio_per_axis():
    s = load_scenario("robust_ramp")

    def record(i, ratio, ratio_all):
        summary = {"status": "completed", "grasp_held": True, "u_tilde_ub": [1.0, 2.0],
                   "u_tilde_ratio": ratio, "u_tilde_ratio_all": ratio_all}
        return {"index": i, "summary": summary}

    out = aggregate(s, [record(0, [0.4, 0.9], [1.2, 0.9]), record(1, [0.6, None], [0.7, 1.1]),
                        {"index": 2, "error": "boom"}, None])
    assert out["u_tilde_ratio_max"] == [0.6, 0.9]
    assert out["u_tilde_ratio_all_max"] == [1.2, 1.1]
    assert aggregate(s, [record(0, None, [None, None])])["u_tilde_ratio_max"] == [None, None]
    # Three axes (a box free to turn): the theta ratio is aggregated too.
    out = aggregate(s, [record(0, [0.4, 0.9, 0.3], [1.2, 0.9, 0.5]),
                        record(1, [0.6, 0.2, 0.7], [0.7, 1.1, 0.4])])
    assert out["u_tilde_ratio_max"] == [0.6, 0.9, 0.7]
    assert out["u_tilde_ratio_all_max"] == [1.2, 1.1, 0.5]


def test_sweep_sample_with_u_tilde_is_not_a_nan_run():
    """u_tilde's undefined last row is documented NaN, not a sample that
    turned NaN (sweep.NAN_ALLOWED_LOGS); its ratios reach the record."""
    s = replace(load_scenario("robust_ramp"), duration=0.1)
    record = run_sample(dump_scenario(s), 0)
    assert "error" not in record, record.get("traceback")
    assert record["nonfinite_logs"] == [] and record["nonfinite"] == []
    # x, y measured; theta null (robust_ramp's box is locked).
    ratio = record["summary"]["u_tilde_ratio_all"]
    assert all(v is not None for v in ratio[:2]) and ratio[2] is None


# ------------------------------------------------------------- a real run


@pytest.fixture(scope="module")
def ramp_2s():
    """paper_ramp stopped at 2 s of its 10 s path."""
    return simulate(scenario=load_scenario("paper_ramp", duration=2.0), figures=False)


def test_final_position_error_is_against_the_reference_at_the_end(ramp_2s):
    """A run stopped by --duration before the path ends is measured
    against the path at its final time (the logged x_r's last sample),
    not the path's end 11.3 m away."""
    S, L = ramp_2s.summary, ramp_2s.logs
    np.testing.assert_allclose(L["x_ref"][-1], [2.0, 2.0], **EXACT)
    assert np.linalg.norm(L["x_obj"][-1] - [10.0, 10.0]) > 11.0  # what it used to report
    assert S["final_position_error"] == pytest.approx(
        float(np.linalg.norm(L["x_obj"][-1] - L["x_ref"][-1])), rel=1e-15)
    assert S["final_position_error"] < 2e-4  # measured 1.4e-4


def test_forward_difference_is_the_plants_step(ramp_2s):
    """The box's acceleration over the step a logged command drives is
    the forward difference: m0 (xdd + g) equals the logged contact forces
    (+ disturbance, none here) to 7e-8 N (measured 3.1e-8 N); the backward
    difference is off by newtons (measured 3.0 N)."""
    s, L = ramp_2s.scenario, ramp_2s.logs
    h = s.plant.time_step
    g = np.array([0.0, s.plant.gravity])
    xdd = np.diff(L["xd_obj"], axis=0) / h
    forces = (L["f_contact0"] + L["f_contact1"] + L["f_disturbance"])
    forward = s.object.mass * (xdd + g) - forces[:-1]
    backward = s.object.mass * (xdd[:-1] + g) - forces[1:-1]
    assert np.abs(forward).max() < 7e-8    # measured 3.1e-8 N
    assert np.abs(backward).max() > 1.5    # measured 2.97 N


def test_u_tilde_log_uses_the_controllers_commanded_acceleration(ramp_2s):
    """a' = f_d / m^0 - g (eq 2) is eq 3 from the logged reference,
    measurement and u to rounding; u_tilde = a' - forward difference."""
    s, L = ramp_2s.scenario, ramp_2s.logs
    k = s.controller
    g = np.array([0.0, s.plant.gravity])
    eq3 = (L["xdd_ref"] + np.asarray(k.kv) * (L["xd_ref"] - L["xd_obj_est"])
           + np.asarray(k.kp) * (L["x_ref"] - L["x_obj_est"]) - L["u"][:, :2])
    a_cmd = L["f_d"] / s.model_object_mass() - g
    np.testing.assert_allclose(a_cmd, eq3, rtol=0, atol=1e-13)  # measured 8.3e-15 m/s^2
    xdd = np.diff(L["xd_obj"], axis=0) / s.plant.time_step
    # measured 8.3e-14 m/s^2 (the difference quotient's rounding, eps / dt)
    np.testing.assert_allclose(L["u_tilde"][:-1, :2], a_cmd[:-1] - xdd, rtol=0, atol=1e-12)
    assert np.all(np.isnan(L["u_tilde"][-1]))
    S = ramp_2s.summary
    # paper_ramp gives ut_ub = 1 (not computed); measured [0.39, 2.4e-4]
    # once the contact has settled and [5.26, 2.4e-4] with the start's first
    # steps (the squeeze building up along x).
    assert S["u_tilde_ratio"][0] < 0.5 and S["u_tilde_ratio"][1] < 5e-4
    assert S["u_tilde_ratio_all"][0] > 3.0


def test_coarse_log_leaves_u_tilde_undefined():
    """logging.period of 2 control periods: u~ is not observable (null in
    the summary, not a number that looks fine)."""
    s = replace(load_scenario("paper_ramp"), **{"duration": 0.1, "logging.period": 0.002})
    run = simulate(scenario=s, figures=False)
    assert np.all(np.isnan(run.logs["u_tilde"]))
    assert run.summary["u_tilde_realized_max"] == [None, None, None]
    assert run.summary["u_tilde_ratio_all"] == [None, None, None]
