"""Validation of a :class:`~dualarm_drake.scenario.config.Scenario`: every field
checked before anything is built or written.

:func:`validate_scenario` raises :class:`ScenarioError` naming the first bad
field, its value and the allowed range, as one line
("object.mass = -1: must be > 0").
"""

from __future__ import annotations

import math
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


def _fail(path: str, value, allowed: str):
    raise ScenarioError(f"{path} = {value!r}: must be {allowed}")


def _finite(path, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, value, "a number")
    if not math.isfinite(value):
        _fail(path, value, "a finite number")


def _whole(ratio) -> bool:
    """Whether a ratio of two times (a period over a step) is a whole
    number, to rounding."""
    return abs(ratio - round(ratio)) <= 1e-9


def _positive(path, value):
    _finite(path, value)
    if value <= 0:
        _fail(path, value, "> 0")


def _nonneg(path, value):
    _finite(path, value)
    if value < 0:
        _fail(path, value, ">= 0")


#: The largest mass [kg] a scenario may give: m g and the squeeze stay
#: far inside the floats (1e308 kg made the static hold's f_d infinite).
MAX_MASS = 1.0e6


#: The farthest a position may lie from the world's origin [m].
MAX_DISTANCE = 1.0e3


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


_length = _bounded(MAX_DISTANCE, "m")
_mass = _bounded(MAX_MASS, "kg")


def _vector(path, value, n=2, check=_finite):
    if not isinstance(value, list) or len(value) != n:
        _fail(path, value, f"a list of {n} numbers")
    for i, v in enumerate(value):
        check(f"{path}[{i}]", v)


def _choice(path, value, allowed):
    if value not in allowed:
        _fail(path, value, "one of " + ", ".join(repr(a) for a in allowed))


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
            d.add_model is not None and d.add_model.name == model.name for d in other.directives):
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
    """A revolute arm's own fields (config.ArmConfig)."""
    _positive(f"{name}.posture_kp", a.posture_kp)
    _positive(f"{name}.posture_kv", a.posture_kv)
    _choice(f"{name}.elbow", a.elbow, ("up", "down"))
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
    if a.link_inertias is not None:
        _vector(f"{name}.link_inertias", a.link_inertias, n=n, check=_bounded(1e6, "kg m^2"))
    if n == 3 and a.effort_limit is not None:
        _fail(f"{name}.effort_limit", a.effort_limit, "null for an arm of 3 joints (the "
              "distributor's effort rows are built for 2 joints an arm)")
    _vector(f"{name}.base_position", a.base_position, n=2, check=_position)
    _bounded(100.0, "rad", _finite)(f"{name}.base_angle", a.base_angle)
    for key in ("joint_lower", "joint_upper"):
        v = getattr(a, key)
        _finite(f"{name}.{key}", v)
        if abs(v) > math.pi:
            _fail(f"{name}.{key}", v, "in [-pi, pi] rad for a revolute arm")


#: The most control periods a run, or the path with the TIRT's settling
#: after it (uncertainty.py walks it), may take: bounds the time and the
#: memory (logs, the TIRT's profile) before anything is allocated.
MAX_STEPS = 2_000_000
#: The most a gain may take of the control rate: T kv and T sqrt(kp) at
#: most this, the discrete loop's poles then inside the unit circle with a
#: margin, on the positive real side (not alternating step to step).
MAX_GAIN_PER_STEP = 0.5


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


def validate_scenario(s: "Scenario") -> None:
    """Checks every field of s (a config.Scenario); raises ScenarioError
    naming the first bad one."""
    if not isinstance(s.name, str):
        _fail("name", s.name, "a string")
    _positive("duration", s.duration)
    if isinstance(s.seed, bool) or not isinstance(s.seed, int) or not 0 <= s.seed < 2 ** 32:
        _fail("seed", s.seed, "an integer in [0, 4294967295] (Drake's RandomGenerator)")

    o = s.object
    _mass("object.mass", o.mass)
    _vector("object.size", o.size, check=_length)
    _length("object.depth", o.depth)
    _vector("object.initial_position", o.initial_position, check=_position)
    _choice("object.rotation", o.rotation, ("locked", "free"))
    if o.inertia is not None:
        _bounded(1e6, "kg m^2")("object.inertia", o.inertia)
    free = o.rotation == "free"

    for name in ("arm0", "arm1"):
        a = getattr(s, name)  # a config.ArmConfig
        _choice(f"{name}.kind", a.kind, ("prismatic", "revolute"))
        if a.kind == "prismatic":
            _mass(f"{name}.link1_mass", a.link1_mass)
            _mass(f"{name}.link2_mass", a.link2_mass)
            for key in ("link_lengths", "link_masses", "link_inertias", "base_position",
                        "fingertip_frame"):
                if getattr(a, key) is not None:
                    _fail(f"{name}.{key}", getattr(a, key), f"null for {name}.kind = prismatic "
                          "(a revolute arm's field)")
            if a.directives:
                _fail(f"{name}.directives", "[...]", f"empty for {name}.kind = prismatic (an "
                      "arm of the user's model file is kind revolute)")
        else:
            _revolute_arm(name, a, getattr(s, "arm1" if name == "arm0" else "arm0"))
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
        _bounded(1e3, "")(f"{name}.model_mass_scale", a.model_mass_scale)
        _nonneg(f"{name}.joint_damping", a.joint_damping)

    for name in ("arm0", "arm1"):
        q = getattr(s, name).initial_joint_positions
        if q is not None:  # on the box's face: the station checks (station/plant.py)
            a = getattr(s, name)
            n = (len(a.link_lengths) if a.kind == "revolute" and not a.directives
                 else 2 if a.kind == "prismatic" else None)   # (a model file's: the station's)
            if not isinstance(q, list) or (n is not None and len(q) != n):
                _fail(f"{name}.initial_joint_positions", q,
                      f"a list of {n or 'its'} joint positions (one per joint)")
            for j, v in enumerate(q):
                _finite(f"{name}.initial_joint_positions[{j}]", v)

    c = s.contact
    _nonneg("contact.mu", c.mu)
    if c.controller_mu is not None:
        _nonneg("contact.controller_mu", c.controller_mu)
    _choice("contact.model", c.model, ("point", "hydroelastic"))
    _bounded(1e12, "N/m")("contact.stiffness", c.stiffness)
    _bounded(1e6, "s/m", _nonneg)("contact.dissipation", c.dissipation)
    _positive("contact.relaxation_time", c.relaxation_time)
    _bounded(1e14, "Pa")("contact.hydroelastic_modulus", c.hydroelastic_modulus)

    p = s.plant
    _positive("plant.time_step", p.time_step)
    if p.time_step > 0.01:
        _fail("plant.time_step", p.time_step, "<= 0.01 s for stiff contact")
    _choice("plant.discrete_contact_approximation",
            p.discrete_contact_approximation, ("sap", "similar", "lagged"))
    _bounded(1e3, "m/s^2")("plant.gravity", p.gravity)

    k = s.controller
    _choice("controller.mode", k.mode, MODES)
    if not isinstance(k.augmented_object, bool):
        _fail("controller.augmented_object", k.augmented_object, "true or false")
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
        if not _whole(ratio):
            _fail("controller.control_period", k.control_period,
                  f"an integer multiple of plant.time_step ({p.time_step})")
    T = s.control_period()
    if s.duration < T * (1 - 1e-9):
        _fail("duration", s.duration, f">= the control period ({T} s): at least one step")
    for i, w in enumerate(k.omega_max):
        if w * T > 0.5:
            _fail(f"controller.omega_max[{i}]", w,
                  f"<= 0.5 / control_period = {0.5 / T:g} rad/s (the control "
                  "rate cannot realise a faster boundary layer)")
    for i in range(2):
        _discrete_loop("controller", k.kp[i], k.kv[i], T, i)
        _discrete_loop("controller", k.C[i], k.B[i], T, i, names=("C", "B"))
    if k.model_object_mass is not None:
        _mass("controller.model_object_mass", k.model_object_mass)
    ko = k.orientation
    for key in ("kp", "kv", "B", "C", "eta", "omega_max"):
        _positive(f"controller.orientation.{key}", getattr(ko, key))
    if free:   # (a locked box's orientation law does not run)
        _discrete_loop("controller.orientation", ko.kp, ko.kv, T)
        _discrete_loop("controller.orientation", ko.C, ko.B, T, names=("C", "B"))
    if ko.u_tilde_ub is not None:
        _nonneg("controller.orientation.u_tilde_ub", ko.u_tilde_ub)
    if ko.omega_max * T > 0.5:
        _fail("controller.orientation.omega_max", ko.omega_max,
              f"<= 0.5 / control_period = {0.5 / T:g} rad/s (the control "
              "rate cannot realise a faster boundary layer)")

    # ut_ub computed from the bounds for the paper's arm law
    # (controller/uncertainty.py) takes |u| <= ut_ub + eta on the sliding
    # surface, which holds when eq 93's (Kp - C) e + (Kv - B) ed vanishes:
    # Kp = C and Kv = B on that axis. The augmented object's bound does not
    # contain u (mode off: u = 0; neither assumes anything of it).
    revolute = [n for n in ("arm0", "arm1") if getattr(s, n).kind == "revolute"]
    if s.arm1.kind != s.arm0.kind:
        _fail("arm1.kind", s.arm1.kind, f"= arm0.kind ({s.arm0.kind!r}): both arms of one kind")
    if revolute and s.uncertainty.contact_offset > 0:
        _fail("uncertainty.contact_offset", s.uncertainty.contact_offset,
              "0 with revolute arms (their bounds take the contacts at the faces' centres)")
    if revolute and k.u_tilde_ub is None and not k.augmented_object:
        _fail("controller.u_tilde_ub", None, f"given for revolute arms ({', '.join(revolute)}) "
              "with the paper's arm law (the computed bound for arms whose J depends on q is "
              "derived for the augmented object), or set controller.augmented_object: true")
    if revolute and o.rotation == "free":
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
    if ko.u_tilde_ub is None and o.rotation == "free" and assumes_u:
        for gain, surface in (("kp", "C"), ("kv", "B")):
            a, b = getattr(ko, gain), getattr(ko, surface)
            if a != b:
                _fail(f"controller.orientation.{gain}", a,
                      f"= controller.orientation.{surface} ({b}) while "
                      "controller.orientation.u_tilde_ub is null (the computed bound "
                      "assumes |u| <= ut_ub + eta, eq 93 with Kp = C, Kv = B), or give "
                      "controller.orientation.u_tilde_ub, or set "
                      "controller.augmented_object: true")

    d = s.distributor
    _choice("distributor.solver", d.solver, SOLVERS)
    for key in ("friction_constraints", "paper_tau_prime", "compiled_warm_start"):
        if not isinstance(getattr(d, key), bool):
            _fail(f"distributor.{key}", getattr(d, key), "true or false")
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
    if d.kkt_tolerance > 1e-3:
        _fail("distributor.kkt_tolerance", d.kkt_tolerance,
              "<= 1e-3 (a relative KKT residual; a looser one certifies anything)")
    if d.moment_balance is not None and not isinstance(d.moment_balance, bool):
        _fail("distributor.moment_balance", d.moment_balance, "true, false or null")
    _choice("distributor.on_infeasible", d.on_infeasible, ("continue", "stop"))

    u = s.uncertainty
    for key in ("object_mass_error", "arm_mass_error"):
        _nonneg(f"uncertainty.{key}", getattr(u, key))
        if getattr(u, key) >= 1:
            _fail(f"uncertainty.{key}", getattr(u, key), "< 1")
    _vector("uncertainty.disturbance_force", u.disturbance_force,
            check=_bounded(1e6, "N", _nonneg))
    _bounded(1e6, "N", _nonneg)("uncertainty.joint_friction", u.joint_friction)
    _bounded(1e6, "N m", _nonneg)("uncertainty.disturbance_torque", u.disturbance_torque)
    _nonneg("uncertainty.contact_offset", u.contact_offset)
    if u.contact_offset >= 0.5 * min(o.size):
        _fail("uncertainty.contact_offset", u.contact_offset,
              f"< half the box's smaller side ({0.5 * min(o.size):g} m)")

    dist = s.disturbance
    _choice("disturbance.kind", dist.kind, KINDS)
    _vector("disturbance.force", dist.force, check=_bounded(1e6, "N", _finite))
    _nonneg("disturbance.start_time", dist.start_time)
    _nonneg("disturbance.duration", dist.duration)
    if dist.kind == "impulse" and dist.duration < s.plant.time_step * (1 - 1e-9):
        _fail("disturbance.duration", dist.duration,
              f">= plant.time_step ({s.plant.time_step} s) for an impulse (the plant "
              "reads the force once a step: a shorter one would fall between steps)")
    _positive("disturbance.frequency", dist.frequency)
    if dist.kind == "sinusoid" and dist.frequency > 0.1 / s.plant.time_step:
        _fail("disturbance.frequency", dist.frequency,
              f"<= 0.1 / plant.time_step = {0.1 / s.plant.time_step:g} Hz for a sinusoid "
              "(ten samples a period; above, the plant's steps alias it)")
    _bounded(1e6, "N m", _finite)("disturbance.torque", dist.torque)
    if dist.torque != 0 and not free:
        _fail("disturbance.torque", dist.torque,
              "0 while object.rotation = 'locked' (the rails take every moment: "
              "set object.rotation = free for a torque to act)")

    _bounded(1e3, "", _nonneg)("sensors.position_noise", s.sensors.position_noise)
    _bounded(1e3, "", _nonneg)("sensors.velocity_noise", s.sensors.velocity_noise)
    _vector("sensors.object_pose_noise", s.sensors.object_pose_noise, n=4,
            check=_bounded(1e3, "", _nonneg))
    _choice("sensors.object_position", s.sensors.object_position, SOURCES)

    if s.safety.max_slip is not None:
        _positive("safety.max_slip", s.safety.max_slip)
    _nonneg("safety.min_manipulability", s.safety.min_manipulability)
    if s.safety.check_period is not None:
        _positive("safety.check_period", s.safety.check_period)
        if s.safety.check_period < s.plant.time_step * (1 - 1e-9):
            _fail("safety.check_period", s.safety.check_period,
                  f">= plant.time_step ({s.plant.time_step}), or null (every step)")
    if s.logging.period is not None:
        _positive("logging.period", s.logging.period)
        ratio = s.logging.period / T
        if ratio < 1 - 1e-9 or not _whole(ratio):
            _fail("logging.period", s.logging.period,
                  f"an integer multiple of the control period ({T} s), or null (every period)")
        if s.logging.period > s.duration * (1 + 1e-9):
            _fail("logging.period", s.logging.period,
                  f"<= duration ({s.duration} s): a run logs its start and at least one more sample")
    log_period = s.log_period()
    if not _whole(s.duration / log_period):
        _fail("duration", s.duration,
              f"an integer multiple of the log period ({log_period:g} s: logging.period, or the "
              "control period when null), so that the run's end is a logged sample")

    r = s.reference
    if not isinstance(r.waypoints, list) or len(r.waypoints) < 2:
        _fail("reference.waypoints", r.waypoints, "a list of at least 2 [x, y] points")
    for i, w in enumerate(r.waypoints):
        _vector(f"reference.waypoints[{i}]", w, check=_position)
    if not isinstance(r.segment_durations, list) or \
            len(r.segment_durations) != len(r.waypoints) - 1:
        _fail("reference.segment_durations", r.segment_durations,
              f"a list of {len(r.waypoints) - 1} durations (one per segment)")
    for i, t in enumerate(r.segment_durations):
        _positive(f"reference.segment_durations[{i}]", t)
    _nonneg("reference.start_time", r.start_time)
    if r.orientations is not None:
        if not isinstance(r.orientations, list) or len(r.orientations) != len(r.waypoints):
            _fail("reference.orientations", r.orientations,
                  f"null or a list of {len(r.waypoints)} angles [rad] (one per waypoint)")
        for i, th in enumerate(r.orientations):
            _bounded(100.0, "rad (16 turns)", _finite)(f"reference.orientations[{i}]", th)
        if not free and any(th != 0 for th in r.orientations):
            _fail("reference.orientations", r.orientations,
                  "null or all 0 while object.rotation = 'locked' (the box cannot "
                  "turn: set object.rotation = free)")
    end = r.start_time + sum(r.segment_durations)
    # The TIRT's settling after the path, 5 kv/kp, by the axis that sets it.
    # (theta's too on a locked box: the design walks the TIRT's three axes)
    loops = [(f"controller.kp[{i}]", kp, kv) for i, (kp, kv) in enumerate(zip(k.kp, k.kv))]
    loops.append(("controller.orientation.kp", ko.kp, ko.kv))
    field_, kp_, kv_ = max(loops, key=lambda f: f[2] / f[1])
    settle = 5.0 * kv_ / kp_
    horizon = MAX_STEPS * T
    if end + settle > horizon:
        if end < 0.5 * horizon:   # the settling is what is too long: name its gain
            _fail(field_, kp_, f">= {5.0 * kv_ / (horizon - end):.4g} with kv = {kv_:g} (the "
                  f"TIRT's settling after the path, 5 kv/kp = {settle:g} s, must end within "
                  f"{MAX_STEPS:g} control periods, {horizon:g} s)")
        _fail("reference.segment_durations", r.segment_durations,
              f"a path that ends, with the TIRT's settling after it (5 kv/kp = {settle:g} s), "
              f"within {MAX_STEPS:g} control periods ({horizon:g} s; it takes "
              f"{end + settle:g} s)")
    if s.duration / T > MAX_STEPS:
        _fail("duration", s.duration, f"<= {MAX_STEPS * T:g} s ({MAX_STEPS:g} control periods)")
    # The box's start and the path within the arms' reach: the design
    # checks (robot/grasp_pose.check_reach), on the arms' kinematics.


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
                       else f"a field of revolute arms of 3 joints" if key.startswith("posture")
                       else "a field of revolute arms")
                out.append(f"{name}.{key} = {getattr(a, key)!r} is ignored: {why}")
    return out
