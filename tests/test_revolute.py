"""Revolute arms (arm*.kind: revolute): the paper's method with J_i(q),
H_i(q), C_i(q, qd) qd and g_i(q) read off the controller plant, against
hand-derived two-link formulas, the plant's own contact results, Clarabel on
the run's logged problems, and the figures of merit of revolute_ramp."""

import math

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from dualarm_drake.cli import EXIT_BAD_INPUT, main
from dualarm_drake.controller.arm_design import arm_designs
from dualarm_drake.controller.design import make_energy_qp
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.robot.planar_chain import arm_kinematics
from dualarm_drake.scenario.config import ScenarioError, load_scenario, replace
from dualarm_drake.simulation.diagram import build_diagram
from dualarm_drake.simulation.simulate import simulate

from test_plant import measured_and_contact_results

G = 9.81


def two_link(q, qd, *, L, m, I, base, angle):
    """(p, J, Jd qd, H, C qd, g) of a two-link planar arm by hand: links of
    lengths L, masses m at their midpoints, inertias I about them, the
    first joint at base, the chain along angle at q = 0, gravity -y."""
    (L1, L2), (m1, m2), (I1, I2) = L, m, I
    l1, l2 = 0.5 * L1, 0.5 * L2
    p1, p12 = angle + q[0], angle + q[0] + q[1]
    c1, s1, c12, s12 = math.cos(p1), math.sin(p1), math.cos(p12), math.sin(p12)
    p = np.array([base[0] + L1 * c1 + L2 * c12, base[1] + L1 * s1 + L2 * s12])
    J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    w1, w12 = qd[0], qd[0] + qd[1]
    Jdqd = np.array([-L1 * c1 * w1 ** 2 - L2 * c12 * w12 ** 2, -L1 * s1 * w1 ** 2 - L2 * s12 * w12 ** 2])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    H = np.array([[I1 + m1 * l1 ** 2 + I2 + m2 * (L1 ** 2 + l2 ** 2 + 2 * L1 * l2 * c2),
                   I2 + m2 * (l2 ** 2 + L1 * l2 * c2)],
                  [I2 + m2 * (l2 ** 2 + L1 * l2 * c2), I2 + m2 * l2 ** 2]])
    h = m2 * L1 * l2 * s2
    Cqd = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    g = np.array([(m1 * l1 + m2 * L1) * G * c1 + m2 * l2 * G * c12, m2 * l2 * G * c12])
    return p, J, Jdqd, H, Cqd, g


def test_the_arm_model_is_the_two_link_formulas():
    """Forward kinematics, J(q), Jd qd (planar_chain and the plant), H(q),
    C(q, qd) qd and g(q) (the controller plant, arm0's masses scaled 1.1,
    arm1 pointing along -x) equal the hand formulas at random q, qd, to
    1e-12."""
    s = load_scenario("revolute_ramp", ["arm0.model_mass_scale=1.1"])
    rng = np.random.default_rng(4)
    for i, (name, model) in enumerate(zip(("arm0", "arm1"), controller_arm_models(s))):
        a = getattr(s, name)
        chain = arm_kinematics(s, name, model)
        scale = a.model_mass_scale
        masses = [scale * v for v in a.link_masses]
        inertias = [v * L * L / 12.0 for v, L in zip(masses, a.link_lengths)]
        for _ in range(20):
            q, qd = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
            p, J, Jdqd, H, Cqd, g = two_link(q, qd, L=a.link_lengths, m=masses, I=inertias,
                                             base=a.base_position, angle=a.base_angle)
            for got, want in ((chain.fingertip(q), p), (model.fingertip(q), p),
                              (chain.jacobian(q), J), (model.jacobian(q), J),
                              (chain.jdot_qdot(q, qd), Jdqd), (model.jdot_qdot(q, qd), Jdqd),
                              (model.mass_matrix(q), H), (model.bias(q, qd), Cqd),
                              (model.gravity(q), g)):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
            assert chain.manipulability(q) == pytest.approx(abs(np.linalg.det(J)), abs=1e-12)
            np.testing.assert_allclose(chain.fingertip(chain.joint_positions(p)), p, atol=1e-12)


@pytest.mark.parametrize("name", ["revolute_ramp", "revolute_turn"])
def test_the_contact_jacobian_is_the_contact_points_own(name):
    """J_c(q, theta) = J + side r (-sin, cos)(theta) [1 ... 1] is the plant's
    Jacobian of the fingertip sphere's point at its contact with the face
    of the box turned by theta (centre + r n, n = +-(cos, sin)(theta)), to
    1e-12, for two and three joints: the force f_di acts there."""
    s = load_scenario(name)
    h = build_diagram(s)
    plant, ph = h.plant, h.plant_handles
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(5)
    for i, (name, model) in enumerate(zip(("arm0", "arm1"), ph.arm_models)):
        chain = ph.kinematics[i]
        frame = model.fingertip_frame
        for _ in range(10):
            q, theta = rng.uniform(-3, 3, chain.num_joints), float(rng.uniform(-0.6, 0.6))
            plant.SetPositions(context, ph.arms[i], q)
            R = frame.CalcPoseInWorld(context).rotation().matrix()
            n = chain.side * np.array([math.cos(theta), math.sin(theta), 0.0])
            Jv = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame, R.T @ (chain.radius * n),
                plant.world_frame(), plant.world_frame())
            cols = model._v
            np.testing.assert_allclose(chain.contact_jacobian(q, theta), Jv[:2, cols],
                                       rtol=0, atol=1e-12)


def test_measured_contact_forces_are_the_contact_results():
    """-J_c^-T tau_c (the diagram's monitor, C++) against the plant's
    ContactResults pair by pair on revolute arms, at rest and moving. The
    monitor takes the force's point at the sphere's surface, c + r n; Drake's
    point contact applies it inside the penetration delta, at c + (r -
    delta / 2) n, and a sphere that turns with its link feels the
    difference as the tangential force's moment f_t delta / 2: 1e-4 of the
    force (measured 3.3e-3 N on 31 N). With the lever r - delta / 2 (delta
    from the contact results) the two agree to 1e-5 N (measured 4.6e-6 N)."""
    import dataclasses
    from dualarm_drake.monitoring.grasp import fingertip_contact_force
    s = replace(load_scenario("revolute_ramp"), **{"duration": 0.3})
    for (h, root), measured, expected, results in measured_and_contact_results(
            s, (0.0, 0.05, 0.25)):
        plant, ph = h.plant, h.plant_handles
        assert expected[0] > 1.0 and expected[2] < -1.0
        np.testing.assert_allclose(measured, expected, rtol=0, atol=2e-4 * np.abs(expected).max())
        pc = plant.GetMyContextFromRoot(root)
        depth = {}
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            depth[0 if info.contact_point()[0] < 0 else 1] = info.point_pair().depth
        for i in (0, 1):
            tau = plant.get_generalized_contact_forces_output_port(ph.arms[i]).Eval(pc)
            q = plant.GetPositions(pc, ph.arms[i])
            kin = dataclasses.replace(ph.kinematics[i], radius=ph.kinematics[i].radius
                                      - 0.5 * depth[i])
            np.testing.assert_allclose(fingertip_contact_force(tau, q, kin),
                                       expected[2 * i:2 * i + 2], rtol=0, atol=1e-5)


@pytest.fixture(scope="module")
def revolute_ramp():
    return simulate(scenario=load_scenario("revolute_ramp"), figures=False)


def test_revolute_ramp_carries_the_box(revolute_ramp):
    """The issue's figures: final error, cross-track error after the first
    second and slip below 1 mm, the grasp held with 0 infeasible steps,
    every step certified to 1e-8, the steady contact force within 1 % of
    the desired."""
    S = revolute_ramp.summary
    assert S["status"] == "completed" and S["grasp_held"]
    assert S["infeasible_steps"] == 0 and S["uncertified_steps"] == 0
    assert S["kkt_residual_max"] <= 1e-12                  # measured 1.8e-16 (<= 1e-8 asked)
    assert S["final_position_error"] < 2.5e-4              # measured 0.12 mm (< 1 mm asked)
    assert S["cross_track_error_max"] < 2.5e-4             # measured 0.11 mm (< 1 mm asked)
    assert S["slip_max"] < 2.6e-4                          # measured 0.13 mm (< 1 mm asked)
    assert S["contact_force_error_ss_rel"] < 0.01          # measured 0.56 % (< 1 % asked)
    assert S["friction_margin_min_all"] > 0.27             # measured 0.55
    assert max(S["u_tilde_ratio"][:2]) < 0.5               # measured 0.12, 0.23


def _arm_dynamics(plant, context, ph, i, q, qd, theta=0.0):
    """Arm i of the simulation plant at (q, qd), by the MultibodyPlant
    itself: its fingertip centre x, J, Jd qd, the Jacobian J_c of the
    sphere's point at its contact with the face of the box turned by theta
    (centre + r n), and H, C qd, g (its block of CalcMassMatrix,
    CalcBiasTerm, -CalcGravityGeneralizedForces)."""
    arm, frame = ph.arms[i], ph.arm_models[i].fingertip_frame
    plant.SetPositions(context, arm, q)
    plant.SetVelocities(context, arm, qd)
    where = np.full(plant.num_velocities(), -1.0)
    plant.SetVelocitiesInArray(arm, np.arange(len(qd), dtype=float), where)
    cols = [int(np.flatnonzero(where == k)[0]) for k in range(len(qd))]
    world = plant.world_frame()
    pose = frame.CalcPoseInWorld(context)
    side = 1.0 if i == 0 else -1.0
    n = side * np.array([math.cos(theta), math.sin(theta), 0.0])
    r = ph.kinematics[i].radius
    J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame,
                                                np.zeros(3), world, world)[:2, cols]
    J_c = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame,
                                                  pose.rotation().matrix().T @ (r * n), world,
                                                  world)[:2, cols]
    Jdqd = plant.CalcBiasTranslationalAcceleration(context, JacobianWrtVariable.kV, frame,
                                                   np.zeros(3), world, world)[:2, 0]
    H = plant.CalcMassMatrix(context)[np.ix_(cols, cols)]
    Cqd = plant.CalcBiasTerm(context)[cols]
    g = -plant.CalcGravityGeneralizedForces(context)[cols]
    return pose.translation()[:2], J, Jdqd, J_c, H, Cqd, g


def test_augmented_object_with_a_20_percent_arm_model_error_is_robust():
    """revolute_ramp with the arms' models 20 % heavy and light, ut_ub
    computed from the bounds over the path's configurations (the
    augmented object): the sliding law keeps the steady TIRT error below
    phi / B and at least 80 times below mode off's (measured 0.105 mm
    against 17.0 mm on 3.5 s runs: 161 times), and the settled u~ within
    ut_ub (measured 0.050, 0.045 of it: the bound's worst case, [15.017,
    11.690] m/s^2, is far from this plant).

    ut_ub against its derivation (general_bounds) computed apart: its
    worst row is the start's grasp (both axes, measured), the fingertips
    moving at (-V, -V), the box at its model's mass and the truths at
    s = (0.8, 1.2) of the models. There, from the simulation plant's own
    H, C qd, g, J, J_c and Jd qd of each arm (the models are 1.2 and 0.8
    of it), M_c,i = J_c^-T H J^-1 and phi_i = J_c^-T (C qd + g - H J^-1
    Jd qd) give the fixed point ut = c + K ut in closed form,
    (I - K)^-1 c, with P = |(m0 I + sum M_c,i / s_i)^-1|, c = P eps_a
    (sum |M_c,i| / s_i (A + eta) + sum |phi_i| / s_i), K = P eps_a sum
    |M_c,i| / s_i: equal to 1e-9."""
    from dualarm_drake.controller.uncertainty import max_tirt_acceleration, max_tirt_speed
    base = ["controller.augmented_object=true", "controller.u_tilde_ub=null",
            "uncertainty.arm_mass_error=0.2", "arm0.model_mass_scale=1.2",
            "arm1.model_mass_scale=0.8", "duration=3.5"]
    s = load_scenario("revolute_ramp", base)
    h = build_diagram(s)
    plant, ph = h.plant, h.plant_handles
    context = plant.CreateDefaultContext()
    eps_a, model_scales, truths = 0.2, (1.2, 0.8), (0.8, 1.2)
    A, V = max_tirt_acceleration(s)[:2], max_tirt_speed(s)
    eta = np.asarray(s.controller.eta, float)
    M_c, M_abs, phi = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)
    for i, arm in enumerate(h.design.arms):
        q = arm.path_configurations[0]
        _, J, _, _, _, _, _ = _arm_dynamics(plant, context, ph, i, q, np.zeros(2))
        qd = np.linalg.solve(J, -V)
        _, J, Jdqd, J_c, H, Cqd, g = _arm_dynamics(plant, context, ph, i, q, qd)
        JcinvT = np.linalg.inv(J_c.T)
        HJinv = H @ np.linalg.inv(J)
        m_c = model_scales[i] * JcinvT @ HJinv
        p = model_scales[i] * JcinvT @ (Cqd + g - HJinv @ Jdqd)
        M_c += m_c / truths[i]
        M_abs += np.abs(m_c) / truths[i]
        phi += np.abs(p) / truths[i]
    P = np.abs(np.linalg.inv(s.model_object_mass() * np.eye(2) + M_c))
    c = P @ (eps_a * (M_abs @ (A + eta) + phi))
    K = P @ (eps_a * M_abs)
    by_hand = np.linalg.solve(np.eye(2) - K, c)
    np.testing.assert_allclose(h.design.u_tilde_ub[:2], by_hand, rtol=1e-9)
    np.testing.assert_allclose(by_hand, [15.017, 11.690], rtol=1e-4)
    runs = {mode: simulate(scenario=load_scenario("revolute_ramp", base + [f"controller.mode={mode}"]),
                           figures=False).summary for mode in ("sat", "off")}
    sat, off = runs["sat"], runs["off"]
    assert sat["grasp_held"] and off["grasp_held"]
    np.testing.assert_allclose(sat["u_tilde_ub"][:2], by_hand, rtol=1e-9)
    assert max(sat["u_tilde_ratio"][:2]) <= 1.0            # measured 0.050, 0.045
    assert off["tirt_error_ss_max"] >= 80 * sat["tirt_error_ss_max"]   # measured 161 times
    assert sat["tirt_error_ss_max"] < 2.2e-4               # measured 0.105 mm


def test_on_the_logged_problems_the_forces_are_clarabels(revolute_ramp):
    """Each logged step's QP rebuilt from the log (f_d, tau', J_c(q) of the
    logged joints, the squeeze floor of the previous step's forces):
    Clarabel's certified forces equal the applied ones to 1e-12 of the
    force scale (measured 3.6e-16 on 200 steps). Both are the KKT vertex
    of one active set (the distributor's dense active set; Clarabel's
    interior point polished on its detected active set, kept when it
    certifies at least as well): they differ by rounding. 1e-12 is
    Clarabel's own tolerances here (tol_gap_abs, tol_gap_rel, tol_feas),
    what its answer would be held to had the polish not been kept."""
    from dualarm_drake.controller.distribution.energy_qp import EnergyQP
    from dualarm_drake.controller.laws.grasp_matrix import squeeze
    run, s = revolute_ramp, revolute_ramp.scenario
    L, d = run.logs, run.handles.design
    qp = make_energy_qp(s, d.limits, d.arms)
    clarabel = EnergyQP(qp.limits, qp.J, solver="clarabel", kkt_tolerance=qp.tol,
                        varying_jacobians=True)
    release = s.distributor.squeeze_release_rate * d.control_period
    kin = d.kinematics
    worst, n = 0.0, 0
    for k in range(1, len(L["t"]), 25):
        J = np.concatenate([np.asarray(kin[0].contact_jacobian(L["q0"][k]), float).ravel(),
                            np.asarray(kin[1].contact_jacobian(L["q1"][k]), float).ravel()])
        previous = np.r_[L["f_d0"][k - 1], L["f_d1"][k - 1]]
        floor = squeeze(previous.tolist(), 0.0) - release
        c = clarabel.solve(L["f_d"][k], L["tau_prime"][k], min_normal=(floor, floor),
                           jacobians=J)
        assert c.certified
        applied = np.r_[L["f_d0"][k], L["f_d1"][k]]
        worst = max(worst, np.max(np.abs(c.f - applied)) / (1 + np.max(np.abs(applied))))
        n += 1
    assert n >= 190 and worst < 1e-12, worst


@pytest.mark.parametrize("setting, arm, figure", [
    # straight up, beyond arm 1's reach (no manipulability floor: near
    # full stretch it would refuse first)
    (["reference.waypoints=[[0.0, 0.0], [0.0, 1.1]]", "safety.min_manipulability=0"],
     "arm1", "reach"),
    # towards arm 1's base: its elbow folds (|sin q2| -> 0) before the
    # fingertip reaches the base
    (["reference.waypoints=[[0.0, 0.0], [0.42, 0.15]]"], "arm1", "manipulability"),
])
def test_a_path_through_a_singularity_or_out_of_reach_is_refused(tmp_path, capsys, setting,
                                                                arm, figure):
    """Refused before the run in one line that names the arm, the time
    along the path and the figure; exit 2, nothing written."""
    out = tmp_path / "o"
    code = main(["run", "revolute_ramp", "--out", str(out)] + [a for v in setting
                                                             for a in ("--set", v)])
    assert code == EXIT_BAD_INPUT == 2
    assert not out.exists()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert arm in lines[0] and figure in lines[0] and "along the path" in lines[0], lines[0]


def test_revolute_fields_are_validated():
    with pytest.raises(ScenarioError, match="arm0.link_lengths"):
        load_scenario("revolute_ramp", ["arm0.link_lengths=[0.5]"])
    with pytest.raises(ScenarioError, match="arm0.elbow"):
        load_scenario("revolute_ramp", ["arm0.elbow=sideways"])
    with pytest.raises(ScenarioError, match="controller.u_tilde_ub"):
        load_scenario("revolute_ramp", ["controller.u_tilde_ub=null"])
    with pytest.raises(ScenarioError, match="arm0.link_lengths"):
        load_scenario("paper_ramp", ["arm0.link_lengths=[0.5, 0.4]"])
    # The designs hold H(q), g(q) at the start and the path's
    # configurations: the start and the ramp from (0, 0) to (0.3, 0.3) in
    # ceil(0.424 / 0.005) = 85 steps (86 points), the box level; each
    # configuration's fingertip (the controller plant's forward kinematics)
    # on the face of the box there, at (box x -+ (0.1 + 0.02), box y), its
    # elbow up (above the line from the base to the fingertip).
    s = load_scenario("revolute_ramp")
    arms = arm_designs(s)
    boxes = [np.zeros(2)] + [k / 85 * np.array([0.3, 0.3]) for k in range(86)]
    for i, (name, arm) in enumerate(zip(("arm0", "arm1"), arms)):
        assert not arm.linear and len(arm.path_configurations) == 87
        assert arm.path_thetas == (0.0,) * 87
        np.testing.assert_array_equal(arm.q0, arm.path_configurations[0])
        base = np.asarray(getattr(s, name).base_position, float)
        L1, angle = getattr(s, name).link_lengths[0], getattr(s, name).base_angle
        for box, q in zip(boxes, arm.path_configurations):
            tip = box + [-0.12 if i == 0 else 0.12, 0.0]
            np.testing.assert_allclose(arm.model.fingertip(q), tip, rtol=0, atol=1e-12)
            elbow = base + L1 * np.array([math.cos(angle + q[0]), math.sin(angle + q[0])])
            along, to = tip - base, elbow - base
            assert (along[0] * to[1] - along[1] * to[0]) * (1 if i == 0 else -1) > 0


@pytest.mark.parametrize("augmented", [False, True])
def test_the_cpp_arm_law_is_the_law(augmented):
    """tau'_i of the C++ block (general_arm_feedforward on the controller
    plant converted to symbolic expressions, its round-off chopped), on
    revolute_ramp's two-joint arms with the box free and turning to 0.2 rad
    (the paper's arm law, and the augmented object's), at random states,
    references, measured box poses and f_d != 0, for both arms (arm 1's
    base turned by pi):

    - it is the same formula on floats (ArmModel's H, C qd, g), to 1e-10
      relative (measured 4.4e-15 N m);
    - it is the law: the simulation plant's own dynamics (CalcMassMatrix,
      CalcBiasTerm, CalcGravityGeneralizedForces, the fingertip's J and Jd
      qd), driven by tau', give the fingertip the acceleration commanded,
      J H^-1 (tau' - C qd - g) + Jd qd = a, with a = xdd_r + Kv (xd_r -
      xd) + Kp (x_r - x) at the fingertip target on the turning box
      (fingertip_target, less the tip's rolling; plus the augmented
      object's term), x and xd the plant's: to 1e-9 m/s^2 (measured
      8.9e-15);
    - tau_act = tau' + J_c^T f_d, J_c the plant's Jacobian of the
      sphere's point at its contact with the face turned by the measured
      theta: to 1e-9 N m (measured 7.1e-15)."""
    from dualarm_drake.controller.laws.arm_actuation import (augmented_acceleration,
                                                             fingertip_target,
                                                             general_arm_feedforward, tip_rolling)
    from dualarm_drake.controller.controller import make_controller
    s = load_scenario("revolute_ramp", ["object.rotation=free", "reference.orientations=[0.0, 0.2]",
                                        f"controller.augmented_object={str(augmented).lower()}"])
    h = build_diagram(s)
    d, plant, ph = h.design, h.plant, h.plant_handles
    assert d.path.turns and d.rotation_free
    gains = (s.controller.orientation.kp, s.controller.orientation.kv)
    assert d.augmented == (gains if augmented else None)
    controller = make_controller(s, d)
    context = plant.CreateDefaultContext()
    kp, kv = np.asarray(s.controller.kp, float), np.asarray(s.controller.kv, float)
    rng = np.random.default_rng(7)
    for i, name in enumerate(("arm0", "arm1")):
        act, a = controller.systems[f"{name}_actuation"], d.arms[i]
        act_context = act.CreateDefaultContext()
        for _ in range(10):
            reference = rng.uniform(-0.3, 0.3, 9)
            x = np.r_[a.q0 + rng.uniform(-0.3, 0.3, 2), rng.uniform(-1, 1, 2)]
            x_measured = np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.3, 0.3),
                               rng.uniform(-0.5, 0.5, 3)]
            f_d, u = rng.uniform(-30, 30, 2), rng.uniform(-2, 2, 3)
            act.GetInputPort("reference").FixValue(act_context, reference)
            act.GetInputPort("arm_state").FixValue(act_context, x)
            act.GetInputPort("f_d").FixValue(act_context, f_d)
            act.GetInputPort("x_measured").FixValue(act_context, x_measured)
            if augmented:
                act.GetInputPort("u").FixValue(act_context, u)
            got = act.GetOutputPort("tau_prime").Eval(act_context).copy()
            tau_act = act.GetOutputPort("tau_act").Eval(act_context).copy()
            extra = dict(u=u, x_measured=x_measured, orientation_gains=gains) if augmented else {}
            want = general_arm_feedforward(
                reference, x, kinematics=a.kinematics, model=a.model,
                grasp_offset=d.grasp_offsets[i], kp=s.controller.kp, kv=s.controller.kv,
                turning=True, roll=d.rolls[i], tip_roll=d.tip_rolls[i],
                tip_angle0=d.tip_angles0[i], **extra)
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
            # the law against the plant
            q, qd = x[:2], x[2:]
            tip, J, Jdqd, J_c, H, Cqd, g = _arm_dynamics(plant, context, ph, i, q, qd,
                                                         theta=x_measured[2])
            x_r, xd_r, xdd_r = fingertip_target(reference, d.grasp_offsets[i], d.rolls[i], True)
            rolled, rolled_d = tip_rolling(a.kinematics, x, d.tip_rolls[i], d.tip_angles0[i],
                                           reference[2], reference[5])
            commanded = xdd_r + kv * (xd_r - rolled_d - J @ qd) + kp * (x_r - rolled - tip)
            if augmented:
                commanded = commanded + augmented_acceleration(
                    reference, u, x_measured, grasp_offset=d.grasp_offsets[i], roll=d.rolls[i],
                    kp=kp, kv=kv, orientation_gains=gains)
            qdd = np.linalg.solve(H, got - Cqd - g)
            np.testing.assert_allclose(J @ qdd + Jdqd, commanded, rtol=0, atol=1e-9)
            assert np.linalg.norm(commanded) > 1.0
            np.testing.assert_allclose(tau_act - got, J_c.T @ f_d, rtol=0, atol=1e-9)


def test_revolute_turn_turns_the_box_to_pi_over_6():
    """Two revolute arms of three joints carry the free box up the ramp
    while it turns to pi/6 (the moment balance, the faces' frames and J_c(q,
    theta) at the measured theta, the redundant arms' posture in J's null
    space): final theta within 1 mrad, final position error and slip below
    1 mm, the grasp held, every step certified, the realised u~_theta
    within the given bound once settled."""
    run = simulate(scenario=load_scenario("revolute_turn"), figures=False)
    S, L = run.summary, run.logs
    assert S["status"] == "completed" and S["grasp_held"]
    assert S["infeasible_steps"] == 0 and S["uncertified_steps"] == 0
    assert S["kkt_residual_max"] <= 1e-12                  # measured 1.0e-15
    assert abs(L["theta_obj"][-1] - math.pi / 6) < 3e-6    # measured 1.4e-6 rad (< 1 mrad asked)
    assert S["final_position_error"] < 3.3e-4              # measured 0.16 mm (< 1 mm asked)
    assert S["slip_max"] < 3.3e-4                          # measured 0.17 mm (< 1 mm asked)
    assert S["orientation_error_max"] < 1.3e-2             # measured 6.3 mrad, the turn's start
    assert S["contact_force_error_ss_rel"] < 0.01          # measured 0.18 %
    assert S["u_tilde_ratio"][2] <= 0.05                   # measured 0.017
    # three joints each: the last link held along the turned face's normal
    # (the null-space posture), within 3 mrad (measured 1.5 mrad)
    psi = L["q0"].sum(axis=1) - L["theta_obj"]
    assert L["q0"].shape[1] == 3 and np.max(np.abs(psi)) < 3e-3


def test_measured_contact_forces_on_a_turning_box():
    """-J_c(q, theta)^-T tau_c on the faces of the turned box (its true
    theta) against the plant's ContactResults, as on the level box (the
    application point inside the penetration: 2e-4 of the force)."""
    s = replace(load_scenario("revolute_turn"), **{
        "reference.segment_durations": [0.4], "reference.waypoints": [[0.0, 0.0], [0.04, 0.04]],
        "reference.orientations": [0.0, 0.2], "duration": 0.5})
    for (h, root), measured, expected, _ in measured_and_contact_results(s, (0.25, 0.45)):
        assert h.plant_handles.kinematics[0].num_joints == 3
        theta = h.plant.GetPositions(h.plant.GetMyContextFromRoot(root), h.plant_handles.box)[2]
        assert theta > 0.05  # measured 0.12, 0.21 rad
        assert np.linalg.norm(expected[:2]) > 1.0 and np.linalg.norm(expected[2:]) > 1.0
        np.testing.assert_allclose(measured, expected, rtol=0, atol=2e-4 * np.abs(expected).max())


def test_a_three_joint_arm_is_its_plant_and_its_posture_moves_no_fingertip():
    """revolute_turn's three-joint arms: the chain's fingertip, J(q), Jd qd
    and J_c equal the plant's at random q to 1e-12, the inverse kinematics
    puts the fingertip where asked with the last link along the face's
    normal, and the redundant law's posture torques give the fingertip no
    acceleration (J H^-1 tau = 0 for the posture alone) while they turn the
    last link at exactly the acceleration asked (psi_dd = a_psi); with a
    task acceleration too, both are met (the posture does not disturb the
    task, nor the task the posture)."""
    from dualarm_drake.controller.laws.arm_actuation import redundant_torques
    s = load_scenario("revolute_turn")
    rng = np.random.default_rng(9)
    for name, model in zip(("arm0", "arm1"), controller_arm_models(s)):
        chain = arm_kinematics(s, name, model)
        assert chain.num_joints == 3
        for _ in range(10):
            q, qd = rng.uniform(-2.5, 2.5, 3), rng.uniform(-1, 1, 3)
            np.testing.assert_allclose(chain.fingertip(q), model.fingertip(q), atol=1e-12)
            np.testing.assert_allclose(chain.jacobian(q), model.jacobian(q), atol=1e-12)
            np.testing.assert_allclose(chain.jdot_qdot(q, qd), model.jdot_qdot(q, qd), atol=1e-12)
            H = model.mass_matrix(q)
            J = np.asarray(chain.jacobian(q), float)
            tau = redundant_torques(J, H, np.zeros(2), 1.0)
            qdd = np.linalg.solve(H, tau)
            np.testing.assert_allclose(J @ qdd, 0.0, atol=1e-10)
            assert qdd.sum() == pytest.approx(1.0, abs=1e-9)
            accel = rng.uniform(-1, 1, 2)
            qdd = np.linalg.solve(H, redundant_torques(J, H, accel, -0.5))
            np.testing.assert_allclose(J @ qdd, accel, atol=1e-9)
            assert qdd.sum() == pytest.approx(-0.5, abs=1e-9)
        tip = np.array([-0.12, 0.0]) if name == "arm0" else np.array([0.12, 0.0])
        q = chain.joint_positions(tip)
        np.testing.assert_allclose(chain.fingertip(q), tip, atol=1e-12)
        assert abs(math.cos(chain.tip_angle(q)) - chain.side) < 1e-12


def test_effort_limits_are_checked_along_the_path(tmp_path, capsys):
    """The static hold's joint forces of a revolute arm change along the
    path: down to [0, -0.2] they grow from 14.3 N m at the start to 20.3 N
    m at the end (measured). Effort limits of 17 N m hold the box at the
    start and not at the path's end: refused before the run in one line
    naming the limits and the time along the path; exit 2, nothing
    written."""
    out = tmp_path / "o"
    code = main(["run", "revolute_ramp", "--out", str(out), "--set",
                 "reference.waypoints=[[0.0, 0.0], [0.0, -0.2]]", "--set", "arm0.effort_limit=17",
                 "--set", "arm1.effort_limit=17"])
    assert code == EXIT_BAD_INPUT and not out.exists()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "effort_limit = 17" in lines[0] and "along the path (at t =" in lines[0]


def test_a_run_whose_arm_nears_a_singularity_stops():
    """The run's monitor reads the plant's truth: with arm 1 straightened
    (q2 = 0: manipulability L1 L2 |sin q2| = 0) it ends the run with that
    reason, naming the arm and the figure; at the start's bent elbow it
    lets the run go on."""
    from dualarm_drake.simulation.diagram import set_initial_conditions
    from dualarm_drake.report.files import SigintFlag
    from dualarm_drake.simulation.simulate import make_monitor
    # (no slip stop: straightening the arm moves its fingertip off the face)
    s = load_scenario("revolute_ramp", ["safety.max_slip=null"])
    h = build_diagram(s)
    root = h.diagram.CreateDefaultContext()
    set_initial_conditions(h, root, s)
    monitor = make_monitor(h, s, SigintFlag())
    assert "singularity" not in monitor(root).message()
    plant_context = h.plant.GetMyMutableContextFromRoot(root)
    q = h.plant.GetPositions(plant_context, h.plant_handles.arms[1]).copy()
    h.plant.SetPositions(plant_context, h.plant_handles.arms[1], np.array([q[0], 0.0]))
    status = monitor(root)
    assert "near a singularity" in status.message() and "arm 1" in status.message()
    assert "safety.min_manipulability" in status.message()
