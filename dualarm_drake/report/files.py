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
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from dualarm_drake.report import plots
# META, atomic_path and save_figure are re-exported: `from
# dualarm_drake.report.files import save_figure` keeps working.
from dualarm_drake.report.common import META, atomic_path, save_figure  # noqa: F401
from dualarm_drake.scenario.config import ScenarioError, dump_scenario
from dualarm_drake.robot.description import MODEL_FILE

#: Files a run writes; an output folder holding any of them is not
#: overwritten without overwrite=True.
RUN_FILES = ("log.npz", "log.csv", "summary.json", "scenario.yaml",
             "fig5_trajectories.png", "time_histories.png", "animation.gif")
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


def log_metadata(scenario, design) -> dict:
    """log.npz's geometry keys (prefixed META), so that a run can be drawn
    from log.npz alone (animate.py):
        meta_arm_base_x (2,) [m]: x of each arm's joint-1 axis (its fingertip at q = 0,
            the design's LinearKinematics b)
        meta_link1_size (2,) [m]: the joint-1 carriage's visual box, x by y (models/dual_arm.sdf)
        meta_fingertip_radius (2,) [m]: arm0, arm1 fingertip radii
        meta_box_size (2,) [m]: the box's width (x) and height (y), object.size
        meta_mu () : the plant's Coulomb friction coefficient contact.mu (eqs 23-24)
    """
    link1 = ET.parse(MODEL_FILE).getroot().find(".//link[@name='arm0_link1']/visual/geometry/box/size")
    extra = {}
    if not all(k.linear for k in design.kinematics):
        # revolute arms (robot/planar_chain.PlanarChain): where their links are
        #   meta_arm_base (2, 2) [m]: each arm's first joint axis
        #   meta_base_angle (2,) [rad]: each chain's direction at q = 0
        #   meta_link_lengths (2, n) [m]
        #   meta_link_offsets (2, n) [rad]: each link's direction at q = 0
        #     relative to base_angle (0 for a generated arm)
        #   meta_joint_signs (2, n): +1 for a joint about +z, -1 about -z
        n = design.kinematics[0].num_joints
        extra = {f"{META}arm_base": np.array([k.base for k in design.kinematics], float),
                 f"{META}base_angle": np.array([k.angle for k in design.kinematics], float),
                 f"{META}link_lengths": np.array([k.lengths for k in design.kinematics], float),
                 f"{META}link_offsets": np.array([k.offsets or (0.0,) * n
                                                  for k in design.kinematics], float),
                 f"{META}joint_signs": np.array([k.signs or (1.0,) * n
                                                 for k in design.kinematics], float)}
    bases = [k.base[0] if not k.linear else k.b[0] for k in design.kinematics]
    return {**extra, f"{META}arm_base_x": np.array(bases, float),
            f"{META}link1_size": np.array(link1.text.split()[:2], float),
            f"{META}fingertip_radius": np.array([scenario.arm0.fingertip_radius,
                                                 scenario.arm1.fingertip_radius], float),
            f"{META}box_size": np.array(scenario.object.size, float),
            f"{META}mu": np.array(scenario.contact.mu, float)}


def write_started(out_dir: Path, scenario) -> None:
    """summary.json at a run's start: "interrupted" until the run's own
    replaces it, so that a run whose process ends early (a second Ctrl-C,
    a kill) still says so."""
    write_json(Path(out_dir) / "summary.json", {
        "scenario": scenario.name, "status": "interrupted",
        "reason": "the run started and its process ended before it did", "files": "none"})


#: [sticky, seen]: in a pool worker (make_sigint_sticky) a SIGINT seen
#: once holds for good, also one that came between two runs or while a
#: run was being built, before its SigintFlag was in place.
_SIGINT = [False, False]


def make_sigint_sticky() -> None:
    """This process (a pool worker) keeps every SIGINT it sees: from then
    on each SigintFlag starts requested, and sigint_seen() is true."""
    _SIGINT[0] = True
    signal.signal(signal.SIGINT, _note_sigint)


def _note_sigint(signum=None, frame=None) -> None:
    _SIGINT[1] = True


def sigint_seen() -> bool:
    """Whether this (sticky) process has seen a SIGINT."""
    return _SIGINT[0] and _SIGINT[1]


class SigintFlag:
    """Turns SIGINT into a flag (``requested``) while in the block: the
    simulator's monitor reads it to end a run at a step boundary, logs
    intact (simulate.py), and write_run holds a Ctrl-C back with it while
    the logs are written (a file half written would be worse than the
    run's end a moment later). Outside the main thread it does nothing.
    In a pool worker it starts requested once the worker has seen one
    (make_sigint_sticky)."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self):
        self.requested = sigint_seen()
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:   # not the main thread
            self._previous = None
        return self

    def _handle(self, signum, frame):
        self.requested = True
        _note_sigint()

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def write_run(run, out_dir: Path, *, figures: bool = True):
    """The run's files in out_dir: summary.json first (the run's end is
    known before its files are), the logs and the scenario (a Ctrl-C held
    back meanwhile), the figures, then summary.json again, last, with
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
        names, table = csv_columns(run.logs)
        buf = io.StringIO()
        np.savetxt(buf, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
        write_text(out_dir / "log.csv", buf.getvalue())
        write_text(out_dir / "scenario.yaml", dump_scenario(run.scenario))
    if deferred.requested:
        write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "logs"}))
        raise KeyboardInterrupt
    if figures:
        try:
            plots.fig5_trajectories(run, out_dir / "fig5_trajectories.png")
            plots.time_histories(run, out_dir / "time_histories.png")
        except KeyboardInterrupt:
            write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "logs"}))
            raise
        except Exception as e:  # a figure must not cost the logs
            summary["figure_error"] = f"{type(e).__name__}: {e}"
    write_json(out_dir / "summary.json", finite_or_none({**summary, "files": "complete"}))
