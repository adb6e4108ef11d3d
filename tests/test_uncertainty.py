"""The bound ut_ub on the perturbation u~ (eq 92, dualarm_drake.controller.uncertainty)
against a brute-force worst case over the bounded parameters, against the
u~ a run realises, and the grasp reserves against hand computation."""

import itertools

import numpy as np
import pytest

from dualarm_drake.monitoring.metrics import CONTACT_SETTLE_TIME, force_step_times, u_tilde_counted
from arms import PAPER_J as J


def arm_inertia(s, i):
    """The true H_i = diag(m_i1 + m_i2, m_i2) of arm i (eq 29), by hand."""
    a = getattr(s, f"arm{i}")
    return np.diag([a.link1_mass + a.link2_mass, a.link2_mass]), None
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate
from dualarm_drake.controller.uncertainty import (arm_rotational_inertia_range, arm_turn_terms,
                                       max_tirt_acceleration, model_object_inertia, normal_margin,
                                       tangential_margin, u_tilde_bound, u_tilde_bound_theta,
                                       u_tilde_bounds)

#: robust_ramp on a 2 m ramp (corner at t = 2 s, where the TIRT's
#: acceleration peaks at Kv |v| = 20 m/s^2), 3 s in all.
SHORT = {"reference.waypoints": [[0.0, 0.0], [2.0, 2.0]],
         "reference.segment_durations": [2.0], "duration": 3.0}


def rigid_grasp_u_tilde(s, *, m0, scales, f_ext, friction, a_pd, u):
    """u~ = a' - xdd (eq 82) of the box and the two arms as rigid bodies,
    solved from the force balances themselves, not from uncertainty.py's
    closed form. Unknowns xdd, f_arm0, f_arm1 (6):

        box (eq 1):     m0 (xdd + g) = f_arm0 + f_arm1 + f_ext
        arm i (29-31):  M_i (xdd + g) = M^_i (a_pd + g) + f_di - f_arm,i - fric_i

    (M^_i = J_i H_i J_i^T of the scenario's arm, the controller's model; M_i
    = M^_i / scale_i the true arm, |M^_i - M_i| <= eps_a M_i for scale_i in
    [1 - eps_a, 1 + eps_a];
    the arm's commanded acceleration a_pd = a' + u, eq 3 without u), with
    f_d0 + f_d1 = f_d = m^0 (a' + g) (eq 2) split with an internal force
    (it cancels) and the fingertips moving with the box."""
    g = np.array([0.0, s.plant.gravity])
    m_model = s.model_object_mass()
    a_cmd = a_pd - u
    f_d = m_model * (a_cmd + g)
    f_di = [0.5 * f_d + [5.0, 0.0], 0.5 * f_d - [5.0, 0.0]]
    A = np.zeros((6, 6))
    b = np.zeros(6)
    I2 = np.eye(2)
    A[0:2, 0:2] = m0 * I2
    A[0:2, 2:4] = A[0:2, 4:6] = -I2
    b[0:2] = f_ext - m0 * g
    for i in range(2):
        H = arm_inertia(s, i)[0]
        M_model = J[i] @ H @ J[i].T  # the controller's model: the scenario's arm
        M = M_model / scales[i]      # an admitted true arm, |M^ - M| <= eps_a M
        rows = slice(2 + 2 * i, 4 + 2 * i)
        A[rows, 0:2] = M
        A[rows, 2 + 2 * i:4 + 2 * i] = I2
        b[rows] = M_model @ (a_pd + g) - M @ g + f_di[i] - friction[i]
    xdd = np.linalg.solve(A, b)[0:2]
    return a_cmd - xdd


def brute_force_max(s, ub, n_random=200, seed=0):
    """max |u~_j| over the corners of the parameter box (and random
    interior points) for |a_pd,j| <= A_j, |u_j| <= ut_ub,j + eta_j: the
    accelerations the bound assumes (|a'_j| = |a_pd,j - u_j| up to
    A_j + ut_ub,j + eta_j)."""
    unc = s.uncertainty
    m_model = s.model_object_mass()
    eps0, eps_a = unc.object_mass_error, unc.arm_mass_error
    masses = [m_model / (1 + eps0), m_model / (1 - eps0)]
    M_total = np.array([sum(a.link2_mass for a in (s.arm0, s.arm1)),
                        sum(a.link1_mass + a.link2_mass for a in (s.arm0, s.arm1))])
    masses += [m for c in {1 - eps_a, 1 + eps_a} for m in m_model - M_total / c
               if masses[0] < m < masses[1]]  # the breakpoints d = -M of the true arms
    A = max_tirt_acceleration(s)[:2]
    U = ub + np.asarray(s.controller.eta)
    F, fr = np.asarray(unc.disturbance_force), unc.joint_friction
    worst = np.zeros(2)
    pm = (-1.0, 1.0)
    for m0, s0, s1, fx, fy, f0x, f0y, f1x, f1y, ax, ay, ux, uy in itertools.product(
            masses, *[(1 - eps_a, 1 + eps_a)] * 2, *[pm] * 10):
        ut = rigid_grasp_u_tilde(
            s, m0=m0, scales=(s0, s1), f_ext=F * [fx, fy],
            friction=(fr * np.array([f0x, f0y]), fr * np.array([f1x, f1y])),
            a_pd=A * [ax, ay], u=U * [ux, uy])
        worst = np.maximum(worst, np.abs(ut))
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        ut = rigid_grasp_u_tilde(
            s, m0=rng.uniform(masses[0], masses[1]), scales=rng.uniform(1 - eps_a, 1 + eps_a, 2),
            f_ext=rng.uniform(-F, F), friction=rng.uniform(-fr, fr, (2, 2)),
            a_pd=rng.uniform(-A, A), u=rng.uniform(-U, U))
        assert np.all(np.abs(ut) <= ub * (1 + 1e-12))
    return worst


CASES = {
    "robust_ramp": {},
    "only_object_mass_error": {"disturbance.kind": "none", "uncertainty.disturbance_force": [0.0, 0.0]},
    "every_error": {"uncertainty.arm_mass_error": 0.1, "uncertainty.joint_friction": 0.2,
                    "uncertainty.disturbance_force": [0.5, 0.4], "controller.eta": [0.3, 0.7]},
    # m^0 - M_x = 8 kg lies inside the admitted masses [6.67, 20]: the
    # breakpoint d = -M_x of the bound's maximisation.
    "heavy_box": {"object.mass": 10.0, "controller.model_object_mass": 10.0,
                  "uncertainty.object_mass_error": 0.5},
}


@pytest.mark.parametrize("case", list(CASES))
def test_bound_is_the_brute_force_worst_case(case):
    """ut_ub bounds u~ for every admitted plant and is attained: equal to
    the worst corner to 1e-12 (the closed form of uncertainty.py is the
    exact worst case of its rigid-grasp model; measured 2.2e-16)."""
    s = replace(load_scenario("robust_ramp"), **CASES[case])
    ub = u_tilde_bound(s)
    worst = brute_force_max(s, ub)
    np.testing.assert_allclose(worst, ub, rtol=1e-12)


def test_only_object_mass_error_by_hand():
    """robust_ramp's numbers (A = Kv |v| = 20, M = [2, 6] kg, m^0 = 0.7,
    eps0 = 0.3, F = 0.3 N, eta = 0.5): the worst plant is the heaviest box
    m0 = m^0/(1 - eps0) = 1 kg, d = 0.3 kg, and the fixed point's
    denominator is m^0 (d >= -M):

        ut_ub,x = (0.3 * 20 + 2.3 * 0.5 + 0.3) / 0.7           = 10.642857...
        ut_ub,y = (0.3 * (20 + 9.81) + 6.3 * 0.5 + 0.3) / 0.7  = 17.704285...

    and that plant at a_pd = +A, u = -(ut_ub + eta) attains it exactly.
    Without the disturbance only the mass error is left."""
    s = load_scenario("robust_ramp")
    np.testing.assert_array_equal(max_tirt_acceleration(s), [20.0, 20.0, 0.0])
    ub = u_tilde_bound(s)
    np.testing.assert_allclose(ub, [7.45 / 0.7, 12.393 / 0.7], rtol=1e-12)
    s0 = replace(s, **CASES["only_object_mass_error"])
    ub0 = u_tilde_bound(s0)
    np.testing.assert_allclose(ub0, [(6.0 + 1.15) / 0.7, (8.943 + 3.15) / 0.7], rtol=1e-12)
    U = ub0 + 0.5
    corner = rigid_grasp_u_tilde(s0, m0=1.0, scales=(1.0, 1.0), f_ext=np.zeros(2),
                                 friction=(np.zeros(2), np.zeros(2)),
                                 a_pd=np.array([20.0, 20.0]), u=-U)
    np.testing.assert_allclose(np.abs(corner), ub0, rtol=1e-12)


def test_the_bound_holds_the_plant_that_broke_its_first_derivation():
    """The first derivation (f_arm0 + f_arm1 = f_d, divided by m0 alone)
    gave [9.58, 13.79] on robust_ramp: its true plant (m0 = 1 kg) at the
    TIRT's peak with rho saturated at that bound exceeds it along y
    (measured 1.028 times). uncertainty.u_tilde_bound's [10.64, 17.70]
    holds that plant, and the plant at its own saturation attains it
    (test_only_object_mass_error_by_hand)."""
    s = load_scenario("robust_ramp")
    old = np.array([9.581632653061224, 13.78591836734694])
    ub = u_tilde_bound(s)
    eta = np.asarray(s.controller.eta, float)

    def plant_at(rho):
        return np.abs(rigid_grasp_u_tilde(s, m0=1.0, scales=(1.0, 1.0), f_ext=np.array([0.3, -0.3]),
                                          friction=(np.zeros(2), np.zeros(2)),
                                          a_pd=np.array([20.0, 20.0]), u=-(rho + eta)))
    broke = plant_at(old)
    assert broke[1] > 1.02 * old[1]  # measured 1.028
    assert np.all(broke <= ub) and np.all(plant_at(ub) <= ub * (1 + 1e-12))


def test_tangential_margin_by_hand():
    """delta_i = eps_a M_i,y (g + A_y) + M_i,y ut_ub,y + f_fric for a box that
    does not turn, M_i,y = m_i1 + m_i2 the heaviest admitted true arm's
    (the model's / (1 - eps_a)): its model error, its inertia resisting the
    perturbation |u~_y| <= ut_ub,y (the normal margin's counterpart), and
    joint friction."""
    s = replace(load_scenario("robust_ramp"), **{
        "uncertainty.arm_mass_error": 0.05, "uncertainty.joint_friction": 0.2,
        "arm1.link1_mass": 3.0, "arm1.link2_mass": 1.5, "controller.u_tilde_ub": [2.0, 4.0]})
    A_y, g = 20.0, 9.81
    M = np.array([3.0, 4.5]) / 0.95
    expected = 0.05 * M * (g + A_y) + M * 4.0 + 0.2
    np.testing.assert_allclose(tangential_margin(s, u_tilde_ub=[2.0, 4.0]), expected,
                               rtol=0, atol=1e-12)
    # robust_ramp: exact arms (eps_a = 0), no friction: its inertia alone,
    # M_y ut_ub,y = 3 kg x 17.704 m/s^2
    np.testing.assert_allclose(tangential_margin(load_scenario("robust_ramp")),
                               [3.0 * 12.393 / 0.7] * 2, rtol=1e-12)


def test_the_tangential_margin_turns_with_the_box():
    """A box that turns to pi/6: the face's tangent t = (-sin, cos) reads
    the arm's inertia and ut_ub along both axes, max over the orientations
    visited of |t_x| M_x ut_ub,x + |t_y| M_y ut_ub,y (exact arms)."""
    s = replace(load_scenario("turn_ramp"), **{"controller.u_tilde_ub": [1.0, 1.0]})
    theta = np.linspace(0.0, np.pi / 6, 2001)
    need = np.abs(np.sin(theta)) * 1.0 * 1.0 + np.abs(np.cos(theta)) * 3.0 * 1.0
    np.testing.assert_allclose(tangential_margin(s, u_tilde_ub=[1.0, 1.0]),
                               [need.max()] * 2, rtol=1e-12)
    assert need.max() > 3.0  # more than a level box's M_y ut_ub,y (measured 3.16)


def test_normal_margin_by_hand():
    """n_i = m^_i2 ut_ub,x with the model's fingertip mass."""
    s = replace(load_scenario("robust_ramp"), **{
        "arm0.model_mass_scale": 1.1, "arm1.link2_mass": 1.5})
    np.testing.assert_allclose(normal_margin(s, [4.0, 99.0]), [1.1 * 4.0, 1.5 * 4.0],
                               rtol=0, atol=1e-12)  # measured 0
    np.testing.assert_allclose(normal_margin(s, [0.0, 5.0]), [0.0, 0.0], rtol=0, atol=1e-12)


# ------------------------------------------------------------- against a run


@pytest.fixture(scope="module")
def short_run():
    return simulate(scenario=replace(load_scenario("robust_ramp"), **SHORT), figures=False)


def test_run_realises_the_rigid_grasp_model(short_run):
    """The u~ the plant realises (log u_tilde) is the bound's model
    evaluated on the run's own a', u and true parameters, to 0.15 m/s^2
    once the contact has settled (CONTACT_SETTLE_TIME after the start
    and the corner; measured 0.10), while the perturbation itself reaches
    4.5 m/s^2: the derivation is the physics, not a fit."""
    run = short_run
    s, L = run.scenario, run.logs
    g = np.array([0.0, s.plant.gravity])
    a_cmd = L["f_d"] / s.model_object_mass() - g
    M = np.array([2.0, 6.0])
    d = s.object.mass - s.model_object_mass()
    model = (d * (a_cmd + g) - M * L["u"][:, :2] - L["f_disturbance"]) / (s.object.mass + M)
    counted = u_tilde_counted(L["t"], force_step_times(run.handles.path, s.disturbance),
                              L["f_disturbance"], s.uncertainty.disturbance_force)
    ok = counted[:, 0] & np.isfinite(L["u_tilde"][:, 0])
    assert ok.sum() == len(L["t"]) - 1 - 2 * round(CONTACT_SETTLE_TIME / s.plant.time_step)
    err = np.abs(L["u_tilde"][ok, :2] - model[ok])
    assert err.max() < 0.15
    assert np.abs(L["u_tilde"][ok]).max(axis=0)[0] > 4.0


def test_bound_holds_on_the_run(short_run):
    """|u~| <= ut_ub (eq 92) over the counted samples; the corner's first
    millisecond (contact compliance) exceeds it along x."""
    S = short_run.summary
    # (The corner at 2 s comes before the TIRT has quite caught up with the
    # ramp: A = 20 + 3e-7.)
    np.testing.assert_allclose(S["u_tilde_ub"][:2], [7.45 / 0.7, 12.393 / 0.7], rtol=5e-8)  # measured 2.0e-8
    assert max(S["u_tilde_ratio"][:2]) <= 0.5  # measured [0.43, 0.32]
    assert S["u_tilde_ratio_all"][0] > 1.05  # measured 1.12, the corner's first step


# ------------------------------------------------------------ the theta axis


def rigid_grasp_u_tilde_theta(s, *, I0, m0, scale, tau_ext, theta, alpha_pd, u_theta,
                              a_pd=np.zeros(2), u=np.zeros(2), squeeze=10.0):
    """u~_theta = a'_theta - thetadd (eq 82's theta row) of the free box and
    the two arms as rigid bodies, solved from the force and moment balances
    themselves, not from uncertainty.py's closed form. Unknowns xdd (2),
    thetadd, f_arm0, f_arm1 (7):

        box (eq 1):      m0 (xdd + g) = f_arm0 + f_arm1
        box, rotation:   I0 thetadd = r_0 x f_arm0 + r_1 x f_arm1 + tau_ext
        arm i (29-31):   M_i (xdd_i + g) = M^_i (a_i + g) + f_di - f_arm,i

    with the contact points r_i = -+ (w/2) R(theta) e_x, each fingertip
    moving with the box's material point at its contact (xdd_i = xdd +
    thetadd e_z x r_i), each arm commanding a_i = a_pd + alpha_pd e_z x r_i
    (its loops do not contain u), M^_i = scale M_i, and the distribution
    G [f_d0; f_d1] = [m^0 (a' + g); I^0 a'_theta] (the moment row) plus a
    squeeze along the line through the contacts (G's null space)."""
    g = np.array([0.0, s.plant.gravity])
    I_model = model_object_inertia(s)
    m_model = s.model_object_mass()
    a_cmd, a_th = a_pd - u, alpha_pd - u_theta
    w = s.object.size[0]
    c, sn = np.cos(theta), np.sin(theta)
    ex, t = np.array([c, sn]), np.array([-sn, c])
    r = [-0.5 * w * ex, 0.5 * w * ex]
    cross = [np.array([-ri[1], ri[0]]) for ri in r]          # r x f = cross . f
    G = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [*cross[0], *cross[1]]], float)
    f_d = np.linalg.pinv(G) @ np.r_[m_model * (a_cmd + g), I_model * a_th]
    f_d += squeeze * np.r_[ex, -ex]
    A = np.zeros((7, 7))
    b = np.zeros(7)
    A[0:2, 0:2] = m0 * np.eye(2)
    A[0:2, 3:5] = A[0:2, 5:7] = -np.eye(2)
    b[0:2] = -m0 * g
    A[2, 2] = I0
    A[2, 3:5], A[2, 5:7] = -cross[0], -cross[1]
    b[2] = tau_ext
    for i in range(2):
        M_model = J[i] @ arm_inertia(s, i)[0] @ J[i].T  # the controller's model
        M = M_model / scale                              # an admitted true arm
        ez_r = np.array([-r[i][1], r[i][0]])
        rows = slice(3 + 2 * i, 5 + 2 * i)
        A[rows, 0:2] = M
        A[rows, 2] = M @ ez_r
        A[rows, 3 + 2 * i:5 + 2 * i] = np.eye(2)
        a_i = a_pd + alpha_pd * ez_r
        b[rows] = M_model @ (a_i + g) - M @ g + f_d[2 * i:2 * i + 2]
    x = np.linalg.solve(A, b)
    assert np.allclose(G @ f_d, np.r_[m_model * (a_cmd + g), I_model * a_th])
    return a_th - x[2]


def brute_force_max_theta(s, ub, n_random=300, seed=0):
    """max |u~_theta| over the corners of the parameter box (the inertia's
    ends and breakpoints, the arms' scale, +-T, +-A, +-(ut_ub + eta), the
    orientations' ends and the translational command's corners, which do
    not move it for two equal arms) and random interior points, which must
    stay within ut_ub."""
    unc = s.uncertainty
    I_model = model_object_inertia(s)
    eps0, eps_a = unc.object_mass_error, unc.arm_mass_error
    J_lo, J_hi = arm_rotational_inertia_range(s)
    inertias = [I_model / (1 + eps0), I_model / (1 - eps0)]
    inertias += [I_model - Jv for Jv in (J_lo, J_hi) if inertias[0] < I_model - Jv < inertias[1]]
    th = [0.0] + list(s.reference.orientations or [])
    thetas = sorted({min(th), max(th)})
    A = float(max_tirt_acceleration(s)[2])
    U = ub + s.controller.orientation.eta
    T = unc.disturbance_torque
    m_model = s.model_object_mass()
    masses = (m_model / (1 + eps0), m_model / (1 - eps0))
    pm = (-1.0, 1.0)
    worst = 0.0
    for I0, m0, scale, theta, st, sa, su, ax, ay in itertools.product(
            inertias, masses, (1 - eps_a, 1 + eps_a), thetas, *[pm] * 5):
        ut = rigid_grasp_u_tilde_theta(
            s, I0=I0, m0=m0, scale=scale, tau_ext=st * T, theta=theta, alpha_pd=sa * A,
            u_theta=su * U, a_pd=np.array([5.0 * ax, 5.0 * ay]), u=np.array([2.0 * ay, -3.0 * ax]))
        worst = max(worst, abs(ut))
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        ut = rigid_grasp_u_tilde_theta(
            s, I0=rng.uniform(*inertias[:2]), m0=rng.uniform(*masses),
            scale=rng.uniform(1 - eps_a, 1 + eps_a), tau_ext=rng.uniform(-T, T),
            theta=rng.uniform(thetas[0], thetas[-1]), alpha_pd=rng.uniform(-A, A),
            u_theta=rng.uniform(-U, U), a_pd=rng.uniform(-5, 5, 2), u=rng.uniform(-3, 3, 2),
            squeeze=rng.uniform(1.0, 30.0))
        assert abs(ut) <= ub * (1 + 1e-12)
    return worst


FREE = {"object.rotation": "free", "uncertainty.disturbance_torque": 0.05}
THETA_CASES = {
    "free_robust_ramp": {},
    # (Arm mass errors: the arms then differ, and the coupled bounds'
    # brute force below covers them.)
    "turn_eta": {"reference.orientations": [0.0, 0.5235987755982988],
                 "controller.orientation.eta": 0.3},
    # A turn through pi/2: the arms' inertia along the face varies from
    # (w/2)^2 sum m_i2 to (w/2)^2 sum (m_i1 + m_i2).
    "turn_past_a_quarter": {"reference.orientations": [0.0, 2.0],
                            "reference.segment_durations": [4.0], "reference.waypoints": [[0, 0], [1, 1]]},
    # I^0 - J inside the admitted inertias: the breakpoint d + J = 0.
    "heavy_inertia": {"object.inertia": 0.5, "uncertainty.object_mass_error": 0.5,
                      "reference.orientations": [0.0, 0.3]},
}


@pytest.mark.parametrize("case", list(THETA_CASES))
def test_theta_bound_is_the_brute_force_worst_case(case):
    """ut_ub,theta bounds u~_theta for every admitted plant of the rigid
    grasp model of two equal arms whose gains are the orientation's
    (robust_ramp's: Delta = 0) and is attained: equal to the worst corner
    to 1e-12 (measured 6.7e-16)."""
    s = replace(load_scenario("robust_ramp"), **{**FREE, **THETA_CASES[case]})
    ub = u_tilde_bound_theta(s)
    if case == "heavy_inertia":
        I_model, (J_lo, J_hi) = model_object_inertia(s), arm_rotational_inertia_range(s)
        assert I_model / 1.5 < I_model - J_hi < I_model / 0.5
    worst = brute_force_max_theta(s, ub)
    np.testing.assert_allclose(worst, ub, rtol=1e-12)


def test_theta_bound_by_hand():
    """robust_ramp free to turn, T = 0.05 N m, no turn (A = 0): I^0 =
    0.7 (0.2^2 + 0.2^2) / 12 = 0.0046667 kg m^2 (object_inertia() m^0 /
    m0), J = (0.1)^2 (2 * 3 kg) = 0.06 kg m^2, the worst box the heaviest,
    I_0 = I^0 / 0.7, d = 0.002:

        ut_ub,theta = ((0.002 + 0.06) * 0.5 + 0.05) / 0.0046667 = 17.357...

    Turning 0 -> pi/6 over 10 s adds A = Kv theta_r' = 20 pi / 60; the
    bound is 0 without errors and torque only where eta is (J eta / I^0)."""
    s = replace(load_scenario("robust_ramp"), **FREE)
    assert model_object_inertia(s) == pytest.approx(0.7 * 0.08 / 12, rel=1e-15)
    assert arm_rotational_inertia_range(s) == pytest.approx((0.06, 0.06), rel=1e-15)
    assert max_tirt_acceleration(s)[2] == 0.0
    assert u_tilde_bound_theta(s) == pytest.approx((0.062 * 0.5 + 0.05) / (0.7 * 0.08 / 12), rel=1e-12)
    turn = replace(s, **{"reference.orientations": [0.0, np.pi / 6]})
    assert max_tirt_acceleration(turn)[2] == pytest.approx(20.0 * np.pi / 60, rel=1e-9)
    J_lo = 0.01 * (2 * 1.0 + 2 * 2.0 * 0.75)
    assert arm_rotational_inertia_range(turn) == pytest.approx((J_lo, 0.06), rel=1e-12)
    exact = replace(s, **{"uncertainty.object_mass_error": 0.0, "uncertainty.disturbance_torque": 0.0,
                          "controller.model_object_mass": 1.0})
    assert u_tilde_bound_theta(exact) == pytest.approx(0.06 * 0.5 / (0.08 / 12), rel=1e-12)


def test_the_margins_by_hand_with_every_term():
    """The normal margin of a level box, nu_i = M_i,x (ut_ub,x + eps_a A_x)
    + f_fric, and a free box's tangential margin with the arms resisting
    its turn, (w/2) M_i,y ut_ub,theta on top (M_i the heaviest admitted
    true arm, the model's / (1 - eps_a))."""
    s = replace(load_scenario("robust_ramp"), **{
        "uncertainty.arm_mass_error": 0.05, "uncertainty.joint_friction": 0.2,
        "arm1.link2_mass": 1.5})
    A_x = 20.0
    m2 = np.array([1.0, 1.5]) / 0.95
    np.testing.assert_allclose(normal_margin(s, [2.0, 4.0]), m2 * (2.0 + 0.05 * A_x) + 0.2,
                               rtol=0, atol=1e-12)
    free = replace(load_scenario("free_ramp"))
    np.testing.assert_allclose(tangential_margin(free, u_tilde_ub=[1.0, 1.0], u_tilde_ub_theta=4.5),
                               [3.0 + 0.1 * 3.0 * 4.5] * 2, rtol=0, atol=1e-12)
    # a locked box has no turn to resist
    np.testing.assert_allclose(tangential_margin(load_scenario("paper_ramp"), u_tilde_ub=[1.0, 1.0],
                                                 u_tilde_ub_theta=4.5), [3.0, 3.0], atol=1e-15)


# ------------------------------------------------- the coupled bounds, both arm laws


def rigid_grasp_u_tilde_3(s, *, m0, I0, scales, f_ext, tau_ext, friction, theta, offsets,
                          a_pd, alpha_pd, u, alpha_arm=None, squeeze=10.0):
    """u~ = [a' - xdd, a'_theta - thetadd] (eq 82) of the free box and the
    two arms as rigid bodies, from the force and moment balances
    themselves, not from uncertainty.py. Unknowns xdd (2), thetadd,
    f_arm0, f_arm1 (7):

        box:            m0 (xdd + g) = f_arm0 + f_arm1 + f_ext
                        I0 thetadd = l_0 . f_arm0 + l_1 . f_arm1 + tau_ext
        arm i (29-31):  M_i (xdd + l_i thetadd + g) = M^_i (a_i + g) + f_di - f_arm,i - fric_i

    with the contact points r_i = -+ (w/2) n + s_i t (offsets s_i along the
    faces), l_i = e_z x r_i, M^_i = scale_i M_i (independent arms), and the
    distribution G f_d = [m^0 (a' + g); I^0 a'_theta] plus a squeeze along
    the line through the contacts. Each arm's command a_i: the paper's
    law a_pd + l_i alpha_arm (alpha_arm its own PD's turn, alpha_pd -
    Delta), or with controller.augmented_object the box's a' + l_i
    a'_theta; a' = a_pd - u (3 axes)."""
    g = np.array([0.0, s.plant.gravity])
    I_model, m_model = model_object_inertia(s), s.model_object_mass()
    a_cmd, a_th = a_pd - u[:2], alpha_pd - u[2]
    hw = 0.5 * s.object.size[0]
    c, sn = np.cos(theta), np.sin(theta)
    n, t = np.array([c, sn]), np.array([-sn, c])
    r = [-hw * n + offsets[0] * t, hw * n + offsets[1] * t]
    lev = [np.array([-ri[1], ri[0]]) for ri in r]            # e_z x r: r x f = lev . f
    G = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [*lev[0], *lev[1]]], float)
    f_d = np.linalg.pinv(G) @ np.r_[m_model * (a_cmd + g), I_model * a_th]
    line = (r[1] - r[0]) / np.linalg.norm(r[1] - r[0])
    f_d += squeeze * np.r_[line, -line]
    A = np.zeros((7, 7))
    b = np.zeros(7)
    A[0:2, 0:2] = m0 * np.eye(2)
    A[0:2, 3:5] = A[0:2, 5:7] = -np.eye(2)
    b[0:2] = f_ext - m0 * g
    A[2, 2] = I0
    A[2, 3:5], A[2, 5:7] = -lev[0], -lev[1]
    b[2] = tau_ext
    for i in range(2):
        M_model = J[i] @ arm_inertia(s, i)[0] @ J[i].T * getattr(s, f"arm{i}").model_mass_scale
        M = M_model / scales[i]
        rows = slice(3 + 2 * i, 5 + 2 * i)
        A[rows, 0:2] = M
        A[rows, 2] = M @ lev[i]
        A[rows, 3 + 2 * i:5 + 2 * i] = np.eye(2)
        if s.controller.augmented_object:
            a_i = a_cmd + a_th * lev[i]
        else:
            a_i = a_pd + (alpha_pd if alpha_arm is None else alpha_arm) * lev[i]
        b[rows] = M_model @ (a_i + g) - M @ g + f_d[2 * i:2 * i + 2] - friction[i]
    x = np.linalg.solve(A, b)
    assert np.allclose(G @ f_d, np.r_[m_model * (a_cmd + g), I_model * a_th])
    return np.r_[a_cmd - x[0:2], a_th - x[2]]


def brute_force_coupled(s, ub, n=4000, seed=1):
    """max |u~| per axis over random admitted plants and commands on the
    sliding surface (every corner-biased: each draw at a bound with
    probability 1/2), each checked against the bounds ub [x, y, theta]:
    the paper's law at |a_pd| <= A, |alpha_pd| <= A_theta, |u| <= ut_ub +
    eta, its arms' turn alpha_arm within A_arm and alpha_pd - alpha_arm
    within Delta; the augmented object at |a'| <= A + eta + ut_ub."""
    unc, k = s.uncertainty, s.controller
    eps0, eps_a = unc.object_mass_error, unc.arm_mass_error
    m_model, I_model = s.model_object_mass(), model_object_inertia(s)
    A = max_tirt_acceleration(s)
    A_arm, delta = arm_turn_terms(s)
    eta = np.r_[k.eta, k.orientation.eta]
    th = [0.0] + list(s.reference.orientations or [])
    rng = np.random.default_rng(seed)

    def draw(lo, hi, size=None):
        x = rng.uniform(lo, hi, size)
        edge = rng.random(np.shape(x)) < 0.5
        return np.where(edge, np.where(rng.random(np.shape(x)) < 0.5, lo, hi), x)

    worst = np.zeros(3)
    for _ in range(n):
        frac = draw(-1.0, 1.0)
        if k.augmented_object:
            a_cmd = draw(-1.0, 1.0, 3) * (np.r_[A[:2], A[2]] + eta + ub)
            a_pd, alpha_pd, u, alpha_arm = a_cmd[:2], a_cmd[2], np.zeros(3), None
        else:
            a_pd, alpha_pd = draw(-1.0, 1.0, 2) * A[:2], frac * A[2]
            u = draw(-1.0, 1.0, 3) * (ub + eta)
            alpha_arm = float(np.clip(alpha_pd - draw(-1.0, 1.0) * delta, -A_arm, A_arm))
        ut = rigid_grasp_u_tilde_3(
            s, m0=draw(m_model / (1 + eps0), m_model / (1 - eps0)),
            I0=draw(I_model / (1 + eps0), I_model / (1 - eps0)),
            scales=draw(1 - eps_a, 1 + eps_a, 2), f_ext=draw(-1, 1, 2) * unc.disturbance_force,
            tau_ext=draw(-1, 1) * unc.disturbance_torque,
            friction=draw(-1, 1, (2, 2)) * unc.joint_friction, theta=draw(min(th), max(th)),
            offsets=draw(-1, 1, 2) * unc.contact_offset, a_pd=a_pd, alpha_pd=alpha_pd, u=u,
            alpha_arm=alpha_arm, squeeze=draw(1.0, 30.0))
        assert np.all(np.abs(ut) <= ub * (1 + 1e-9)), (ut, ub)
        worst = np.maximum(worst, np.abs(ut))
    return worst


#: free_ramp with ut_ub computed on every axis (the paper's law needs Kp =
#: C, Kv = B for that) and every declared error.
COUPLED = {
    "paper_law": {"controller.kp": [100.0, 100.0], "controller.kv": [20.0, 20.0],
                  "controller.u_tilde_ub": None, "uncertainty.arm_mass_error": 0.02,
                  "arm0.model_mass_scale": 1.02, "arm1.model_mass_scale": 0.98,
                  "uncertainty.joint_friction": 0.1, "uncertainty.disturbance_torque": 0.05,
                  "uncertainty.object_mass_error": 0.1, "uncertainty.contact_offset": 0.005},
    "paper_law_turning": {"controller.kp": [100.0, 100.0], "controller.kv": [20.0, 20.0],
                          "controller.orientation.kp": 400.0, "controller.orientation.C": 400.0,
                          "controller.u_tilde_ub": None, "uncertainty.arm_mass_error": 0.01,
                          "reference.orientations": [0.0, 0.5235987755982988],
                          "uncertainty.contact_offset": 0.005},
    "augmented": {"controller.augmented_object": True, "controller.u_tilde_ub": None,
                  "uncertainty.arm_mass_error": 0.1, "uncertainty.object_mass_error": 0.3,
                  "uncertainty.disturbance_torque": 0.05, "uncertainty.joint_friction": 0.1,
                  "uncertainty.contact_offset": 0.005, "arm1.model_mass_scale": 0.95},
    "augmented_turning": {"controller.augmented_object": True, "controller.u_tilde_ub": None,
                          "uncertainty.arm_mass_error": 0.1,
                          "reference.orientations": [0.0, 2.0],
                          "reference.segment_durations": [4.0],
                          "reference.waypoints": [[0, 0], [1, 1]],
                          "uncertainty.contact_offset": 0.005},
}


@pytest.mark.parametrize("case", list(COUPLED))
def test_coupled_bounds_hold_for_every_admitted_plant(case):
    """The three axes' bounds (uncertainty.u_tilde_bounds) are never
    exceeded by the rigid-grasp model with independent arms, off-centre
    contacts and every declared error, and they are not loose beyond what
    taking each term's worst case separately costs (the brute force
    reaches at least a quarter of each; measured 0.77-0.94, 0.28-0.53
    turning through 2 rad, where the terms peak at different angles)."""
    s = replace(load_scenario("free_ramp"), **COUPLED[case])
    ub = u_tilde_bounds(s)
    worst = brute_force_coupled(s, ub)
    assert np.all(worst >= ub / 4.0), worst / ub
