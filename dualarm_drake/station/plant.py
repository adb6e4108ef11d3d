"""The station's MultibodyPlant: the arms and the box (paper Fig. 1), with
the true masses, real contact and friction.

robot/description.py renders ``models/dual_arm.sdf`` with the scenario's
parameters; :func:`add_plant` parses it into a discrete SAP plant.

The box (docs/theory.md §1): with object.rotation = locked it rides on two
prismatic joints, world -box_x-> box_carriage -box_y-> box, the paper's
no-rotation assumption (section 2); its generalized coordinates are its
centre [x, y]. With object.rotation = free a revolute joint box_theta about
z through the box's centre follows box_y, world -box_x-> box_carriage
-box_y-> box_pivot -box_theta-> box (both intermediate links massless): a
planar joint whose coordinates are [x, y, theta] in the world frame, its
velocities [xd, yd, thetad] and its generalized forces [fx, fy, tau] (force
at the centre, torque about z), docs/theory.md §15. The box's
z inertia is Scenario.object_inertia() in both modes.

Each arm is an ArmModel on this plant (robot/arm_model.py): the station
places its fingertips with it and its monitors read them through it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.robot.arm_model import ArmModel
from dualarm_drake.robot.description import (ARMS, SCOPE, add_directive_arms,
                                             arm_instance_name, fingertip_body_name,
                                             render_model_sdf)
from dualarm_drake.robot.planar_chain import arm_kinematics
from dualarm_drake.robot.grasp_pose import fingertip_positions, joint_positions_for_object
from dualarm_drake.scenario.validation import ScenarioError


#: The box's joints in the order of its generalized coordinates.
BOX_JOINTS = {"locked": ("box_x", "box_y"), "free": ("box_x", "box_y", "box_theta")}


@dataclasses.dataclass
class PlantHandles:
    """What the diagram needs from the plant.

    ``box_position_indices`` are the plant's q indices of the box's joints
    (box_x, box_y and, with rotation_free, box_theta), ``box_velocity_indices``
    their v indices (in the full state [q; v] a velocity index k is at
    num_positions() + k). The box's own state (get_state_output_port(box))
    is [x, y, xd, yd] locked, [x, y, theta, xd, yd, thetad] free.
    """

    plant: object
    scene_graph: object
    box: object  # ModelInstanceIndex
    arms: tuple  # (ModelInstanceIndex, ModelInstanceIndex)
    fingertip_geometries: tuple  # GeometryId of each fingertip
    box_geometry: object
    rotation_free: bool = False
    box_position_indices: tuple = ()
    box_velocity_indices: tuple = ()
    arm_models: tuple = ()  # ArmModel of each arm on this plant
    kinematics: tuple = ()  # their kinematics (LinearKinematics, PlanarChain)


def add_plant(builder, scenario) -> PlantHandles:
    """A discrete MultibodyPlant + SceneGraph with the scenario's model."""
    config = MultibodyPlantConfig(
        time_step=scenario.plant.time_step,
        use_sampled_output_ports=False,  # see simulation/diagram.py, "The clock"
        discrete_contact_approximation=scenario.plant.discrete_contact_approximation,
        contact_model=("point" if scenario.contact.model == "point"
                       else "hydroelastic_with_fallback"))
    plant, scene_graph = AddMultibodyPlant(config, builder)
    Parser(plant).AddModelsFromString(render_model_sdf(scenario), "sdf")
    spheres = add_directive_arms(plant, scenario)
    plant.mutable_gravity_field().set_gravity_vector([0.0, -scenario.plant.gravity, 0.0])
    plant.Finalize()
    box = plant.GetModelInstanceByName(SCOPE + "box")
    arms = tuple(plant.GetModelInstanceByName(arm_instance_name(a, scenario)) for a in ARMS)
    tips = tuple(spheres[a] if a in spheres else plant.GetCollisionGeometriesForBody(
        plant.GetBodyByName(fingertip_body_name(a, scenario), m))[0] for a, m in zip(ARMS, arms))
    box_geom = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("box", box))[0]
    free = scenario.object.rotation == "free"
    joints = [plant.GetJointByName(n, box) for n in BOX_JOINTS[scenario.object.rotation]]
    q_box = tuple(j.position_start() for j in joints)
    v_box = tuple(j.velocity_start() for j in joints)
    # The box's instance state lists its joints in this order ([x, y, (theta)]).
    order = plant.GetPositionsFromArray(box, np.arange(plant.num_positions(), dtype=float))
    assert [int(k) for k in order] == list(q_box), (order, q_box)
    models = tuple(ArmModel(plant, a, scenario) for a in ARMS)
    kinematics = tuple(arm_kinematics(scenario, a, m) for a, m in zip(ARMS, models))
    return PlantHandles(plant, scene_graph, box, arms, tips, box_geom,
                        rotation_free=free, box_position_indices=q_box,
                        box_velocity_indices=v_box, arm_models=models,
                        kinematics=kinematics)




def contact_penetration(scenario, normal_force: float, i: int) -> float:
    """Static penetration of fingertip i into the box under normal_force:
    f / k for point contact; for hydroelastic contact, solved from the
    contact surfaces SceneGraph computes (hydroelastic_penetration)."""
    if scenario.contact.model == "point":
        return normal_force / scenario.contact.stiffness
    return hydroelastic_penetration(scenario, normal_force, i)


def hydroelastic_penetration(scenario, normal_force: float, i: int) -> float:
    """The depth at which the elastic part of the hydroelastic force of
    fingertip i on the box, sum over the contact polygons of pressure x
    area, equals normal_force (bisection on log depth), on a plant of its
    own (the box at its initial pose, level)."""
    if normal_force <= 0:
        return 0.0
    builder = DiagramBuilder()
    handles = add_plant(builder, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = handles.plant.GetMyMutableContextFromRoot(context)
    sg_context = handles.scene_graph.GetMyContextFromRoot(context)
    box = np.asarray(scenario.object.initial_position, float)
    handles.plant.SetPositions(plant_context, handles.box,
                               np.r_[box, 0.0] if handles.rotation_free else box)
    tip = handles.fingertip_geometries[i]

    def force(depth):
        q = joint_positions_for_object(handles.kinematics, scenario, box, (depth, depth))
        handles.plant.SetPositions(plant_context, handles.arms[i], q[i])
        query = handles.scene_graph.get_query_output_port().Eval(sg_context)
        total = 0.0
        for surface in query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon):
            if tip in (surface.id_M(), surface.id_N()):
                mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
                total += sum(mesh.area(f) * field.EvaluateCartesian(f, mesh.element_centroid(f))
                             for f in range(mesh.num_elements()))
        return total

    lo, hi = 1e-7, 0.5 * getattr(scenario, ARMS[i]).fingertip_radius
    if force(hi) < normal_force:
        return hi
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if force(mid) < normal_force else (lo, mid)
    return float(np.sqrt(lo * hi))


def static_penetrations(scenario, normal_forces):
    """Each fingertip's static penetration into the box under
    normal_forces[i] (contact_penetration), refused in one line
    (ScenarioError) where it would crush the box: a squeeze that presses a
    fingertip past its radius."""
    pen = tuple(contact_penetration(scenario, f, i) for i, f in enumerate(normal_forces))
    for i, name in enumerate(ARMS):
        radius = getattr(scenario, name).fingertip_radius
        if not (math.isfinite(pen[i]) and pen[i] < radius):
            raise ScenarioError(
                "object.mass, the arms' link masses, distributor.min_normal_force, normal_margin, "
                "tangential_margin and controller.u_tilde_ub: must let the box be held without "
                f"crushing it (the static hold squeezes {name} with {normal_forces[i]:.4g} N, "
                f"{pen[i]:.3g} m into the box, past its fingertip radius {radius} m; lower them, "
                "or raise contact.stiffness)")
    return pen


def check_initial_joint_positions(handles: PlantHandles, scenario) -> None:
    """Given initial_joint_positions must put each fingertip on its face of
    the box at rest (ScenarioError naming the field otherwise)."""
    o = scenario.object
    for i, name in enumerate(ARMS):
        q = getattr(scenario, name).initial_joint_positions
        if q is None:
            continue
        n = handles.arm_models[i].num_joints
        if len(q) != n:
            raise ScenarioError(f"{name}.initial_joint_positions = {q!r}: must be a list of {n} "
                                f"joint positions (the arm's joints)")
        tip = handles.arm_models[i].fingertip(q)
        r = getattr(scenario, name).fingertip_radius
        face = o.initial_position[0] + (-0.5 if i == 0 else 0.5) * o.size[0]
        gap = (face - tip[0]) * (1 if i == 0 else -1) - r  # > 0: apart
        if not -0.25 * r <= gap <= 1e-9:
            raise ScenarioError(
                f"{name}.initial_joint_positions = {q!r}: must be a pose whose fingertip touches "
                f"the box: it is {gap:+.4g} m from the box face (allowed: 0 down to "
                f"-{0.25 * r:g} m of penetration)")
        if abs(tip[1] - o.initial_position[1]) > 0.5 * o.size[1]:
            raise ScenarioError(
                f"{name}.initial_joint_positions = {q!r}: must be a pose whose fingertip is on "
                f"the box face: y = {tip[1]:g} is off the face (|y - {o.initial_position[1]}| "
                f"<= {0.5 * o.size[1]})")


def set_initial_state(handles: PlantHandles, plant_context, scenario, penetrations):
    """Box at rest at object.initial_position (and, free to turn, at
    theta = 0), fingertips in static contact, each pressed penetrations[i]
    into the box (static_penetrations of the squeeze it should start
    with, so the run starts without a transient), or at the arm's
    initial_joint_positions where given."""
    plant = handles.plant
    q = joint_positions_for_object(handles.kinematics, scenario,
                                   scenario.object.initial_position, penetrations)
    box = np.asarray(scenario.object.initial_position, float)
    plant.SetPositions(plant_context, handles.box, np.r_[box, 0.0] if handles.rotation_free else box)
    for i, (name, m) in enumerate(zip(ARMS, handles.arms)):
        given = getattr(scenario, name).initial_joint_positions
        plant.SetPositions(plant_context, m, q[i] if given is None else np.asarray(given, float))
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
