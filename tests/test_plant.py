"""The MultibodyPlant: real contact and friction, nothing welded."""

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.multibody.tree import JointIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dualarm_drake.robot.grasp_pose import joint_positions_for_object
from dualarm_drake.station.plant import add_plant, set_initial_state, static_penetrations
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.monitoring.grasp import fingertip_contact_force


def _open_loop(scenario, normal_force, duration=1.0):
    """The arms press normal_force and each lifts half the box's weight,
    open loop: what the physics does with no controller."""
    builder = DiagramBuilder()
    h = add_plant(builder, scenario)
    g = scenario.plant.gravity
    for i, m in enumerate(h.arms):
        arm = h.arm_models[i]  # the plant's own arm: its true g_i and J_i
        q = np.zeros(arm.num_joints)
        f = np.array([normal_force if i == 0 else -normal_force, 0.5 * scenario.object.mass * g])
        src = builder.AddSystem(ConstantVectorSource(arm.gravity(q) + arm.jacobian(q).T @ f))
        builder.Connect(src.get_output_port(), h.plant.get_actuation_input_port(m))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = h.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_initial_state(h, ctx, scenario, static_penetrations(scenario, [normal_force] * 2))
    y0 = h.plant.GetPositions(ctx, h.box)[1]
    sim.AdvanceTo(duration)
    return h, ctx, h.plant.GetPositions(ctx, h.box)[1] - y0


def test_grasp_is_contact_only():
    s = load_scenario("paper_ramp")
    builder = DiagramBuilder()
    h = add_plant(builder, s)
    plant = h.plant
    assert plant.num_constraints() == 0
    box_bodies = {plant.GetBodyByName("box", h.box).index(),
                  plant.GetBodyByName("box_carriage", h.box).index()}
    for j in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(j))
        ends = {joint.parent_body().index(), joint.child_body().index()}
        if ends & box_bodies:
            assert joint.name() in ("box_x", "box_y")
            assert joint.type_name() == "prismatic"
    # The box and the two fingertips are the only geometries that collide,
    # with the scenario's Coulomb friction.
    inspector = h.scene_graph.model_inspector()
    ids = inspector.GetAllGeometryIds(Role.kProximity)
    assert set(ids) == {h.box_geometry, *h.fingertip_geometries}
    for gid in ids:
        props = inspector.GetProximityProperties(gid)
        friction = props.GetProperty("material", "coulomb_friction")
        assert friction.dynamic_friction() == s.contact.mu
    # Only the arms are actuated.
    assert plant.num_actuators() == 4
    assert plant.num_actuated_dofs(h.box) == 0


def test_masses_come_from_the_scenario():
    s = replace(load_scenario("paper_ramp"), **{"object.mass": 2.5, "arm1.link2_mass": 0.7})
    builder = DiagramBuilder()
    h = add_plant(builder, s)
    assert h.plant.GetBodyByName("box", h.box).default_mass() == 2.5
    assert h.plant.GetBodyByName("box_carriage", h.box).default_mass() == 0.0
    assert h.plant.GetBodyByName("arm1_link2", h.arms[1]).default_mass() == 0.7


def test_initial_configuration_touches_the_box():
    s = load_scenario("paper_ramp")
    h = add_plant(DiagramBuilder(), s)
    q = joint_positions_for_object(h.kinematics, s, [0.0, 0.0])
    w, r = s.object.size[0], s.arm0.fingertip_radius
    np.testing.assert_allclose(h.arm_models[0].fingertip(q[0]), [-w / 2 - r, 0], atol=1e-15)
    np.testing.assert_allclose(h.arm_models[1].fingertip(q[1]), [w / 2 + r, 0], atol=1e-15)


def test_friction_holds_the_box_when_squeezed_enough():
    s = load_scenario("paper_ramp")
    need = s.object.mass * s.plant.gravity / (2 * s.contact.mu)  # 9.81 N
    _, _, drop = _open_loop(s, 1.5 * need)
    assert abs(drop) < 7e-6  # measured 3.4e-6 m in 1 s (the contact's compliance)
    # Below what friction needs, the same physics lets it slide down.
    _, _, drop = _open_loop(s, 0.5 * need)
    assert drop < -2.0  # measured -4.03 m in 1 s


def _forces_from_contact_results(plant, results, box_body, tip_bodies, box_geometry,
                                 tip_geometries):
    """The force each fingertip applies to the box, summed from the plant's
    ContactResults pair by pair (the independent check of the C++ path)."""
    f = np.zeros(4)
    for k in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(k)
        a, b = info.bodyA_index(), info.bodyB_index()
        for i, tip in enumerate(tip_bodies):
            if a == tip and b == box_body:
                f[2 * i:2 * i + 2] += info.contact_force()[:2]   # on B, by A
            elif b == tip and a == box_body:
                f[2 * i:2 * i + 2] -= info.contact_force()[:2]
    for k in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(k)
        surface = info.contact_surface()
        on_m = info.F_Ac_W().translational()[:2]                  # on M's body
        for i, tip in enumerate(tip_geometries):
            if surface.id_M() == box_geometry and surface.id_N() == tip:
                f[2 * i:2 * i + 2] += on_m
            elif surface.id_N() == box_geometry and surface.id_M() == tip:
                f[2 * i:2 * i + 2] -= on_m
    return f


def measured_and_contact_results(s, times):
    """For each time: (handles, the diagram's measured fingertip forces,
    the per-pair sum of the plant's ContactResults, the ContactResults),
    on the closed loop of scenario s advanced to that time."""
    from dualarm_drake.simulation.diagram import build_diagram, set_initial_conditions
    from dualarm_drake.robot.description import fingertip_body_name
    h = build_diagram(s)
    sim = Simulator(h.diagram)
    set_initial_conditions(h, sim.get_mutable_context(), s)
    sim.Initialize()
    plant, ph = h.plant, h.plant_handles
    box = plant.GetBodyByName("box", ph.box).index()
    tips = [plant.GetBodyByName(fingertip_body_name(a, s), m).index()
            for a, m in zip(("arm0", "arm1"), ph.arms)]
    for t in times:
        sim.AdvanceTo(t)
        root = sim.get_context()
        pc = plant.GetMyContextFromRoot(root)
        if "contact" in h.systems:   # the paper's arms: the diagram's monitor
            measured = h.systems["contact"].GetOutputPort("f_contact").Eval(
                h.systems["contact"].GetMyContextFromRoot(root))
        else:                        # revolute arms: the logs' formula, at this state
            theta = plant.GetPositions(pc, ph.box)[2] if ph.rotation_free else 0.0
            measured = np.concatenate([fingertip_contact_force(
                plant.get_generalized_contact_forces_output_port(m).Eval(pc),
                plant.GetPositions(pc, m), k, float(theta))
                for m, k in zip(ph.arms, ph.kinematics)])
        results = plant.get_contact_results_output_port().Eval(pc)
        yield (h, root), measured, _forces_from_contact_results(
            plant, results, box, tips, ph.box_geometry, ph.fingertip_geometries), results


@pytest.mark.parametrize("contact_model", ["point", "hydroelastic"])
def test_fingertip_contact_forces_match_the_contact_results(contact_model):
    """The diagram's measured fingertip forces (generalized contact forces
    through -J_i^-T, C++ primitives) equal the per-pair sum of the plant's
    ContactResults, at rest and while the box is carried."""
    s = replace(load_scenario("paper_ramp"), **{"contact.model": contact_model,
                                               "reference.waypoints": [[0.0, 0.0], [0.2, 0.1]],
                                               "reference.segment_durations": [0.3]})
    for _, measured, expected, _ in measured_and_contact_results(s, (0.0, 0.05, 0.2)):
        assert expected[0] > 1.0 and expected[2] < -1.0       # both fingertips press
        # measured: equal (point), 3.6e-15 N apart on ~20 N (hydroelastic)
        np.testing.assert_allclose(measured, expected, rtol=0, atol=1e-13)
