"""The closed loop with the box free to turn (beyond the paper): free_ramp
and turn_ramp, measured against their README figures, and a torque inside
the told bound with and without the moment balance."""

import math

import numpy as np
import pytest

from dualarm_drake.controller.laws.grasp_matrix import face_components
from dualarm_drake.scenario.config import load_scenario
from dualarm_drake.simulation.simulate import simulate

TORQUE_STEP = ["disturbance.kind=step", "disturbance.torque=0.05", "disturbance.start_time=3.0",
               "uncertainty.disturbance_torque=0.05", "controller.orientation.u_tilde_ub=null"]


@pytest.fixture(scope="module")
def free_ramp():
    return simulate(scenario=load_scenario("free_ramp"), figures=False)


@pytest.fixture(scope="module")
def turn_ramp():
    return simulate(scenario=load_scenario("turn_ramp"), figures=False)


def assert_held_and_certified(S, kkt):
    assert S["status"] == "completed" and S["grasp_held"] and S["contact_lost_samples"] == 0
    assert S["infeasible_steps"] == 0 and S["uncertified_steps"] == 0
    assert S["kkt_residual_max"] <= kkt and S["kkt_residual_max"] <= 1e-8


def test_free_ramp_tracks_and_holds_the_orientation(free_ramp):
    S = free_ramp.summary
    assert_held_and_certified(S, kkt=3e-15)                 # measured 1.44e-15
    assert S["final_position_error"] < 2e-4                 # measured 9.7e-5 m (< 1 mm asked)
    assert S["cross_track_error_max"] < 2.2e-4              # measured 1.05e-4 m
    assert S["tirt_error_max"] < 3.1e-4                     # measured 1.55e-4 m, |x_t - x|
    assert S["slip_max"] < 1.5e-4                           # measured 7.4e-5 m (< 1 mm asked)
    assert S["orientation_error_ss_max"] < 5e-5             # measured 2.3e-5 rad (< 1 mrad asked)
    assert S["orientation_error_max"] < 2.5e-4              # measured 1.1e-4 rad
    assert S["orientation_final_error"] < 1.2e-7            # measured 5.6e-8 rad
    # The measured contact forces against the distribution, and the
    # friction margin of the QP's 1.5 safety factor with the 4.35 N tangential
    # reserve (1/3 + 4.35 / (0.5 f_n)), in the turned frames.
    assert S["contact_force_error_ss_max"] < 1e-2           # measured 4.53e-3 N
    assert S["friction_margin_min"] == pytest.approx(0.6450, abs=1e-3)  # measured 0.64500
    assert S["friction_margin_min_all"] > 0.3               # the start included: 0.340
    # The moment of the measured contact forces about the centre, steady.
    assert S["contact_moment_ss_mean_abs"] < 0.01           # asked
    assert S["contact_moment_ss_mean_abs"] < 7e-6           # measured 3.5e-6 N m
    # The realised perturbation stays inside the computed bounds, per axis.
    assert np.all(np.array(S["u_tilde_ratio"]) < [0.7, 0.02, 0.14])  # measured [0.34, 0.008, 0.069]


def test_turn_ramp_turns_to_pi_over_6(turn_ramp):
    S, L = turn_ramp.summary, turn_ramp.logs
    assert_held_and_certified(S, kkt=6e-15)                 # measured 3.0e-15
    assert abs(L["theta_obj"][-1] - math.pi / 6) < 2.6e-6   # measured 1.3e-6 rad (< 1 mrad asked)
    assert S["final_position_error"] < 2.5e-4               # measured 1.23e-4 m (< 1 mm asked)
    assert S["cross_track_error_max"] < 2.5e-4              # measured 1.22e-4 m
    assert S["tirt_error_max"] < 4e-4                       # measured 2.0e-4 m, |x_t - x|
    assert S["contact_force_error_ss_max"] < 2.1e-2         # measured 1.04e-2 N
    assert S["friction_margin_min"] == pytest.approx(0.5922, abs=1e-3)  # measured 0.59224
    assert S["slip_max"] < 4e-4                             # measured 2.01e-4 m (< 1 mm asked)
    assert S["orientation_error_ss_max"] < 1.9e-5            # measured 9.2e-6 rad
    assert S["orientation_error_max"] < 5e-3                # measured 2.5e-3 rad
    assert S["contact_moment_ss_mean_abs"] < 2.2e-3         # measured 1.08e-3 N m
    assert S["u_tilde_ratio"][2] < 1.0                      # the theta bound holds: 0.33
    # on every sample too (0.53): the bound holds the arms' own turning
    # gains against the TIRT's lag at the turn's start (1.07 without)
    assert S["u_tilde_ratio_all"][2] < 1.0


def test_measured_forces_stay_inside_the_turned_cones(turn_ramp):
    """The forces each fingertip puts on the turning box (up to pi/6) lie
    inside the friction cone about its face's turned normal, with the QP's
    safety factor's reserve once the contact has built up: in steady
    motion on the QP's cone of mu / 1.5, at the ramp's corners a little
    beyond it, never near the plant's."""
    from dualarm_drake.monitoring.metrics import steady_mask
    L, s = turn_ramp.logs, turn_ramp.scenario
    settled = L["t"] > 0.02
    steady = steady_mask(L["t"], turn_ramp.handles.path)[settled]
    assert steady.sum() > 5000
    for i in (0, 1):
        fn, ft = face_components(L[f"f_contact{i}"][settled], L["theta_obj"][settled], i)
        assert np.all(fn > 4.0)    # measured 8.3 N, at the ramp's corner
        ratio = np.abs(ft) / (s.contact.mu * fn)
        assert ratio.max() < 0.8   # measured 0.70 at the corner
        assert ratio[steady].max() <= 1 / 1.5 + 1e-3   # measured 0.6665


def test_fingertips_roll_on_the_turning_faces(turn_ramp):
    """Slip along each face in the box frame stays small while the box
    turns pi/6, so the fingertips roll rather than rub (a rigidly carried
    sphere would rub r theta = 10.5 mm)."""
    L = turn_ramp.logs
    assert max(np.abs(L["slip0"]).max(), np.abs(L["slip1"]).max()) < 2.7e-4


def test_a_torque_inside_the_bound_needs_the_moment_balance():
    """0.05 N m from t = 3 s on free_ramp, told to the controller
    (uncertainty.disturbance_torque): with the moment balance the box
    turns by a few mrad and comes back; the paper's distributor on the
    free box (moment_balance: false) lets it turn 14 times as far and
    stay turned, the perturbation outside its bound (the tangential
    reserve keeps the grasp)."""
    runs = {mb: simulate(scenario=load_scenario("free_ramp", TORQUE_STEP + [
        f"distributor.moment_balance={str(mb).lower()}"]), figures=False).summary
            for mb in (True, False)}
    with_mb, without = runs[True], runs[False]
    assert with_mb["status"] == "completed" and with_mb["grasp_held"]
    assert with_mb["orientation_error_max"] < 5.5e-3        # measured 2.7e-3 rad
    assert with_mb["orientation_final_error"] < 1e-7         # measured 4.3e-8 rad
    assert with_mb["slip_max"] < 1.5e-4                      # measured 7.2e-5 m
    assert with_mb["u_tilde_ratio"][2] < 0.9                 # inside the bound: measured 0.72
    assert without["status"] == "completed" and without["grasp_held"]
    # the README's figures
    assert without["orientation_error_max"] == pytest.approx(0.0393, rel=0.1)  # measured 39.3 mrad
    assert without["orientation_final_error"] == pytest.approx(0.0156, rel=0.1)  # measured 15.6
    assert without["orientation_error_max"] > 10 * with_mb["orientation_error_max"]
    assert without["u_tilde_ratio"][2] > 1.2                  # outside the bound: measured 1.50
