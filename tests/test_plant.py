"""The MultibodyPlant: real contact and friction, nothing welded."""

import numpy as np
from pydrake.geometry import Role
from pydrake.multibody.tree import JointIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dualarm_drake.plant.model import (J, add_plant, arm_inertia,
                                       joint_positions_for_object, set_initial_state)
from dualarm_drake.scenario import load_scenario, replace


def _open_loop(scenario, normal_force, duration=1.0):
    """The arms press normal_force and each lifts half the box's weight,
    open loop: what the physics does with no controller."""
    builder = DiagramBuilder()
    h = add_plant(builder, scenario)
    g = scenario.plant.gravity
    for i, m in enumerate(h.arms):
        _, gi = arm_inertia(scenario, i)
        f = np.array([normal_force if i == 0 else -normal_force, 0.5 * scenario.object.mass * g])
        src = builder.AddSystem(ConstantVectorSource(gi + J[i].T @ f))
        builder.Connect(src.get_output_port(), h.plant.get_actuation_input_port(m))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = h.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_initial_state(h, ctx, scenario, [normal_force, normal_force])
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
    q = joint_positions_for_object(s, [0.0, 0.0])
    w, r = s.object.size[0], s.arm0.fingertip_radius
    np.testing.assert_allclose(J[0] @ q["arm0"] + [-1, 0], [-w / 2 - r, 0])
    np.testing.assert_allclose(J[1] @ q["arm1"] + [1, 0], [w / 2 + r, 0])


def test_friction_holds_the_box_when_squeezed_enough():
    s = load_scenario("paper_ramp")
    need = s.object.mass * s.plant.gravity / (2 * s.contact.mu)  # 9.81 N
    _, _, drop = _open_loop(s, 1.5 * need)
    assert abs(drop) < 1e-4
    # Below what friction needs, the same physics lets it slide down.
    _, _, drop = _open_loop(s, 0.5 * need)
    assert drop < -0.5
