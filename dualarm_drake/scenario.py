"""The scenario schema: every number a run depends on, with its unit.

A scenario is a YAML document loaded with ``pydrake.common.yaml.yaml_load_typed``
into the :class:`Scenario` dataclass (unknown keys are rejected). The shipped
scenarios live in ``dualarm_drake/scenarios/*.yaml``; ``paper_ramp`` is the
paper's Fig. 5 experiment. Units are SI (m, kg, s, N); vectors given as
``[x, y]`` are per task-space axis (x horizontal, y vertical).

:func:`load_scenario` resolves a name or a file, applies ``--set`` overrides
by dotted path, and :func:`validate_scenario` checks every field before a
simulation starts, raising :class:`ScenarioError` that names the field, the
value and the allowed range.
"""


import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

SCENARIO_DIR = Path(__file__).parent / "scenarios"


class _Loader(yaml.SafeLoader):
    """PyYAML's SafeLoader reading YAML 1.2 scalars, as Drake's loader does:
    "1e5" is a float, and only true/false are booleans ("off", the
    controller mode, stays a string)."""


_Loader.yaml_implicit_resolvers = {
    first: [(tag, regex) for tag, regex in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
    list("tTfF"))

_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _yaml_load(text: str):
    return yaml.load(text, Loader=_Loader)


class ScenarioError(ValueError):
    """A scenario field is missing, unknown, of the wrong type or out of range."""


def _pair(x: float, y: float):
    return field(default_factory=lambda: [float(x), float(y)])


@dataclass
class ObjectConfig:
    """The grasped box (paper section 2): a rigid body that translates in x, y."""

    # m0, the box's true mass in the plant [kg].
    mass: float = 1.0
    # Box width (x, between the fingertips) and height (y) [m].
    size: list[float] = _pair(0.2, 0.2)
    # Box depth along z [m]; only its inertia and look depend on it.
    depth: float = 0.1
    # Initial position of the box centre in the world [m]. The paper's ramp
    # starts at (0, 0).
    initial_position: list[float] = _pair(0.0, 0.0)


@dataclass
class ArmConfig:
    """One arm of two prismatic joints (paper section 4, eqs 29 and 33).

    Joint 1 slides along y and carries links 1 and 2; joint 2 slides along x
    (arm 0: +x, arm 1: -x) and carries link 2, whose fingertip touches the box.
    """

    # m_i1, mass of link 1 [kg].
    link1_mass: float = 2.0
    # m_i2, mass of link 2 (the fingertip link) [kg].
    link2_mass: float = 1.0
    # Radius of the spherical fingertip [m].
    fingertip_radius: float = 0.02
    # Lower and upper limits of both joints' travel [m] (joint coordinates).
    joint_lower: float = -15.0
    joint_upper: float = 15.0
    # The controller's model of this arm's masses (H_i, g_i of eqs 29-35)
    # is this factor times the true masses.
    model_mass_scale: float = 1.0
    # Viscous friction of each joint in the plant, unknown to the
    # controller [N s/m].
    joint_damping: float = 0.0
    # Joint positions [q_i1, q_i2] at the start [m]; null means computed so
    # that the fingertip touches the box pressing the distributor's initial
    # squeeze. Given, they must put the fingertip on the box's face.
    initial_joint_positions: typing.Optional[list[float]] = None
    # Largest joint force an actuator can give [N]; null means unlimited.
    # When set, the load distributor adds |tau_act| <= limit rows to its QP.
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

    # Corners of a piecewise-linear path [[x, y], ...] [m]. The first
    # waypoint must equal object.initial_position; the paper's ramp is
    # [[0, 0], [10, 10]].
    waypoints: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.0], [10.0, 10.0]])
    # Time to travel each segment at constant velocity [s]; one per segment.
    segment_durations: list[float] = field(
        default_factory=lambda: [10.0])
    # Time the reference waits at the first waypoint before moving [s].
    start_time: float = 0.0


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
    # "compute it from the uncertainty bounds" (see dualarm_drake.uncertainty).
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


@dataclass
class DistributorConfig:
    """The load distributor: the energy QP of section 5 (eqs 38-63)."""

    # "clarabel" (Drake MathematicalProgram + Clarabel), "osqp"
    # (MathematicalProgram + OSQP, tight tolerances) or "active_set"
    # (the KKT conditions solved directly on a warm-started active set).
    solver: str = "active_set"
    # Include the friction rows h5-h8 (eqs 25-28). false gives the paper's
    # simplified problem of eqs 64-81.
    friction_constraints: bool = True
    # Friction safety factor: the QP uses mu / factor (>= 1).
    friction_safety_factor: float = 1.5
    # Minimum normal force each fingertip must press with [N] (>= 0).
    min_normal_force: float = 1.0
    # Tangential capacity each fingertip keeps in reserve beyond what f_di
    # needs, mu/SF f_n - |f_t| >= margin [N], per arm; null means computed
    # from the uncertainty bounds (dualarm_drake.uncertainty.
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
    # Relative tolerance of the KKT certificate.
    kkt_tolerance: float = 1.0e-8
    # What to do at a step whose QP is infeasible: "continue" (apply the
    # least-violating distribution, flagged) or "stop" (end the run).
    on_infeasible: str = "continue"


@dataclass
class UncertaintyConfig:
    """Bounds the controller is told about the model errors and the
    disturbance; when controller.u_tilde_ub is null, ut_ub is computed from
    them (dualarm_drake.uncertainty). They bound, they do not cause: the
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


@dataclass
class DisturbanceConfig:
    """An external force on the box (Drake ExternallyAppliedSpatialForce),
    unknown to the controller."""

    # "none", "constant", "step", "sinusoid" or "impulse".
    kind: str = "none"
    # Force amplitude [fx, fy] [N].
    force: list[float] = _pair(0.0, 0.0)
    # When the force starts [s] (not used by "constant").
    start_time: float = 0.0
    # How long it lasts [s]: the impulse's width; for "step" 0 means until
    # the end of the run.
    duration: float = 0.0
    # Frequency of the sinusoid [Hz].
    frequency: float = 1.0


@dataclass
class SensorConfig:
    """Joint measurements read by the controllers."""

    # Standard deviation of white noise on each joint position [m].
    position_noise: float = 0.0
    # Standard deviation of white noise on each joint velocity [m/s].
    velocity_noise: float = 0.0


@dataclass
class SafetyConfig:
    """Monitors that end a run with a reason."""

    # Fingertip-to-box tangential slip beyond which the grasp counts as
    # lost and the run stops [m]; null disables the stop (slip is still
    # logged).
    max_slip: typing.Optional[float] = 0.01
    # How often the run is checked for these stops, a non-finite state and
    # a SIGINT [s of simulated time]; null: after every plant step. Between
    # checks the simulator runs in C++ (a check every step costs a Python
    # call a step); a stop reports the first bad sample's time either way,
    # and the run ends at most check_period after it.
    # distributor.on_infeasible = stop checks after every step regardless.
    check_period: typing.Optional[float] = 0.01


@dataclass
class LoggingConfig:
    """Drake VectorLogSinks on every signal."""

    # Sampling period of the logs [s]; null means every control period.
    period: typing.Optional[float] = None


@dataclass
class Scenario:
    """One simulation: plant, controller and reference. See the README."""

    # A label written into summary.json.
    name: str = "unnamed"
    # Simulated time [s].
    duration: float = 12.0
    # Seed of every random number the run draws.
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


def _type_name(t) -> str:
    return getattr(t, "__name__", None) or str(t).replace("typing.", "")


def _check_value(value, hint, path: str):
    """Names the full dotted path of an unknown key or a wrongly typed value
    (yaml_load_typed would name only the leaf)."""
    origin = typing.get_origin(hint)
    if origin is typing.Union:  # Optional[X]
        if value is None:
            return
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
        origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ScenarioError(
                f"{path or 'scenario'}: expected a mapping with keys "
                f"{', '.join(f.name for f in dataclasses.fields(hint))}, got {value!r}")
        hints = typing.get_type_hints(hint)
        for key, item in value.items():
            if key not in hints:
                raise ScenarioError(
                    f"unknown key '{path + '.' if path else ''}{key}': allowed keys at "
                    f"'{path or 'top level'}' are {', '.join(hints)}")
            _check_value(item, hints[key], f"{path + '.' if path else ''}{key}")
        return
    if origin is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{path} = {value!r}: must be a list of {_type_name(typing.get_args(hint)[0])}")
        for i, item in enumerate(value):
            _check_value(item, typing.get_args(hint)[0], f"{path}[{i}]")
        return
    ok = {float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          bool: lambda v: isinstance(v, bool),
          str: lambda v: isinstance(v, str)}[hint](value)
    if not ok:
        raise ScenarioError(f"{path} = {value!r}: must be of type {_type_name(hint)}")


def _parse_overrides(overrides: typing.Sequence[str]) -> dict:
    tree: dict = {}
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(
                f"--set '{item}': expected KEY=VALUE, e.g. object.mass=3")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ScenarioError(f"--set '{item}': empty name in '{key}'")
        try:
            value = _yaml_load(text)
        except yaml.YAMLError as e:
            raise ScenarioError(f"--set {key}: cannot parse value '{text}': {e}")
        node = tree
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"--set {key}: '{p}' is set twice")
        node[parts[-1]] = value
    return tree


def _load_dict(data: dict, defaults: Scenario, origin: str) -> Scenario:
    _check_value(data, Scenario, "")
    try:
        return yaml_load_typed(
            schema=Scenario, data=yaml.safe_dump(data), defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ScenarioError(f"{origin}: {e}") from None


def load_scenario(name_or_file: str = "paper_ramp",
                  overrides: typing.Sequence[str] = (),
                  duration: typing.Optional[float] = None) -> Scenario:
    """Loads a shipped scenario by name, or a YAML file, then applies
    ``overrides`` ("object.mass=3") and ``duration``, then validates."""
    path = _resolve(name_or_file)
    try:
        data = _yaml_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ScenarioError(f"scenario file '{path}': not valid YAML: {e}")
    scenario = _load_dict(data, Scenario(), f"scenario '{path.name}'")
    for item in overrides:
        scenario = _load_dict(_parse_overrides([item]), scenario, f"--set {item}")
    if duration is not None:
        scenario.duration = duration
    validate_scenario(scenario)
    return scenario


def scenario_from_yaml(text: str) -> Scenario:
    scenario = _load_dict(_yaml_load(text) or {}, Scenario(), "scenario")
    validate_scenario(scenario)
    return scenario


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML that scenario_from_yaml reads back equal. (Drake's
    yaml_dump_typed leaves out a field that is None, which would read back
    as its default: an explicit null is written instead.)"""
    return yaml.safe_dump(dataclasses.asdict(scenario), sort_keys=False, default_flow_style=None)


def replace(scenario: Scenario, **dotted) -> Scenario:
    """A validated copy with fields replaced by dotted path,
    e.g. ``replace(s, **{"contact.mu": 0.2})``."""
    overrides = [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"
                 for k, v in dotted.items()]
    out = _load_dict(_parse_overrides(overrides), dataclasses.replace(scenario), "replace")
    validate_scenario(out)
    return out


# ------------------------------------------------------------- validation


def _fail(path: str, value, allowed: str):
    raise ScenarioError(f"{path} = {value!r}: must be {allowed}")


def _finite(path, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, value, "a number")
    if not math.isfinite(value):
        _fail(path, value, "a finite number")


def _positive(path, value):
    _finite(path, value)
    if value <= 0:
        _fail(path, value, "> 0")


def _nonneg(path, value):
    _finite(path, value)
    if value < 0:
        _fail(path, value, ">= 0")


def _vector(path, value, n=2, check=_finite):
    if not isinstance(value, list) or len(value) != n:
        _fail(path, value, f"a list of {n} numbers")
    for i, v in enumerate(value):
        check(f"{path}[{i}]", v)


def _choice(path, value, allowed):
    if value not in allowed:
        _fail(path, value, "one of " + ", ".join(repr(a) for a in allowed))


def validate_scenario(s: Scenario) -> None:
    """Checks every field; raises ScenarioError naming the first bad one."""
    _positive("duration", s.duration)
    if not isinstance(s.seed, int) or s.seed < 0:
        _fail("seed", s.seed, "an integer >= 0")

    o = s.object
    _positive("object.mass", o.mass)
    _vector("object.size", o.size, check=_positive)
    _positive("object.depth", o.depth)
    _vector("object.initial_position", o.initial_position)

    for name in ("arm0", "arm1"):
        a: ArmConfig = getattr(s, name)
        _positive(f"{name}.link1_mass", a.link1_mass)
        _positive(f"{name}.link2_mass", a.link2_mass)
        _positive(f"{name}.fingertip_radius", a.fingertip_radius)
        if a.fingertip_radius > 0.5 * min(o.size):
            _fail(f"{name}.fingertip_radius", a.fingertip_radius,
                  f"<= half the box's smaller side ({0.5 * min(o.size)})")
        _finite(f"{name}.joint_lower", a.joint_lower)
        _finite(f"{name}.joint_upper", a.joint_upper)
        if a.joint_upper <= a.joint_lower:
            _fail(f"{name}.joint_upper", a.joint_upper,
                  f"> {name}.joint_lower ({a.joint_lower})")
        if a.effort_limit is not None:
            _positive(f"{name}.effort_limit", a.effort_limit)
        _positive(f"{name}.model_mass_scale", a.model_mass_scale)
        _nonneg(f"{name}.joint_damping", a.joint_damping)

    from dualarm_drake.plant.model import fingertip_positions_from_joints
    for i, name in enumerate(("arm0", "arm1")):
        q = getattr(s, name).initial_joint_positions
        if q is None:
            continue
        _vector(f"{name}.initial_joint_positions", q)
        tip = fingertip_positions_from_joints(i, q)
        r = getattr(s, name).fingertip_radius
        face = o.initial_position[0] + (-0.5 if i == 0 else 0.5) * o.size[0]
        gap = (face - tip[0]) * (1 if i == 0 else -1) - r  # > 0: apart
        if not -0.25 * r <= gap <= 1e-9:
            _fail(f"{name}.initial_joint_positions", q,
                  f"a pose whose fingertip touches the box: it is {gap:+.4g} m from "
                  f"the box face (allowed: 0 down to -{0.25 * r:g} m of penetration)")
        if abs(tip[1] - o.initial_position[1]) > 0.5 * o.size[1]:
            _fail(f"{name}.initial_joint_positions", q,
                  f"a pose whose fingertip is on the box face: y = {tip[1]:g} is off "
                  f"the face (|y - {o.initial_position[1]}| <= {0.5 * o.size[1]})")

    c = s.contact
    _nonneg("contact.mu", c.mu)
    if c.controller_mu is not None:
        _nonneg("contact.controller_mu", c.controller_mu)
    _choice("contact.model", c.model, ("point", "hydroelastic"))
    _positive("contact.stiffness", c.stiffness)
    _nonneg("contact.dissipation", c.dissipation)
    _positive("contact.relaxation_time", c.relaxation_time)
    _positive("contact.hydroelastic_modulus", c.hydroelastic_modulus)

    p = s.plant
    _positive("plant.time_step", p.time_step)
    if p.time_step > 0.01:
        _fail("plant.time_step", p.time_step, "<= 0.01 s for stiff contact")
    _choice("plant.discrete_contact_approximation",
            p.discrete_contact_approximation, ("sap", "similar", "lagged"))
    _positive("plant.gravity", p.gravity)

    k = s.controller
    _choice("controller.mode", k.mode, ("sat", "sign", "off"))
    for key in ("kp", "kv", "B", "C", "eta", "omega_max"):
        _vector(f"controller.{key}", getattr(k, key), check=_positive)
    if k.u_tilde_ub is not None:
        _vector("controller.u_tilde_ub", k.u_tilde_ub, check=_nonneg)
    if k.control_period is not None:
        _positive("controller.control_period", k.control_period)
        ratio = k.control_period / p.time_step
        if ratio < 1 - 1e-9:
            _fail("controller.control_period", k.control_period,
                  f">= plant.time_step ({p.time_step})")
        if abs(ratio - round(ratio)) > 1e-9:
            _fail("controller.control_period", k.control_period,
                  f"an integer multiple of plant.time_step ({p.time_step})")
    T = s.control_period()
    for i, w in enumerate(k.omega_max):
        if w * T > 0.5:
            _fail(f"controller.omega_max[{i}]", w,
                  f"<= 0.5 / control_period = {0.5 / T:g} rad/s (the control "
                  "rate cannot realise a faster boundary layer)")
    if k.model_object_mass is not None:
        _positive("controller.model_object_mass", k.model_object_mass)

    d = s.distributor
    _choice("distributor.solver", d.solver, ("clarabel", "osqp", "active_set"))
    if not isinstance(d.friction_constraints, bool):
        _fail("distributor.friction_constraints", d.friction_constraints, "true or false")
    _finite("distributor.friction_safety_factor", d.friction_safety_factor)
    if d.friction_safety_factor < 1:
        _fail("distributor.friction_safety_factor", d.friction_safety_factor, ">= 1")
    _nonneg("distributor.min_normal_force", d.min_normal_force)
    _vector("distributor.internal_force", d.internal_force)
    if d.tangential_margin is not None:
        _vector("distributor.tangential_margin", d.tangential_margin, check=_nonneg)
    if d.normal_margin is not None:
        _vector("distributor.normal_margin", d.normal_margin, check=_nonneg)
    if d.squeeze_release_rate is not None:
        _positive("distributor.squeeze_release_rate", d.squeeze_release_rate)
    _positive("distributor.kkt_tolerance", d.kkt_tolerance)
    _choice("distributor.on_infeasible", d.on_infeasible, ("continue", "stop"))

    u = s.uncertainty
    for key in ("object_mass_error", "arm_mass_error"):
        _nonneg(f"uncertainty.{key}", getattr(u, key))
        if getattr(u, key) >= 1:
            _fail(f"uncertainty.{key}", getattr(u, key), "< 1")
    _vector("uncertainty.disturbance_force", u.disturbance_force, check=_nonneg)
    _nonneg("uncertainty.joint_friction", u.joint_friction)

    dist = s.disturbance
    _choice("disturbance.kind", dist.kind, ("none", "constant", "step", "sinusoid", "impulse"))
    _vector("disturbance.force", dist.force)
    _nonneg("disturbance.start_time", dist.start_time)
    _nonneg("disturbance.duration", dist.duration)
    if dist.kind == "impulse" and dist.duration <= 0:
        _fail("disturbance.duration", dist.duration, "> 0 for an impulse")
    _positive("disturbance.frequency", dist.frequency)

    _nonneg("sensors.position_noise", s.sensors.position_noise)
    _nonneg("sensors.velocity_noise", s.sensors.velocity_noise)

    if s.safety.max_slip is not None:
        _positive("safety.max_slip", s.safety.max_slip)
    if s.safety.check_period is not None:
        _positive("safety.check_period", s.safety.check_period)
        if s.safety.check_period < s.plant.time_step * (1 - 1e-9):
            _fail("safety.check_period", s.safety.check_period,
                  f">= plant.time_step ({s.plant.time_step}), or null (every step)")
    if s.logging.period is not None:
        _positive("logging.period", s.logging.period)
        if s.logging.period < T * (1 - 1e-9):
            _fail("logging.period", s.logging.period,
                  f">= the control period ({T})")

    r = s.reference
    if not isinstance(r.waypoints, list) or len(r.waypoints) < 2:
        _fail("reference.waypoints", r.waypoints, "a list of at least 2 [x, y] points")
    for i, w in enumerate(r.waypoints):
        _vector(f"reference.waypoints[{i}]", w)
    if len(r.segment_durations) != len(r.waypoints) - 1:
        _fail("reference.segment_durations", r.segment_durations,
              f"a list of {len(r.waypoints) - 1} durations (one per segment)")
    for i, t in enumerate(r.segment_durations):
        _positive(f"reference.segment_durations[{i}]", t)
    _nonneg("reference.start_time", r.start_time)
    if any(abs(a - b) > 1e-9 for a, b in zip(r.waypoints[0], o.initial_position)):
        _fail("reference.waypoints[0]", r.waypoints[0],
              f"equal to object.initial_position {o.initial_position}")

    # The reference must stay inside both arms' joint travel.
    from dualarm_drake.plant.model import joint_positions_for_object
    for i, w in enumerate(r.waypoints):
        for arm, q in joint_positions_for_object(s, w).items():
            lim = getattr(s, arm)
            for j, qj in enumerate(q):
                if not lim.joint_lower <= qj <= lim.joint_upper:
                    _fail(f"reference.waypoints[{i}]", w,
                          f"reachable: {arm} joint {j + 1} would need "
                          f"q = {qj:.3f} m, outside [{lim.joint_lower}, "
                          f"{lim.joint_upper}] ({arm}.joint_lower/upper)")
