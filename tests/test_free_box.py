"""The box free to turn (object.rotation = free), plant side: the planar
joint, the wrench disturbance, the object pose sensor and slip along the
face."""

import numpy as np
import pydrake.symbolic as sym
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from arms import PAPER_ARMS
from dualarm_drake.monitoring.grasp import SlipGauge, face_coordinate, slip
from dualarm_drake.station.disturbance import BoxDisturbance, disturbance_wrench
from dualarm_drake.robot.grasp_pose import fingertip_positions
from dualarm_drake.station.plant import add_plant, set_initial_state, static_penetrations
from dualarm_drake.station.pose_sensor import ObjectPoseSensor
from dualarm_drake.scenario.config import DisturbanceConfig, load_scenario, replace

FREE = {"object.rotation": "free"}


def _free(**more):
    return replace(load_scenario("paper_ramp"), **{**FREE, **more})


# ------------------------------------------------------------------ plant


@pytest.mark.parametrize("inertia", [None, 0.02, 1e-5])
def test_free_box_is_a_planar_joint(inertia, caplog):
    """x, y prismatic and theta revolute about z through the box's centre,
    the links between massless, izz = Scenario.object_inertia(), also for
    an object.inertia beyond what a uniform box of that size has (Drake
    would replace an inertia that fails its triangle inequality)."""
    s = _free(**{"object.inertia": inertia, "object.size": [0.2, 0.25]})
    h = add_plant(DiagramBuilder(), s)
    assert "invalid inertia" not in caplog.text
    plant = h.plant
    assert h.rotation_free and h.box_position_indices == (0, 1, 2) == h.box_velocity_indices
    assert plant.num_positions(h.box) == 3 and plant.num_constraints() == 0
    joints = {plant.get_joint(j).name(): plant.get_joint(j) for j in plant.GetJointIndices(h.box)}
    assert {n: j.type_name() for n, j in joints.items()} == {
        "box_x": "prismatic", "box_y": "prismatic", "box_theta": "revolute"}
    np.testing.assert_array_equal(joints["box_theta"].revolute_axis(), [0.0, 0.0, 1.0])
    assert joints["box_theta"].child_body().name() == "box"
    for link in ("box_carriage", "box_pivot"):
        assert plant.GetBodyByName(link, h.box).default_mass() == 0.0
    box = plant.GetBodyByName("box", h.box)
    izz = box.default_rotational_inertia().get_moments()[2]
    expected = inertia or 1.0 * (0.2 ** 2 + 0.25 ** 2) / 12
    assert izz == pytest.approx(expected, rel=1e-15) and s.object_inertia() == pytest.approx(expected)
    # The locked box's izz is the same number (it cannot act there).
    locked = add_plant(DiagramBuilder(), replace(s, **{"object.rotation": "locked"}))
    assert not locked.rotation_free and locked.box_position_indices == (0, 1)
    assert locked.plant.GetBodyByName("box", locked.box).default_rotational_inertia() \
        .get_moments()[2] == pytest.approx(expected, rel=1e-15)


def test_free_box_generalized_forces_are_force_and_torque():
    """A constant wrench [fx, fy, tau] (BoxDisturbance) on the box alone (the
    fingertips 0.8 m away): the plant's semi-implicit Euler steps give
    q_n = h^2 a n (n + 1) / 2 with a = [fx / m, fy / m - g, tau / I_0],
    so the generalized forces are the force at the centre and the torque
    about z, and the torque does not move the centre."""
    s = _free(**{"object.inertia": 0.01, "disturbance.kind": "constant",
                 "disturbance.force": [0.3, 2.0], "disturbance.torque": 0.004})
    builder = DiagramBuilder()
    h = add_plant(builder, s)
    for m in h.arms:
        src = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
        builder.Connect(src.get_output_port(), h.plant.get_actuation_input_port(m))
    push = builder.AddSystem(BoxDisturbance(s.disturbance, h.plant.num_velocities(),
                                            h.box_velocity_indices))
    builder.Connect(push.GetOutputPort("generalized_forces"),
                    h.plant.get_applied_generalized_force_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = h.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    h.plant.SetPositions(ctx, h.box, [0.0, 0.0, 0.0])
    n = 200
    sim.AdvanceTo(n * s.plant.time_step)
    a = np.array([0.3, 2.0 - 9.81, 0.4])
    expected = s.plant.time_step ** 2 * a * n * (n + 1) / 2
    np.testing.assert_allclose(h.plant.GetPositions(ctx, h.box), expected, rtol=1e-9)
    root = sim.get_context()
    np.testing.assert_array_equal(push.GetOutputPort("torque").Eval(push.GetMyContextFromRoot(root)), [0.004])
    np.testing.assert_array_equal(push.GetOutputPort("force").Eval(push.GetMyContextFromRoot(root)), [0.3, 2.0])


def test_free_box_starts_level_at_rest():
    s = _free(**{"object.initial_position": [0.3, -0.2]})
    h = add_plant(DiagramBuilder(), s)
    ctx = h.plant.CreateDefaultContext()
    set_initial_state(h, ctx, s, static_penetrations(s, [14.7, 14.7]))
    np.testing.assert_array_equal(h.plant.GetPositions(ctx, h.box), [0.3, -0.2, 0.0])
    np.testing.assert_array_equal(h.plant.GetVelocities(ctx), np.zeros(7))


# ------------------------------------------------------------ disturbance


@pytest.mark.parametrize("kind", ["none", "constant", "step", "sinusoid", "impulse"])
def test_disturbance_wrench_float_and_symbolic_agree(kind):
    """One formula: evaluated at a float t, and as the symbolic expression
    the C++ system is built from, the same numbers; the torque has the
    force's profile."""
    c = DisturbanceConfig(kind=kind, force=[0.4, -0.2], torque=0.05, start_time=0.5,
                          duration=0.3, frequency=2.0)
    t = sym.Variable("t")
    with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
        expr = disturbance_wrench(c, t)
    for tk in (0.0, 0.49, 0.5, 0.6, 0.79, 0.8, 1.3):
        w = disturbance_wrench(c, tk)
        assert w.shape == (3,)
        symbolic = [e.Evaluate({t: tk}) if isinstance(e, sym.Expression) else e for e in expr]
        np.testing.assert_allclose(symbolic, w, rtol=1e-15, atol=1e-15)
        profile = w[2] / 0.05
        np.testing.assert_allclose(w[:2], profile * np.array([0.4, -0.2]), rtol=1e-15, atol=1e-15)
    assert disturbance_wrench(c, 0.6)[2] == {"none": 0.0, "constant": 0.05, "step": 0.05,
                                             "impulse": 0.05}.get(kind, 0.05 * np.sin(0.4 * np.pi))


def test_box_disturbance_puts_the_torque_on_box_theta():
    c = DisturbanceConfig(kind="constant", force=[0.4, -0.2], torque=0.05)
    for free, idx in ((True, (0, 1, 2)), (False, (0, 1))):
        system = BoxDisturbance(c if free else DisturbanceConfig(kind="constant", force=[0.4, -0.2]),
                                7 if free else 6, idx)
        ctx = system.CreateDefaultContext()
        gf = system.GetOutputPort("generalized_forces").Eval(ctx)
        expected = np.zeros(7 if free else 6)
        expected[list(idx)] = [0.4, -0.2, 0.05][:len(idx)]
        np.testing.assert_array_equal(gf, expected)


# ------------------------------------------------------------ pose sensor


def _sensor_run(rotation_free, noise, seed, state, n=4000, T=0.002):
    builder = DiagramBuilder()
    sensor = builder.AddSystem(ObjectPoseSensor(rotation_free=rotation_free, noise=noise, period=T))
    src = builder.AddSystem(ConstantVectorSource(np.asarray(state, float)))
    builder.Connect(src.get_output_port(), sensor.GetInputPort("box_state"))
    log = LogVectorOutput(sensor.GetOutputPort("pose"), builder, T)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sensor.set_random_state(sim.get_mutable_context(), RandomGenerator(seed))
    sim.Initialize()
    sim.AdvanceTo((n - 0.5) * T)
    return log.FindLog(sim.get_context()).data().T


def test_pose_sensor_without_noise_is_the_state():
    for free, state, pose in ((True, [1, 2, 0.3, 4, 5, 6], [1, 2, 0.3, 4, 5, 6]),
                              (False, [1, 2, 4, 5], [1, 2, 0, 4, 5, 0])):
        sensor = ObjectPoseSensor(rotation_free=free, noise=[0, 0, 0, 0], period=0.001)
        ctx = sensor.CreateDefaultContext()
        sensor.GetInputPort("box_state").FixValue(ctx, np.asarray(state, float))
        np.testing.assert_array_equal(sensor.GetOutputPort("pose").Eval(ctx), pose)
        assert sensor.noisy_rows == ()


def test_pose_sensor_noise_statistics_and_seed():
    """4000 draws: each row's standard deviation within 5 % of its sigma
    (the estimate's own spread is 1.1 %), means within 4 standard errors,
    the rows uncorrelated; the same seed gives the same readings bit for
    bit, another seed others; a locked box reads theta = thetad = 0."""
    noise = [1e-3, 2e-3, 3e-3, 4e-2]
    state = [0.1, -0.2, 0.05, 0.3, -0.4, 0.5]
    data = _sensor_run(True, noise, seed=7, state=state)
    sigma = np.array([1e-3, 1e-3, 2e-3, 3e-3, 3e-3, 4e-2])
    err = data - state
    n = len(err)
    assert n == 4000
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=0.05)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sigma / np.sqrt(n))
    corr = np.corrcoef(err.T)
    assert np.max(np.abs(corr - np.eye(6))) < 0.07  # measured 0.025
    # held over each period: one new draw per sample
    assert len(np.unique(err[:, 0])) == n
    np.testing.assert_array_equal(_sensor_run(True, noise, 7, state), data)
    assert not np.array_equal(_sensor_run(True, noise, 8, state)[:, 0], data[:, 0])
    locked = _sensor_run(False, noise, 7, [0.1, -0.2, 0.3, -0.4], n=200)
    assert np.all(locked[:, [2, 5]] == 0.0)
    np.testing.assert_allclose((locked[:, [0, 1, 3, 4]] - [0.1, -0.2, 0.3, -0.4]).std(axis=0),
                               [1e-3, 1e-3, 3e-3, 3e-3], rtol=0.25)


# ------------------------------------------------------------------- slip


def _rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def test_slip_locked_box_is_the_paper_formula_bit_for_bit():
    """The locked gauge (and the free formula at theta = 0) give
    y_tip - y_box - offset exactly."""
    rng = np.random.default_rng(0)
    box = rng.normal(size=(4, 50))
    arm0, arm1 = rng.normal(size=(4, 50)), rng.normal(size=(4, 50))
    offsets = (0.0123, -0.0045)
    kin = tuple(a.linear_kinematics() for a in PAPER_ARMS)
    gauge = SlipGauge(kinematics=kin, joint_indices=((2, 3), (4, 5)), box_indices=(0, 1),
                      initial_offsets=offsets)
    got = gauge.from_instance_states(box, arm0, arm1)
    for i, arm in enumerate((arm0, arm1)):
        assert np.array_equal(got[i], arm[0] - box[1] - offsets[i])
    x = np.r_[box[:2, 0], arm0[:2, 0], arm1[:2, 0], np.zeros(6)]
    assert gauge.from_state(x) == [arm0[0, 0] - box[1, 0] - offsets[0],
                                   arm1[0, 0] - box[1, 0] - offsets[1]]
    tips = [(np.full(50, 0.3), arm0[0]), (np.full(50, -0.3), arm1[0])]
    free = slip(tips, box[:2], np.zeros(50), offsets, 0.0, (0.02, 0.02))
    for i, arm in enumerate((arm0, arm1)):
        assert np.array_equal(free[i], arm[0] - box[1] - offsets[i])


def _free_gauge(s):
    h = add_plant(DiagramBuilder(), s)
    tips0 = fingertip_positions(s, s.object.initial_position)
    return h, SlipGauge.for_plant(h, s, tips0, s.object.initial_position), tips0


def _arm_states(tips):
    """Arm instance states [q_i1, q_i2, 0, 0] whose fingertip centres are tips."""
    q0 = np.array([tips[0][1], tips[0][0] + 1.0])
    q1 = np.array([tips[1][1], 1.0 - tips[1][0]])
    return [np.r_[q, 0.0, 0.0] for q in (q0, q1)]


def test_slip_of_a_turning_box_by_hand():
    """Box at x_b = (0.3, -0.2) turns by 0.1 rad (w = 0.2, r = 0.02).
    - Fingertip centres carried rigidly with the box: the face coordinates
      s_i are unchanged, and since the spheres do not turn their surfaces
      rub over the faces by slip = (-r0 dtheta, +r1 dtheta) = (-2, +2) mm,
      where y_tip - y_box reads -(w/2 + r) sin 0.1 = -11.98 mm and +11.98.
    - Rolling without slipping (the centres carried and moved along each
      face by +-r dtheta): slip 0.
    - A pure tangential slide of 3 mm along the turned face: slip 3 mm.
    All at 1e-12, from the full state and from the logged instance states."""
    s = _free(**{"object.initial_position": [0.3, -0.2]})
    h, gauge, tips0 = _free_gauge(s)
    xb, dth, r = np.array([0.3, -0.2]), 0.1, 0.02
    R, t = _rot(dth), _rot(dth) @ [0.0, 1.0]
    carried = [xb + R @ (p - xb) for p in tips0]
    cases = {
        "carried": (carried, [-r * dth, +r * dth]),
        "rolling": ([carried[0] + r * dth * t, carried[1] - r * dth * t], [0.0, 0.0]),
        "slide": ([carried[0] + (r * dth + 3e-3) * t, carried[1] + (-r * dth + 3e-3) * t],
                  [3e-3, 3e-3]),
    }
    for name, (tips, expected) in cases.items():
        box = np.r_[xb, dth, 0.0, 0.0, 0.0]
        a0, a1 = _arm_states(tips)
        got = gauge.from_instance_states(box, a0, a1)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=name)
        x = np.zeros(14)
        x[list(h.box_position_indices)] = box[:3]
        x[3:5], x[5:7] = a0[:2], a1[:2]
        np.testing.assert_allclose(gauge.from_state(x), expected, rtol=0, atol=1e-12, err_msg=name)
    old = [c[1] - xb[1] for c in carried]
    np.testing.assert_allclose(old, [-(0.1 + r) * np.sin(dth), (0.1 + r) * np.sin(dth)], rtol=1e-12)
    assert abs(old[0]) > 0.0119
    with pytest.raises(ValueError, match="box_state has 4 rows: a free box has 6"):
        gauge.from_instance_states(np.zeros(4), a0, a1)


def test_face_coordinate_is_the_contact_points_too():
    """t . (p_i - x_b) of the contact point p_i = c_i -+ r R e_x equals s_i:
    the contact point and the sphere's centre share the face coordinate."""
    xb, th = np.array([0.1, 0.2]), 0.3
    c = np.array([-0.05, 0.27])
    p = c + 0.02 * _rot(th) @ [1.0, 0.0]
    assert face_coordinate(p, xb, th) == pytest.approx(face_coordinate(c, xb, th), abs=1e-15)
    assert face_coordinate(c, xb, None) == pytest.approx(0.07, abs=1e-15)


def test_fingertips_roll_on_a_turning_box():
    """The physics: open loop, both arms squeeze 14.7 N and lift half the
    weight, a 0.05 N m torque turns the free box (the squeeze's couple
    F (w - 2r) theta adds to it, docs/theory.md §15). Friction holds: Drake's
    contact slip speed stays below 0.02 mm/s, and the gauge reads below
    0.02 mm of slip while the box turns past 0.1 rad, where y_tip - y_box
    has moved by over 10 mm."""
    s = _free(**{"disturbance.kind": "constant", "disturbance.torque": 0.05})
    builder = DiagramBuilder()
    h = add_plant(builder, s)
    N, g = 14.7, s.plant.gravity
    for i, m in enumerate(h.arms):
        arm, q = h.arm_models[i], np.zeros(2)
        f = np.array([N if i == 0 else -N, 0.5 * s.object.mass * g])
        src = builder.AddSystem(ConstantVectorSource(arm.gravity(q) + arm.jacobian(q).T @ f))
        builder.Connect(src.get_output_port(), h.plant.get_actuation_input_port(m))
    push = builder.AddSystem(BoxDisturbance(s.disturbance, h.plant.num_velocities(),
                                            h.box_velocity_indices))
    builder.Connect(push.GetOutputPort("generalized_forces"),
                    h.plant.get_applied_generalized_force_input_port())
    sim = Simulator(builder.Build())
    ctx = h.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_initial_state(h, ctx, s, static_penetrations(s, [N, N]))
    tips0 = [a.fingertip(h.plant.GetPositions(ctx, m)) for a, m in zip(h.arm_models, h.arms)]
    gauge = SlipGauge.for_plant(h, s, tips0, s.object.initial_position)
    sim.Initialize()
    worst_speed, t = 0.0, 0.0
    while True:
        t += 0.01
        sim.AdvanceTo(t)
        results = h.plant.get_contact_results_output_port().Eval(ctx)
        assert results.num_point_pair_contacts() == 2
        worst_speed = max(worst_speed, *(results.point_pair_contact_info(k).slip_speed()
                                         for k in range(2)))
        x = ctx.get_discrete_state_vector().value()
        if abs(x[2]) > 0.1:
            break
    assert t < 0.5                                      # measured 0.41 s
    assert worst_speed < 2e-5                           # measured 5.9e-6 m/s
    assert np.max(np.abs(gauge.from_state(x))) < 2e-5   # measured 9.6e-6 m
    old = [x[j[0]] - x[1] - o for j, o in zip(gauge.joint_indices, gauge.initial_offsets)]
    assert np.min(np.abs(old)) > 0.01                   # measured 10.2 mm
