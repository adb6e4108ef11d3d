"""The model description both halves build from: models/dual_arm.sdf with a
scenario's parameters written in (render_model_sdf), and the names of its
arms, links and frames.

The station parses the whole model (arms and box, the true masses); the
controller parses the arms alone with its own model errors (arms_only:
link masses times arm_i.model_mass_scale), so the two plants come from
the same file, as RussTedrake/manipulation's MakeMultibodyPlant builds a
controller's plant from the station's directives.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from pydrake.geometry import (AddCompliantHydroelasticProperties, AddContactMaterial,
                              ProximityProperties, Sphere)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import CoulombFriction

from dualarm_drake.scenario.validation import ScenarioError, package_map

MODEL_FILE = Path(__file__).resolve().parent.parent / "models" / "dual_arm.sdf"
DRAKE_NS = "http://drake.mit.edu"
ET.register_namespace("drake", DRAKE_NS)

#: The arms' model instances, in the order of the grasp (arm 0 on the
#: box's left face, arm 1 on its right face).
ARMS = ("arm0", "arm1")
#: Where Parser puts each instance (the SDF's outer model is dual_arm).
SCOPE = "dual_arm::"
#: The robot's interface, by port name: what it measures (each arm's
#: joint state, the box's pose), read by a controller, and the joint
#: forces it takes. The station exports these ports and the controller
#: reads and writes them (station/station.py, controller/controller.py).
MEASURED_PORTS = tuple(f"{a}.state_measured" for a in ARMS) + ("box.pose_measured",)
ACTUATION_PORTS = tuple(f"{a}.actuation" for a in ARMS)


def from_directives(scenario, arm: str) -> bool:
    """Whether the arm comes from a model file of the user's
    (config.ArmConfig.directives), not from the generated SDF."""
    return scenario is not None and bool(getattr(scenario, arm).directives)


def arm_instance_name(arm: str, scenario=None) -> str:
    """The arm's model instance: dual_arm::arm0 in the generated model, or
    the name its directives' add_model gives it."""
    if not from_directives(scenario, arm):
        return SCOPE + arm
    (name,) = [d.add_model.name for d in getattr(scenario, arm).directives if d.add_model]
    return name


def fingertip_body_name(arm: str, scenario=None) -> str:
    """The arm's last link, which carries the fingertip (link 2 of the
    paper's arm, whose frame origin is the fingertip centre; a revolute
    arm's last link, the fingertip at its end)."""
    if scenario is None or getattr(scenario, arm).kind == "prismatic":
        return f"{arm}_link2"
    return f"{arm}_link{len(getattr(scenario, arm).link_lengths)}"


def fingertip_frame_name(arm: str, scenario=None) -> str:
    """The frame at the fingertip centre (on fingertip_body_name's link; the
    directives' fingertip_frame for a model of the user's)."""
    if from_directives(scenario, arm):
        return getattr(scenario, arm).fingertip_frame
    return f"{arm}_fingertip"


def _contact_entries(scenario):
    """The fingertip's and the box's proximity properties, as (SDF tag,
    value) pairs (a value None: a tag of its own). Two equal geometries
    in series give the scenario's values: stiffnesses combine as k1 k2 /
    (k1 + k2), relaxation times add, equal mu and Hunt-Crossley
    dissipations are kept."""
    c = scenario.contact
    out = [("point_contact_stiffness", 2 * c.stiffness),
           ("hunt_crossley_dissipation", c.dissipation),
           ("relaxation_time", 0.5 * c.relaxation_time),
           ("mu_dynamic", c.mu), ("mu_static", c.mu)]
    if c.model == "hydroelastic":
        out += [("compliant_hydroelastic", None),
                ("hydroelastic_modulus", c.hydroelastic_modulus),
                ("mesh_resolution_hint", 0.25 * min(
                    scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius))]
    return out


def _proximity_properties(scenario):
    """_contact_entries as SceneGraph's ProximityProperties (the same
    values the SDF's drake:proximity_properties give), for the fingertip
    sphere added to an arm of the user's."""
    v = dict(_contact_entries(scenario))
    props = ProximityProperties()
    AddContactMaterial(dissipation=v["hunt_crossley_dissipation"],
                       point_stiffness=v["point_contact_stiffness"],
                       friction=CoulombFriction(v["mu_static"], v["mu_dynamic"]),
                       properties=props)
    props.AddProperty("material", "relaxation_time", v["relaxation_time"])
    if "compliant_hydroelastic" in v:
        AddCompliantHydroelasticProperties(resolution_hint=v["mesh_resolution_hint"],
                                           hydroelastic_modulus=v["hydroelastic_modulus"],
                                           properties=props)
    return props


def package_map_add(parser) -> None:
    """package://dualarm_drake/ names this package's folder (its models)."""
    if not parser.package_map().Contains("dualarm_drake"):
        parser.package_map().AddMap(package_map())


def add_directive_arms(plant, scenario) -> dict:
    """Adds each arm given by directives (config.ArmConfig.directives) to
    ``plant`` (not finalized) with Drake's ProcessModelDirectives, and a
    fingertip sphere of fingertip_radius with the scenario's contact at
    its fingertip_frame. Returns {arm: the sphere's GeometryId}. Drake's
    own errors (a missing file, a weld to an unknown frame) become one
    line naming the arm's directives (ScenarioError)."""
    out = {}
    for arm in ARMS:
        if not from_directives(scenario, arm):
            continue
        a = getattr(scenario, arm)
        parser = Parser(plant)
        package_map_add(parser)
        try:
            ProcessModelDirectives(ModelDirectives(directives=a.directives), plant, parser)
            instance = plant.GetModelInstanceByName(arm_instance_name(arm, scenario))
            frame = plant.GetFrameByName(a.fingertip_frame, instance)
        except RuntimeError as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ScenarioError(f"{arm}.directives: Drake cannot build the arm: {first}") from None
        X_BF = frame.GetFixedPoseInBodyFrame()
        if plant.geometry_source_is_registered():
            out[arm] = plant.RegisterCollisionGeometry(
                frame.body(), RigidTransform(X_BF), Sphere(a.fingertip_radius), "fingertip",
                _proximity_properties(scenario))
    return out


def _box_inertia(m, a, b, c):
    return (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)


def render_model_sdf(scenario, *, arms_only: bool = False) -> str:
    """models/dual_arm.sdf with the scenario's parameters written in: the
    station's model. ``arms_only``: the controller's model instead, the
    arms alone (no box) with each link's mass and inertia scaled by
    arm_i.model_mass_scale (the controller plant, controller_plant.py)."""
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
        props = collision.find("drake:proximity_properties", ns)
        for child in list(props):
            props.remove(child)
        for tag, value in _contact_entries(scenario):
            e = ET.SubElement(props, f"{{{DRAKE_NS}}}{tag}")
            if value is not None:
                e.text = repr(float(value))

    o = scenario.object
    size = f"{o.size[0]!r} {o.size[1]!r} {o.depth!r}"
    box = link("box")
    if arms_only:
        (model,) = [m for m in root.iter("model") if m.get("name") == "box"]
        root.find("model").remove(model)
    ixx, iyy, _ = _box_inertia(o.mass, o.size[0], o.size[1], o.depth)
    izz = scenario.object_inertia()
    if not (abs(ixx - iyy) <= izz <= ixx + iyy):
        # An object.inertia no uniform box of this size has would fail
        # Drake's triangle inequality (and be replaced): ixx and iyy never
        # act in planar motion, so they become equal and large enough.
        ixx = iyy = max(ixx, iyy, 0.5 * izz)
    set_inertial(box, o.mass, ixx, iyy, izz)
    if scenario.object.rotation == "free" and not arms_only:
        _add_box_theta(root)
    for geom in box.iter("box"):
        geom.find("size").text = size
    set_contact(box.find("collision"))

    for name in ARMS:
        a = getattr(scenario, name)
        scale = a.model_mass_scale if arms_only else 1.0
        if from_directives(scenario, name):   # added by add_directive_arms
            (model,) = [m for m in root.iter("model") if m.get("name") == name]
            root.find("model").remove(model)
            continue
        if a.kind == "revolute":
            (model,) = [m for m in root.iter("model") if m.get("name") == name]
            outer = root.find("model")
            index = list(outer).index(model)
            outer.remove(model)
            outer.insert(index, _revolute_arm_model(name, a, scale, model))
            set_contact(link(fingertip_body_name(name, scenario)).find("collision"))
            continue
        m1, m2 = scale * a.link1_mass, scale * a.link2_mass
        l1, l2 = link(f"{name}_link1"), link(f"{name}_link2")
        set_inertial(l1, m1, *(0.005 * m1,) * 3)
        set_inertial(l2, m2, *(0.4 * m2 * a.fingertip_radius ** 2,) * 3)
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


def _revolute_arm_model(name, a, scale, template):
    """The <model> of a revolute arm (config.ArmConfig kind "revolute"): a
    planar chain in the x-y plane, link k a body of mass m_k at its
    midpoint with inertia I_k about z (a thin rod's m L^2 / 12 by
    default), joint k about z at link k's start (the first at the base),
    and the fingertip sphere at the last link's end, where the frame
    fingertip_frame_name sits. At q = 0 the chain points along
    base_angle. Masses and inertias times ``scale`` (the controller's
    model); the colours are the template arm's."""
    colour = template.find(".//visual/material/diffuse").text
    tip_collision = template.find(".//collision[@name='fingertip']")
    model = ET.Element("model", {"name": name})
    c, s = math.cos(a.base_angle), math.sin(a.base_angle)
    x, y = a.base_position
    inertias = a.link_inertias or [m * L * L / 12.0 for m, L in zip(a.link_masses, a.link_lengths)]
    n = len(a.link_lengths)
    parent = "world"
    for k, (L, m, inertia) in enumerate(zip(a.link_lengths, a.link_masses, inertias), start=1):
        link = ET.SubElement(model, "link", {"name": f"{name}_link{k}"})
        ET.SubElement(link, "pose").text = f"{x!r} {y!r} 0 0 0 {a.base_angle!r}"
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "pose").text = f"{0.5 * L!r} 0 0 0 0 0"
        ET.SubElement(inertial, "mass").text = repr(float(scale * m))
        izz = float(scale * inertia)
        box = ET.SubElement(inertial, "inertia")
        for tag, v in (("ixx", 0.5 * izz), ("iyy", 0.5 * izz), ("izz", izz),
                       ("ixy", 0.0), ("ixz", 0.0), ("iyz", 0.0)):
            ET.SubElement(box, tag).text = repr(v)
        visual = ET.SubElement(link, "visual", {"name": "visual"})
        ET.SubElement(visual, "pose").text = f"{0.5 * L!r} 0 0 0 0 0"
        geometry = ET.SubElement(ET.SubElement(visual, "geometry"), "box")
        ET.SubElement(geometry, "size").text = f"{L!r} 0.03 0.03"
        ET.SubElement(ET.SubElement(visual, "material"), "diffuse").text = colour
        joint = ET.SubElement(model, "joint", {"name": f"{name}_joint{k}", "type": "revolute"})
        ET.SubElement(joint, "parent").text = parent
        ET.SubElement(joint, "child").text = f"{name}_link{k}"
        axis = ET.SubElement(joint, "axis")
        ET.SubElement(axis, "xyz").text = "0 0 1"
        limit = ET.SubElement(axis, "limit")
        ET.SubElement(limit, "lower").text = repr(float(a.joint_lower))
        ET.SubElement(limit, "upper").text = repr(float(a.joint_upper))
        ET.SubElement(limit, "effort").text = "1e9"
        if a.joint_damping > 0:
            ET.SubElement(ET.SubElement(axis, "dynamics"), "damping").text = repr(
                float(a.joint_damping))
        parent = f"{name}_link{k}"
        x, y = x + L * c, y + L * s
        if k == n:
            r = a.fingertip_radius
            for tag, el in (("visual", None), ("collision", tip_collision)):
                node = ET.SubElement(link, tag, {"name": "fingertip" if tag == "collision"
                                                 else "fingertip_visual"})
                ET.SubElement(node, "pose").text = f"{L!r} 0 0 0 0 0"
                sphere = ET.SubElement(ET.SubElement(node, "geometry"), "sphere")
                ET.SubElement(sphere, "radius").text = repr(float(r))
                if el is None:
                    ET.SubElement(ET.SubElement(node, "material"), "diffuse").text = colour
                else:
                    node.append(ET.fromstring(ET.tostring(el.find(
                        f"{{{DRAKE_NS}}}proximity_properties"))))
            frame = ET.SubElement(model, "frame", {"name": fingertip_frame_name(name),
                                                   "attached_to": f"{name}_link{k}"})
            ET.SubElement(frame, "pose", {"relative_to": f"{name}_link{k}"}).text = \
                f"{L!r} 0 0 0 0 0"
    return model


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
