"""The arms as data: ArmModel off a MultibodyPlant against hand-derived
formulas, the controller plant's model errors, and the energy QP with a
Hessian that is not I."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits, joint_map
from dualarm_drake.robot.arm_model import ArmModel
from dualarm_drake.robot.controller_plant import controller_arm_models, make_controller_plant
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.diagram import design_for

G = 9.81


@pytest.mark.parametrize("scale", [1.0, 0.7])
def test_the_papers_prismatic_arms_by_hand(scale):
    """Section 4 / eq 29 for the paper's arms, at random q, qd: fingertip
    arm 0 (-1 + q2, q1), arm 1 (1 - q2, q1); J0 = [[0, 1], [1, 0]], J1 =
    [[0, -1], [1, 0]]; H = diag(m1 + m2, m2), g = [(m1 + m2) g, 0] with the
    model's masses (model_mass_scale); Jd qd = 0 and C qd = 0. To 1e-12."""
    s = replace(load_scenario("paper_ramp"), **{"arm0.model_mass_scale": scale,
                                                 "arm1.model_mass_scale": scale,
                                                 "arm1.link1_mass": 2.5})
    rng = np.random.default_rng(0)
    J_hand = (np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0, -1.0], [1.0, 0.0]]))
    for i, arm in enumerate(controller_arm_models(s)):
        a = getattr(s, f"arm{i}")
        m1, m2 = scale * a.link1_mass, scale * a.link2_mass
        for _ in range(5):
            q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
            x_tip = -1.0 + q[1] if i == 0 else 1.0 - q[1]
            np.testing.assert_allclose(arm.fingertip(q), [x_tip, q[0]], rtol=0, atol=1e-12)
            np.testing.assert_allclose(arm.jacobian(q), J_hand[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(arm.jdot_qdot(q, qd), [0.0, 0.0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(arm.mass_matrix(q), np.diag([m1 + m2, m2]),
                                       rtol=0, atol=1e-12)
            np.testing.assert_allclose(arm.bias(q, qd), [0.0, 0.0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(arm.gravity(q), [(m1 + m2) * G, 0.0], rtol=0, atol=1e-12)
        kin = arm.linear_kinematics()
        np.testing.assert_array_equal(kin.J, J_hand[i])
        np.testing.assert_array_equal(kin.b, [-1.0 if i == 0 else 1.0, 0.0])
        tip = np.array([0.3, -0.7])
        np.testing.assert_allclose(kin.fingertip(kin.joint_positions(tip)), tip, atol=1e-15)
        np.testing.assert_allclose(kin.task_mass(np.diag([m1 + m2, m2])),
                                   np.diag([m2, m1 + m2]), atol=1e-12)


def test_the_controller_plant_is_the_arms_alone_with_the_models_masses():
    s = replace(load_scenario("paper_ramp"), **{"arm0.model_mass_scale": 1.2})
    plant = make_controller_plant(s)
    names = {plant.GetModelInstanceName(plant.GetModelInstanceByName(n))
             for n in ("dual_arm::arm0", "dual_arm::arm1")}
    assert names == {"dual_arm::arm0", "dual_arm::arm1"}
    assert not plant.HasModelInstanceNamed("dual_arm::box")
    assert plant.num_positions() == 4
    m = plant.GetBodyByName("arm0_link1").default_mass()
    assert m == pytest.approx(1.2 * s.arm0.link1_mass, rel=1e-15)
    assert plant.GetBodyByName("arm1_link1").default_mass() == s.arm1.link1_mass


REVOLUTE = """<?xml version="1.0"?>
<sdf version="1.9"><model name="dual_arm"><model name="arm0">
  <link name="arm0_link1"><inertial><mass>1.0</mass>
    <inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia></inertial></link>
  <link name="arm0_link2"><pose>0.5 0 0 0 0 0</pose><inertial><mass>1.0</mass>
    <inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia></inertial></link>
  <joint name="shoulder" type="revolute"><parent>world</parent><child>arm0_link1</child>
    <axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="elbow" type="revolute"><parent>arm0_link1</parent><child>arm0_link2</child>
    <pose relative_to="arm0_link2">0 0 0 0 0 0</pose><axis><xyz>0 0 1</xyz></axis></joint>
  <frame name="arm0_fingertip" attached_to="arm0_link2"/>
</model></model></sdf>"""


def test_an_arm_whose_jacobian_depends_on_q_is_refused_as_linear():
    """A two-link revolute arm (one 0.5 m link to the fingertip frame, the
    elbow at the fingertip): ArmModel reads its J(q) = 0.5 [-sin q1, cos q1;
    ...]; it has no constant J, and linear_kinematics says so."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(REVOLUTE, "sdf")
    plant.Finalize()
    arm = ArmModel(plant, "arm0")
    q = np.array([0.4, -0.3])
    np.testing.assert_allclose(arm.fingertip(q), [0.5 * np.cos(0.4), 0.5 * np.sin(0.4)],
                               atol=1e-12)
    np.testing.assert_allclose(arm.jacobian(q)[:, 0], [-0.5 * np.sin(0.4), 0.5 * np.cos(0.4)],
                               atol=1e-12)
    with pytest.raises(ValueError, match="does not move linearly"):
        arm.linear_kinematics()


def _problems(n, seed):
    """n random (f_d, tau'): the box's force, and each arm's tau' lifting
    10-60 N on its vertical joint."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-30, 30, 2), np.r_[rng.uniform(10, 60), rng.uniform(-10, 10),
                                             rng.uniform(10, 60), rng.uniform(-10, 10)]


def _skewed_J():
    """Non-orthogonal Jacobians: Q = blockdiag(J_i J_i^T) is not I."""
    return (np.array([[0.2, 1.0], [1.1, 0.1]]), np.array([[0.0, -0.9], [1.2, 0.3]]))


def test_the_hessian_is_the_energys_own():
    J = _skewed_J()
    qp = EnergyQP(GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0), J,
                  solver="active_set")
    expected = np.zeros((4, 4))
    for i, Ji in enumerate(J):
        expected[2 * i:2 * i + 2, 2 * i:2 * i + 2] = Ji @ Ji.T
    np.testing.assert_allclose(qp.Q, expected, rtol=0, atol=1e-15)
    assert not qp.identity_hessian
    np.testing.assert_array_equal(qp.JT, joint_map(J))
    # the paper's arms: exactly I, and the fast path serves
    paper = design_for(load_scenario("paper_ramp")).arms
    assert EnergyQP(GraspLimits(mu=0.5), tuple(a.J for a in paper)).identity_hessian


def test_with_a_hessian_not_I_the_optimum_is_the_energys_and_certified():
    """With Q != I the distribution minimises 1/2 sum_i |tau'_i + J_i^T f_i|^2
    (eq 41) itself: certified (KKT with Q), and no feasible perturbation
    in the null space of the force balance lowers the energy."""
    J = _skewed_J()
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0)
    qp = EnergyQP(limits, J, solver="active_set")   # the dense active set, then Clarabel
    clarabel = EnergyQP(limits, J, solver="clarabel")
    JT = joint_map(J)
    checked, dense = 0, 0
    for f_d, tau in _problems(40, seed=3):
        d = qp.solve(f_d, tau)
        if not d.feasible:
            continue
        assert d.certified and d.certificate.residual <= 1e-9
        assert d.method in ("dense_active_set", "clarabel")
        dense += d.method == "dense_active_set"
        # the fast path's forces are Clarabel's, to 1e-9 relative
        c = clarabel.solve(f_d, tau)
        np.testing.assert_allclose(d.f, c.f, rtol=0, atol=1e-9 * (1 + np.abs(c.f).max()))
        energy = 0.5 * np.sum((tau + JT @ d.f) ** 2)
        *_, A, lb, ub = qp.problem(f_d, tau)
        for angle in np.linspace(0, 2 * np.pi, 12, endpoint=False):
            delta = 1e-3 * np.array([np.cos(angle), np.sin(angle)])
            f2 = d.f + np.r_[delta, -delta]
            if np.all(A @ f2 >= lb - 1e-12) and np.all(A @ f2 <= ub + 1e-12):
                assert 0.5 * np.sum((tau + JT @ f2) ** 2) >= energy - 1e-9
        checked += 1
    assert checked >= 30
    assert dense >= 0.5 * checked  # cold starts (no warm set): measured 27 of 40


def test_with_a_hessian_not_I_a_bound_perturbation_moves_the_cost_by_its_dual():
    """d(optimal cost)/d(bound) = dual for every active row and the
    equalities, with Q != I (central differences, 1e-7 relative)."""
    J = _skewed_J()
    qp = EnergyQP(GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0), J)
    delta, LB, BEQ = 1e-4, 5, 3
    checked = 0
    for f_d, tau in _problems(40, seed=8):
        data = qp.problem(f_d, tau)
        base = qp.solve_problem(data)
        if not base.feasible:
            continue
        assert base.certified
        cases = [(LB, j, base.y[j]) for j in np.flatnonzero(base.side > 0)]
        cases += [(BEQ, k, base.y_eq[k]) for k in range(2)]
        for which, j, dual in cases:
            costs = []
            for sign in (1, -1):
                moved = list(data)
                moved[which] = moved[which].copy()
                moved[which][j] += sign * delta
                costs.append(qp.solve_problem(tuple(moved)).cost)
            slope = (costs[0] - costs[1]) / (2 * delta)
            assert abs(slope - dual) <= 1e-7 * max(1.0, abs(dual)), (which, j, slope, dual)
            checked += 1
    assert checked >= 60
