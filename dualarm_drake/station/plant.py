"""The MultibodyPlant of the two prismatic arms and the box (paper Fig. 1).

``models/dual_arm.sdf`` holds the nominal model; :func:`render_model_sdf`
rewrites its masses, sizes, joint limits and contact properties from a
scenario, and :func:`add_plant` parses the result into a discrete SAP plant.

Kinematics (docs/theory.md §1), fingertip centres:
    arm 0: x = ARM_BASE_X[0] + q02, y = q01     J0 = [[0, 1], [1, 0]]
    arm 1: x = ARM_BASE_X[1] - q12, y = q11     J1 = [[0, -1], [1, 0]]
Each J_i is constant and orthogonal (J_i J_i^T = I).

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
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

from dualarm_drake.controller.laws.arm_actuation import fingertip_position

MODEL_FILE = Path(__file__).resolve().parent.parent / "models" / "dual_arm.sdf"
DRAKE_NS = "http://drake.mit.edu"
ET.register_namespace("drake", DRAKE_NS)

ARMS = ("arm0", "arm1")
#: x of each arm's joint-1 axis in the world [m] (fixed by the SDF).
ARM_BASE_X = (-1.0, 1.0)
#: Task-space Jacobians, x_i = J_i q_i + const (q_i = [q_i1, q_i2]).
J = (np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0, -1.0], [1.0, 0.0]]))


def arm_inertia(scenario, i: int, model: bool = False):
    """H_i = diag(m_i1 + m_i2, m_i2) and g_i = [(m_i1 + m_i2) g, 0] (eq 29)
    of the plant, or with model=True of the controller's model of arm i
    (the true masses times arm_i.model_mass_scale)."""
    a = getattr(scenario, ARMS[i])
    scale = a.model_mass_scale if model else 1.0
    m1, m2 = scale * a.link1_mass, scale * a.link2_mass
    return np.diag([m1 + m2, m2]), np.array([(m1 + m2) * scenario.plant.gravity, 0.0])


def arm_task_mass(scenario, i: int, model: bool = False) -> np.ndarray:
    """M_i = J_i H_i J_i^T = diag(m_i2, m_i1 + m_i2), arm i's task-space
    mass along [x, y] (J_i orthogonal), of the plant or, with model=True,
    of the controller's model (arm_inertia)."""
    return J[i] @ arm_inertia(scenario, i, model)[0] @ J[i].T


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
    area, equals normal_force (bisection on log depth)."""
    from pydrake.geometry import HydroelasticContactRepresentation
    from pydrake.systems.framework import DiagramBuilder
    if normal_force <= 0:
        return 0.0
    builder = DiagramBuilder()
    handles = add_plant(builder, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = handles.plant.GetMyMutableContextFromRoot(context)
    sg_context = handles.scene_graph.GetMyContextFromRoot(context)
    box = np.asarray(scenario.object.initial_position, float)
    handles.plant.SetPositions(plant_context, handles.box, box)
    tip = handles.fingertip_geometries[i]

    def force(depth):
        q = joint_positions_for_object(scenario, box, (depth, depth))
        handles.plant.SetPositions(plant_context, handles.arms[i], q[ARMS[i]])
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


def fingertip_positions(scenario, box_xy, penetration=(0.0, 0.0)):
    """Fingertip centres that touch the box faces at box_xy, each pressing
    penetration[i] into the box."""
    w = scenario.object.size[0]
    r0, r1 = scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius
    x, y = box_xy
    return (np.array([x - 0.5 * w - r0 + penetration[0], y]),
            np.array([x + 0.5 * w + r1 - penetration[1], y]))


def fingertip_positions_from_joints(i: int, q):
    """Fingertip centre c_i = J_i q_i + b_i of arm i at joint positions
    q = [q_i1, q_i2] (each a number, or N samples: a 2 x N result),
    arm_actuation.fingertip_position with this plant's J_i and b_i."""
    return fingertip_position(np.asarray(q, float), J=J[i], base=[ARM_BASE_X[i], 0.0])


def joint_positions_for_object(scenario, box_xy, penetration=(0.0, 0.0)):
    """Joint positions {arm: [q_i1, q_i2]} that grasp the box at box_xy."""
    p0, p1 = fingertip_positions(scenario, box_xy, penetration)
    return {"arm0": np.array([p0[1], p0[0] - ARM_BASE_X[0]]),
            "arm1": np.array([p1[1], ARM_BASE_X[1] - p1[0]])}


def _box_inertia(m, a, b, c):
    return (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)


def render_model_sdf(scenario) -> str:
    """models/dual_arm.sdf with the scenario's parameters written in."""
    root = ET.parse(MODEL_FILE).getroot()
    ns = {"drake": DRAKE_NS}

    def link(name):
        (el,) = root.findall(f".//link[@name='{name}']")
        return el

    def set_inertial(el, mass, ixx, iyy, izz):
        inertial = el.find("inertial")
        inertial.find("mass").text = repr(float(mass))
        inertia = inertial.find("inertia")
        for tag, v in (("ixx", ixx), ("iyy", iyy), ("izz", izz)):
            inertia.find(tag).text = repr(float(v))

    def set_contact(collision):
        c = scenario.contact
        props = collision.find("drake:proximity_properties", ns)
        for child in list(props):
            props.remove(child)

        def put(tag, value=None):
            e = ET.SubElement(props, f"{{{DRAKE_NS}}}{tag}")
            if value is not None:
                e.text = repr(float(value))

        # Two equal geometries in series give the scenario's values:
        # stiffnesses combine as k1 k2 / (k1 + k2), relaxation times add,
        # equal mu and Hunt-Crossley dissipations are kept.
        put("point_contact_stiffness", 2 * c.stiffness)
        put("hunt_crossley_dissipation", c.dissipation)
        put("relaxation_time", 0.5 * c.relaxation_time)
        put("mu_dynamic", c.mu)
        put("mu_static", c.mu)
        if c.model == "hydroelastic":
            put("compliant_hydroelastic")
            put("hydroelastic_modulus", c.hydroelastic_modulus)
            put("mesh_resolution_hint", 0.25 * min(
                scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius))

    o = scenario.object
    size = f"{o.size[0]!r} {o.size[1]!r} {o.depth!r}"
    box = link("box")
    ixx, iyy, _ = _box_inertia(o.mass, o.size[0], o.size[1], o.depth)
    izz = scenario.object_inertia()
    if not (abs(ixx - iyy) <= izz <= ixx + iyy):
        # An object.inertia no uniform box of this size has would fail
        # Drake's triangle inequality (and be replaced): ixx and iyy never
        # act in planar motion, so they become equal and large enough.
        ixx = iyy = max(ixx, iyy, 0.5 * izz)
    set_inertial(box, o.mass, ixx, iyy, izz)
    if scenario.object.rotation == "free":
        _add_box_theta(root)
    for geom in box.iter("box"):
        geom.find("size").text = size
    set_contact(box.find("collision"))

    for name in ARMS:
        a = getattr(scenario, name)
        l1, l2 = link(f"{name}_link1"), link(f"{name}_link2")
        set_inertial(l1, a.link1_mass, *(0.005 * a.link1_mass,) * 3)
        set_inertial(l2, a.link2_mass, *(0.4 * a.link2_mass * a.fingertip_radius ** 2,) * 3)
        for sphere in l2.iter("sphere"):
            sphere.find("radius").text = repr(float(a.fingertip_radius))
        set_contact(l2.find("collision"))
        for j in (1, 2):
            (joint,) = root.findall(f".//joint[@name='{name}_joint{j}']")
            lim = joint.find("axis").find("limit")
            lim.find("lower").text = repr(float(a.joint_lower))
            lim.find("upper").text = repr(float(a.joint_upper))
            if a.joint_damping > 0:
                dynamics = ET.SubElement(joint.find("axis"), "dynamics")
                ET.SubElement(dynamics, "damping").text = repr(float(a.joint_damping))
    return ET.tostring(root, encoding="unicode")


def _add_box_theta(root) -> None:
    """Turns the box's rails into a planar joint: box_y's child becomes a
    massless link box_pivot, and a revolute joint box_theta (axis z, through
    the box frame's origin, the box's centre) joins it to the box."""
    (model,) = [m for m in root.iter("model") if m.get("name") == "box"]
    carriage = model.find("link[@name='box_carriage']")
    pivot = ET.fromstring(ET.tostring(carriage))
    pivot.set("name", "box_pivot")
    model.insert(list(model).index(carriage) + 1, pivot)
    (box_y,) = model.findall("joint[@name='box_y']")
    box_y.find("child").text = "box_pivot"
    theta = ET.SubElement(model, "joint", {"name": "box_theta", "type": "revolute"})
    ET.SubElement(theta, "parent").text = "box_pivot"
    ET.SubElement(theta, "child").text = "box"
    axis = ET.SubElement(theta, "axis")
    ET.SubElement(axis, "xyz").text = "0 0 1"
    limit = ET.SubElement(axis, "limit")
    ET.SubElement(limit, "effort").text = "0"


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


def add_plant(builder, scenario) -> PlantHandles:
    """A discrete MultibodyPlant + SceneGraph with the scenario's model."""
    config = MultibodyPlantConfig(
        time_step=scenario.plant.time_step,
        use_sampled_output_ports=False,  # see diagram.py, "The clock"
        discrete_contact_approximation=scenario.plant.discrete_contact_approximation,
        contact_model=("point" if scenario.contact.model == "point"
                       else "hydroelastic_with_fallback"))
    plant, scene_graph = AddMultibodyPlant(config, builder)
    Parser(plant).AddModelsFromString(render_model_sdf(scenario), "sdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, -scenario.plant.gravity, 0.0])
    plant.Finalize()
    box = plant.GetModelInstanceByName("dual_arm::box")
    arms = tuple(plant.GetModelInstanceByName(f"dual_arm::{a}") for a in ARMS)
    tips = tuple(plant.GetCollisionGeometriesForBody(
        plant.GetBodyByName(f"{a}_link2", m))[0] for a, m in zip(ARMS, arms))
    box_geom = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("box", box))[0]
    free = scenario.object.rotation == "free"
    joints = [plant.GetJointByName(n, box) for n in BOX_JOINTS[scenario.object.rotation]]
    q_box = tuple(j.position_start() for j in joints)
    v_box = tuple(j.velocity_start() for j in joints)
    # The box's instance state lists its joints in this order ([x, y, (theta)]).
    order = plant.GetPositionsFromArray(box, np.arange(plant.num_positions(), dtype=float))
    assert [int(k) for k in order] == list(q_box), (order, q_box)
    return PlantHandles(plant, scene_graph, box, arms, tips, box_geom,
                        rotation_free=free, box_position_indices=q_box,
                        box_velocity_indices=v_box)


def set_initial_state(handles: PlantHandles, plant_context, scenario, normal_forces=None, *,
                      penetrations=None):
    """Box at rest at object.initial_position (and, free to turn, at
    theta = 0), fingertips in static contact pressing normal_forces[i] (so
    the run starts without a transient): each pressed penetrations[i] into
    the box, contact_penetration(scenario, normal_forces[i], i) unless
    given (ControllerDesign.penetrations already holds them; for
    hydroelastic contact computing them builds a plant again). Returns the
    penetrations, a list."""
    plant = handles.plant
    if penetrations is not None:
        pen = list(penetrations)
    elif normal_forces is not None:
        pen = [contact_penetration(scenario, f, i) for i, f in enumerate(normal_forces)]
    else:
        raise ValueError("set_initial_state needs normal_forces or penetrations")
    q = joint_positions_for_object(scenario, scenario.object.initial_position, pen)
    box = np.asarray(scenario.object.initial_position, float)
    plant.SetPositions(plant_context, handles.box, np.r_[box, 0.0] if handles.rotation_free else box)
    for name, m in zip(ARMS, handles.arms):
        given = getattr(scenario, name).initial_joint_positions
        plant.SetPositions(plant_context, m, q[name] if given is None else np.asarray(given, float))
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    return pen
