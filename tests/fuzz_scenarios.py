"""Random scenario edits for the property-based test (test_fuzz.py): every
field of the Scenario schema, values inside and outside its range (huge,
tiny, zero, negative, NaN, inf, wrong types, long lists), as the --set
overrides a user would type, and the worker that runs one draw through the
command line."""

import dataclasses
import io
import json
import math
import random
import contextlib
import signal
import tempfile
import time
import traceback
import typing
from pathlib import Path

from dualarm_drake.scenario.config import Scenario

#: Fields whose values are not YAML scalars or lists of numbers (Drake's
#: ModelDirective), drawn separately or left out.
SKIP = {"arm0.directives", "arm1.directives"}

SCALARS = ["0", "-1", "1", "1e-400", "1e-12", "1e12", "1e308", "-1e308", ".nan", ".inf", "-.inf",
           "abc", "''", "null", "true", "[1, 2]", "{a: 1}", "3.5", "0.001", "1e6", "-0.0"]
WORDS = ["sat", "off", "sign", "free", "locked", "revolute", "prismatic", "point", "hydroelastic",
         "none", "impulse", "step", "sinusoid", "constant", "up", "down", "leader", "truth",
         "clarabel", "osqp", "active_set", "stop", "continue", "sap", "lagged", "similar",
         "''", "nope", "12", "null", "[a]"]


def fields(hint=Scenario, prefix=""):
    """(dotted key, type hint) of every leaf field of the schema."""
    out = []
    for name, h in typing.get_type_hints(hint).items():
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(h):
            out += fields(h, key + ".")
        elif key not in SKIP:
            out.append((key, h))
    return out


def _base(hint):
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if typing.get_origin(hint) is typing.Union else hint


def value_for(hint, rng: random.Random) -> str:
    """A YAML value for a field of type ``hint``: usually of its type, often
    out of its range, sometimes of another type."""
    h = _base(hint)
    if rng.random() < 0.15:
        return rng.choice(SCALARS)
    if typing.get_origin(h) is list:
        inner = typing.get_args(h)[0]
        n = rng.choice([0, 1, 2, 2, 2, 3, 4, 40])
        if typing.get_origin(inner) is list:   # waypoints: a list of pairs
            items = [f"[{_number(rng)}, {_number(rng)}]" for _ in range(n)]
        else:
            items = [_number(rng) for _ in range(n)]
        return "[" + ", ".join(items) + "]"
    if h is bool:
        return rng.choice(["true", "false", "yes", "2", "null"])
    if h is int:
        return rng.choice(["0", "1", "-1", "4294967295", "4294967296", "1.5", "7", "99"])
    if h is str:
        return rng.choice(WORDS)
    return _number(rng)


def _number(rng: random.Random) -> str:
    r = rng.random()
    if r < 0.35:
        return repr(round(rng.uniform(-2.0, 2.0) * 10 ** rng.choice([-3, -1, 0, 0, 1, 2]), 6))
    if r < 0.6:
        return repr(round(rng.uniform(0.0, 5.0), 4))
    return rng.choice(["0", "-1", "1e-400", "1e-12", "1e12", "1e308", "-1e308", ".nan", ".inf",
                       "-.inf", "1e-6", "1e5", "3"])


def draw(index: int, seed: int = 2026) -> typing.List[str]:
    """Draw ``index``: 1 to 3 --set overrides of random fields."""
    rng = random.Random(seed * 100003 + index)
    keys = fields()
    picks = rng.sample(keys, rng.choice([1, 1, 2, 3]))
    return [f"{key}={value_for(hint, rng)}" for key, hint in picks]


class DrawTimeout(Exception):
    """A draw ran past its time bound (a hang)."""


def _timeout(signum, frame):
    raise DrawTimeout("the draw ran past its time bound")


def run_draw(index: int, scenario: str, duration: float, seed: int = 2026,
             max_seconds: float = 60.0) -> dict:
    """Runs draw ``index`` through the command line (in this process, a
    worker of the pool) and reports how it ended: exit code, stderr's
    lines, the summary's status, a traceback if one escaped (a
    DrawTimeout after max_seconds: a hang), wall time."""
    from dualarm_drake.cli import main
    overrides = draw(index, seed)
    argv = ["run", scenario, "--duration", str(duration), "--no-figures"]
    for item in overrides:
        argv += ["--set", item]
    err = io.StringIO()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        record = {"index": index, "overrides": overrides}
        previous = signal.signal(signal.SIGALRM, _timeout)
        signal.setitimer(signal.ITIMER_REAL, max_seconds)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(argv + ["--out", str(out)])
            record["code"] = code
        except BaseException as e:   # what must never happen: say what escaped
            record["code"] = None
            record["traceback"] = "".join(traceback.format_exception(e))[-2000:]
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        summary = out / "summary.json"
        record["summary_status"] = (json.loads(summary.read_text())["status"]
                                    if summary.exists() else None)
        record["out_exists"] = out.exists()
    record["stderr"] = [line for line in err.getvalue().splitlines()
                        if not line.startswith(("[dualarm-sim] ", "dualarm-sim: warning: "))]
    record["wall_time_s"] = time.perf_counter() - start
    return record


def problems(record: dict, max_seconds: float) -> typing.List[str]:
    """What is wrong with a draw's end (an empty list: it ran to a summary,
    or was refused in one line with exit 2 and nothing written)."""
    out = []
    if record.get("error"):
        out.append(f"the worker died: {record['error']}")
        return out
    if record.get("traceback"):
        out.append("a traceback escaped:\n" + record["traceback"])
    code = record.get("code")
    if code == 2:
        if len(record["stderr"]) != 1 or not record["stderr"][0].startswith("dualarm-sim: error: "):
            out.append(f"exit 2 without one error line: {record['stderr']}")
        if record["out_exists"]:
            out.append("exit 2 but the output folder was written")
    elif code in (0, 1):
        if record["summary_status"] not in ("completed", "stopped", "failed"):
            out.append(f"exit {code} without a summary (status {record['summary_status']})")
    elif code is not None:
        out.append(f"exit {code}")
    if record["wall_time_s"] > max_seconds:
        out.append(f"took {record['wall_time_s']:.1f} s (> {max_seconds} s)")
    if any("Traceback" in line for line in record.get("stderr", [])):
        out.append("a traceback on stderr")
    return out
