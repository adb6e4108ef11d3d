"""The scenario schema: every number a run depends on, with its unit.

A scenario is a YAML document loaded with ``pydrake.common.yaml.yaml_load_typed``
into the :class:`Scenario` dataclass (unknown keys are rejected). The shipped
scenarios live in ``dualarm_drake/scenario/shipped/*.yaml``; ``paper_ramp`` is the
paper's Fig. 5 experiment. Units are SI (m, kg, s, N); vectors given as
``[x, y]`` are per task-space axis (x horizontal, y vertical).

:func:`load_scenario` resolves a name or a file, applies ``--set`` overrides
by dotted path (each a small YAML document merged by ``yaml_load_typed``),
and ``dualarm_drake.scenario.validation.validate_scenario`` checks every field before
a simulation starts, raising :class:`ScenarioError` that names the field,
the value and the allowed range.
"""


import copy
import dataclasses
import functools
import os
import re
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.multibody.parsing import ModelDirective, ModelDirectives

# validate_scenario is re-exported: `from dualarm_drake.scenario.config import
# validate_scenario` keeps working.
from dualarm_drake.scenario.validation import (IgnoredSetting, ScenarioError, ignored_settings,
                                               validate_scenario)

SCENARIO_DIR = Path(__file__).parent / "shipped"


def _pair(x: float, y: float):
    return field(default_factory=lambda: [float(x), float(y)])


@dataclass
class ObjectConfig:
    """The grasped box (paper section 2): a rigid body that translates in
    x, y and, with rotation = "free", also turns about z."""

    # m0, the box's true mass in the plant [kg].
    mass: float = 1.0
    # Box width (x, between the fingertips) and height (y) [m].
    size: list[float] = _pair(0.2, 0.2)
    # Box depth along z [m]; only its inertia and look depend on it.
    depth: float = 0.1
    # Initial position of the box centre in the world [m], where the box
    # starts at rest; both arms must reach it within their joint limits.
    # It may lie off reference.waypoints[0]: the TIRT starts at the
    # measured box state and absorbs the error (eq 83). The paper's ramp
    # starts at (0, 0), on its first waypoint.
    initial_position: list[float] = _pair(0.0, 0.0)
    # "locked": the box rides on two prismatic joints (x, y) and cannot
    # turn, the paper's model (section 2: "the object will not undergo any
    # rotational motion"); the world absorbs every moment. "free": the box
    # also turns about z (a planar joint x, y, theta), held by contact and
    # friction alone.
    rotation: str = "locked"
    # I_0, the box's moment of inertia about z through its centre
    # [kg m^2], in the plant and the controller's model; null means a
    # uniform box, mass (width^2 + height^2) / 12.
    inertia: typing.Optional[float] = None


@dataclass
class ArmConfig:
    """One arm (paper section 4, eqs 29 and 33): the paper's two prismatic
    joints (kind "prismatic"), or a planar chain of revolute joints
    (kind "revolute").

    Prismatic: joint 1 slides along y and carries links 1 and 2; joint 2
    slides along x (arm 0: +x, arm 1: -x) and carries link 2, whose
    fingertip touches the box. Revolute: joints about z at the base and at
    each link's end, the fingertip at the last link's end.
    """

    # "prismatic" (the paper's arm: link1_mass, link2_mass) or "revolute"
    # (link_lengths, link_masses, link_inertias, base_position, base_angle,
    # elbow).
    kind: str = "prismatic"
    # revolute: the arm from a model file of one's own (SDF or URDF),
    # spelled as Drake's ModelDirectives (hardware_sim's scenarios): one
    # add_model (its name becomes the arm's model instance) and the
    # add_weld of its base to the world. Its file is a package:// URL
    # (package dualarm_drake is this package) or a file:// path. Its
    # joints (2 or 3, revolute about z, each actuated) must move
    # fingertip_frame in the x-y plane at z = 0; a sphere of
    # fingertip_radius with the scenario's contact is added there. A
    # relative file: path (file:arm.urdf, file://arm.urdf, file:../m/a.sdf)
    # is read from the scenario file's folder (from the current folder for
    # a --set), and becomes the absolute file:///... Drake reads. The
    # file gives the masses, damping and every joint limit (travel,
    # velocity, effort: its actuators' effort limits bound the load
    # distributor's rows as effort_limit would): link_lengths,
    # link_masses, link_inertias and base_position stay null, and
    # effort_limit too where the file gives any. Empty: the arm is built
    # from those fields.
    directives: typing.List[ModelDirective] = field(default_factory=list)
    # revolute with directives: the frame of the model at the fingertip
    # sphere's centre ("tip", in the add_model's instance).
    fingertip_frame: typing.Optional[str] = None
    # revolute: each link's length [m]; their count is the arm's joints (2
    # or 3).
    link_lengths: typing.Optional[list[float]] = None
    # revolute: each link's mass [kg], at its midpoint.
    link_masses: typing.Optional[list[float]] = None
    # revolute: each link's inertia about z through its midpoint [kg m^2];
    # null means a thin rod's, m L^2 / 12.
    link_inertias: typing.Optional[list[float]] = None
    # revolute: the first joint's axis in the world [x, y] [m].
    base_position: typing.Optional[list[float]] = None
    # revolute: the chain's direction at q = 0 [rad] (0: along +x).
    base_angle: float = 0.0
    # revolute: the elbow branch of the inverse kinematics that places the
    # fingertip at the start, "up" (the elbow above the base-fingertip
    # line) or "down".
    elbow: str = "up"
    # revolute, 3 joints: the gains of the posture held in J's null space,
    # the last link along the face's normal into the box [1/s^2, 1/s].
    posture_kp: float = 100.0
    posture_kv: float = 20.0
    # m_i1, mass of link 1 [kg].
    link1_mass: float = 2.0
    # m_i2, mass of link 2 (the fingertip link) [kg].
    link2_mass: float = 1.0
    # Radius of the spherical fingertip [m].
    fingertip_radius: float = 0.02
    # Lower and upper limits of every joint's travel [m for prismatic,
    # rad for revolute] (joint coordinates).
    joint_lower: float = -15.0
    joint_upper: float = 15.0
    # The controller's model of this arm's masses (H_i, g_i of eqs 29-35)
    # is this factor times the true masses.
    model_mass_scale: float = 1.0
    # Viscous friction of each joint in the plant, unknown to the
    # controller [N s/m, N m s/rad].
    joint_damping: float = 0.0
    # Joint positions [q_i1, q_i2] at the start [m]; null means computed so
    # that the fingertip touches the box pressing the distributor's initial
    # squeeze. Given, they must put the fingertip on the box's face.
    initial_joint_positions: typing.Optional[list[float]] = None
    # Largest joint force an actuator can give [N, N m for revolute];
    # null means unlimited (or, for an arm given by directives, the model
    # file's effort limits). When set, the load distributor adds |tau_act|
    # <= limit rows to its QP.
    effort_limit: typing.Optional[float] = None


@dataclass
class ContactConfig:
    """Fingertip-box contact: Coulomb friction and a compliant contact law."""

    # Coulomb friction coefficient mu between fingertips and box (paper
    # eqs 23-24), used by the plant and, unless controller_mu is set, by the
    # load distributor.
    mu: float = 0.5
    # Friction coefficient the load distributor believes in; null means mu.
    controller_mu: typing.Optional[float] = None
    # "point" (linear point-contact stiffness) or "hydroelastic".
    model: str = "point"
    # Point-contact stiffness [N/m].
    stiffness: float = 1.0e5
    # Hunt-Crossley dissipation [s/m] (used by the non-SAP approximations).
    dissipation: float = 5.0
    # SAP dissipation time scale [s].
    relaxation_time: float = 0.002
    # Hydroelastic modulus [Pa] (contact.model = hydroelastic only).
    hydroelastic_modulus: float = 1.0e8


@dataclass
class PlantConfig:
    """The discrete MultibodyPlant."""

    # Plant step [s].
    time_step: float = 1.0e-3
    # Discrete contact approximation: "sap", "similar" or "lagged".
    discrete_contact_approximation: str = "sap"
    # Gravity magnitude g, acting along -y [m/s^2].
    gravity: float = 9.81


@dataclass
class ReferenceConfig:
    """The object's reference path x_r(t) (paper section 6, Fig. 5)."""

    # Corners of a piecewise-linear path [[x, y], ...] [m], each within
    # both arms' reach. The path starts at the first waypoint, which may
    # differ from object.initial_position (the TIRT absorbs the initial
    # error); the paper's ramp is [[0, 0], [10, 10]].
    waypoints: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.0], [10.0, 10.0]])
    # Time to travel each segment at constant velocity [s]; one per segment.
    segment_durations: list[float] = field(
        default_factory=lambda: [10.0])
    # Time the reference waits at the first waypoint before moving [s].
    start_time: float = 0.0
    # The box's orientation theta_r at each waypoint [rad], interpolated
    # linearly along each segment like the position; null means 0 at
    # every waypoint. Only a free box (object.rotation = free) turns.
    orientations: typing.Optional[list[float]] = None


@dataclass
class OrientationControllerConfig:
    """The third task axis, the box's orientation theta: its TIRT (eq 83),
    object law (m_d = I_0 a'_theta, eq 3's third row) and boundary-layer
    sliding controller (eqs 87-104), with gains of their own."""

    # Kp [1/s^2], Kv [1/s] of eq 3's and eq 83's theta rows.
    kp: float = 100.0
    kv: float = 20.0
    # B [1/s], C [1/s^2] of the theta sliding surface (eq 87).
    B: float = 20.0
    C: float = 100.0
    # eta, the reaching margin [rad/s^2].
    eta: float = 0.5
    # ut_ub of the theta axis [rad/s^2]; null means computed from the
    # uncertainty bounds (uncertainty.disturbance_torque among them).
    u_tilde_ub: typing.Optional[float] = 1.0
    # omega_max, the theta boundary layer's break frequency [rad/s].
    omega_max: float = 100.0


@dataclass
class ControllerConfig:
    """Object-level law (eqs 2-3), TIRT (eq 83) and sliding controller
    (eqs 87-104), all sampled at control_period."""

    # "sat" (boundary layer, eq 97), "sign" (exact switching, eq 94) or
    # "off" (u = 0).
    mode: str = "sat"
    # Kp, proportional gains of eqs 3, 31, 35 and 83 per axis [1/s^2].
    kp: list[float] = _pair(25.0, 25.0)
    # Kv, velocity gains per axis [1/s].
    kv: list[float] = _pair(10.0, 10.0)
    # B, C of the sliding surface s = ed + B e + C int(e) (eq 87); both > 0
    # make s^2 + B s + C Hurwitz [1/s, 1/s^2].
    B: list[float] = _pair(20.0, 20.0)
    C: list[float] = _pair(100.0, 100.0)
    # eta, the reaching margin of eq 90 [m/s^2].
    eta: list[float] = _pair(0.5, 0.5)
    # ut_ub, the bound on the perturbation |u~| (eq 92) [m/s^2]. Null means
    # "compute it from the uncertainty bounds" (see dualarm_drake.controller.uncertainty).
    u_tilde_ub: typing.Optional[list[float]] = field(
        default_factory=lambda: [1.0, 1.0])
    # omega_max, the boundary layer's break frequency (eqs 101-104) [rad/s];
    # limited by the control rate: omega_max * control_period <= 0.5.
    omega_max: list[float] = _pair(100.0, 100.0)
    # Control period [s]; an integer multiple of plant.time_step. Null means
    # plant.time_step.
    control_period: typing.Optional[float] = None
    # Mass of the box the controller believes in [kg]; null means the true
    # object.mass.
    model_object_mass: typing.Optional[float] = None
    # false: the paper's arm law (eq 31), each arm's acceleration its own
    # PD on the path, which resists u with the arm's whole mass. true: the
    # augmented object, each arm commanded the box's a' (u and, for a box
    # free to turn, the orientation law's a'_theta included), so the box
    # and the arms move as one body under u (docs/theory.md §7, §12).
    augmented_object: bool = False
    # The orientation axis (used when the box is free to turn).
    orientation: OrientationControllerConfig = field(default_factory=OrientationControllerConfig)


@dataclass
class DistributorConfig:
    """The load distributor: the energy QP of section 5 (eqs 38-63)."""

    # "clarabel" (Drake MathematicalProgram + Clarabel), "osqp"
    # (MathematicalProgram + OSQP, tight tolerances) or "active_set"
    # (the KKT conditions solved directly on a warm-started active set).
    solver: str = "active_set"
    # With solver active_set and rows that do not turn (a locked box, no
    # moment balance): solve and certify each step on the previous step's
    # active set in C++ systems (controller/distribution/warm_start.py), the Python solver
    # only for the steps where that fails. false: the Python solver every
    # step.
    compiled_warm_start: bool = True
    # Include the friction rows h5-h8 (eqs 25-28). false gives the paper's
    # simplified problem of eqs 64-81.
    friction_constraints: bool = True
    # Friction safety factor: the QP uses mu / factor (>= 1).
    friction_safety_factor: float = 1.5
    # Minimum normal force each fingertip must press with [N] (>= 0).
    min_normal_force: float = 1.0
    # Tangential capacity each fingertip keeps in reserve beyond what f_di
    # needs, mu/SF f_n - |f_t| >= margin [N], per arm; null means computed
    # from the uncertainty bounds (dualarm_drake.controller.uncertainty.
    # tangential_margin: the arms' own model errors and joint friction,
    # which the object-level loop does not see).
    tangential_margin: typing.Optional[list[float]] = None
    # Normal force each fingertip keeps in reserve above min_normal_force
    # [N], per arm; null means computed from ut_ub (dualarm_drake.
    # uncertainty.normal_margin: what an unrejected perturbation of the
    # box's acceleration can take from a fingertip).
    normal_margin: typing.Optional[list[float]] = None
    # Largest rate at which the squeeze (the smaller normal force) may fall
    # [N/s]; null means unlimited. Keeps a sudden drop of the friction need
    # (a corner of the path) from releasing the squeeze faster than the
    # contact can follow (LoadDistributor, "Squeeze release limit").
    squeeze_release_rate: typing.Optional[float] = 200.0
    # Phi_d0 = -Phi_d1, the internal force of eq 8 [N]; it only changes
    # how the optimum is written as chi, not the optimal forces.
    internal_force: list[float] = _pair(5.0, 0.0)
    # Cost uses tau'_i = g_i (the paper's eq 46) instead of the actual tau'_i.
    paper_tau_prime: bool = False
    # Relative tolerance of the KKT certificate, at most 1e-3.
    kkt_tolerance: float = 1.0e-8
    # Balance the moment too: the equality G f = w_d = [f_d; m_d] with the
    # grasp matrix G of the contact points about the box's centre. false
    # keeps the paper's two force rows f_d0 + f_d1 = f_d (eqs 13-14); null
    # means true when object.rotation = free, false when locked.
    moment_balance: typing.Optional[bool] = None
    # What to do at a step whose QP is infeasible: "continue" (apply the
    # least-violating distribution, flagged) or "stop" (end the run).
    on_infeasible: str = "continue"


@dataclass
class UncertaintyConfig:
    """Bounds the controller is told about the model errors and the
    disturbance; when controller.u_tilde_ub is null, ut_ub is computed from
    them (dualarm_drake.controller.uncertainty). They bound, they do not cause: the
    true errors are set by controller.model_object_mass,
    arm*.model_mass_scale, disturbance and arm*.joint_damping."""

    # eps0, bound on |m^0 - m0| / m0 of the box mass (< 1).
    object_mass_error: float = 0.0
    # eps_a, bound on the arms' relative mass error (< 1).
    arm_mass_error: float = 0.0
    # Bound on |f_ext| per axis of the external force on the box [N].
    disturbance_force: list[float] = _pair(0.0, 0.0)
    # Bound on each joint's unmodelled friction force [N].
    joint_friction: float = 0.0
    # Bound on |tau_ext| of the external torque on the box [N m] (theta
    # axis's ut_ub).
    disturbance_torque: float = 0.0
    # Bound on how far a contact point may sit along its face from the
    # face's centre line through the box's centre [m] (placement and
    # slip; the station starts each fingertip on it): the lever arm of
    # the arms' forces along the normal, in the theta axis's ut_ub.
    contact_offset: float = 0.0


@dataclass
class DisturbanceConfig:
    """An external force [fx, fy] at the box's centre and a torque about z
    on the box, unknown to the controller, applied as the plant's
    generalized forces on the box's joints (plant/disturbance.py
    BoxDisturbance)."""

    # "none", "constant", "step", "sinusoid" or "impulse".
    kind: str = "none"
    # Force amplitude [fx, fy] [N].
    force: list[float] = _pair(0.0, 0.0)
    # When the force starts [s] (not used by "constant").
    start_time: float = 0.0
    # How long it lasts [s]: the impulse's width, at least one plant step;
    # for "step" 0 means until the end of the run.
    duration: float = 0.0
    # Frequency of the sinusoid [Hz], at most 0.1 / plant.time_step.
    frequency: float = 1.0
    # Torque about z on the box [N m], with the same kind and timing as
    # the force (a free box only).
    torque: float = 0.0


@dataclass
class SensorConfig:
    """Joint measurements read by the controllers."""

    # Standard deviation of white noise on each joint position [m].
    position_noise: float = 0.0
    # Standard deviation of white noise on each joint velocity [m/s].
    velocity_noise: float = 0.0
    # The object pose sensor (motion-capture-like: the box's x, y, theta
    # and their rates, read from the plant): standard deviations of its
    # white noise [position m, angle rad, velocity m/s, angular rate rad/s].
    object_pose_noise: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    # Where the controller reads the box's x, y from: "leader" (the
    # paper's estimate from arm 0's joints, section 2) or "pose_sensor".
    # theta always comes from the pose sensor.
    object_position: str = "leader"


@dataclass
class SafetyConfig:
    """Monitors that end a run with a reason."""

    # Fingertip-to-box tangential slip beyond which the grasp counts as
    # lost and the run stops [m]; null disables the stop (slip is still
    # logged).
    max_slip: typing.Optional[float] = 0.01
    # The least manipulability sqrt(det(J J^T)) [m^2] an arm whose J
    # depends on q (a revolute arm) may reach: a path that takes one below
    # it is refused before the run, and a run that does stops.
    min_manipulability: float = 0.02
    # How often the run is checked for these stops, a non-finite state and
    # a SIGINT [s of simulated time]; null: after every plant step. Between
    # checks the simulator runs in C++; a check costs 150-260 us of CPU
    # (the simulator's setup of each AdvanceTo call, the checks in Python,
    # the caches they evict), 3-5 us a plant step at 0.05 s and 15-26 us
    # at 0.01 s (docs/performance.md). A stop reports the first bad
    # sample's time either way, and the run ends at most check_period
    # after it. The run loop's chunks are these periods (run_loop.py).
    # distributor.on_infeasible = stop checks after every step regardless.
    check_period: typing.Optional[float] = 0.05


@dataclass
class LoggingConfig:
    """Drake VectorLogSinks on every signal."""

    # Sampling period of the logs [s]: an integer multiple of the control
    # period, at most the duration; null means every control period.
    period: typing.Optional[float] = None


@dataclass
class Scenario:
    """One simulation: plant, controller and reference. See the README."""

    # A label written into summary.json.
    name: str = "unnamed"
    # Simulated time [s]: at least one control period, and an integer
    # multiple of the log period (so that the run's end is logged).
    duration: float = 12.0
    # Seed of every random number the run draws, in [0, 2^32 - 1].
    seed: int = 0
    object: ObjectConfig = field(default_factory=ObjectConfig)
    arm0: ArmConfig = field(default_factory=ArmConfig)
    arm1: ArmConfig = field(default_factory=ArmConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    distributor: DistributorConfig = field(default_factory=DistributorConfig)
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)

    # Derived values used across the package.
    def control_period(self) -> float:
        cp = self.controller.control_period
        return self.plant.time_step if cp is None else cp

    def log_period(self) -> float:
        lp = self.logging.period
        return self.control_period() if lp is None else lp

    def controller_mu(self) -> float:
        cm = self.contact.controller_mu
        return self.contact.mu if cm is None else cm

    def moment_balance(self) -> bool:
        mb = self.distributor.moment_balance
        return self.object.rotation == "free" if mb is None else mb

    def object_inertia(self) -> float:
        """I_0 about z [kg m^2] (object.inertia, or a uniform box)."""
        o = self.object
        if o.inertia is not None:
            return o.inertia
        return o.mass * (o.size[0] ** 2 + o.size[1] ** 2) / 12.0

    def model_object_mass(self) -> float:
        m = self.controller.model_object_mass
        return self.object.mass if m is None else m


# ---------------------------------------------------------------- loading


def shipped_scenarios() -> typing.List[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _resolve(name_or_file: str) -> Path:
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file '{name_or_file}' does not exist")
        return path
    shipped = SCENARIO_DIR / f"{name_or_file}.yaml"
    if not shipped.is_file():
        raise ScenarioError(
            f"unknown scenario '{name_or_file}': allowed names are "
            f"{', '.join(shipped_scenarios())}, or a path to a .yaml file")
    return shipped


def _field_hint(key: str, origin: str):
    """The type hint of Scenario's field at the dotted path ``key``; an
    unknown name raises ScenarioError naming the path and the keys allowed
    there (Drake's own error names only the leaf)."""
    hint, done = Scenario, []
    for part in key.split("."):
        fields = typing.get_type_hints(hint) if dataclasses.is_dataclass(hint) else {}
        if part not in fields:
            where = ".".join(done) or "top level"
            allowed = (f"are {', '.join(fields)}" if fields
                       else f"are none ('{where}' is a value, not a section)")
            raise ScenarioError(f"{origin}unknown key '{'.'.join(done + [part])}': "
                                f"allowed keys at '{where}' {allowed}")
        hint = fields[part]
        done.append(part)
    return hint


def _without_optional(hint):
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if typing.get_origin(hint) is typing.Union else hint


def _describe(hint, article=True) -> str:
    """'a float', 'a list of float', 'null or a list of float', ..."""
    if _without_optional(hint) is not hint:
        return "null or " + _describe(_without_optional(hint))
    if typing.get_origin(hint) is list:
        text = "list of " + _describe(typing.get_args(hint)[0], article=False)
    elif dataclasses.is_dataclass(hint):
        text = "mapping with keys " + ", ".join(typing.get_type_hints(hint))
    else:
        text = {bool: "boolean (true or false)", str: "string"}.get(hint, hint.__name__)
    return ("an " if text[0] in "aeiou" else "a ") + text if article else text


def _loads(text: str, section, key: str, hint) -> bool:
    """Whether Drake's yaml_load_typed reads the document's field ``key``
    (of top-level ``section``, or None) as ``hint``, ignoring its other
    fields (a one-field schema)."""
    probe = dataclasses.make_dataclass("Probe", [(key, hint, field(default=None))])
    try:
        yaml_load_typed(schema=probe, data=text, child_name=section,
                        allow_yaml_with_no_schema=True)
        return True
    except (RuntimeError, ValueError, TypeError, AssertionError, OverflowError):
        return False


def _first_bad_field(text: str, node: dict, origin: str, section=None):
    """'path = value: must be ...' for the first field of the document
    (parsed as ``node``) that Drake cannot read, or None."""
    for key, value in node.items():
        path = f"{section}.{key}" if section else str(key)
        hint = _field_hint(path, origin)
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            bad = _first_bad_field(text, value, origin, key)
            if bad:
                return bad
        elif not _loads(text, section, key, hint):
            quote = (" (YAML reads on/off/yes/no as booleans: quote the word, e.g. 'off')"
                     if isinstance(value, bool) and _without_optional(hint) is str else "")
            return f"{path} = {value!r}: must be {_describe(hint)}{quote}"
    return None


def _check_keys(text: str, origin: str, where: bool):
    """ScenarioError for a key that is not a name (a number; a dotted
    path, which only --set takes) or is given twice in one mapping (YAML's
    loaders keep the last one silently)."""
    def walk(node, path):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key, value in node.value:
                if key.tag == "tag:yaml.org,2002:merge":  # <<: *anchor, merged under
                    walk(value, path)                      # keys given here
                    continue
                name = f"{path}.{key.value}" if path else str(key.value)
                at = f" at line {key.start_mark.line + 1}" if where else ""
                if key.tag != "tag:yaml.org,2002:str" or "." in key.value:
                    raise ScenarioError(f"{origin}: unknown key {name!r}{at}: keys are names, "
                                        "and a file nests its sections (object: {mass: 3})")
                if key.value in seen:
                    raise ScenarioError(f"{origin}: duplicate key {name!r}{at}")
                seen.add(key.value)
                walk(value, name)
        elif isinstance(node, yaml.SequenceNode):
            for item in node.value:
                walk(item, path)
    walk(yaml.compose(text, Loader=yaml.SafeLoader), "")


def _merge(defaults: Scenario, text: str, origin: str, where=True) -> Scenario:
    """``defaults`` updated by the YAML document ``text`` through Drake's
    yaml_load_typed (unknown keys rejected, fields it leaves out kept).
    Its errors become one line naming the full dotted path (and, if
    ``where``, a syntax error's line and column)."""
    text = text if text.strip() else "{}"  # (Drake takes data="" for no data)
    try:
        _check_keys(text, origin, where)
    except yaml.YAMLError:
        pass  # reported below, with its line
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) if where else None
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{origin}: not valid YAML: {getattr(e, 'problem', None) or e}{at}") from None
    except (RuntimeError, ValueError, TypeError, AssertionError, AttributeError,
            OverflowError) as e:   # (an integer too large for a float: 10**400 written out)
        error = e
    document = yaml_load(data=text)
    if document is None:  # only comments
        return copy.deepcopy(defaults)
    bad = isinstance(document, dict) and _first_bad_field(text, document, f"{origin}: ")
    raise ScenarioError(f"{origin}: {bad or error}")


#: One dotted part of a --set KEY: a name and its list indices ("waypoints[1]").
_KEY_PART = re.compile(r"([^.\[\]]+)((?:\[[^\]]*\])*)")


def _key_parts(item: str, key: str):
    """[(name, [index, ...]), ...] of a --set KEY ("arm0.directives[1].add_weld"),
    or ScenarioError naming what is malformed."""
    out = []
    for part in key.split("."):
        m = _KEY_PART.fullmatch(part)
        if not part or not m:
            raise ScenarioError(f"--set '{item}': empty name in '{key}'" if not part else
                                f"--set '{item}': '{part}' is not a name with list indices "
                                "(e.g. waypoints[1])")
        indices = re.findall(r"\[([^\]]*)\]", m.group(2))
        for i in indices:
            if not i.isdigit():
                raise ScenarioError(f"--set '{item}': index [{i}] in '{key}': must be a whole "
                                    "number >= 0 (the entry's place in the list, from 0)")
        out.append((m.group(1), [int(i) for i in indices]))
    return out


def _override_document(item: str, current: typing.Optional[Scenario] = None) -> str:
    """The YAML document of one ``--set KEY=VALUE``: the dotted KEY as nested
    mappings, VALUE as YAML text ("3", "[0.3, -0.2]", "null", "{mass: 3}").
    For a string field VALUE is the string itself, quoted unless it already
    is, so that off stays the word (YAML reads a bare off as false). A KEY
    that indexes a list (reference.waypoints[1], arm0.directives[1].add_weld.
    X_PC.translation) sets that entry, or a field in it, of ``current``'s
    list, and the document carries the whole list (a YAML list is replaced
    whole); an index past the list's end is refused, naming its length."""
    if "=" not in item:
        raise ScenarioError(f"--set '{item}': expected KEY=VALUE, e.g. object.mass=3")
    key, value = item.split("=", 1)
    key, value = key.strip(), value.strip()
    parts = _key_parts(item, key)
    if any(indices for _, indices in parts):
        return _list_entry_document(item, key, parts, value, current or Scenario())
    hint = _field_hint(key, f"--set {item}: ")
    if hint is str and value in ("null", "~", ""):
        raise ScenarioError(f"--set {item}: {key} = null: must be a string (the field "
                            "has no null; quote the word 'null' for the string)")
    if _without_optional(hint) is str \
            and value[:1] not in ("'", '"'):
        value = "'" + value.replace("'", "''") + "'"
    lines = [f"{'  ' * i}{p}:" for i, (p, _) in enumerate(parts)]
    return "\n".join(lines) + f" {value}\n"


def _list_entry_document(item, key, parts, value, current) -> str:
    """_override_document of a KEY through a list index: the list (the
    first indexed part, a field of the schema) read off ``current`` as YAML
    nodes (Drake's tags, e.g. !Rpy, kept), the node at the rest of KEY
    replaced by VALUE's (a mapping key it names added where missing), and
    the list written back under its dotted path."""
    origin = f"--set {item}: "
    k = next(n for n, (_, indices) in enumerate(parts) if indices)
    field_path = ".".join(name for name, _ in parts[:k + 1])
    hint = _field_hint(field_path, origin)
    value_now = functools.reduce(getattr, field_path.split("."), current)
    if not isinstance(value_now, list):
        raise ScenarioError(f"{origin}{field_path} = {value_now!r} is not a list: "
                            f"{field_path}[...] indexes nothing")
    root = yaml.compose(yaml.dump(value_now, Dumper=_Dumper, default_flow_style=None))
    steps = list(parts[k][1]) + [s for name, indices in parts[k + 1:] for s in [name] + indices]
    node, where = root, field_path
    for n, step in enumerate(steps):
        last = n == len(steps) - 1
        if isinstance(step, int):
            if not isinstance(node, yaml.SequenceNode):
                raise ScenarioError(f"{origin}{where} is not a list: {where}[{step}] indexes "
                                    "nothing")
            if step >= len(node.value):
                raise ScenarioError(f"{origin}index {step} is out of range: {where} has "
                                    f"{len(node.value)} entr{'y' if len(node.value) == 1 else 'ies'}"
                                    f" (indices 0 to {len(node.value) - 1})")
            child = node.value[step]
            where = f"{where}[{step}]"
            put = lambda new, node=node, step=step: node.value.__setitem__(step, new)  # noqa: E731
        else:
            if not isinstance(node, yaml.MappingNode):
                raise ScenarioError(f"{origin}unknown key '{where}.{step}': '{where}' is a value, "
                                    "not a section")
            found = [pair for pair in node.value if pair[0].value == step]
            if not found:
                pair = (yaml.ScalarNode("tag:yaml.org,2002:str", step),
                        yaml.MappingNode("tag:yaml.org,2002:map", []))
                node.value.append(pair)
                found = [pair]
            index = node.value.index(found[0])
            child = found[0][1]
            where = f"{where}.{step}"
            put = lambda new, node=node, index=index: node.value.__setitem__(   # noqa: E731
                index, (node.value[index][0], new))
        if last:
            put(_value_node(item, value, _entry_hint(hint, steps)))
        node = child
    text = yaml.serialize(root)
    lines = [f"{'  ' * i}{name}:" for i, (name, _) in enumerate(parts[:k + 1])]
    body = "\n".join("  " * (k + 1) + line for line in text.splitlines())
    return "\n".join(lines) + "\n" + body + "\n"


def _entry_hint(hint, steps):
    """The schema's type at ``steps`` (list indices and field names) below
    a list field's ``hint``; None where the schema does not say (a Drake
    directive's fields)."""
    for step in steps:
        hint = _without_optional(hint)
        if isinstance(step, int) and typing.get_origin(hint) is list:
            hint = typing.get_args(hint)[0]
        elif dataclasses.is_dataclass(hint) and step in typing.get_type_hints(hint):
            hint = typing.get_type_hints(hint)[step]
        else:
            return None
    return hint


def _value_node(item, value, hint):
    """VALUE of a --set as a YAML node (a string field's quoted as
    _override_document quotes it)."""
    if _without_optional(hint) is str and value[:1] not in ("'", '"'):
        value = "'" + value.replace("'", "''") + "'"
    try:
        node = yaml.compose(value if value else "null")
    except yaml.YAMLError as e:
        raise ScenarioError(f"--set {item}: not valid YAML: {getattr(e, 'problem', None) or e}") \
            from None
    return node if node is not None else yaml.ScalarNode("tag:yaml.org,2002:null", "null")


def _file_path(url: str):
    """The path of a file: URL that Drake's PackageMap does not read (a
    relative one: file:arm.urdf, file://arm.urdf, file:./m/arm.sdf; or
    file:/abs/arm.urdf), or None for the URLs it reads (file:///abs...,
    file://localhost/abs..., package://...)."""
    if not isinstance(url, str) or not url.startswith("file:") \
            or url.startswith(("file:///", "file://localhost/")):
        return None
    rest = url[len("file://"):] if url.startswith("file://") else url[len("file:"):]
    return rest or None


def resolve_model_files(scenario: Scenario, base: Path, origin: str) -> None:
    """Rewrites, in place, each arm's add_model file given by a relative
    file: path (_file_path) as the absolute file:///... URL Drake reads,
    the path read from the folder ``base`` (``origin`` says which, for
    messages); a path to no file is refused in one line."""
    for name in ("arm0", "arm1"):
        for k, directive in enumerate(getattr(scenario, name).directives):
            model = directive.add_model
            path = _file_path(model.file) if model is not None else None
            if path is None:
                continue
            target = os.path.normpath(os.path.join(os.fspath(base), path))
            if not os.path.isfile(target):
                raise ScenarioError(f"{name}.directives[{k}].add_model.file = {model.file!r}: "
                                    f"must name an existing file (a relative path is read from "
                                    f"{origin}: {target} is not a file)")
            model.file = "file://" + target


def load_scenario(name_or_file: str = "paper_ramp",
                  overrides: typing.Sequence[str] = (),
                  duration: typing.Optional[float] = None) -> Scenario:
    """Loads a shipped scenario by name, or a YAML file, then applies
    ``overrides`` ("object.mass=3", each a YAML document merged into the
    scenario by yaml_load_typed) and ``duration``, then validates."""
    path = _resolve(name_or_file)
    scenario = _merge(Scenario(), path.read_text(), f"scenario '{path.name}'")
    folder = path.resolve().parent
    resolve_model_files(scenario, folder, f"the scenario file's folder {folder}")
    for item in overrides:
        scenario = _merge(scenario, _override_document(item, scenario), f"--set {item}",
                          where=False)
        resolve_model_files(scenario, Path.cwd(), f"the current folder {Path.cwd()} (--set)")
    if duration is not None:
        scenario.duration = duration
    validate_scenario(scenario)
    for line in ignored_settings(scenario):
        warnings.warn(line, IgnoredSetting, stacklevel=2)
    return scenario


def scenario_from_yaml(text: str, base: typing.Optional[Path] = None) -> Scenario:
    """The validated scenario of a YAML document (a relative file: path in
    it read from ``base``, the current folder by default)."""
    scenario = _merge(Scenario(), text, "scenario")
    base = Path.cwd() if base is None else Path(base)
    resolve_model_files(scenario, base, f"the folder {base}")
    validate_scenario(scenario)
    return scenario


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML that scenario_from_yaml reads back equal. (Drake's
    yaml_dump_typed leaves out a field that is None, which would read back
    as its default: an explicit null is written instead.)"""
    return yaml.dump(dataclasses.asdict(scenario), Dumper=_Dumper, sort_keys=False,
                     default_flow_style=None)


#: ArmConfig's fields that only one kind of arm reads (the others'
#: values do not apply, and record_scenario leaves them out).
_PRISMATIC_ONLY = ("link1_mass", "link2_mass")
_REVOLUTE_ONLY = ("directives", "fingertip_frame", "link_lengths", "link_masses",
                  "link_inertias", "base_position", "base_angle", "elbow", "posture_kp",
                  "posture_kv")
#: Those a model file gives for an arm given by directives.
_FILE_GIVES = ("link_lengths", "link_masses", "link_inertias", "base_position", "base_angle",
               "joint_lower", "joint_upper", "joint_damping", "model_mass_scale")


def record_scenario(scenario: Scenario, read: typing.Optional[dict] = None) -> str:
    """The scenario as a run read it (a run folder's scenario.yaml): as
    dump_scenario, without the arm fields that do not apply to its kind of
    arm (a revolute arm's link1_mass, a prismatic one's link_lengths, an
    arm from a model file's joint_lower, the posture gains of a 2-joint
    arm), and, under an arm given by directives, what the run read from
    its file (``read``: {arm: {key: value}}, e.g. robot.joint_limits.
    file_arm_record's) as YAML comments, which a load does not read (the
    file is). Loading it back (dualarm-sim run scenario.yaml) gives the
    same run: the fields left out are ones it does not read."""
    read = read or {}
    data = dataclasses.asdict(scenario)
    for name in ("arm0", "arm1"):
        a, d = getattr(scenario, name), data[name]
        dropped = list(_PRISMATIC_ONLY if a.kind == "revolute" else _REVOLUTE_ONLY)
        if a.kind == "revolute" and a.directives:
            dropped += _FILE_GIVES
        elif a.kind == "revolute":
            dropped += ["directives", "fingertip_frame"]
        joints = (len(a.link_lengths) if a.kind == "revolute" and a.link_lengths
                  else len(read[name]["joints"]) if name in read else None)
        if joints == 2:
            dropped += ["posture_kp", "posture_kv"]
        for key in dropped:
            d.pop(key, None)
    lines = ["# The scenario as run (dualarm-sim run writes it with the run's files): the arm",
             "# fields that do not apply to its kind of arm are left out. It reads back as it",
             "# is: dualarm-sim run scenario.yaml gives the same run."]
    for line in yaml.dump(data, Dumper=_Dumper, sort_keys=False,
                          default_flow_style=None).splitlines():
        lines.append(line)
        name = line[:-1]
        if line.endswith(":") and name in read:
            record = yaml.dump(read[name], Dumper=_Dumper, sort_keys=False,
                               default_flow_style=None, width=1000)
            lines.append("  # as the run read its model file (a comment: a load reads the file):")
            lines += [f"  #   {r}" for r in record.splitlines()]
    return "\n".join(lines) + "\n"


class _Dumper(yaml.SafeDumper):
    """SafeDumper that writes a ModelDirective as Drake's yaml_dump_typed
    does (its tags, e.g. !Rpy, kept), so that Drake reads it back."""


def _directive_node(dumper, directive):
    text = yaml_dump_typed(ModelDirectives(directives=[directive]))
    (_, sequence), = yaml.compose(text).value   # {directives: [the one]}
    return sequence.value[0]


_Dumper.add_representer(ModelDirective, _directive_node)


def replace(scenario: Scenario, **dotted) -> Scenario:
    """A validated copy with fields replaced by dotted path,
    e.g. ``replace(s, **{"contact.mu": 0.2})``."""
    out = copy.deepcopy(scenario)
    for key, value in dotted.items():
        hint = _field_hint(key, "replace: ")
        if dataclasses.is_dataclass(hint) and not isinstance(value, hint):
            raise ScenarioError(f"replace: {key} = {value!r}: must be an instance of {hint.__name__}")
        *parents, leaf = key.split(".")
        setattr(functools.reduce(getattr, parents, out), leaf, copy.deepcopy(value))
    validate_scenario(out)
    return out
