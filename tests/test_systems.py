"""Each LeafSystem alone (FixValue + Eval) against hand computation of its
equations."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from dualarm_drake.controller.laws.arm_actuation import ArmActuation
from dualarm_drake.controller.laws.estimator import LeaderObjectEstimator
from dualarm_drake.robot.arm_model import LinearKinematics
from dualarm_drake.controller.laws.object_law import ObjectForceLaw
from dualarm_drake.controller.laws.reference import PiecewiseLinearPath, ReferenceTrajectory, tirt_step
from dualarm_drake.controller.laws.sliding import BoundaryLayerSlidingController
from arms import PAPER_J as J

# Per task axis [x, y, theta].
KP, KV = np.array([25.0, 16.0, 30.0]), np.array([10.0, 8.0, 11.0])
B, C = np.array([20.0, 12.0, 15.0]), np.array([100.0, 36.0, 50.0])
ETA, UB, WMAX, T = np.array([0.5, 0.2, 0.3]), np.array([1.0, 2.0, 1.5]), np.array([100.0, 50.0, 80.0]), 1e-3


def test_path_is_the_papers_ramp_then_hold():
    path = PiecewiseLinearPath([[0, 0], [10, 10]], [10.0])
    x, xd, xdd = path(2.5)
    np.testing.assert_allclose(x, [2.5, 2.5, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(xd, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(xdd, [0.0, 0.0, 0.0])
    x, xd, _ = path(11.0)
    np.testing.assert_allclose(x, [10, 10, 0])
    np.testing.assert_allclose(xd, [0, 0, 0])
    # Cross-track: off the line, not lagging or overshooting along it.
    d = path.distance_to_path(np.array([[1.0, 0.0], [11.0, 11.0], [-1.0, -1.0]]))
    np.testing.assert_allclose(d, [np.sqrt(0.5), 0.0, 0.0], atol=1e-12)


def test_path_waypoints():
    path = PiecewiseLinearPath([[0, 0], [1, 0], [1, 2]], [1.0, 4.0], start_time=0.5,
                               orientations=[0.0, 0.2, 1.0])
    np.testing.assert_allclose(path(0.25)[0], [0, 0, 0])
    np.testing.assert_allclose(path(1.0)[0], [0.5, 0, 0.1])
    np.testing.assert_allclose(path(3.5)[0], [1.0, 1.0, 0.6])
    np.testing.assert_allclose(path(3.5)[1], [0.0, 0.5, 0.2])
    assert path.turns and not PiecewiseLinearPath([[0, 0], [1, 0]], [1.0]).turns


def test_reference_trajectory_tirt_starts_at_measurement_and_follows_eq_83():
    path = PiecewiseLinearPath([[0, 0], [10, 10]], [10.0])
    system = ReferenceTrajectory(path, KP, KV, T, held=False)
    context = system.CreateDefaultContext()
    x0 = np.array([0.01, -0.02, 0.05, 0.3, 0.0, -0.1])
    # The TIRT starts at the measured state, set in the context.
    system.set_initial_state(context, x0)
    simulator = Simulator(system, context)
    simulator.Initialize()
    np.testing.assert_array_equal(system.GetOutputPort("tirt").Eval(context), x0)
    np.testing.assert_array_equal(system.GetOutputPort("reference").Eval(context),
                                  [0, 0, 0, 1, 1, 0, 0, 0, 0])
    # One period of eq (83), semi-implicit Euler, by hand.
    simulator.AdvanceTo(T)
    xdd = 0 + KV * (np.array([1, 1, 0]) - x0[3:]) + KP * (np.zeros(3) - x0[:3])
    xd1 = x0[3:] + T * xdd
    x1 = x0[:3] + T * xd1
    np.testing.assert_allclose(system.GetOutputPort("tirt").Eval(context), np.r_[x1, xd1],
                               rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(system.GetOutputPort("reference").Eval(context),
                               [T, T, 0, 1, 1, 0, 0, 0, 0], rtol=1e-12)
    # The same step by the formula the system is built from.
    x_next, xd_next, _ = tirt_step(x0[:3], x0[3:], np.zeros(3), [1, 1, 0], np.zeros(3), KP, KV, T)
    np.testing.assert_allclose(np.r_[x_next, xd_next], np.r_[x1, xd1], rtol=1e-15)


def test_reference_held_at_a_slower_control_period():
    """With the controller at 4 plant steps, the reference changes at the
    control instants only: the update at t_k loads x_r(t_k+1), which the
    controllers' updates at t_k+1 read (as they read x_r(t_k) at t_k)."""
    path = PiecewiseLinearPath([[0, 0], [10, 10]], [10.0])
    system = ReferenceTrajectory(path, KP, KV, 4 * T, held=True)
    context = system.CreateDefaultContext()
    system.set_initial_state(context, np.zeros(6))
    simulator = Simulator(system, context)
    simulator.Initialize()
    for k in range(1, 9):
        simulator.AdvanceTo(k * T)
        held = 4 * T * -(-k // 4)
        np.testing.assert_allclose(system.GetOutputPort("reference").Eval(context),
                                   [held, held, 0, 1, 1, 0, 0, 0, 0], rtol=1e-12, atol=1e-15)


def _sliding(mode):
    system = BoundaryLayerSlidingController(kp=KP, kv=KV, B=B, C=C, eta=ETA, u_tilde_ub=UB,
                                            omega_max=WMAX, mode=mode, period=T)
    context = system.CreateDefaultContext()
    return system, context


@pytest.mark.parametrize("mode", ["sat", "sign", "off"])
def test_sliding_controller_eqs_87_to_104(mode):
    system, context = _sliding(mode)
    tirt = np.array([1.0, 2.0, 0.1, 0.5, -0.1, 0.02])
    x = np.array([1.001, 1.9995, 0.1003, 0.49, -0.1002, 0.021])
    integral = np.array([2e-5, -1e-5, 3e-6])
    system.GetInputPort("tirt").FixValue(context, tirt)
    system.GetInputPort("x_measured").FixValue(context, x)
    context.SetDiscreteState(integral)
    e, ed = tirt[:3] - x[:3], tirt[3:] - x[3:]
    s = ed + B * e + C * integral
    phi = (UB + ETA) / WMAX
    np.testing.assert_allclose(system.GetOutputPort("s").Eval(context), s, rtol=1e-14)
    rho = {"sat": (UB + ETA) * np.clip(s / phi, -1, 1), "sign": (UB + ETA) * np.sign(s)}
    u = (np.zeros(3) if mode == "off" else (KP - C) * e + (KV - B) * ed - rho[mode])
    np.testing.assert_allclose(system.GetOutputPort("u").Eval(context), u, rtol=1e-14, atol=1e-15)
    # The integral of e advances by T e each control period.
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.5 * T)  # the update at t = 0 only
    np.testing.assert_allclose(context.get_discrete_state_vector().value(), integral + T * e, rtol=1e-14)


def test_boundary_layer_is_linear_inside_and_saturates_outside():
    system, context = _sliding("sat")
    phi = (UB + ETA) / WMAX
    system.GetInputPort("x_measured").FixValue(context, np.zeros(6))
    for scale, expect in ((0.5, 0.5), (3.0, 1.0), (-3.0, -1.0)):
        s = scale * phi  # from ed alone: e = 0
        system.GetInputPort("tirt").FixValue(context, np.r_[0.0, 0.0, 0.0, s])
        u = system.GetOutputPort("u").Eval(context)
        np.testing.assert_allclose(u, (KV - B) * s - (UB + ETA) * expect, rtol=1e-13)


def test_object_force_law_eqs_2_3():
    system = ObjectForceLaw(object_mass=1.7, object_inertia=0.02, kp=KP, kv=KV, gravity=9.81)
    context = system.CreateDefaultContext()
    ref = np.array([1.0, 2.0, 0.1, 0.5, 0.6, 0.05, 0.1, -0.2, 0.3])
    x = np.array([0.99, 2.01, 0.11, 0.45, 0.62, 0.04])
    u = np.array([0.3, -0.4, 0.2])
    system.GetInputPort("reference").FixValue(context, ref)
    system.GetInputPort("x_measured").FixValue(context, x)
    system.GetInputPort("u").FixValue(context, u)
    a = ref[6:] + KV * (ref[3:6] - x[3:]) + KP * (ref[:3] - x[:3]) - u
    np.testing.assert_allclose(system.GetOutputPort("f_d").Eval(context),
                               1.7 * a[:2] + 1.7 * np.array([0, 9.81]), rtol=1e-14)
    np.testing.assert_allclose(system.GetOutputPort("m_d").Eval(context), [0.02 * a[2]], rtol=1e-14)


def test_leader_estimator():
    d0 = np.array([0.12, 0.0])
    system = LeaderObjectEstimator(LinearKinematics(J[0], np.array([-1.0, 0.0])), d0)
    context = system.CreateDefaultContext()
    system.GetInputPort("arm0_state").FixValue(context, [0.3, 0.9, -0.1, 0.2])
    system.GetInputPort("pose").FixValue(context, [7, 7, 0.0, 7, 7, 0.0])
    np.testing.assert_allclose(system.GetOutputPort("x_measured").Eval(context),
                               [0.9 - 0.88, 0.3, 0, 0.2, -0.1, 0], rtol=1e-15, atol=1e-15)


def test_leader_estimator_on_a_turning_box():
    """x0 = c0 + R(theta) d0, xd0 = J0 qd0 + thetad S R(theta) d0, theta
    and its rate from the pose sensor; "pose_sensor" reads x, y there too."""
    d0 = np.array([0.12, 0.01])
    system = LeaderObjectEstimator(LinearKinematics(J[0], np.array([-1.0, 0.0])), d0, turning=True)
    context = system.CreateDefaultContext()
    pose = np.array([5.0, 6.0, 0.3, 0.7, 0.8, -0.2])
    system.GetInputPort("arm0_state").FixValue(context, [0.3, 0.9, -0.1, 0.2])
    system.GetInputPort("pose").FixValue(context, pose)
    c, s = np.cos(0.3), np.sin(0.3)
    Rd = np.array([c * d0[0] - s * d0[1], s * d0[0] + c * d0[1]])
    expect = np.r_[np.array([-0.1, 0.3]) + Rd, 0.3, np.array([0.2, -0.1]) - 0.2 * np.array([-Rd[1], Rd[0]]), -0.2]
    np.testing.assert_allclose(system.GetOutputPort("x_measured").Eval(context), expect, rtol=1e-14)
    sensor = LeaderObjectEstimator(LinearKinematics(J[0], np.array([-1.0, 0.0])), d0, source="pose_sensor", turning=True)
    ctx = sensor.CreateDefaultContext()
    sensor.GetInputPort("arm0_state").FixValue(ctx, np.zeros(4))
    sensor.GetInputPort("pose").FixValue(ctx, pose)
    np.testing.assert_array_equal(sensor.GetOutputPort("x_measured").Eval(ctx), pose)


@pytest.mark.parametrize("i", [0, 1])
def test_arm_actuation_eqs_30_31_34_35(i):
    H = np.diag([3.0, 1.0])
    g = np.array([3 * 9.81, 0.0])
    base = np.array([-1.0 if i == 0 else 1.0, 0.0])
    d = np.array([0.12 if i == 0 else -0.12, 0.0])
    system = ArmActuation(J=J[i], base=base, grasp_offset=d, H=H, g=g, kp=KP[:2], kv=KV[:2])
    context = system.CreateDefaultContext()
    ref = np.array([0.5, 0.4, 0.0, 1.0, 1.0, 0.0, 0.2, 0.0, 0.0])
    q, v = np.array([0.41, 0.35]), np.array([1.01, 0.98])
    f = np.array([14.0 if i == 0 else -14.0, 4.9])
    system.GetInputPort("reference").FixValue(context, ref)
    system.GetInputPort("arm_state").FixValue(context, np.r_[q, v])
    system.GetInputPort("f_d").FixValue(context, f)
    x, xd = J[i] @ q + base, J[i] @ v
    a = ref[6:8] + KV[:2] * (ref[3:5] - xd) + KP[:2] * (ref[:2] - d - x)
    tau_prime = H @ np.linalg.solve(J[i], a) + g
    np.testing.assert_allclose(system.GetOutputPort("tau_prime").Eval(context), tau_prime, rtol=1e-14)
    np.testing.assert_allclose(system.GetOutputPort("tau_act").Eval(context),
                               tau_prime + J[i].T @ f, rtol=1e-14)
    # tau' does not depend on f_d: the distributor can use it without an
    # algebraic loop.
    assert not system.HasDirectFeedthrough(
        system.GetInputPort("f_d").get_index(), system.GetOutputPort("tau_prime").get_index())


def test_arm_follows_the_turning_box_by_finite_differences():
    """fingertip_target: x_r - R(theta_r) d, and its velocity and
    acceleration, against central differences of the position along a
    turning reference; the turning ArmActuation uses it."""
    from dualarm_drake.controller.laws.arm_actuation import fingertip_target
    d = np.array([0.12, -0.03])

    def pose(t):  # x_r, theta_r and derivatives of a smooth test motion
        x = np.array([np.sin(t), t * t, 0.4 * t + 0.3 * np.sin(2 * t)])
        xd = np.array([np.cos(t), 2 * t, 0.4 + 0.6 * np.cos(2 * t)])
        xdd = np.array([-np.sin(t), 2.0, -1.2 * np.sin(2 * t)])
        return np.r_[x, xd, xdd]

    t, h = 0.7, 1e-4
    p, v, a = fingertip_target(pose(t), d)
    pm, pp = fingertip_target(pose(t - h), d)[0], fingertip_target(pose(t + h), d)[0]
    # measured 2.1e-9 (the central difference's h^2 term) and 1.3e-8 (its
    # rounding, eps / h^2). The rounding is another CPU's too (numpy's sin
    # and cos are its SIMD ones, a few ulp apart between CPUs): p's few
    # ulp, 4 of them over h^2, reach 1.8e-7 m/s^2 of the x component's 0.6
    # (3e-7 of it), so the acceleration is allowed 4e-7.
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), rtol=5e-9)
    np.testing.assert_allclose(a, (pp - 2 * p + pm) / h ** 2, rtol=4e-7)
    H, g = np.diag([3.0, 1.0]), np.array([3 * 9.81, 0.0])
    system = ArmActuation(J=J[0], base=[-1.0, 0.0], grasp_offset=d, H=H, g=g,
                          kp=KP[:2], kv=KV[:2], turning=True)
    context = system.CreateDefaultContext()
    q, qd = np.array([0.41, 0.35]), np.array([1.01, 0.98])
    system.GetInputPort("reference").FixValue(context, pose(t))
    system.GetInputPort("arm_state").FixValue(context, np.r_[q, qd])
    system.GetInputPort("f_d").FixValue(context, np.zeros(2))
    x, xd = J[0] @ q + [-1.0, 0.0], J[0] @ qd
    expect = H @ np.linalg.solve(J[0], a + KV[:2] * (v - xd) + KP[:2] * (p - x)) + g
    np.testing.assert_allclose(system.GetOutputPort("tau_prime").Eval(context), expect, rtol=1e-13)


def test_jacobians_are_orthogonal():
    """docs/theory.md §1: J_i constant and orthogonal."""
    for Ji in J:
        np.testing.assert_array_equal(Ji @ Ji.T, np.eye(2))
    np.testing.assert_array_equal(J[1].T, [[0, 1], [-1, 0]])


def test_diagram_has_no_algebraic_loop_and_named_ports():
    from dualarm_drake.simulation.diagram import build_diagram
    from dualarm_drake.scenario.config import load_scenario
    handles = build_diagram(load_scenario("paper_ramp"))
    assert handles.diagram.GetSubsystemByName("station") is handles.station
    assert handles.diagram.GetSubsystemByName("controller") is handles.controller
    names = {handles.controller.GetSubsystemByName(n).get_name() for n in (
        "reference_trajectory", "boundary_layer_sliding_controller", "object_force_law",
        "load_distributor", "leader_object_estimator", "arm0_actuation", "arm1_actuation")}
    assert len(names) == 7
    # Building a Simulator context and evaluating the actuation exercises
    # the whole chain; Drake raises on an algebraic loop.
    context = handles.diagram.CreateDefaultContext()
    act = handles.systems["arm0_actuation"]
    act.GetOutputPort("tau_act").Eval(act.GetMyContextFromRoot(context))
