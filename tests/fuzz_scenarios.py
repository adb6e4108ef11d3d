"""Draws for the property-based test (test_fuzz.py), and the worker that runs
them through the command line.

Every field of the Scenario schema is drawn at least MIN_DRAWS times
(stratified: each field its own draws, not left to chance), in a scenario
where it acts (CONTEXTS: a revolute arm's fields on revolute arms, theta's
on a box free to turn, a disturbance's timing with a disturbance of that
kind):

- an invalid value, which must be refused naming the field (NaN, an
  integer beyond the floats, a word for a number, a list of the wrong
  length, a choice that is none of the allowed words);
- valid extremes: the smallest and the largest value validation accepts
  (probed with validate_scenario, then bisected to its boundary), another
  allowed word, null where the field takes it (FIELDS_A_RUN fields to a
  run);
- a valid value near the scenario's (NOMINAL_A_RUN to a run): every field
  reaches a run;
- for the timing fields, one period, two periods, a long time and the
  longest allowed (the last, whose TIRT walk takes ~50 s, in the slow
  set: cheap), and the magnitudes that overflowed (1e308, 1e-308,
  10**400), given as --set and, for duration, as --duration too.

A drawn duration runs as drawn (at most MAX_DURATION: runs stay cheap);
the other draws run for SHORT seconds. Random edits of one to three
fields add interactions. Every command is drawn (command_draws): its
counts and times at both ends of their ranges and beyond, its grids, the
refusals that depend on the scenario; its valid runs kept tiny.

Each draw must end (problems): in summaries whose status is completed or
stopped (a lost grasp, a monitor's stop: a result for an extreme physical
value), never failed (a non-finite signal, or a solver error, in a
validated scenario: a defect); or refused, exit 2, in one line
("dualarm-sim: error: ...") naming the drawn field when the draw is
invalid, with nothing written in --out; never a traceback, another exit
code, a hang (each draw under a SIGALRM time bound) or a dead worker.
"""

import contextlib
import dataclasses
import functools
import io
import json
import math
import random
import re
import signal
import tempfile
import time
import traceback
import typing
from pathlib import Path

from dualarm_drake.scenario import validation
from dualarm_drake.scenario.cli_types import (MAX_REPEATS, MAX_SAMPLES, MAX_TORQUE,
                                              MAX_WORKERS)
from dualarm_drake.scenario.config import Scenario, ScenarioError, load_scenario

#: The fewest draws of each field.
MIN_DRAWS = 3
#: How many fields' valid extremes share a run, and their values near
#: the scenario's (nominal_value: one draw of each field that reaches a
#: run).
FIELDS_A_RUN, NOMINAL_A_RUN = 6, 10
#: The fast set's valid draws: a TIRT walk of at most this many control
#: periods, a run of at most this many plant steps (cheap).
FAST_WALK, FAST_PLANT_STEPS = 200_000, 20_000
#: The simulated time of a draw that does not draw duration [s].
SHORT = 0.02
#: The longest a drawn duration runs [s] (its larger valid values are
#: refused by validation without running: checked, not run).
MAX_DURATION = 0.5
#: Spelled out: an integer beyond the floats (float() overflows).
HUGE = "1" + "0" * 400
#: Stands for the draw's output folder in its argv (a fresh one per draw).
OUT = "{out}"

#: (field pattern, scenario, --set overrides): the first that matches is
#: where a field is drawn, a scenario where it acts.
CONTEXTS = [
    (r"arm[01]\.(directives|fingertip_frame)", "revolute_urdf", []),
    (r"arm[01]\.(posture_kp|posture_kv)", "revolute_turn", []),
    (r"arm[01]\.(link_lengths|link_masses|link_inertias|base_position|base_angle|elbow)|"
     r"safety\.min_manipulability", "revolute_ramp", []),
    (r"controller\.orientation\.|reference\.orientations|object\.inertia|disturbance\.torque|"
     r"uncertainty\.(disturbance_torque|contact_offset)|distributor\.moment_balance",
     "free_ramp", []),
    (r"disturbance\.force", "paper_ramp", ["disturbance.kind=step"]),
    (r"disturbance\.duration", "paper_ramp", ["disturbance.kind=impulse",
                                               "disturbance.force=[0.5, 0.5]",
                                               "disturbance.duration=0.005"]),
    (r"disturbance\.(frequency|start_time)", "paper_ramp", ["disturbance.kind=sinusoid",
                                                             "disturbance.force=[0.5, 0.5]"]),
    (r"contact\.hydroelastic_modulus", "paper_ramp", ["contact.model=hydroelastic"]),
    (r"contact\.dissipation", "paper_ramp", ["plant.discrete_contact_approximation=lagged"]),
    (r"uncertainty\.", "paper_ramp", ["controller.u_tilde_ub=null", "controller.C=[25, 25]",
                                      "controller.B=[10, 10]"]),
    (r"", "paper_ramp", []),
]

WORDS = ["sat", "off", "sign", "free", "locked", "revolute", "prismatic", "point",
         "hydroelastic", "none", "impulse", "step", "sinusoid", "constant", "up", "down",
         "leader", "pose_sensor", "clarabel", "osqp", "active_set", "stop", "continue", "sap",
         "lagged", "similar"]
#: The magnitudes probed for a number's valid extremes (each signed, and 0).
MAGNITUDES = [1e-300, 1e-30, 1e-12, 1e-6, 1e-3, 0.1, 1.0, 10.0, 1e3, 1e6, 1e12, 1e30, 1e300,
              1.7e308]
#: The magnitudes that overflowed, for the timing fields.
OVERFLOWS = ["1e308", "-1e308", "1e-308", HUGE, "-" + HUGE]

#: The timing fields (drawn at one period, two, the longest allowed, and
#: the OVERFLOWS), and those of them whose valid values at one level (one
#: period, two, ...) share a run.
TIMING = ["duration", "plant.time_step", "controller.control_period", "logging.period",
          "reference.segment_durations", "reference.start_time", "disturbance.start_time",
          "disturbance.duration", "disturbance.frequency", "safety.check_period",
          "contact.relaxation_time"]
SHARED_TIMING = {"logging.period", "safety.check_period", "contact.relaxation_time",
                 "reference.start_time", "reference.segment_durations"}


def fields(hint=Scenario, prefix=""):
    """(dotted key, type hint) of every leaf field of the schema."""
    out = []
    for name, h in typing.get_type_hints(hint).items():
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(h):
            out += fields(h, key + ".")
        else:
            out.append((key, h))
    return out


def _base(hint):
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if typing.get_origin(hint) is typing.Union else hint


def _optional(hint) -> bool:
    return typing.get_origin(hint) is typing.Union and type(None) in typing.get_args(hint)


def context(key):
    """(scenario name, --set overrides) where ``key`` is drawn."""
    for pattern, scenario, overrides in CONTEXTS:
        if re.match(pattern, key):
            return scenario, list(overrides)
    raise AssertionError(key)


def _yaml(value) -> str:
    """A Python value as the YAML text of a --set VALUE."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {math.inf: ".inf", -math.inf: "-.inf"}.get(value, repr(value))
    if isinstance(value, list):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    return str(value)


@dataclasses.dataclass
class Draw:
    """One command line: argv (OUT for its output folder), the fields it
    draws, and the field an invalid draw's refusal must name."""
    argv: list
    fields: list
    kind: str                      # "invalid", "valid", "random", "command"
    names: typing.Optional[str] = None
    out_is_file: bool = False      # animate's --out is a file
    needs_run: bool = False        # animate: a run to animate, made first


def _run_argv(scenario, overrides, duration=None, cli_duration=None):
    argv = ["run", scenario, "--no-figures", "--quiet"]
    if duration is not None:
        argv += ["--set", f"duration={duration}"]
    for item in overrides:
        argv += ["--set", item]
    if cli_duration is not None:
        argv += ["--duration", cli_duration]
    return argv + ["--out", OUT]


# ------------------------------------------------------------ field values


def invalid_value(key, hint, k: int) -> str:
    """The k-th invalid value of field ``key``: refused, naming the field,
    whatever the scenario."""
    h = _base(hint)
    if key == "name":
        return "x" * (validation.MAX_NAME + 1)
    if key == "seed":
        return ["-1", "4294967296", "1.5", HUGE][k % 4]
    if key.endswith(".directives"):
        arm = "left_arm" if key.startswith("arm0") else "right_arm"
        return (f"[{{add_model: {{name: '{arm}::x', file: "
                "'package://dualarm_drake/models/planar_two_link.urdf'}}]")
    if key.endswith(".fingertip_frame"):
        return "''"
    if key == "reference.waypoints":
        return ["[[.nan, 0], [1, 1]]", "[[0, 0]]", "[[0, 0], [1]]"][k % 3]
    if typing.get_origin(h) is list:
        n = 4 if key == "sensors.object_pose_noise" else 2
        return ["[" + ", ".join([".nan"] * n) + "]", "[" + ", ".join(["1"] * 5) + "]",
                "[" + ", ".join([HUGE] * n) + "]"][k % 3]
    if h is bool:
        return ["2", "abc"][k % 2]
    if h is str:
        return ["nope", "12"][k % 2]
    return [".nan", HUGE, "abc", ".inf", "-.inf"][k % 5]


def _with(scenario, key, value):
    """A shallow copy of ``scenario`` with ``key`` = ``value`` (unvalidated;
    the sections along the path copied, the rest shared)."""
    head, _, rest = key.partition(".")
    inner = value if not rest else _with(getattr(scenario, head), rest, value)
    return dataclasses.replace(scenario, **{head: inner})


def _accepts(scenario, key, value) -> bool:
    try:
        validation.validate_scenario(_with(scenario, key, value))
        return True
    except ScenarioError:
        return False


def _bisect(scenario, key, good, bad, make, steps=8):
    """Between an accepted magnitude ``good`` and a refused ``bad`` (log
    scale): the accepted end after ``steps`` halvings, near the boundary."""
    for _ in range(steps):
        mid = math.sqrt(good * bad) if good > 0 and bad > 0 else 0.5 * (good + bad)
        if _accepts(scenario, key, make(mid)):
            good = mid
        else:
            bad = mid
    return good


def valid_extremes(scenario, key, hint) -> list:
    """The values of ``key`` validation accepts in ``scenario`` at the ends
    of its range (Python values): the smallest positive, the largest, the
    most negative (each bisected to the boundary) or 0, null if taken;
    the allowed words of a choice; true and false."""
    h, current = _base(hint), _get(scenario, key)
    out = []
    if _optional(hint) and current is not None and _accepts(scenario, key, None):
        out.append(None)
    if h is bool:
        return out + [v for v in (True, False) if _accepts(scenario, key, v)]
    if h is str:
        return out + [w for w in WORDS if w != current and _accepts(scenario, key, w)]
    if h is int or key.endswith(".directives") or key == "reference.waypoints":
        return out
    n = None
    if typing.get_origin(h) is list:
        n = len(current) if isinstance(current, list) and current else 2
        if key == "reference.orientations":
            n = len(scenario.reference.waypoints)

    def make(v):
        return v if n is None else [v] * n
    signed = sorted({s * m for m in MAGNITUDES for s in (1, -1)} | {0.0})
    accepted = [v for v in signed if _accepts(scenario, key, make(v))]
    if not accepted:
        return out
    positive = [v for v in accepted if v > 0]
    ends = []
    if positive:
        low = positive[0]
        below = [v for v in signed if 0 < v < low]
        ends.append(_bisect(scenario, key, low, below[-1], make) if below else low)
    high = accepted[-1]
    above = [v for v in signed if v > high]
    ends.append(_bisect(scenario, key, high, above[0], make) if above and high > 0 else high)
    if accepted[0] < 0:
        low = accepted[0]
        below = [v for v in signed if v < low]
        ends.append(-_bisect(scenario, key, -low, -below[-1], lambda v: make(-v))
                    if below else low)
    elif accepted[0] == 0.0:
        ends.append(0.0)
    return out + [make(v) for v in dict.fromkeys(ends)]


def _get(scenario, key):
    value = scenario
    for part in key.split("."):
        value = getattr(value, part)
    return value


def nominal_value(scenario, key):
    """A valid value of ``key`` near its value in ``scenario`` (a tenth
    more; 0.01 for a 0; the value itself where neither is accepted, or
    for a word, a flag or a null): the draw that reaches a run."""
    current = _get(scenario, key)

    def near(v):
        if isinstance(v, bool) or not isinstance(v, (int, float, list)):
            return v
        if isinstance(v, list):
            return [near(x) for x in v]
        return 1.1 * v if v else 0.01
    if key in ("seed", "name") or isinstance(current, (bool, str)) or current is None:
        return current
    for value in (near(current), current):
        if _accepts(scenario, key, value):
            return value
    return current


def cheap(scenario, key, value) -> bool:
    """Whether ``key`` = ``value`` costs the fast set little: refused by
    validation, or a TIRT walk (uncertainty.py walks the path and its
    settling at the control period, ~25 us a step in Python) of at most
    FAST_WALK steps and a run of at most FAST_PLANT_STEPS plant steps."""
    s = _with(scenario, key, value)
    try:
        validation.validate_scenario(s)
    except ScenarioError:
        return True
    end, settle, _ = validation.tirt_walk(s)
    walk = (end + settle) / s.control_period()
    return walk <= FAST_WALK and s.duration / s.plant.time_step <= FAST_PLANT_STEPS


def timing_values(scenario, key):
    """(valid, invalid) draws of a timing field, as (value, extra --set
    items[, the field its refusal names]). Valid: one period, two, a long
    time (a twentieth of the longest) and the longest allowed (for
    duration MAX_DURATION: a cheap run). Invalid: beyond the longest,
    between the periods, the OVERFLOWS."""
    dt, T, d = scenario.plant.time_step, scenario.control_period(), scenario.duration
    horizon = validation.MAX_STEPS * T
    _, settle, _ = validation.tirt_walk(scenario)
    slow = ["controller.omega_max=[24, 24]", "controller.orientation.omega_max=24"]
    path = sum(scenario.reference.segment_durations)
    longest_path = horizon - settle - scenario.reference.start_time - T
    longest_wait = horizon - settle - path - T
    MAX_TIME = validation.MAX_TIME
    table = {
        "duration": ([(T, []), (2 * T, []), (MAX_DURATION, [])],
                     [(1.5 * T, []), (horizon * 1.01, [])]),
        "plant.time_step": ([(1e-5, []), (1e-4, []), (2 * dt, []),
                             (validation.MAX_TIME_STEP, slow)],
                            [(validation.MIN_TIME_STEP / 2, []),
                             (validation.MAX_TIME_STEP * 1.1, [])]),
        "controller.control_period": ([(dt, []), (2 * dt, []), (d, slow)],
                                      [(1.5 * dt, []), (d + dt, [], "duration")]),
        "logging.period": ([(T, []), (2 * T, []), (d, [])],
                           [(1.5 * T, []), (d + T, [])]),
        "reference.segment_durations": ([([T], []), ([2 * T], []), ([longest_path / 20], []),
                                         ([longest_path], [])],
                                        [([T / 2], []), ([horizon], [])]),
        "reference.start_time": ([(T, []), (2 * T, []), (longest_wait / 20, []),
                                  (longest_wait, [])],
                                 [(T / 2, []), (horizon, [])]),
        "disturbance.start_time": ([(dt, []), (2 * dt, []), (MAX_TIME, [])],
                                   [(MAX_TIME * 1.01, [])]),
        "disturbance.duration": ([(dt, []), (2 * dt, []), (MAX_TIME, [])],
                                 [(dt / 2, []), (MAX_TIME * 1.01, [])]),
        "disturbance.frequency": ([(1e-300, []), (1.0 / d, []), (0.1 / dt, [])],
                                  [(0.2 / dt, [])]),
        "safety.check_period": ([(dt, []), (2 * dt, []), (MAX_TIME, [])],
                                [(dt / 2, []), (MAX_TIME * 1.01, [])]),
        "contact.relaxation_time": ([(dt, []), (2 * dt, []), (MAX_TIME, [])],
                                    [(MAX_TIME * 1.01, [])]),
    }
    valid, invalid = table[key]
    over = ([f"[{o}]" for o in OVERFLOWS] if key == "reference.segment_durations"
            else OVERFLOWS)
    return valid, invalid + [(o, []) for o in over]


def _special_valid(key):
    """Valid draws of the fields the probing does not reach (lists of
    points, model directives, names, seeds): (--set items, ...)."""
    if key == "name":
        return [["name=''"], ["name=" + "x" * validation.MAX_NAME]]
    if key == "seed":
        return [["seed=0"], ["seed=4294967295"]]
    if key == "reference.waypoints":
        n = validation.MAX_WAYPOINTS   # the most corners, a zig-zag inside the reach
        points = [[0.1 * (i % 2), 0.1 * (i % 2)] for i in range(n)]
        return [["reference.waypoints=[[0, 0], [0, 0]]"],
                [f"reference.waypoints={_yaml(points)}",
                 f"reference.segment_durations={_yaml([0.01] * (n - 1))}"]]
    if key.endswith(".directives"):
        arm, (x, y), rpy = (("left_arm", (-0.3, 0.15), "") if key.startswith("arm0") else
                            ("right_arm", (0.6, 0.15), ", rotation: !Rpy {deg: [0.0, 0.0, 180.0]}"))
        model = Path(validation.PACKAGE_DIR, "models", "planar_two_link.urdf").as_uri()
        return [[f"{key}=[{{add_model: {{name: {arm}, file: '{model}'}}}}, "
                 f"{{add_weld: {{parent: world, child: '{arm}::base', "
                 f"X_PC: {{translation: [{x}, {y}, 0.0]{rpy}}}}}}}, "
                 f"{{add_frame: {{name: '{arm}::spare', X_PF: {{base_frame: '{arm}::tip'}}}}}}]"]]
    return []


@functools.lru_cache(maxsize=None)
def _scenario(name, overrides: tuple):
    return load_scenario(name, list(overrides) + [f"duration={SHORT}"])


def _loads(name, overrides: tuple) -> bool:
    try:
        _scenario(name, overrides)
        return True
    except ScenarioError:
        return False


def _as_text(value) -> str:
    """A drawn Python value as --set VALUE text (a word quoted)."""
    return f"'{value}'" if isinstance(value, str) else _yaml(value)


def field_draws(seed: int, scenarios=None, costly: bool = False) -> typing.List[Draw]:
    """Every field's draws (module docstring): its invalid ones (named in
    the refusal); its valid extremes, FIELDS_A_RUN fields of one context
    to a run; the timing fields' alone. ``scenarios``: replaces the
    context scenario paper_ramp or free_ramp of a field (the slow set's
    other bases). ``costly``: also the valid draws that are not cheap
    (the longest paths, the smallest steps: the slow set)."""
    rng = random.Random(seed)
    invalid, valid, singles, shared = [], {}, [], {}

    def run(name, ctx, items, key, kind, names=None, cli=None):
        duration = None if key == "duration" else SHORT
        return Draw(_run_argv(name, ctx + items, duration, cli), [key], kind, names=names)

    nominal = {}
    for key, hint in fields():
        name, ctx = context(key)
        other = rng.choice(scenarios) if scenarios else None
        if other and name in ("paper_ramp", "free_ramp") and _loads(other, tuple(ctx)):
            name = other
        s = _scenario(name, tuple(ctx))
        invalid.append(run(name, ctx, [f"{key}={invalid_value(key, hint, rng.randrange(60))}"],
                           key, "invalid", names=key))
        if not key.endswith(".directives"):   # (a list of Drake's structs: its own draws)
            nominal.setdefault((name, tuple(ctx)), []).append(
                (key, [f"{key}={_as_text(nominal_value(s, key))}"]))
        if key in TIMING:
            good, bad = timing_values(s, key)
            for level, (value, extra) in enumerate(good):
                if not (costly or cheap(s, key, value)):
                    continue
                text = _as_text(value)
                longest_path = key.startswith("reference.") and level == 3   # (not both)
                if (key in SHARED_TIMING or key.startswith("disturbance.")) and not extra \
                        and not longest_path:
                    shared.setdefault((name, tuple(ctx), level), []).append((key, f"{key}={text}"))
                    continue
                cli = key == "duration" and rng.random() < 0.5   # --duration, or --set
                singles.append(run(name, ctx, extra + ([] if cli else [f"{key}={text}"]), key,
                                  "valid", cli=text if cli else None))
            for value, extra, *names in bad:
                text = value if isinstance(value, str) else _as_text(value)
                cli = key == "duration" and rng.random() < 0.5
                singles.append(run(name, ctx, extra + ([] if cli else [f"{key}={text}"]), key,
                                  "invalid", names=(names or [key])[0],
                                  cli=text if cli else None))
            continue
        if key.endswith(".directives"):   # a model of one's own: a run of its own
            singles += [run(name, ctx, items, key, "valid") for items in _special_valid(key)]
            continue
        values = [v for v in valid_extremes(s, key, hint) if costly or cheap(s, key, v)]
        items = [[f"{key}={_as_text(v)}"] for v in values] + _special_valid(key)
        if len(items) > 3:   # the ends first, then one of the rest
            items = items[:2] + rng.sample(items[2:], 1)
        for extra in items:
            valid.setdefault((name, tuple(ctx)), []).append((key, extra))
    for (name, ctx, _), entries in shared.items():
        singles.append(Draw(_run_argv(name, list(ctx) + [item for _, item in entries], SHORT),
                           [key for key, _ in entries], "valid"))
    combos = []
    for groups, size in ((valid, FIELDS_A_RUN), (nominal, NOMINAL_A_RUN)):
        for (name, ctx), entries in groups.items():
            rng.shuffle(entries)
            while entries:   # ``size`` fields to a run, each once
                group, rest = [], []
                for key, extra in entries:
                    (group if len(group) < size and key not in [g[0] for g in group]
                     else rest).append((key, extra))
                entries = rest
                combos.append(Draw(_run_argv(name, list(ctx) + [i for _, e in group for i in e],
                                             SHORT), [g[0] for g in group], "valid"))
    drawn = {key: 0 for key, _ in fields()}
    for d in invalid + singles + combos:
        for key in d.fields:
            drawn[key] += 1
    for key, hint in fields():   # at least MIN_DRAWS each: more invalid ones
        name, ctx = context(key)
        for j in range(MIN_DRAWS - drawn[key]):
            invalid.append(run(name, ctx, [
                f"{key}={invalid_value(key, hint, rng.randrange(60) + j)}"], key, "invalid",
                names=key))
    return invalid + singles + combos


# ------------------------------------------------------- random and commands


def _random_value(hint, rng: random.Random) -> str:
    """A YAML value for a field of type ``hint``: usually of its type, often
    out of its range, sometimes of another type."""
    h = _base(hint)
    if rng.random() < 0.15:
        return rng.choice(["0", "-1", "1", "1e-400", "1e308", "-1e308", ".nan", ".inf", "abc",
                           "''", "null", "true", "[1, 2]", "{a: 1}", "3.5", HUGE])
    if typing.get_origin(h) is list:
        inner = typing.get_args(h)[0]
        n = rng.choice([0, 1, 2, 2, 2, 3, 4, 40])
        if typing.get_origin(inner) is list:
            return "[" + ", ".join(f"[{_number(rng)}, {_number(rng)}]" for _ in range(n)) + "]"
        if dataclasses.is_dataclass(inner) or inner.__name__ == "ModelDirective":
            return "[]"
        return "[" + ", ".join(_number(rng) for _ in range(n)) + "]"
    if h is bool:
        return rng.choice(["true", "false", "2", "null"])
    if h is int:
        return rng.choice(["0", "1", "-1", "4294967295", "4294967296", "1.5", "7"])
    if h is str:
        return rng.choice(WORDS + ["''", "nope", "12", "null"])
    return _number(rng)


def _number(rng: random.Random) -> str:
    r = rng.random()
    if r < 0.35:
        return repr(round(rng.uniform(-2.0, 2.0) * 10 ** rng.choice([-3, -1, 0, 0, 1, 2]), 6))
    if r < 0.6:
        return repr(round(rng.uniform(0.0, 5.0), 4))
    return rng.choice(["0", "-1", "1e-400", "1e-12", "1e12", "1e308", "-1e308", ".nan", ".inf",
                       "-.inf", "1e-6", "1e5", "3", "1e-308", HUGE])


def random_draws(n: int, seed: int, scenarios=("paper_ramp",)) -> typing.List[Draw]:
    """n draws of one to three random fields at random values (the
    interactions the stratified draws leave out)."""
    rng = random.Random(seed * 7919 + 1)
    keys = fields()
    out = []
    for _ in range(n):
        picks = rng.sample(keys, rng.choice([1, 2, 2, 3]))
        items = [f"{key}={_random_value(hint, rng)}" for key, hint in picks]
        out.append(Draw(_run_argv(rng.choice(scenarios), items, SHORT), [k for k, _ in picks],
                        "random"))
    return out


def _cmd(argv, kind="command", names=None, **kw):
    return Draw(list(argv), [argv[0]], kind, names=names, **kw)


def command_draws(costly: bool = False) -> typing.List[Draw]:
    """Every command: its counts and times beyond their ranges (refused
    at parsing, one line naming the option), the refusals that depend on
    the scenario (before anything is written), and tiny runs at the ends
    of the ranges; ``costly``: instead, the costlier runs (the slow set:
    a pool of the most workers, two-worker pools, a root locus, bench)."""
    if costly:
        return _costly_command_draws()
    q, d = ["--quiet"], ["--duration", "0.01"]
    out = []
    for v in ["0", str(MAX_SAMPLES + 1), "abc", HUGE, "-3"]:
        out.append(_cmd(["sweep", "--samples", v, "--out", OUT, *q], names="--samples"))
    for v in ["0", str(MAX_WORKERS + 1), "1.5"]:
        for c in (["sweep", "--samples", "1"], ["compare"], ["stability"],
                  ["envelope", "--x", "contact.mu=0.4:0.6:2", "--y", "object.mass=1:2:2"]):
            out.append(_cmd([*c, "--workers", v, "--out", OUT, *q], names="--workers"))
    for v in ["0", "-1", ".nan", "inf", "1e308", HUGE]:
        out.append(_cmd(["compare", "--tradeoff", "--tradeoff-duration", v, "--out", OUT, *q],
                        names="--tradeoff-duration"))
        out.append(_cmd(["stability", "--at", v, "--out", OUT, *q], names="--at"))
    for v in ["0", "nan", str(10 * MAX_TORQUE)]:
        out.append(_cmd(["stability", "--impulse", v, "--out", OUT, *q], names="--impulse"))
    for v in ["0", "-1", str(MAX_REPEATS + 1)]:
        out.append(_cmd(["bench", "--repeats", v, "--out", OUT, *q], names="--repeats"))
    for flag, values in (("--fps", ["0", "0.5", "101", "nan", "inf"]),
                         ("--speed", ["0", "1e-4", "1e4", "-1"])):
        for v in values:
            out.append(_cmd(["animate", "missing_run", flag, v, "--out", OUT + "/a.gif", *q],
                            names=flag, out_is_file=True))
    for grid in ["contact.mu=0.4:0.6:1", "contact.mu=0.4:0.6:51", "contact.mu=.nan:1:2",
                 "contact.mu=0:1:abc", f"contact.mu=0:1:{HUGE}", "contact.mu", "nosuch.key=0:1:2",
                 "seed=0:1:2", "reference.waypoints=0:1:2"]:
        out.append(_cmd(["envelope", "--x", grid, "--y", "object.mass=1:2:2", "--out", OUT, *q,
                         *d]))
        out.append(_cmd(["stability", "--sweep", grid, "--out", OUT, *q]))
    for argv in (["run", "paper_ramp", "--duration", v, "--out", OUT, *q]
                 for v in ["1e308", "-1e308", "1e-308", HUGE, "-" + HUGE, "nan", "inf", "0.0015"]):
        out.append(_cmd(argv, names="duration"))
    # refusals that depend on the scenario: before anything is written
    out += [
        _cmd(["stability", "--at", "0.0015", "--out", OUT, *q]),   # not a logged sample
        _cmd(["stability", "--at", "3000", "--out", OUT, *q]),     # beyond MAX_STEPS periods
        _cmd(["stability", "paper_ramp", "--at", "0.01", "--impulse", "--out", OUT, *q]),
        _cmd(["compare", "--tradeoff", "--tradeoff-duration", "0.0015", *d, "--out", OUT, *q]),
        _cmd(["sweep", "--samples", "2", "--set", "seed=4294967295", "--out", OUT, *q]),
        _cmd(["bench", "--duration", "0.0015", "--out", OUT, *q]),
        _cmd(["diagram", "--set", "object.mass=-1", "--out", OUT, *q], names="object.mass"),
        _cmd(["scenarios", "--show", "nope"]),
        *[_cmd(["diagram", "--depth", v, "--out", OUT, *q]) for v in ["0", "-1", "abc", HUGE]],
        *[_cmd(["lcm-hub", *args, "--quiet"]) for args in (
            ["--port", "-1"], ["--port", "65536"], ["--port", HUGE], ["--duration", "0"],
            ["--duration", "nan"], ["--max-message-bytes", "0"], ["--host", "nowhere"])],
        _cmd(["run", "paper_ramp", "--set", "object.mass", "--out", OUT, *q]),
    ]
    # tiny runs at the ends of the ranges (compare's and stability's: costly)
    out += [
        _cmd(["diagram", "paper_ramp", "--out", OUT, *q]),
        _cmd(["diagram", "paper_ramp", "--depth", "1", "--out", OUT, *q]),
        _cmd(["scenarios"]),
        _cmd(["scenarios", "--show", "paper_ramp"]),
        _cmd(["lcm-hub", "--port", "0", "--duration", "0.05", "--quiet"]),
        _cmd(["animate", OUT + "/run", "--fps", "1", "--speed", "1000", "--out",
              OUT + "/a.gif", *q], out_is_file=True, needs_run=True),
    ]
    return out


def _costly_command_draws() -> typing.List[Draw]:
    q, d = ["--quiet"], ["--duration", "0.01"]
    return [
            _cmd(["compare", "paper_ramp", *d, "--no-figures", "--out", OUT, *q]),
            _cmd(["stability", "free_ramp", "--at", "0.002", "--out", OUT, *q]),
            _cmd(["sweep", "--samples", "1", "--workers", str(MAX_WORKERS), *d, "--out", OUT,
                  *q]),
            _cmd(["sweep", "--samples", "3", "--workers", "2", *d, "--out", OUT, *q]),
            _cmd(["envelope", "paper_ramp", "--x", "contact.mu=0.3:0.6:2", "--y",
                  "object.mass=0.5:2:2", "--workers", "2", *d, "--out", OUT, *q]),
            _cmd(["compare", "paper_ramp", "--tradeoff", "--tradeoff-duration", "0.01",
                  "--workers", "2", *d, "--no-figures", "--out", OUT, *q]),
            _cmd(["stability", "free_ramp", "--at", "0.001", "--sweep",
                  "contact.mu=0.4:0.6:2", "--out", OUT, *q]),
            _cmd(["bench", "paper_ramp", "--repeats", "1", "--duration", "0.04", "--no-sweep",
                  "--no-memory", "--out", OUT, *q]),
            _cmd(["animate", OUT + "/run", "--fps", "100", "--speed", "1", "--out",
                  OUT + "/a.gif", *q], out_is_file=True, needs_run=True),
    ]


# ------------------------------------------------------------------ worker


class DrawTimeout(Exception):
    """A draw ran past its time bound (a hang)."""


def _timeout(signum, frame):
    raise DrawTimeout("the draw ran past its time bound")


def _statuses(folder: Path) -> list:
    """The status of every run summary.json under ``folder``."""
    out = []
    for path in sorted(folder.rglob("summary.json")) if folder.is_dir() else []:
        with contextlib.suppress(ValueError, KeyError, OSError):
            summary = json.loads(path.read_text())
            out.append((str(path.relative_to(folder)), summary["status"], summary.get("reason")))
    return out


def run_draw(draw: Draw, max_seconds: float = 60.0) -> dict:
    """Runs ``draw`` through the command line (in this process, a worker of
    the pool) and reports how it ended: exit code, stderr's lines, the
    runs' statuses, whether --out was written, a traceback if one escaped
    (a DrawTimeout after max_seconds: a hang), wall time."""
    from dualarm_drake.cli import main
    err = io.StringIO()
    start = time.perf_counter()
    record = {"argv": draw.argv, "fields": draw.fields, "kind": draw.kind, "names": draw.names}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "out"
        argv = [a.replace(OUT, str(base)) for a in draw.argv]
        out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None
        previous = signal.signal(signal.SIGALRM, _timeout)
        signal.setitimer(signal.ITIMER_REAL, max_seconds)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                if draw.needs_run:
                    made = main(["run", "paper_ramp", "--duration", "0.02", "--no-figures",
                                 "--quiet", "--out", str(base / "run")])
                    assert made == 0, f"the run to animate exited {made}"
                    err.truncate(0)
                    err.seek(0)
                before = (sorted(p.name for p in base.iterdir()) if base.is_dir() else [])
                code = main(argv)
            record["code"] = code
        except BaseException as e:   # what must never happen: say what escaped
            record["code"] = None
            record["traceback"] = "".join(traceback.format_exception(e))[-2000:]
            before = []
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        record["statuses"] = _statuses(base)
        record["out_written"] = out is not None and out.exists() and (
            not out.is_dir() or sorted(p.name for p in out.iterdir()) != before)
    record["stderr"] = [line for line in err.getvalue().splitlines()
                        if not line.startswith(("[dualarm-sim] ", "dualarm-sim: warning: "))]
    record["wall_time_s"] = time.perf_counter() - start
    return record


def run_draws(draws: typing.Sequence[Draw], max_seconds: float = 60.0) -> list:
    """run_draw of each draw, in this process (a work item of the pool
    that holds several refusals, which build no system: fewer items, fewer
    fresh pools)."""
    return [run_draw(d, max_seconds) for d in draws]


#: How many refusals (invalid draws, refused at validation or parsing:
#: no system built, nothing to collect) share a work item of the pool.
REFUSALS_AN_ITEM = 20


def work_items(draws: typing.Sequence[Draw]) -> typing.List[list]:
    """The draws as the pool's work items for run_draws: the refusals
    REFUSALS_AN_ITEM to an item, each run alone (its LeafSystems are not
    collected: the pool's recycling counts them)."""
    refusals = [d for d in draws if d.kind == "invalid" or d.names and d.kind == "command"]
    runs = [d for d in draws if not (d.kind == "invalid" or d.names and d.kind == "command")]
    return ([refusals[i:i + REFUSALS_AN_ITEM] for i in range(0, len(refusals), REFUSALS_AN_ITEM)]
            + [[d] for d in runs])


def problems(record: dict, max_seconds: float) -> typing.List[str]:
    """What is wrong with a draw's end (an empty list: the module
    docstring's contract held)."""
    out = []
    if record.get("error"):
        return [f"the worker died: {record['error']}"]
    if record.get("traceback"):
        out.append("a traceback escaped:\n" + record["traceback"])
    code = record.get("code")
    if code == 2:
        lines = record["stderr"]
        if len(lines) != 1 or not lines[0].startswith("dualarm-sim: error: "):
            out.append(f"exit 2 without one error line: {lines}")
        elif record.get("names") and record["names"] not in lines[0]:
            out.append(f"refused without naming {record['names']}: {lines[0]}")
        if record["out_written"]:
            out.append("exit 2 but --out was written")
    elif code in (0, 1):
        if record.get("kind") == "invalid":
            out.append(f"an invalid {record['names']} was not refused (exit {code})")
        if record["argv"][0] == "run" and not record["statuses"]:
            out.append(f"exit {code} without a summary")
        failed = [f"{p}: {s} ({why})" for p, s, why in record["statuses"]
                  if s not in ("completed", "stopped")]
        if failed:
            out.append(f"a run ended {failed} (failed: a non-finite signal or a solver error "
                       "in a validated scenario)")
    elif code is not None:
        out.append(f"exit {code}: {record['stderr'][-3:]}")
    if record["wall_time_s"] > max_seconds:
        out.append(f"took {record['wall_time_s']:.1f} s (> {max_seconds} s)")
    if any("Traceback" in line for line in record.get("stderr", [])):
        out.append("a traceback on stderr")
    return out


def tally(records) -> dict:
    """Per field: {"drawn", "ran", "refused"} over the records."""
    out = {key: {"drawn": 0, "ran": 0, "refused": 0} for key, _ in fields()}
    for r in records:
        for key in r.get("fields", []):
            if key in out:
                out[key]["drawn"] += 1
                out[key]["ran" if r.get("code") in (0, 1) else "refused"] += 1
    return out
