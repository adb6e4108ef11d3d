"""Validation of a :class:`~dualarm_drake.scenario.config.Scenario`: every field
checked before anything is built or written.

:func:`validate_scenario` raises :class:`ScenarioError` naming the first bad
field, its value and the allowed range, as one line
("object.mass = -1: must be > 0"). It runs :data:`CHECKS` in order: one
short function per config section, registered by :func:`_check` with the
section whose fields it refuses. A rule that relates two sections (a
period against the plant step, the path against the controller's
horizon) sits in the check of the field its message names.

Every number that becomes a time, a count or an allocation is bounded
before it is used: a run takes at most MAX_STEPS control periods and
MAX_PLANT_STEPS plant steps, every time at most MAX_TIME, the path at
most MAX_WAYPOINTS corners, a list no more entries than its meaning
allows; no ratio of two times is rounded before both are bounded
(1e308 / 1e-3 is inf, and round(inf) raised OverflowError).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from pydrake.multibody.parsing import PackageMap

from dualarm_drake.scenario.choices import KINDS, MODES, SOLVERS, SOURCES


#: This package's folder: package://dualarm_drake/ in a model's URL.
PACKAGE_DIR = Path(__file__).resolve().parent.parent


def package_map() -> PackageMap:
    """Drake's PackageMap with package dualarm_drake (PACKAGE_DIR) added."""
    packages = PackageMap()
    packages.Add("dualarm_drake", str(PACKAGE_DIR))
    return packages


class ScenarioError(ValueError):
    """A scenario field is missing, unknown, of the wrong type or out of range."""


#: The longest a value is quoted in a message (a 400-digit integer, a list
#: of thousands of points): the rest is elided, the message stays a line.
MAX_QUOTED = 80


def elided(text: str) -> str:
    """``text``, cut to MAX_QUOTED characters (its length said) when longer."""
    if len(text) <= MAX_QUOTED:
        return text
    return f"{text[:MAX_QUOTED - 20]}... ({len(text)} characters)"


def _quoted(value) -> str:
    return elided(repr(value))


def _fail(path: str, value, allowed: str):
    raise ScenarioError(f"{path} = {_quoted(value)}: must be {allowed}")


def _finite(path, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, value, "a number")
    try:
        finite = math.isfinite(value)
    except OverflowError:   # an int beyond the floats (10**400)
        finite = False
    if not finite:
        _fail(path, value, "a finite number")
    if value != 0 and abs(value) < sys.float_info.min:   # (SDFormat's parser refuses them)
        _fail(path, value, f"0 or of magnitude >= {sys.float_info.min:g} (not a subnormal float)")


def _whole(ratio) -> bool:
    """Whether a ratio of two times (a period over a step) is a whole
    number, to rounding (False for one that is not finite)."""
    return math.isfinite(ratio) and abs(ratio - round(ratio)) <= 1e-9


def _positive(path, value):
    _finite(path, value)
    if value <= 0:
        _fail(path, value, "> 0")


def _nonneg(path, value):
    _finite(path, value)
    if value < 0:
        _fail(path, value, ">= 0")


def _boolean(path, value):
    if not isinstance(value, bool):
        _fail(path, value, "true or false")


#: The largest mass [kg] a scenario may give: m g and the squeeze stay
#: far inside the floats (1e308 kg made the static hold's f_d infinite).
MAX_MASS = 1.0e6
#: The lightest mass [kg] (a gram): the plant's mass matrix and the
#: static hold stay well scaled (7.8e-303 kg made SAP's Hessian NaN).
MIN_MASS = 1.0e-3
#: The farthest a position may lie from the world's origin [m].
MAX_DISTANCE = 1.0e3
#: The shortest length [m] (a millimetre: a box's side, a link, a
#: fingertip's radius; the inverse kinematics divides by L1 L2).
MIN_LENGTH = 1.0e-3
#: How far an inertia may lie from the uniform body's (the box's about z,
#: a link's about its midpoint), a factor either way: the theta bound
#: divides by I_0 beside the arms' rotational inertia (a 7.8e-303 kg m^2
#: box's was a division by zero), and a turn of a box 1.5e8 times too
#: heavy to turn (1e6 kg m^2 for 1 kg) asked moments the distributor's QP
#: failed on.
INERTIA_FACTOR = 1.0e3
#: The largest friction coefficient (mu, controller_mu): beyond any
#: material pair's, and the friction cones' rows stay well scaled (1.7e308
#: failed the static hold's QP).
MAX_MU = 100.0
#: The smallest effort limit [N, N m]: the design's search for the effort a
#: hold needs (design.effort_need) stays within the QP solver's range
#: (1e-6 N failed Clarabel; 1e-3 N is refused in the design's terms).
MIN_EFFORT = 1.0e-3
#: The largest reaching margin eta [m/s^2, rad/s^2] (1.7e308 made the
#: sliding law's u infinite), and theta's u_tilde_ub [rad/s^2] (1e300
#: failed the distributor's QP in the run).
MAX_ETA = 1.0e6
#: The largest perturbation bound (u_tilde_ub) and squeeze (the
#: distributor's min_normal_force, margins, release rate): the margins
#: and the QP's rows add and scale them, and stay inside the floats (at
#: 1.7e308 they overflowed: the static hold's QP failed). A squeeze that
#: crushes the box is refused by the design, in its own terms.
MAX_MAGNITUDE = 1.0e300
#: The largest standard deviations of the sensors' noise, of a position
#: or angle [m, rad] and of a rate [m/s, rad/s]: a reading off by more
#: is no measurement (10 m on a free box's joints asked forces no
#: relaxed split of the distributor's met).
MAX_NOISE = (1.0, 10.0)
#: The most control periods a run, or the path with the TIRT's settling
#: after it (uncertainty.py walks it), may take: bounds the time and the
#: memory (logs, the TIRT's profile) before anything is allocated.
MAX_STEPS = 2_000_000
#: The most plant steps a run may take (a controller slower than the
#: plant steps it many times a period): bounds the run's time.
MAX_PLANT_STEPS = 20_000_000
#: plant.time_step's range [s]: at most 0.01 s for stiff contact; at
#: least 1 us (MAX_STEPS of them are 2 s: a finer step resolves nothing
#: the contact's time scales need, and leaves no path room to run).
MIN_TIME_STEP, MAX_TIME_STEP = 1.0e-6, 0.01
#: The longest time any field may give [s]: MAX_PLANT_STEPS of the
#: coarsest plant step, the longest run any scenario can take.
MAX_TIME = MAX_PLANT_STEPS * MAX_TIME_STEP
#: The most corners a path may have (reference.waypoints).
MAX_WAYPOINTS = 1000
#: The most directives an arm's model may take (one add_model, its welds
#: and frames).
MAX_DIRECTIVES = 64
#: The longest name [characters] (a label in summary.json and the figures).
MAX_NAME = 200
#: The most a gain may take of the control rate: T kv and T sqrt(kp) at
#: most this, the discrete loop's poles then inside the unit circle with a
#: margin, on the positive real side (not alternating step to step).
MAX_GAIN_PER_STEP = 0.5


def _position(path, value):
    _finite(path, value)
    if abs(value) > MAX_DISTANCE:
        _fail(path, value, f"within {MAX_DISTANCE:g} m of the origin")


def _bounded(limit, unit, check=_positive):
    """A check: ``check``, then |value| <= limit (magnitudes the floats of
    the plant and the QP carry with room: m g, k delta, squeezes)."""
    def bounded(path, value):
        check(path, value)
        if abs(value) > limit:
            _fail(path, value, f"<= {limit:g} {unit}".rstrip())
    return bounded


def _at_least(limit, unit, check):
    """A check: ``check``, then value >= limit."""
    def at_least(path, value):
        check(path, value)
        if value < limit:
            _fail(path, value, f">= {limit:g} {unit}".rstrip())
    return at_least


_length = _at_least(MIN_LENGTH, "m", _bounded(MAX_DISTANCE, "m"))
_mass = _at_least(MIN_MASS, "kg", _bounded(MAX_MASS, "kg"))
_mu = _bounded(MAX_MU, "", _nonneg)
_eta = _bounded(MAX_ETA, "")
_magnitude = _bounded(MAX_MAGNITUDE, "(within the floats, with room for the sums the QP makes)",
                      _nonneg)


def _inertia(path, value, uniform):
    """An inertia [kg m^2] within INERTIA_FACTOR of ``uniform``, the
    uniform body's, either way."""
    _positive(path, value)
    if not uniform / INERTIA_FACTOR <= value <= uniform * INERTIA_FACTOR:
        _fail(path, value, f"in [{uniform / INERTIA_FACTOR:.4g}, {uniform * INERTIA_FACTOR:.4g}] "
              f"kg m^2 (within a factor {INERTIA_FACTOR:g} of the uniform body's)")
#: A time [s] (a period, a duration, an instant) > 0 (or >= 0) and at most
#: MAX_TIME, before any ratio of it is taken.
_LONGEST = f"s (the longest run: {MAX_PLANT_STEPS:g} plant steps of {MAX_TIME_STEP:g} s)"
_time = _bounded(MAX_TIME, _LONGEST)
_instant = _bounded(MAX_TIME, _LONGEST, _nonneg)


def _vector(path, value, n=2, check=_finite):
    if not isinstance(value, list) or len(value) != n:
        _fail(path, value, f"a list of {n} numbers")
    for i, v in enumerate(value):
        check(f"{path}[{i}]", v)


def _choice(path, value, allowed):
    if value not in allowed:
        _fail(path, value, "one of " + ", ".join(repr(a) for a in allowed))


#: (section, check) in the order validate_scenario runs them; section is
#: the config section (dotted path, "" for the top level) whose fields the
#: check refuses.
CHECKS = []


def _check(*sections):
    """Registers a check of ``sections`` (run in the order defined)."""
    def register(function):
        for section in sections:
            CHECKS.append((section, function))
        return function
    return register


def validate_scenario(s: "Scenario") -> None:
    """Checks every field of s (a config.Scenario), section by section
    (CHECKS); raises ScenarioError naming the first bad one."""
    done = set()
    for _, check in CHECKS:
        if check not in done:   # (one check may serve two sections: arm0, arm1)
            done.add(check)
            check(s)


# ------------------------------------------------------------ the sections


@_check("")
def _scenario(s) -> None:
    """name, duration (> 0 here; against the periods in _run_length), seed."""
    if not isinstance(s.name, str) or len(s.name) > MAX_NAME:
        _fail("name", s.name, f"a string of at most {MAX_NAME} characters")
    _positive("duration", s.duration)
    if isinstance(s.seed, bool) or not isinstance(s.seed, int) or not 0 <= s.seed < 2 ** 32:
        _fail("seed", s.seed, "an integer in [0, 4294967295] (Drake's RandomGenerator)")


@_check("object")
def _object(s) -> None:
    """The box: mass, size, depth, initial_position, rotation, inertia."""
    o = s.object
    _mass("object.mass", o.mass)
    _vector("object.size", o.size, check=_length)
    _length("object.depth", o.depth)
    _vector("object.initial_position", o.initial_position, check=_position)
    _choice("object.rotation", o.rotation, ("locked", "free"))
    if o.inertia is not None:
        _inertia("object.inertia", o.inertia, o.mass * (o.size[0] ** 2 + o.size[1] ** 2) / 12.0)


@_check("arm0", "arm1")
def _arms(s) -> None:
    """Each arm's fields (_arm), its initial_joint_positions, and both of
    one kind."""
    for name in ("arm0", "arm1"):
        _arm(s, name)
    for name in ("arm0", "arm1"):
        a = getattr(s, name)
        q = a.initial_joint_positions
        if q is not None:  # on the box's face: the station checks (station/plant.py)
            n = (len(a.link_lengths) if a.kind == "revolute" and not a.directives
                 else 2 if a.kind == "prismatic" else None)   # (a model file's: the station's)
            if not isinstance(q, list) or (len(q) != n if n is not None else len(q) not in (2, 3)):
                _fail(f"{name}.initial_joint_positions", q,
                      f"a list of {n or 'its 2 or 3'} joint positions (one per joint)")
            for j, v in enumerate(q):
                _finite(f"{name}.initial_joint_positions[{j}]", v)
    if s.arm1.kind != s.arm0.kind:
        _fail("arm1.kind", s.arm1.kind, f"= arm0.kind ({s.arm0.kind!r}): both arms of one kind")


def _arm(s, name) -> None:
    """One arm (config.ArmConfig): the fields of every arm, whether its
    kind reads them or not (ignored_settings names those it does not),
    then its kind's (_prismatic_arm, _revolute_arm)."""
    a, o = getattr(s, name), s.object
    _choice(f"{name}.kind", a.kind, ("prismatic", "revolute"))
    _mass(f"{name}.link1_mass", a.link1_mass)
    _mass(f"{name}.link2_mass", a.link2_mass)
    _positive(f"{name}.posture_kp", a.posture_kp)
    _positive(f"{name}.posture_kv", a.posture_kv)
    _choice(f"{name}.elbow", a.elbow, ("up", "down"))
    _bounded(100.0, "rad", _finite)(f"{name}.base_angle", a.base_angle)
    if not isinstance(a.directives, list) or len(a.directives) > MAX_DIRECTIVES:
        _fail(f"{name}.directives", "[...]", f"a list of at most {MAX_DIRECTIVES} directives")
    if a.kind == "prismatic":
        _prismatic_arm(name, a)
    else:
        _revolute_arm(name, a, getattr(s, "arm1" if name == "arm0" else "arm0"))
    _length(f"{name}.fingertip_radius", a.fingertip_radius)
    if a.fingertip_radius > 0.5 * min(o.size):
        _fail(f"{name}.fingertip_radius", a.fingertip_radius,
              f"<= half the box's smaller side ({0.5 * min(o.size)})")
    _finite(f"{name}.joint_lower", a.joint_lower)
    _finite(f"{name}.joint_upper", a.joint_upper)
    if a.joint_upper <= a.joint_lower:
        _fail(f"{name}.joint_upper", a.joint_upper,
              f"> {name}.joint_lower ({a.joint_lower})")
    if a.effort_limit is not None:
        _at_least(MIN_EFFORT, "N (N m)", _positive)(f"{name}.effort_limit", a.effort_limit)
    _bounded(1e3, "")(f"{name}.model_mass_scale", a.model_mass_scale)
    _nonneg(f"{name}.joint_damping", a.joint_damping)


def _prismatic_arm(name, a) -> None:
    """The paper's arm: none of a revolute arm's fields."""
    for key in ("link_lengths", "link_masses", "link_inertias", "base_position",
                "fingertip_frame"):
        if getattr(a, key) is not None:
            _fail(f"{name}.{key}", getattr(a, key), f"null for {name}.kind = prismatic "
                  "(a revolute arm's field)")
    if a.directives:
        _fail(f"{name}.directives", "[...]", f"empty for {name}.kind = prismatic (an "
              "arm of the user's model file is kind revolute)")


def _directive_arm(name, a, other) -> None:
    """A revolute arm from the user's model file (config.ArmConfig
    directives): add_model and add_weld (and add_frame) only, one model, a
    file that resolves, and none of the fields the file gives. ``other``
    is the other arm's config (the two instances' names differ)."""
    defaults = type(a)()   # config.ArmConfig's defaults
    for key in ("link_lengths", "link_masses", "link_inertias", "base_position"):
        if getattr(a, key) is not None:
            _fail(f"{name}.{key}", getattr(a, key), f"null for an arm given by {name}.directives "
                  "(its model file gives the links)")
    for key, why in (("joint_lower", "its model file's joint limits apply"),
                     ("joint_upper", "its model file's joint limits apply"),
                     ("joint_damping", "its model file's damping applies"),
                     ("base_angle", "its add_weld places the base"),
                     ("model_mass_scale", "the controller's model is the file's")):
        if getattr(a, key) != getattr(defaults, key):
            _fail(f"{name}.{key}", getattr(a, key), f"left at {getattr(defaults, key)!r} for an "
                  f"arm given by {name}.directives ({why})")
    models = []
    for k, d in enumerate(a.directives):
        given = [f for f in ("add_model", "add_model_instance", "add_frame", "add_weld",
                             "add_collision_filter_group", "add_directives")
                 if getattr(d, f, None) is not None]
        if not set(given) <= {"add_model", "add_weld", "add_frame"} or len(given) != 1:
            _fail(f"{name}.directives[{k}]", "+".join(given) or "{}",
                  "one of add_model, add_weld, add_frame")
        if d.add_model is not None:
            models.append((k, d.add_model))
    if len(models) != 1:
        _fail(f"{name}.directives", f"{len(models)} add_model", "exactly one add_model (the arm)")
    (k, model), = models
    path = f"{name}.directives[{k}].add_model"
    if not model.name or "::" in model.name:
        _fail(f"{path}.name", model.name, "a model instance name without '::'")
    if model.name == "dual_arm" or any(
            getattr(d, "add_model", None) is not None and d.add_model.name == model.name
            for d in (other.directives if isinstance(other.directives, list) else [])):
        _fail(f"{path}.name", model.name, "a name of its own (not dual_arm's, nor the other "
              "arm's)")
    try:
        file = package_map().ResolveUrl(model.file)
    except RuntimeError as e:
        _fail(f"{path}.file", model.file, "a package:// URL (package dualarm_drake is this "
              f"package) or a file:// path to an existing file ({str(e).splitlines()[0]})")
    if not file.lower().endswith((".sdf", ".urdf")):
        _fail(f"{path}.file", model.file, "an .sdf or .urdf file")
    if not isinstance(a.fingertip_frame, str) or not a.fingertip_frame:
        _fail(f"{name}.fingertip_frame", a.fingertip_frame,
              f"the name of the model's frame at the fingertip centre (for {name}.directives)")


def _revolute_arm(name, a, other) -> None:
    """A revolute arm's own fields (config.ArmConfig): its model file's
    (_directive_arm), or the links it is built from."""
    if a.directives:
        return _directive_arm(name, a, other)
    if a.fingertip_frame is not None:
        _fail(f"{name}.fingertip_frame", a.fingertip_frame,
              f"null without {name}.directives (the generated arm's frame is its own)")
    if not isinstance(a.link_lengths, list) or len(a.link_lengths) not in (2, 3):
        _fail(f"{name}.link_lengths", a.link_lengths,
              "a list of 2 or 3 link lengths for a revolute arm (its joints)")
    n = len(a.link_lengths)
    _vector(f"{name}.link_lengths", a.link_lengths, n=n, check=_length)
    _vector(f"{name}.link_masses", a.link_masses, n=n, check=_mass)
    if a.link_inertias is not None:   # (a thin rod's m L^2 / 12 the uniform one)
        if not isinstance(a.link_inertias, list) or len(a.link_inertias) != n:
            _fail(f"{name}.link_inertias", a.link_inertias, f"a list of {n} numbers")
        for i, (v, m, L) in enumerate(zip(a.link_inertias, a.link_masses, a.link_lengths)):
            _inertia(f"{name}.link_inertias[{i}]", v, m * L * L / 12.0)
    if n == 3 and a.effort_limit is not None:
        _fail(f"{name}.effort_limit", a.effort_limit, "null for an arm of 3 joints (the "
              "distributor's effort rows are built for 2 joints an arm)")
    _vector(f"{name}.base_position", a.base_position, n=2, check=_position)
    for key in ("joint_lower", "joint_upper"):
        v = getattr(a, key)
        _finite(f"{name}.{key}", v)
        if abs(v) > math.pi:
            _fail(f"{name}.{key}", v, "in [-pi, pi] rad for a revolute arm")


@_check("contact")
def _contact(s) -> None:
    """mu, controller_mu, model, stiffness, dissipation, relaxation_time,
    hydroelastic_modulus."""
    c = s.contact
    _mu("contact.mu", c.mu)
    if c.controller_mu is not None:
        _mu("contact.controller_mu", c.controller_mu)
    _choice("contact.model", c.model, ("point", "hydroelastic"))
    _bounded(1e12, "N/m")("contact.stiffness", c.stiffness)
    _bounded(1e6, "s/m", _nonneg)("contact.dissipation", c.dissipation)
    _time("contact.relaxation_time", c.relaxation_time)
    _bounded(1e14, "Pa")("contact.hydroelastic_modulus", c.hydroelastic_modulus)


@_check("plant")
def _plant(s) -> None:
    """time_step, discrete_contact_approximation, gravity."""
    p = s.plant
    _positive("plant.time_step", p.time_step)
    if p.time_step > MAX_TIME_STEP:
        _fail("plant.time_step", p.time_step, f"<= {MAX_TIME_STEP:g} s for stiff contact")
    if p.time_step < MIN_TIME_STEP:
        _fail("plant.time_step", p.time_step, f">= {MIN_TIME_STEP:g} s (a microsecond: "
              f"{MAX_STEPS:g} steps of it are {MAX_STEPS * MIN_TIME_STEP:g} s)")
    _choice("plant.discrete_contact_approximation",
            p.discrete_contact_approximation, ("sap", "similar", "lagged"))
    _bounded(1e3, "m/s^2")("plant.gravity", p.gravity)


@_check("controller")
def _control_period(s) -> None:
    """controller.control_period: a whole number of plant steps."""
    cp, dt = s.controller.control_period, s.plant.time_step
    if cp is None:
        return
    _time("controller.control_period", cp)
    ratio = cp / dt   # both bounded: finite
    if ratio < 1 - 1e-9:
        _fail("controller.control_period", cp, f">= plant.time_step ({dt})")
    if not _whole(ratio):
        _fail("controller.control_period", cp, f"an integer multiple of plant.time_step ({dt})")


@_check("")
def _run_length(s) -> None:
    """duration against the periods: at least one control period, at most
    MAX_STEPS of them and MAX_PLANT_STEPS plant steps."""
    T, dt = s.control_period(), s.plant.time_step
    if s.duration < T * (1 - 1e-9):
        _fail("duration", s.duration, f">= the control period ({T} s): at least one step")
    if s.duration / T > MAX_STEPS:
        _fail("duration", s.duration, f"<= {MAX_STEPS * T:g} s ({MAX_STEPS:g} control periods)")
    if s.duration / dt > MAX_PLANT_STEPS:
        _fail("duration", s.duration, f"<= {MAX_PLANT_STEPS * dt:g} s ({MAX_PLANT_STEPS:g} "
              f"plant steps of {dt:g} s)")


@_check("arm0", "arm1")
def _postures(s) -> None:
    """posture_kp, posture_kv of a revolute arm (of 3 joints, or of a
    model file's, which may have 3): the discrete loop they make at the
    control period (_discrete_loop)."""
    for name in ("arm0", "arm1"):
        a = getattr(s, name)
        if a.kind == "revolute" and (a.directives or len(a.link_lengths) == 3):
            _discrete_loop(name, a.posture_kp, a.posture_kv, s.control_period(),
                           names=("posture_kp", "posture_kv"))


def _discrete_loop(section, kp, kv, T, i=None, names=("kp", "kv")):
    """A second-order loop xdd = -kv xd - kp x as the controller steps it
    (semi-implicit Euler at the control period T, reference.tirt_step; the
    sliding law's B, C likewise): T kv and T sqrt(kp) at most
    MAX_GAIN_PER_STEP, or the discrete poles leave the unit circle (the
    TIRT of kv = 3000 at T = 1 ms overflows in a second)."""
    at = "" if i is None else f"[{i}]"
    for name, value, per_step in ((names[1], kv, T * kv), (names[0], kp, T * math.sqrt(kp))):
        if per_step > MAX_GAIN_PER_STEP:
            limit = (MAX_GAIN_PER_STEP / T if name == names[1]
                     else (MAX_GAIN_PER_STEP / T) ** 2)
            _fail(f"{section}.{name}{at}", value,
                  f"<= {limit:g} at the control period {T:g} s (T {name} "
                  f"{'' if name == names[1] else 'squared '}at most "
                  f"{MAX_GAIN_PER_STEP:g}: the discretised loop's poles inside the unit circle "
                  "with margin)")


def _boundary_layer(path, omega_max, T):
    if omega_max * T > 0.5:
        _fail(path, omega_max, f"<= 0.5 / control_period = {0.5 / T:g} rad/s (the control "
              "rate cannot realise a faster boundary layer)")


@_check("controller")
def _controller(s) -> None:
    """mode, augmented_object, the gains kp, kv, B, C, eta, omega_max and
    u_tilde_ub per axis (the discrete loops they make at the control
    period), model_object_mass."""
    k, T = s.controller, s.control_period()
    _choice("controller.mode", k.mode, MODES)
    _boolean("controller.augmented_object", k.augmented_object)
    for key in ("kp", "kv", "B", "C", "eta", "omega_max"):
        _vector(f"controller.{key}", getattr(k, key), check=_eta if key == "eta" else _positive)
    if k.u_tilde_ub is not None:
        _vector("controller.u_tilde_ub", k.u_tilde_ub, check=_magnitude)
    for i, w in enumerate(k.omega_max):
        _boundary_layer(f"controller.omega_max[{i}]", w, T)
    for i in range(2):
        _discrete_loop("controller", k.kp[i], k.kv[i], T, i)
        _discrete_loop("controller", k.C[i], k.B[i], T, i, names=("C", "B"))
    if k.model_object_mass is not None:
        _mass("controller.model_object_mass", k.model_object_mass)


@_check("controller.orientation")
def _orientation(s) -> None:
    """The theta axis's kp, kv, B, C, eta, u_tilde_ub, omega_max (its
    discrete loops on a box free to turn: a locked box's does not run)."""
    ko, T = s.controller.orientation, s.control_period()
    for key in ("kp", "kv", "B", "C", "eta", "omega_max"):
        (_eta if key == "eta" else _positive)(f"controller.orientation.{key}", getattr(ko, key))
    if s.object.rotation == "free":
        _discrete_loop("controller.orientation", ko.kp, ko.kv, T)
        _discrete_loop("controller.orientation", ko.C, ko.B, T, names=("C", "B"))
    if ko.u_tilde_ub is not None:   # (an angular acceleration, as eta: 1e300 failed the QP)
        _bounded(MAX_ETA, "rad/s^2", _nonneg)("controller.orientation.u_tilde_ub", ko.u_tilde_ub)
    _boundary_layer("controller.orientation.omega_max", ko.omega_max, T)


@_check("controller", "controller.orientation")
def _computed_bounds(s) -> None:
    """controller.u_tilde_ub (and the theta axis's) null, computed from
    the bounds: only where its derivation holds.

    ut_ub computed for the paper's arm law (controller/uncertainty.py)
    takes |u| <= ut_ub + eta on the sliding surface, which holds when eq
    93's (Kp - C) e + (Kv - B) ed vanishes: Kp = C and Kv = B on that
    axis. The augmented object's bound does not contain u (mode off: u =
    0; neither assumes anything of it)."""
    k, ko, free = s.controller, s.controller.orientation, s.object.rotation == "free"
    revolute = [n for n in ("arm0", "arm1") if getattr(s, n).kind == "revolute"]
    if revolute and k.u_tilde_ub is None and not k.augmented_object:
        _fail("controller.u_tilde_ub", None, f"given for revolute arms ({', '.join(revolute)}) "
              "with the paper's arm law (the computed bound for arms whose J depends on q is "
              "derived for the augmented object), or set controller.augmented_object: true")
    if revolute and free:
        if k.u_tilde_ub is None:
            _fail("controller.u_tilde_ub", None, "given for revolute arms holding a box free "
                  "to turn (the computed bound for arms whose J depends on q is derived for a "
                  "box that cannot turn)")
        if ko.u_tilde_ub is None:
            _fail("controller.orientation.u_tilde_ub", None, "given for revolute arms (the "
                  "computed theta bound is derived for arms whose task-space mass is constant)")
    assumes_u = k.mode != "off" and not k.augmented_object
    if k.u_tilde_ub is None and assumes_u:
        for i in range(len(k.kp)):
            for gain, surface in (("kp", "C"), ("kv", "B")):
                a, b = getattr(k, gain)[i], getattr(k, surface)[i]
                if a != b:
                    _fail(f"controller.{gain}[{i}]", a,
                          f"= controller.{surface}[{i}] ({b}) while controller.u_tilde_ub "
                          "is null (the computed bound assumes |u| <= ut_ub + eta, eq 93 "
                          "with Kp = C, Kv = B), or give controller.u_tilde_ub, or set "
                          "controller.augmented_object: true")
    if ko.u_tilde_ub is None and free and assumes_u:
        for gain, surface in (("kp", "C"), ("kv", "B")):
            a, b = getattr(ko, gain), getattr(ko, surface)
            if a != b:
                _fail(f"controller.orientation.{gain}", a,
                      f"= controller.orientation.{surface} ({b}) while "
                      "controller.orientation.u_tilde_ub is null (the computed bound "
                      "assumes |u| <= ut_ub + eta, eq 93 with Kp = C, Kv = B), or give "
                      "controller.orientation.u_tilde_ub, or set "
                      "controller.augmented_object: true")


@_check("distributor")
def _distributor(s) -> None:
    """solver, compiled_warm_start, friction_constraints,
    friction_safety_factor, min_normal_force, tangential_margin,
    normal_margin, squeeze_release_rate, internal_force, paper_tau_prime,
    kkt_tolerance, moment_balance, on_infeasible."""
    d = s.distributor
    _choice("distributor.solver", d.solver, SOLVERS)
    for key in ("friction_constraints", "paper_tau_prime", "compiled_warm_start"):
        _boolean(f"distributor.{key}", getattr(d, key))
    _finite("distributor.friction_safety_factor", d.friction_safety_factor)
    if d.friction_safety_factor < 1:
        _fail("distributor.friction_safety_factor", d.friction_safety_factor, ">= 1")
    _magnitude("distributor.min_normal_force", d.min_normal_force)
    _vector("distributor.internal_force", d.internal_force,
            check=_bounded(MAX_MAGNITUDE, "N", _finite))
    if d.tangential_margin is not None:
        _vector("distributor.tangential_margin", d.tangential_margin, check=_magnitude)
    if d.normal_margin is not None:
        _vector("distributor.normal_margin", d.normal_margin, check=_magnitude)
    if d.squeeze_release_rate is not None:
        _positive("distributor.squeeze_release_rate", d.squeeze_release_rate)
        _magnitude("distributor.squeeze_release_rate", d.squeeze_release_rate)
    _positive("distributor.kkt_tolerance", d.kkt_tolerance)
    if d.kkt_tolerance > 1e-3:
        _fail("distributor.kkt_tolerance", d.kkt_tolerance,
              "<= 1e-3 (a relative KKT residual; a looser one certifies anything)")
    if d.moment_balance is not None and not isinstance(d.moment_balance, bool):
        _fail("distributor.moment_balance", d.moment_balance, "true, false or null")
    _choice("distributor.on_infeasible", d.on_infeasible, ("continue", "stop"))


@_check("uncertainty")
def _uncertainty(s) -> None:
    """object_mass_error, arm_mass_error, disturbance_force,
    joint_friction, disturbance_torque, contact_offset."""
    u, o = s.uncertainty, s.object
    for key in ("object_mass_error", "arm_mass_error"):
        _nonneg(f"uncertainty.{key}", getattr(u, key))
        if getattr(u, key) >= 1:
            _fail(f"uncertainty.{key}", getattr(u, key), "< 1")
    _vector("uncertainty.disturbance_force", u.disturbance_force,
            check=_bounded(1e6, "N", _nonneg))
    _bounded(1e6, "N", _nonneg)("uncertainty.joint_friction", u.joint_friction)
    _bounded(1e6, "N m", _nonneg)("uncertainty.disturbance_torque", u.disturbance_torque)
    _nonneg("uncertainty.contact_offset", u.contact_offset)
    if u.contact_offset > 0 and s.arm0.kind == "revolute":
        _fail("uncertainty.contact_offset", u.contact_offset,
              "0 with revolute arms (their bounds take the contacts at the faces' centres)")
    if u.contact_offset >= 0.5 * min(o.size):
        _fail("uncertainty.contact_offset", u.contact_offset,
              f"< half the box's smaller side ({0.5 * min(o.size):g} m)")


@_check("disturbance")
def _disturbance(s) -> None:
    """kind, force, start_time, duration, frequency, torque."""
    dist, dt = s.disturbance, s.plant.time_step
    _choice("disturbance.kind", dist.kind, KINDS)
    _vector("disturbance.force", dist.force, check=_bounded(1e6, "N", _finite))
    _instant("disturbance.start_time", dist.start_time)
    _instant("disturbance.duration", dist.duration)
    if dist.kind == "impulse" and dist.duration < dt * (1 - 1e-9):
        _fail("disturbance.duration", dist.duration,
              f">= plant.time_step ({dt} s) for an impulse (the plant "
              "reads the force once a step: a shorter one would fall between steps)")
    if dist.kind == "step" and 0 < dist.duration < dt * (1 - 1e-9):
        _fail("disturbance.duration", dist.duration,
              f"0 (until the run's end) or >= plant.time_step ({dt} s) for a step (the plant "
              "reads the force once a step: a shorter one would fall between steps)")
    _positive("disturbance.frequency", dist.frequency)
    if dist.kind == "sinusoid" and dist.frequency > 0.1 / dt:
        _fail("disturbance.frequency", dist.frequency,
              f"<= 0.1 / plant.time_step = {0.1 / dt:g} Hz for a sinusoid "
              "(ten samples a period; above, the plant's steps alias it)")
    _bounded(1e6, "N m", _finite)("disturbance.torque", dist.torque)
    if dist.torque != 0 and s.object.rotation != "free":
        _fail("disturbance.torque", dist.torque,
              "0 while object.rotation = 'locked' (the rails take every moment: "
              "set object.rotation = free for a torque to act)")


@_check("sensors")
def _sensors(s) -> None:
    """position_noise, velocity_noise, object_pose_noise, object_position."""
    _bounded(MAX_NOISE[0], "(m, rad)", _nonneg)("sensors.position_noise",
                                                 s.sensors.position_noise)
    _bounded(MAX_NOISE[1], "(m/s, rad/s)", _nonneg)("sensors.velocity_noise",
                                                    s.sensors.velocity_noise)
    noise = s.sensors.object_pose_noise
    _vector("sensors.object_pose_noise", noise, n=4, check=_nonneg)
    for i, (v, limit) in enumerate(zip(noise, MAX_NOISE * 2)):
        _bounded(limit, "(m, rad; m/s, rad/s)", _nonneg)(f"sensors.object_pose_noise[{i}]", v)
    _choice("sensors.object_position", s.sensors.object_position, SOURCES)


@_check("safety")
def _safety(s) -> None:
    """max_slip, min_manipulability, check_period."""
    if s.safety.max_slip is not None:
        _positive("safety.max_slip", s.safety.max_slip)
    _nonneg("safety.min_manipulability", s.safety.min_manipulability)
    if s.safety.check_period is not None:
        _time("safety.check_period", s.safety.check_period)
        if s.safety.check_period < s.plant.time_step * (1 - 1e-9):
            _fail("safety.check_period", s.safety.check_period,
                  f">= plant.time_step ({s.plant.time_step}), or null (every step)")


@_check("logging")
def _logging(s) -> None:
    """logging.period, and duration a whole number of log periods."""
    T, period = s.control_period(), s.logging.period
    if period is not None:
        _positive("logging.period", period)
        if period > s.duration * (1 + 1e-9):   # (first: the ratio below is then bounded)
            _fail("logging.period", period,
                  f"<= duration ({s.duration} s): a run logs its start and at least one more sample")
        ratio = period / T
        if ratio < 1 - 1e-9 or not _whole(ratio):
            _fail("logging.period", period,
                  f"an integer multiple of the control period ({T} s), or null (every period)")
    log_period = s.log_period()
    if not _whole(s.duration / log_period):
        _fail("duration", s.duration,
              f"an integer multiple of the log period ({log_period:g} s: logging.period, or the "
              "control period when null), so that the run's end is a logged sample")


@_check("reference")
def _reference(s) -> None:
    """waypoints, segment_durations, start_time, orientations (the path's
    corners and times; its horizon: _horizon)."""
    r, T = s.reference, s.control_period()
    if not isinstance(r.waypoints, list) or not 2 <= len(r.waypoints) <= MAX_WAYPOINTS:
        _fail("reference.waypoints", r.waypoints,
              f"a list of at least 2 [x, y] points (at most {MAX_WAYPOINTS})")
    for i, w in enumerate(r.waypoints):
        _vector(f"reference.waypoints[{i}]", w, check=_position)
    if not isinstance(r.segment_durations, list) or \
            len(r.segment_durations) != len(r.waypoints) - 1:
        _fail("reference.segment_durations", r.segment_durations,
              f"a list of {len(r.waypoints) - 1} durations (one per segment)")
    for i, t in enumerate(r.segment_durations):
        _positive(f"reference.segment_durations[{i}]", t)   # (their sum: _horizon)
        if t < T * (1 - 1e-9):
            _fail(f"reference.segment_durations[{i}]", t, f">= the control period ({T:g} s: the "
                  "controller samples the path once a period)")
    _nonneg("reference.start_time", r.start_time)
    if 0 < r.start_time < T * (1 - 1e-9):
        _fail("reference.start_time", r.start_time, f"0 or >= the control period ({T:g} s: the "
              "controller samples the path once a period)")
    if r.orientations is not None:
        if not isinstance(r.orientations, list) or len(r.orientations) != len(r.waypoints):
            _fail("reference.orientations", r.orientations,
                  f"null or a list of {len(r.waypoints)} angles [rad] (one per waypoint)")
        for i, th in enumerate(r.orientations):
            _bounded(100.0, "rad (16 turns)", _finite)(f"reference.orientations[{i}]", th)
        if s.object.rotation != "free" and any(th != 0 for th in r.orientations):
            _fail("reference.orientations", r.orientations,
                  "null or all 0 while object.rotation = 'locked' (the box cannot "
                  "turn: set object.rotation = free)")
    # The box's start and the path within the arms' reach: the design
    # checks (robot/grasp_pose.check_reach), on the arms' kinematics.


def tirt_walk(s):
    """(the path's end [s], the TIRT's settling after it, 5 kv/kp [s], and
    (the field, kp, kv) of the axis that sets it): the time uncertainty.py
    walks the TIRT over, at the control period. (theta's axis too on a
    locked box: the design walks the TIRT's three axes.)"""
    k, ko = s.controller, s.controller.orientation
    loops = [(f"controller.kp[{i}]", kp, kv) for i, (kp, kv) in enumerate(zip(k.kp, k.kv))]
    loops.append(("controller.orientation.kp", ko.kp, ko.kv))
    slowest = max(loops, key=lambda f: f[2] / f[1])
    return (s.reference.start_time + sum(s.reference.segment_durations),
            5.0 * slowest[2] / slowest[1], slowest)


@_check("reference")
def _horizon(s) -> None:
    """The path and the TIRT's settling after it (tirt_walk) within
    MAX_STEPS control periods: uncertainty.py walks them. Names the gain
    when the settling is what is too long, reference.start_time when the
    wait is, else the segments."""
    r, T = s.reference, s.control_period()
    end, settle, (field_, kp_, kv_) = tirt_walk(s)
    horizon = MAX_STEPS * T
    if end + settle > horizon:
        if end < 0.5 * horizon:   # the settling is what is too long: name its gain
            _fail(field_, kp_, f">= {5.0 * kv_ / (horizon - end):.4g} with kv = {kv_:g} (the "
                  f"TIRT's settling after the path, 5 kv/kp = {settle:g} s, must end within "
                  f"{MAX_STEPS:g} control periods, {horizon:g} s)")
        if r.start_time > 0.5 * horizon:
            _fail("reference.start_time", r.start_time,
                  f"<= {horizon - sum(r.segment_durations) - settle:g} s (the path after it, "
                  f"with the TIRT's settling, 5 kv/kp = {settle:g} s, must end within "
                  f"{MAX_STEPS:g} control periods, {horizon:g} s)")
        _fail("reference.segment_durations", r.segment_durations,
              f"a path that ends, with the TIRT's settling after it (5 kv/kp = {settle:g} s), "
              f"within {MAX_STEPS:g} control periods ({horizon:g} s; it takes "
              f"{end + settle:g} s)")


# ------------------------------------------------------- ignored settings


class IgnoredSetting(UserWarning):
    """A scenario field set away from its default that this scenario does
    not read (a disturbance's force with kind none, say)."""


def ignored_settings(s: "Scenario") -> list:
    """One line for each field given a value the scenario never uses, in
    the form "FIELD = VALUE is ignored: WHY"; empty when there is none.
    Only fields changed from their defaults are named."""
    defaults = type(s)()
    out = []

    def changed(section, key, default_section=None):
        value = getattr(getattr(s, section) if isinstance(section, str) else section, key)
        base = getattr(default_section if default_section is not None
                       else getattr(defaults, section), key)
        return value != base, value

    d = s.disturbance
    if d.kind == "none":
        for key in ("force", "torque", "start_time", "duration", "frequency"):
            moved, value = changed("disturbance", key)
            if moved:
                out.append(f"disturbance.{key} = {value!r} is ignored: disturbance.kind is 'none'")
    if s.object.rotation == "locked":
        ko, kd = s.controller.orientation, defaults.controller.orientation
        for key in ("kp", "kv", "B", "C", "eta", "omega_max"):
            if getattr(ko, key) != getattr(kd, key):
                out.append(f"controller.orientation.{key} = {getattr(ko, key)!r} is ignored: "
                           "object.rotation is 'locked' (the box cannot turn)")
    for name in ("arm0", "arm1"):
        a, ad = getattr(s, name), getattr(defaults, name)
        keys = (("link1_mass", "link2_mass") if a.kind == "revolute"
                else ("posture_kp", "posture_kv", "elbow", "base_angle"))
        if a.kind == "revolute" and a.link_lengths is not None and len(a.link_lengths) == 2:
            keys += ("posture_kp", "posture_kv")
        for key in keys:
            if getattr(a, key) != getattr(ad, key):
                why = ("a revolute arm's masses are link_masses" if key.startswith("link")
                       else "a field of revolute arms of 3 joints" if key.startswith("posture")
                       else "a field of revolute arms")
                out.append(f"{name}.{key} = {getattr(a, key)!r} is ignored: {why}")
    return out
