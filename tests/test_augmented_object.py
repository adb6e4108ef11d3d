"""The augmented object (controller.augmented_object): each arm commanded
the box's own acceleration a', so that under u the box and the arms move as
one body. Its arm law by hand, its break frequency against kappa omega_max,
and the free box's counterexample of the rotation bound under both arm
laws."""

import numpy as np
import pytest

from dualarm_drake.controller.laws.arm_actuation import augmented_acceleration
from dualarm_drake.experiments.break_frequency import break_frequencies
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate


def test_augmented_acceleration_by_hand():
    """Locked: -u_xy. Free, arm 0 on the left face of a 0.2 m box with a
    0.02 m fingertip rolling (roll = r): at theta = 0 its lever p'(0) =
    S o0 + (0, r) = (0, -(w/2 + r)) + (0, r) = (0, -w/2), so the turn's
    bracket, (20 - 10)(0.05 - 0.01) + (100 - 25)(0.002 - 0) - 0.3 = 0.25,
    moves it along -y by 0.1 * 0.25."""
    u = np.array([0.4, -0.7, 0.3])
    np.testing.assert_array_equal(
        augmented_acceleration(np.zeros(9), u, grasp_offset=[0.12, 0.0], roll=0.0,
                               kp=[25.0, 25.0], kv=[10.0, 10.0]), [-0.4, 0.7])
    reference = np.zeros(9)
    reference[2], reference[5] = 0.002, 0.05        # theta_r, thetad_r
    x_m = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.01])  # theta = 0, thetad = 0.01
    a = augmented_acceleration(reference, u, x_m, grasp_offset=[0.12, 0.0], roll=0.02,
                               kp=[25.0, 25.0], kv=[10.0, 10.0], orientation_gains=(100.0, 20.0))
    bracket = 10.0 * 0.04 + 75.0 * 0.002 - 0.3
    np.testing.assert_allclose(a, [-0.4, 0.7 - 0.1 * bracket], rtol=0, atol=1e-15)


def test_the_break_frequency_is_kappa_omega_max():
    """robust_ramp held at rest, a 0.3 N step force: s relaxes at kappa
    omega_max. The paper's arm law: kappa = m^0 / (m0 + M) = 0.233 (x),
    0.100 (y), measured 28.1 and 10.9 /s against 23.3 and 10.0. The
    augmented object: kappa = 1 - d / (m0 + M) = 0.90, 0.96, measured 121
    and 107 /s against 90 and 96 (the contact's compliance along the
    normal adds to x): at least 4 times faster on both axes."""
    r = break_frequencies(load_scenario("robust_ramp"))
    paper, aug = np.array(r["paper"]["measured"]), np.array(r["augmented"]["measured"])
    np.testing.assert_allclose(r["paper"]["kappa"], [0.7 / 3.0, 0.7 / 7.0], rtol=1e-12)
    np.testing.assert_allclose(r["augmented"]["kappa"], [0.9, 1 - 0.3 / 7.0], rtol=1e-12)
    np.testing.assert_allclose(paper, r["paper"]["predicted"], rtol=0.3)
    assert np.all(aug >= 0.8 * np.array(r["augmented"]["predicted"]))
    assert np.all(aug >= 4.0 * paper)  # measured 4.3 (x), 9.8 (y)


#: The rotation bound's counterexample: free_ramp with 2 % arm mass errors
#: declared and the arms' models 2 % heavy and light, on a 2 m ramp.
COUNTER = {"uncertainty.arm_mass_error": 0.02, "arm0.model_mass_scale": 1.02,
           "arm1.model_mass_scale": 0.98, "reference.waypoints": [[0.0, 0.0], [2.0, 2.0]],
           "reference.segment_durations": [2.0], "duration": 3.5}


@pytest.mark.parametrize("augmented", [False, True])
def test_the_counterexample_stays_in_its_boundary_layer(augmented):
    """The theta bound now holds the arms' weight-error moment and their
    own gains: once settled the realised |u~_theta| is within it, and the
    box stays level (< 1 mrad steady; before, with the moment left out, it
    was 2.0 times the bound and the box tilted 39 mrad). The paper's arm
    law needs a bound 11 times the augmented object's (measured 50.0 and
    4.44 rad/s^2: the arms' inertia divides the perturbation only when
    they are commanded the box's acceleration)."""
    s = replace(load_scenario("free_ramp"), **COUNTER,
                **{"controller.augmented_object": augmented})
    S = simulate(scenario=s, out_dir=None, figures=False).summary
    assert S["status"] == "completed" and S["grasp_held"]
    assert S["u_tilde_ub"][2] == pytest.approx(4.4397 if augmented else 49.981, rel=1e-4)
    assert S["u_tilde_ratio"][2] <= 1.0  # measured 0.56 (paper), 0.73 (augmented)
    assert S["orientation_error_ss_max"] < 1e-3  # measured 0.10, 0.005 mrad


def test_the_controller_commands_each_arm_the_box_acceleration():
    """The augmented controller alone (free_ramp), its measured ports fixed
    off the TIRT (the box turned by 5 mrad and moving, so u != 0 on all
    three axes): each arm's tau'_i is the Python formula of
    arm_feedforward with the controller's own u and x_measured, to 1e-12,
    its augmented part (augmented_acceleration) not 0. What it makes the
    box do: test_the_box_accelerates_at_a_prime_whatever_u."""
    from dualarm_drake.controller.controller import make_controller
    from dualarm_drake.controller.design import design_controller
    from dualarm_drake.controller.laws.arm_actuation import arm_feedforward
    from dualarm_drake.robot.description import MEASURED_PORTS
    from dualarm_drake.simulation.diagram import measure_initial_state
    from dualarm_drake.station.station import make_station

    s = load_scenario("free_ramp", ["controller.augmented_object=true"])
    initial = measure_initial_state(s, make_station(s))
    design = design_controller(s, initial)
    assert design.augmented == (100.0, 20.0)
    controller = make_controller(s, design)
    context = controller.CreateDefaultContext()
    values = {MEASURED_PORTS[0]: np.array(initial.arm_states[0], float),
              MEASURED_PORTS[1]: np.array(initial.arm_states[1], float),
              MEASURED_PORTS[2]: np.array(initial.box_pose, float)}
    for port, value in values.items():
        controller.GetInputPort(port).FixValue(context, value)
    controller.set_initial_state(context)
    moved = values[MEASURED_PORTS[2]].copy()
    moved[2], moved[5] = 0.005, -0.02
    arm0 = values[MEASURED_PORTS[0]].copy()
    arm0[2:] = [0.01, -0.03]
    controller.GetInputPort(MEASURED_PORTS[2]).FixValue(context, moved)
    controller.GetInputPort(MEASURED_PORTS[0]).FixValue(context, arm0)
    get = {p: np.array(controller.GetOutputPort(p).Eval(context))
           for p in ("u", "reference", "x_measured", "tau_prime0", "tau_prime1")}
    assert np.all(np.abs(get["u"]) > 1e-3), get["u"]
    states = (arm0, values[MEASURED_PORTS[1]])
    for i, a in enumerate(design.arms):
        common = dict(J=a.J, base=a.base, grasp_offset=design.grasp_offsets[i], H=a.H, g=a.g,
                      kp=s.controller.kp, kv=s.controller.kv, turning=design.path.turns,
                      roll=design.rolls[i])
        expected = arm_feedforward(get["reference"], states[i], u=get["u"],
                                   x_measured=get["x_measured"], orientation_gains=(100.0, 20.0),
                                   **common)
        np.testing.assert_allclose(get[f"tau_prime{i}"], expected, rtol=1e-12, atol=1e-12)
        added = augmented_acceleration(get["reference"], get["u"], get["x_measured"],
                                       grasp_offset=design.grasp_offsets[i], roll=design.rolls[i],
                                       kp=s.controller.kp, kv=s.controller.kv,
                                       orientation_gains=(100.0, 20.0))
        assert np.linalg.norm(added) > 1e-3


@pytest.mark.parametrize("augmented, slope, allowed", [(False, -2.0 / 3.0, 0.05),
                                                       (True, 0.0, 0.1)])
def test_the_box_accelerates_at_a_prime_whatever_u(augmented, slope, allowed):
    """free_ramp, 0.5 s, each arm law: the box's acceleration in the plant
    (the forward difference of its velocity over the step each logged
    command drives) against a' of eq 3 (from the logged reference,
    measurement and u), a' - xdd regressed on u_x over the samples after
    the contact settles (20 ms), while u_x sweeps from 0 to -0.56 (paper)
    and -0.70 m/s^2 (augmented) at the ramp's start.

    The paper's arm law commands the arms a' + u and the box's force m^0
    a': the rigid grasp splits the difference, xdd = a' + (1 - kappa) u,
    kappa = m^0 / (m0 + M_x) = 1/3 (the 1 kg box, the arms' 2 kg along x),
    so the slope is -2/3: measured -0.678 (correlation -0.996). The
    augmented object commands each arm a' itself: the box's acceleration
    does not see u, measured slope 0.051 (what is left, correlation 0.25,
    is the contact's compliance along the normal). Along y, u_y stays
    below 1.5e-4 m/s^2 here, under the contact's own transients: not
    regressed."""
    s = load_scenario("free_ramp", [f"controller.augmented_object={str(augmented).lower()}"],
                      duration=0.5)
    L, k = simulate(scenario=s, figures=False).logs, s.controller
    a_prime = (L["xdd_ref"] + np.asarray(k.kv) * (L["xd_ref"] - L["xd_obj_est"])
               + np.asarray(k.kp) * (L["x_ref"] - L["x_obj_est"]) - L["u"][:, :2])
    xdd = np.diff(L["xd_obj"], axis=0) / s.plant.time_step
    settled = L["t"][:-1] >= 0.02
    u = L["u"][:-1, 0][settled]
    assert np.ptp(u) > 0.5                                   # measured 0.57, 0.70
    fitted = np.polyfit(u, (a_prime[:-1, 0] - xdd[:, 0])[settled], 1)[0]
    assert abs(fitted - slope) < allowed, fitted
