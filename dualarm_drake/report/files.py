"""Writing a run's folder: log.npz, log.csv, summary.json, figures. Every
file is written to a temporary name and renamed, so a reader never sees a
half-written file (an interrupted write can leave some of a run's files
missing, never a truncated one)."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import tempfile
import typing
from multiprocessing import resource_tracker
from pathlib import Path

import numpy as np

from dualarm_drake.report import plots
# META, atomic_path, log_metadata and save_figure are re-exported: `from
# dualarm_drake.report.files import save_figure` keeps working.
from dualarm_drake.report.common import META, atomic_path, log_metadata, save_figure  # noqa: F401
from dualarm_drake.scenario.config import ScenarioError, record_scenario
from dualarm_drake.robot.description import ARMS, from_directives
from dualarm_drake.robot.joint_limits import file_arm_record

#: Files a run writes; an output folder holding any of them is not
#: overwritten without overwrite=True.
RUN_FILES = ("log.npz", "log.csv", "summary.json", "scenario.yaml",
             "fig5_trajectories.png", "time_histories.png", "joints.png", "animation.gif")
#: Columns of log.csv: the components of a signal by its width, and the
#: signals whose components are named otherwise.
AXES = {2: ("x", "y"), 3: ("x", "y", "theta")}
COMPONENTS = {"f_face0": ("n", "t"), "f_face1": ("n", "t")}


def prepare_out_dir(out_dir: Path, *, overwrite: bool) -> Path:
    """The output folder, made and checked writable before the run
    (ScenarioError, one line, otherwise). An earlier run's files are
    kept unless ``overwrite``; write_run removes them before it writes."""
    out_dir = Path(out_dir)
    existing = [f for f in RUN_FILES if (out_dir / f).exists()]
    if existing and not overwrite:
        raise ScenarioError(
            f"--out {out_dir}: already holds {', '.join(existing)}; pass --overwrite "
            "to replace them, or choose another folder")
    return writable_dir(out_dir)


def writable_dir(out_dir: Path) -> Path:
    """``out_dir``, made if missing and checked writable, or ScenarioError
    (one line) before anything is built or run."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(f"--out {out_dir}: exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass
    except OSError as e:
        raise ScenarioError(f"--out {out_dir}: cannot be written ({e.strerror or e})") from None
    return out_dir


def write_text(path: Path, text: str):
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path, data):
    write_text(path, json.dumps(data, indent=2, default=_json_default, allow_nan=False) + "\n")


def _json_default(o):
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {o!r}")


def finite_or_none(data):
    """JSON has no NaN: a non-finite figure becomes null (never silently a
    number)."""
    if isinstance(data, dict):
        return {k: finite_or_none(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_or_none(v) for v in data]
    if isinstance(data, (float, np.floating)) and not np.isfinite(data):
        return None
    return data


#: The logged signals with one column per task axis x, y, theta.
THREE_AXIS = ("u", "s", "integral", "u_tilde")


def csv_columns(logs: dict):
    """(header names, 2-D array) of every logged signal, one column per
    component: x_ref_x, x_ref_y, u_theta, f_face0_n, tau_0 ... tau_3, t."""
    names, cols = [], []
    for key, arr in logs.items():
        if key.startswith(META):
            continue
        arr = np.asarray(arr, float)
        if arr.ndim == 1:
            names.append(key)
            cols.append(arr[:, None])
        else:
            width = arr.shape[1]
            suffix = COMPONENTS.get(key) or (AXES.get(width) if key in THREE_AXIS or width == 2
                                             else None) or [str(i) for i in range(width)]
            names += [f"{key}_{s}" for s in suffix]
            cols.append(arr)
    return names, np.hstack(cols) if cols else np.zeros((0, 0))


#: Each logged signal's unit, for log.csv's header ("1": a ratio, a flag
#: or a count). A tuple: one per task axis x, y, theta. JOINT, JOINT_RATE
#: and JACOBIAN: arm i's (the signal's last digit) joints' own (m, m/s and
#: 1 on a prismatic arm, rad, rad/s and m/rad for J_c,i(q) on a revolute
#: one); EFFORT: both arms' joint forces one after the other (N, or N m).
JOINT, JOINT_RATE, EFFORT, JACOBIAN = "joint", "joint rate", "effort", "jacobian"
_AXIS_UNITS = {"u": ("m/s^2", "m/s^2", "rad/s^2"), "u_tilde": ("m/s^2", "m/s^2", "rad/s^2"),
               "s": ("m/s", "m/s", "rad/s"), "integral": ("m s", "m s", "rad s")}
UNITS = {
    "t": "s",
    "x_ref": "m", "xd_ref": "m/s", "xdd_ref": "m/s^2", "theta_ref": "rad", "thetad_ref": "rad/s",
    "x_t": "m", "xd_t": "m/s", "theta_t": "rad",
    "x_obj": "m", "xd_obj": "m/s", "theta_obj": "rad", "thetad_obj": "rad/s",
    "x_obj_est": "m", "xd_obj_est": "m/s", "theta_est": "rad",
    "q0": JOINT, "q1": JOINT, "qd0": JOINT_RATE, "qd1": JOINT_RATE, "x_ee0": "m", "x_ee1": "m",
    "f_d": "N", "m_d": "N m", "f_d0": "N", "f_d1": "N", "tau_prime": EFFORT, "tau": EFFORT,
    "f_contact0": "N", "f_contact1": "N", "f_face0": "N", "f_face1": "N",
    "p_contact0": "m", "p_contact1": "m", "m_contact": "N m", "chi": "1",
    **_AXIS_UNITS,
    "active_set": "1", "kkt": "1", "kkt_residual": "1", "feasible": "1", "certified": "1",
    "refined": "1", "case_id": "1",
    "slip0": "m", "slip1": "m", "f_disturbance": "N", "torque_disturbance": "N m",
    "jacobian0": JACOBIAN, "jacobian1": JACOBIAN,
    "orientation_error": "rad", "tracking_error": "m", "tirt_error": "m",
}


def csv_units(logs: dict, kinematics) -> typing.List[str]:
    """The unit of each of csv_columns(logs)'s columns (UNITS; ``kinematics``:
    the two arms', whose joints say JOINT's, JOINT_RATE's, EFFORT's and
    JACOBIAN's); "?" for a signal UNITS lacks (tests/test_commands.py
    checks there is none)."""
    def joints(i, kind):
        linear = kinematics[i].linear
        return {JOINT: "m" if linear else "rad", JOINT_RATE: "m/s" if linear else "rad/s",
                EFFORT: "N" if linear else "N m", JACOBIAN: "1" if linear else "m/rad"}[kind]
    units = []
    for key, arr in logs.items():
        if key.startswith(META):
            continue
        unit, width = UNITS.get(key, "?"), (1 if np.ndim(arr) == 1 else np.shape(arr)[1])
        if isinstance(unit, tuple):
            units += list(unit[:width])
        elif unit == EFFORT:   # arm 0's joints, then arm 1's
            n0 = kinematics[0].num_joints
            units += [joints(0 if c < n0 else 1, unit) for c in range(width)]
        elif unit in (JOINT, JOINT_RATE, JACOBIAN):
            units += [joints(int(key[-1]), unit)] * width
        else:
            units += [unit] * width
    return units


def write_csv(run, path: Path) -> None:
    """log.csv: every logged signal, one column per component, its header
    ``name [unit]`` (``x_obj_x [m]``, csv_units)."""
    names, table = csv_columns(run.logs)
    units = csv_units(run.logs, run.handles.design.kinematics)
    header = ",".join(f"{n} [{u}]" for n, u in zip(names, units))
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=header, comments="", fmt="%.17g")
    write_text(path, buf.getvalue())


def arms_read(run) -> dict:
    """{arm: file_arm_record} of each arm of the run given by a model file
    of the user's (what scenario.yaml records of it)."""
    design = run.handles.design
    return {name: file_arm_record(run.scenario, name, arm.model, arm.kinematics,
                                  design.joint_limits[i])
            for i, (name, arm) in enumerate(zip(ARMS, design.arms))
            if from_directives(run.scenario, name)}


def write_started(out_dir: Path, scenario) -> None:
    """summary.json at a run's start: "interrupted" until the run's own
    replaces it, so that a run whose process ends early (a second Ctrl-C,
    a kill) still says so."""
    write_json(Path(out_dir) / "summary.json", {
        "scenario": scenario.name, "status": "interrupted",
        "reason": "the run started and its process ended before it did", "files": "none"})


#: [sticky, seen]: in a pool worker (make_sigint_sticky), or in a command's
#: main thread while it runs many runs (HeldSigint), a SIGINT seen once
#: holds for good, also one that came between two runs or while a run was
#: being built, before its SigintFlag was in place.
_SIGINT = [False, False]


def make_sigint_sticky() -> None:
    """This process (a pool worker) keeps every SIGINT it sees: from then
    on each SigintFlag is requested, and sigint_seen() is true. The pool's
    processes start with SIGINT blocked (sigint_blocked): one that came
    while they were starting (importing Drake) was held back, and is seen
    here, once they can keep it."""
    _SIGINT[0] = True
    signal.signal(signal.SIGINT, _note_sigint)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _note_sigint(signum=None, frame=None) -> None:
    _SIGINT[1] = True


def sigint_seen() -> bool:
    """Whether this (sticky) process has seen a SIGINT."""
    return _SIGINT[0] and _SIGINT[1]


class HeldSigint:
    """While in the block, this process's main thread keeps every SIGINT
    as a pool worker does (make_sigint_sticky): no KeyboardInterrupt
    anywhere (a record half written, a pool half made), sigint_seen() true
    from the first one on and every SigintFlag requested; the block
    decides where to stop (sweep.run_all, compare's own loop).
    ``forward`` (a callable) is called at each SIGINT, in the handler (it
    tells a pool's workers at once). The state before is restored at the
    block's end. Outside the main thread it does nothing."""

    def __init__(self, forward=None):
        self.forward = forward
        self._previous = None

    def __enter__(self):
        self._saved = list(_SIGINT)
        _SIGINT[:] = [True, False]   # before the handler: a SIGINT in between is kept
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:   # not the main thread
            self._previous = None
            _SIGINT[:] = self._saved
        return self

    def _handle(self, signum, frame):
        _note_sigint()
        if self.forward is not None:
            self.forward()

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            _SIGINT[:] = self._saved


@contextlib.contextmanager
def sigint_blocked():
    """SIGINT blocked in this thread while in the block, and in the
    threads and processes started meanwhile (a spawned pool worker keeps
    it blocked until make_sigint_sticky): a SIGINT meanwhile waits, and is
    delivered when the block ends (the thread's mask before is restored).
    multiprocessing's resource tracker is started first: starting it
    unblocks SIGINT."""
    resource_tracker.ensure_running()
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


class SigintFlag:
    """Turns SIGINT into a flag (``requested``) while in the block: the
    simulator's monitor reads it to end a run at a step boundary, logs
    intact (simulate.py), and write_run holds a Ctrl-C back with it while
    the logs are written (a file half written would be worse than the
    run's end a moment later). Outside the main thread it does nothing.
    In a sticky process (a pool worker, HeldSigint) it is requested once
    the process has seen one, also one seen after the block began, before
    its handler was in place."""

    def __init__(self):
        self._requested = False
        self._previous = None

    @property
    def requested(self) -> bool:
        return self._requested or sigint_seen()

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:   # not the main thread
            self._previous = None
        return self

    def _handle(self, signum, frame):
        self._requested = True
        _note_sigint()

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def write_run(run, out_dir: Path, *, figures: bool = True, csv: bool = False):
    """The run's files in out_dir: summary.json first (the run's end is
    known before its files are), the logs (log.npz, and log.csv with
    ``csv``) and the scenario (a Ctrl-C held back meanwhile), the figures, then summary.json again, last, with
    ``files`` saying how far the writing got ("complete", or
    "logs" when an interrupt came before the figures: KeyboardInterrupt
    is raised then)."""
    out_dir = Path(out_dir)
    # An earlier run's files (--overwrite) go first, once this run has its
    # results: none of them (a figure of other settings, an animation of
    # another motion) may stand beside this run's logs.
    for name in RUN_FILES:
        with contextlib.suppress(FileNotFoundError):
            (out_dir / name).unlink()
    summary = dict(run.summary)
    write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "summary"}))
    with SigintFlag() as deferred:
        with atomic_path(out_dir / "log.npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, **run.logs, **log_metadata(run.scenario, run.handles.design))
        if csv:   # (log.npz holds the same; a 12 s run's CSV is 18-20 MB)
            write_csv(run, out_dir / "log.csv")
        write_text(out_dir / "scenario.yaml", record_scenario(run.scenario, arms_read(run)))
    if deferred.requested:
        write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "logs"}))
        raise KeyboardInterrupt
    if figures:
        try:
            plots.fig5_trajectories(run, out_dir / "fig5_trajectories.png")
            plots.time_histories(run, out_dir / "time_histories.png")
            plots.joints(run, out_dir / "joints.png")
        except KeyboardInterrupt:
            write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "logs"}))
            raise
        except Exception as e:  # a figure must not cost the logs
            summary["figure_error"] = f"{type(e).__name__}: {e}"
    write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "complete"}))
