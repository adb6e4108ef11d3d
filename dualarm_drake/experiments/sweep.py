"""Seeded Monte Carlo over a scenario's uncertainty bounds, locally or on a dask cluster.

``dualarm-sim sweep SCENARIO --samples N --out DIR [--workers K]
[--scheduler ADDRESS]`` runs N copies of the scenario, each with a true
plant drawn within the bounds the controller is told about
(scenario.uncertainty, the bounds behind ut_ub of eq 92,
dualarm_drake.controller.uncertainty), and checks what the robust controller of
section 6 promises: the error stays small, the grasp holds, nothing turns
NaN.

Sampling. Sample i runs with seed = scenario.seed + i (the seed of the
sensors' noise) and draws its plant from numpy.random.default_rng(
(scenario.seed, i)), always in this order, so that sample i is the same
plant whatever N, the worker count or the executor:

- the box's true mass object.mass, uniform in [m^0/(1+eps0), m^0/(1-eps0)],
  with m^0 = the controller's model (controller.model_object_mass, kept
  fixed) and eps0 = uncertainty.object_mass_error. That is exactly the set
  |m^0 - m0| <= eps0 m0 that uncertainty.py's bound admits (a range
  m^0 (1 +- eps0) would not be: m^0 (1 - eps0) breaks it);
- each arm's arm*.model_mass_scale (the model's masses over the true ones),
  uniform in 1 +- uncertainty.arm_mass_error: |H^_i - H_i| <= eps_a H_i;
- the disturbance force disturbance.force, each component uniform in
  +-uncertainty.disturbance_force. A scenario without a disturbance
  (kind none) gets a constant one; a step, sinusoid or impulse keeps its
  time profile with the drawn amplitude;
- each arm's viscous joint friction arm*.joint_damping, uniform in
  [0, uncertainty.joint_friction / (1.5 v)], v the path's largest speed
  along an axis: the friction force d |qd| stays within the bound for
  joint speeds up to 1.5 v (the TIRT's velocity overshoots a velocity step
  of the path by exp(-2) = 13.5 % when critically damped);
- for a box free to turn, the disturbance torque disturbance.torque,
  uniform in +-uncertainty.disturbance_torque, with the force's profile.
  With object.inertia given, it scales with the drawn mass (a box of the
  same shape), so that the controller's model inertia stays the scenario's.

A zero bound draws the nominal value. Everything else (the controller, the
sensors' noise levels) is the scenario's; a computed ut_ub is each sample's
own, from the arms' model it draws (sweep.json's u_tilde_ub_range).

Execution. Each sample is one call of :func:`run_sample`, a top-level
function of plain data (the scenario as YAML text and the sample index),
submitted to a concurrent.futures executor: a ProcessPoolExecutor of
--workers processes (spawned, each imports Drake once), or, with
--scheduler, ``dask.distributed.Client(ADDRESS).get_executor()`` (the
``cluster`` extra). A run keeps no logs or figures (simulate(out_dir=None,
figures=False)); its record, the summary plus the sampled parameters, is
written to DIR/runs/<i>.json (atomically) as soon as it finishes; with a
local pool the worker writes a record there already as the sample starts
(STARTED_ERROR, "error_kind": "executor"), which the sample's own
replaces. A sample that raises is recorded there with its "error" and the
others go on. A Ctrl-C (run_all) starts no more samples; each one begun
is recorded, interrupted (its summary says so, at which t and why) or at
its end. Running the command again skips the samples already recorded (a
larger N extends the sweep), retrying the interrupted ones and those the
executor lost (a crashed or killed worker, "error_kind": "executor");
--retry-failed retries every error.
DIR/sweep.json aggregates the N samples; DIR/sweep_hist.png shows their
distribution.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import multiprocessing
import os
import signal
import sys
import time
import traceback
import typing
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # as report.plots: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from dualarm_drake.report import files as outputs  # noqa: E402
from dualarm_drake.report.progress import Progress, note  # noqa: E402
from dualarm_drake.scenario.cli_types import SAMPLES, WORKERS  # noqa: E402
from dualarm_drake.scenario.config import (Scenario, ScenarioError, dump_scenario,  # noqa: E402
                                           load_scenario, replace, scenario_from_yaml)
from dualarm_drake.simulation.diagram import design_for  # noqa: E402
from dualarm_drake.simulation.simulate import simulate  # noqa: E402

#: The margin on the path's speed used to bound the joint damping (module
#: docstring).
SPEED_MARGIN = 1.5
#: Logged signals allowed to hold NaN: chi is undefined where F is
#: singular, and the distributor's statistics use NaN for "not yet"
#: (kkt_residual_max before the first feasible step, the infeasible times
#: before the first infeasible one); u_tilde is undefined in its last row
#: (no next state) and between samples further apart than the control
#: period (metrics.realized_perturbation); a relaxed (infeasible) step has
#: no KKT certificate (kkt, kkt_residual: NaN).
NAN_ALLOWED_LOGS = ("chi", "meta_statistics", "u_tilde", "kkt", "kkt_residual")
#: Summary fields the aggregate reports the worst sample of.
WORST_FIELDS = ("tracking_error_ss_max", "tirt_error_ss_max", "slip_max", "chatter_index")
#: Samples a local worker process runs before it is replaced by a fresh
#: one: a process that has built and run many diagrams keeps ~2 MB more
#: per run (measured: 200 -> 390 MB over 100 runs), and a fresh process
#: costs ~2 s of imports.
MAX_TASKS_PER_CHILD = 25
#: Executor failures (not the sample's fault): retried on the next run.
EXECUTOR_ERRORS = ("BrokenProcessPool", "BrokenExecutor", "CancelledError", "KilledWorker",
                   "CommClosedError", "FutureCancelledError")


#: A sample's record while it runs (sweep: written by its worker as it
#: starts): what stays when its process ends before the sample does.
STARTED_ERROR = "the sample started and its process ended before it did (killed?)"


class MissingDependency(ImportError):
    """An optional dependency (dask.distributed) is not installed."""


class ExecutorError(RuntimeError):
    """The executor cannot be had (e.g. no scheduler at the address)."""


# ------------------------------------------------------------- sampling


def draw_sample(scenario: Scenario, index: int) -> typing.Tuple[Scenario, dict]:
    """Sample ``index``'s scenario and its drawn parameters (module docstring)."""
    rng = np.random.default_rng((scenario.seed, index))
    u = scenario.uncertainty
    m_model = scenario.model_object_mass()
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    mass = rng.uniform(m_model / (1.0 + eps0), m_model / (1.0 - eps0))
    scales = rng.uniform(1.0 - eps_a, 1.0 + eps_a, size=2)
    F = np.asarray(u.disturbance_force, float)
    force = rng.uniform(-F, F)
    r = scenario.reference
    speed = float(np.max(np.abs(np.diff(np.asarray(r.waypoints, float), axis=0)
                                / np.asarray(r.segment_durations, float)[:, None])))
    d_max = u.joint_friction / (SPEED_MARGIN * speed) if speed > 0 else 0.0
    damping = rng.uniform(0.0, d_max, size=2)
    torque = rng.uniform(-u.disturbance_torque, u.disturbance_torque)
    kind = scenario.disturbance.kind if scenario.disturbance.kind != "none" else "constant"
    params = {
        "seed": scenario.seed + index,
        "object.mass": float(mass),
        "controller.model_object_mass": float(m_model),
        "arm0.model_mass_scale": float(scales[0]),
        "arm1.model_mass_scale": float(scales[1]),
        "disturbance.kind": kind,
        "disturbance.force": [float(f) for f in force],
        "arm0.joint_damping": float(damping[0]),
        "arm1.joint_damping": float(damping[1]),
    }
    if scenario.object.rotation == "free":
        params["disturbance.torque"] = float(torque)
    if scenario.object.inertia is not None:
        # The true inertia scales with the drawn mass (a box of the same
        # shape), so the controller's model (design: I0_hat = I0 m^0 / m0)
        # stays what the scenario says.
        params["object.inertia"] = float(scenario.object.inertia * mass / scenario.object.mass)
    return replace(scenario, **params), params


def _nonfinite(data, path=""):
    """Dotted paths of the non-finite numbers in nested dicts and lists."""
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _nonfinite(v, f"{path}.{k}" if path else k)]
    if isinstance(data, (list, tuple)):
        return [p for i, v in enumerate(data) for p in _nonfinite(v, f"{path}[{i}]")]
    if isinstance(data, (float, np.floating)) and not math.isfinite(data):
        return [path]
    return []


def run_sample(scenario_yaml: str, index: int) -> dict:
    """Draws and simulates sample ``index`` of the scenario given as YAML
    text; returns its record: index, seed, parameters and summary, with
    the summary's non-finite fields (``nonfinite``, written as null) and
    the logged signals holding a non-finite value (``nonfinite_logs``). A
    run that raises returns a record with "error" and "traceback" instead
    of a summary. Plain data in and out: a process pool or a dask worker
    can run it."""
    start = time.perf_counter()
    record = {"index": index}
    try:
        base = scenario_from_yaml(scenario_yaml)
        record["seed"] = base.seed + index
        scenario, record["parameters"] = draw_sample(base, index)
        run = simulate(scenario=scenario, out_dir=None, figures=False)
        record["nonfinite"] = _nonfinite(run.summary)
        record["nonfinite_logs"] = sorted(
            k for k, v in run.logs.items()
            if k not in NAN_ALLOWED_LOGS and not np.all(np.isfinite(np.asarray(v, float))))
        record["summary"] = outputs.finite_or_none(run.summary)
    except Exception as e:  # recorded, the sweep goes on
        record["error"] = f"{type(e).__name__}: {e}"
        record["error_kind"] = "run"
        record["traceback"] = traceback.format_exc()
    record["wall_time_s"] = time.perf_counter() - start
    return record


# ------------------------------------------------------------- executors


def _worker_init():
    """A pool worker keeps every SIGINT it sees (files.make_sigint_sticky),
    also one that came while it was starting: its run ends interrupted,
    and it starts nothing more (_guarded)."""
    outputs.make_sigint_sticky()


#: What a work item that never started returns (its worker had seen a
#: SIGINT): run_all neither keeps nor reports it.
NOT_STARTED = {"error": "interrupted before it started", "error_kind": "not_started"}
#: How often run_all's loop looks for a SIGINT while it waits for the
#: pool [s]: the longest a Ctrl-C waits before the queued items are
#: cancelled (the workers are told at once, HeldSigint's forward).
POLL_S = 0.2


def interrupted(result) -> bool:
    """Whether a work item's result says its run was interrupted (a run's
    summary, a sweep record, an envelope cell), or that it never started
    for a SIGINT."""
    if not isinstance(result, dict):
        return False
    return ("interrupted" in (result.get("status"), result.get("outcome"),
                              result.get("error_kind"))
            or result.get("error_kind") == NOT_STARTED["error_kind"]
            or (result.get("summary") or {}).get("status") == "interrupted")


def _guarded(work, started, *item):
    """work(*item) in a pool worker, unless the worker has seen a SIGINT:
    then nothing starts (NOT_STARTED). ``started``, when given, is a
    (path, record) written first, so that an item begun leaves its trace
    also when its process ends before it does (sweep's runs/<i>.json;
    the parent replaces it with the item's result)."""
    if outputs.sigint_seen():
        return dict(NOT_STARTED)
    if started is not None:
        outputs.write_json(Path(started[0]), started[1])
    try:
        return work(*item)
    except KeyboardInterrupt:   # a run the interrupt ended, re-raised (write_run)
        return {"error": "interrupted", "error_kind": "interrupted"}


def _interrupt_workers(executor) -> None:
    """SIGINT to a local pool's worker processes (a signal sent to this
    process alone does not reach them), so that their runs end
    interrupted and they start nothing more."""
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, AttributeError):
            os.kill(process.pid, signal.SIGINT)


def make_executor(workers: int, scheduler: typing.Optional[str] = None):
    """(executor, description, worker count, close()) of a local process
    pool, or of the dask.distributed cluster at ``scheduler``."""
    if scheduler is None:
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init)
        return (pool, f"ProcessPoolExecutor(max_workers={workers})", workers,
                lambda: pool.shutdown(wait=True, cancel_futures=True))
    try:
        from dask.distributed import Client
    except ImportError as e:
        raise MissingDependency(
            f"--scheduler needs dask.distributed, which is not installed ({e}); install the "
            "project's 'cluster' extra: pip install -e .[cluster]") from None
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as e:
        raise ExecutorError(f"--scheduler {scheduler}: cannot connect ({e})") from None
    executor = client.get_executor(pure=False)
    n = int(sum(client.nthreads().values()))

    def close():
        executor.shutdown(wait=True)
        client.close()
    return executor, f"dask.distributed {scheduler}", n, close


def _error_kind(exc: BaseException) -> str:
    return "executor" if type(exc).__name__ in EXECUTOR_ERRORS else "run"


def _describe(result) -> str:
    """A finished item's end in a progress line: its error, outcome or
    status."""
    if not isinstance(result, dict):
        return "done"
    return str(result.get("error") or result.get("outcome") or result.get("status")
               or (result.get("summary") or {}).get("status") or "done")


def run_all(work: typing.Callable, items: typing.Sequence[tuple], *, workers: int = 1,
            scheduler: typing.Optional[str] = None, progress: typing.Optional[str] = None,
            on_result: typing.Optional[typing.Callable] = None,
            labels: typing.Optional[typing.Sequence[str]] = None,
            started: typing.Optional[typing.Sequence[tuple]] = None) -> list:
    """work(*item) for every item on make_executor's pool, in order. A
    local pool is replaced by a fresh one every MAX_TASKS_PER_CHILD items
    per worker (not with max_tasks_per_child: on Python 3.11 a pool that
    has to replace its workers can hang, as one did here after its 50th
    sample; and Python LeafSystems are not collected there, drake#23930).
    An item whose work raises gets {"error": ..., "error_kind": ...}.
    on_result(index, result) is called as each finishes; ``progress``
    (a label) prints a line per item on stderr, naming it by ``labels``
    (default "item <n>") and its end. ``started`` (local pools only) gives
    per item a (path, record) its worker writes when the item starts
    (_guarded). Returns (results, description, worker count).

    A Ctrl-C (SIGINT, to this process or its process group) at any moment
    starts nothing more: this process holds it (files.HeldSigint, no
    KeyboardInterrupt while a record is written or a pool made) and
    forwards it to the workers, whose runs end interrupted (their
    summaries say so) and which start no queued item (NOT_STARTED: no
    result, no on_result); every item begun is waited for and reported,
    then KeyboardInterrupt is raised. A pool's processes start with SIGINT
    blocked (files.sigint_blocked): one that comes while they import Drake
    is kept, not a KeyboardInterrupt that would break the pool. The same
    when a worker's run was interrupted by a signal this process did not
    get."""
    results = [None] * len(items)
    batch = len(items) if scheduler is not None else MAX_TASKS_PER_CHILD * workers
    description, n_workers = "none (nothing to run)", 0
    meter = Progress(progress, len(items)) if progress else None
    done = 0
    pool = [None]   # the executor the SIGINT is forwarded to

    def finish(i, future):
        nonlocal done
        try:
            result = future.result()
        except KeyboardInterrupt:
            result = {"error": "interrupted", "error_kind": "interrupted"}
        except Exception as e:
            result = {"error": f"{type(e).__name__}: {e}", "error_kind": _error_kind(e)}
        if result == NOT_STARTED:
            return result
        done += 1
        results[i] = result
        if on_result is not None:
            on_result(i, result)
        if meter is not None:
            name = labels[i] if labels is not None else f"item {i + 1}"
            meter.update(done, f"{name}: {_describe(result)}", force=True)
        return result

    def forward():
        if pool[0] is not None:
            _interrupt_workers(pool[0])

    stop = False
    try:
        with outputs.HeldSigint(forward=forward if scheduler is None else None):
            for first in range(0, len(items), batch):
                if outputs.sigint_seen():
                    stop = True
                    break
                futures = {}
                if meter is not None:   # what the lines say until an item ends
                    meter.update(done, "starting the workers" if scheduler is None else "submitting")
                with outputs.sigint_blocked() if scheduler is None else contextlib.nullcontext():
                    executor, description, n_workers, close = make_executor(workers, scheduler)
                    try:
                        pool[0] = executor
                        for i in range(first, min(first + batch, len(items))):
                            if scheduler is None:
                                future = executor.submit(
                                    _guarded, work, None if started is None else started[i],
                                    *items[i])
                            else:
                                future = executor.submit(_unguarded, work, *items[i])
                            futures[future] = i
                    except BaseException:
                        close()
                        raise
                try:
                    pending = set(futures)
                    while pending and not stop:
                        finished, pending = concurrent.futures.wait(
                            pending, timeout=POLL_S,
                            return_when=concurrent.futures.FIRST_COMPLETED)
                        for future in sorted(finished, key=futures.get):
                            stop = interrupted(finish(futures[future], future)) or stop
                        stop = stop or outputs.sigint_seen()
                    if stop:
                        # Nothing new starts: the queued items are
                        # cancelled, the workers told (their runs end
                        # interrupted, with their records), and the items
                        # begun are waited for.
                        for future in pending:
                            future.cancel()
                        forward()
                        for future in sorted(pending, key=futures.get):
                            if not future.cancelled():
                                concurrent.futures.wait([future])
                                finish(futures[future], future)
                finally:
                    pool[0] = None
                    close()
                if stop:
                    break
    finally:
        if meter is not None:
            meter.close()
    if stop:
        raise KeyboardInterrupt
    return results, description, n_workers


def _unguarded(work, *item):
    return work(*item)


# ------------------------------------------------------------- the sweep


def _read_record(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _finished(record, retry_failed: bool) -> bool:
    """Whether a recorded sample is final: it ran to its end (an
    interrupted run, e.g. by a Ctrl-C reaching the workers, is not), or it
    raised and retry_failed is off (an executor's loss is always retried)."""
    if record is None:
        return False
    if "error" not in record:
        return record.get("summary", {}).get("status") != "interrupted"
    return not retry_failed and record.get("error_kind") == "run"


def _ub_rows(runs) -> np.ndarray:
    """The runs' ut_ub per axis (rows), NaN where a summary has none."""
    return np.array([[np.nan if v is None else float(v) for v in r["summary"]["u_tilde_ub"]]
                     for r in runs], float)


def _other_sweep(stored_text: str, scenario: Scenario) -> str:
    """What the recorded sweep differs in: only its duration, or more."""
    try:
        stored = scenario_from_yaml(stored_text)
    except ScenarioError:
        return "holds a sweep of another scenario"
    if dump_scenario(replace(stored, duration=scenario.duration)) == dump_scenario(scenario):
        return (f"holds a sweep of the same scenario with duration {stored.duration:g} s, not "
                f"{scenario.duration:g} s")
    return "holds a sweep of another scenario"


def sweep(scenario: Scenario, samples: int, out_dir: Path, *, workers: int = 1,
          scheduler: typing.Optional[str] = None, work: typing.Callable = run_sample,
          retry_failed: bool = False, progress: bool = False, overwrite: bool = False) -> dict:
    """Runs samples 0 .. samples-1 of ``scenario`` (skipping those already
    in out_dir/runs/), writes out_dir/sweep.json and sweep_hist.png and
    returns sweep.json's content. ``work(scenario_yaml, index) -> record``
    is the per-sample function (run_sample; a test may pass another
    top-level function)."""
    if samples < 1:
        raise ScenarioError(f"--samples {samples}: must be >= 1")
    if workers < 1:
        raise ScenarioError(f"--workers {workers}: must be >= 1")
    if scenario.seed + samples - 1 >= 2 ** 32:
        raise ScenarioError(f"seed = {scenario.seed}: must be <= {2 ** 32 - samples} for "
                            f"--samples {samples} (sample i runs with seed + i, below 2^32)")
    out_dir = outputs.writable_dir(Path(out_dir))
    text = dump_scenario(scenario)
    stored = out_dir / "scenario.yaml"
    if stored.exists() and stored.read_text() != text:
        if not overwrite:
            raise ScenarioError(f"--out {out_dir}: {_other_sweep(stored.read_text(), scenario)} "
                                f"({stored}); pass --overwrite to replace it, or choose another "
                                "folder (the recorded runs would not be comparable)")
        for old in (out_dir / "runs").glob("*.json"):
            old.unlink()
        for name in ("sweep.json", "sweep_hist.png"):
            with contextlib.suppress(FileNotFoundError):
                (out_dir / name).unlink()
    runs_dir = outputs.writable_dir(out_dir / "runs")
    outputs.write_text(stored, text)

    records = {i: _read_record(runs_dir / f"{i}.json") for i in range(samples)}
    todo = [i for i in range(samples) if not _finished(records[i], retry_failed)]
    skipped = samples - len(todo)
    start = time.perf_counter()
    done = []
    meter = Progress("sweep", len(todo)) if progress else None

    def record_of(k, record):
        i = todo[k]
        if "error" in record and "index" not in record:
            record = {"index": i, "seed": scenario.seed + i, **record}
        outputs.write_json(runs_dir / f"{i}.json", outputs.finite_or_none(record))
        records[i] = record
        done.append(i)
        if meter is not None:
            meter.update(len(done), f"sample {i}: "
                         f"{record.get('error') or record['summary']['status']}", force=True)

    # A sample begun leaves its record at once (its worker writes it, a
    # local pool only): an executor's loss until the sample's own replaces
    # it, so that one whose process is killed says so and is run again.
    started = [(str(runs_dir / f"{i}.json"), {
        "index": i, "seed": scenario.seed + i, "error": STARTED_ERROR,
        "error_kind": "executor"}) for i in todo] if scheduler is None else None
    try:
        _, description, n_workers = run_all(work, [(text, i) for i in todo], workers=workers,
                                            scheduler=scheduler, on_result=record_of,
                                            started=started)
    finally:
        if meter is not None:
            meter.close()
    if not todo:
        description = "none (every sample already recorded)"
    wall = time.perf_counter() - start
    result = aggregate(scenario, [records[i] for i in range(samples)])
    result.update({"ran": len(todo), "skipped": skipped, "wall_time_s": wall,
                   "executor": description, "workers": n_workers})
    outputs.write_json(out_dir / "sweep.json", outputs.finite_or_none(result))
    plot_histograms(scenario, [records[i] for i in range(samples)], out_dir / "sweep_hist.png")
    return result


def _worst(runs, key):
    values = [(r["summary"].get(key), r) for r in runs if r["summary"].get(key) is not None]
    if not values:
        return None
    value, r = max(values, key=lambda vr: vr[0])
    return {"value": value, "index": r["index"], "parameters": r.get("parameters")}


def _axis_max(runs, key):
    """[max over the runs of summary[key][j] for each axis j], None for an
    axis no run reports."""
    lists = [r["summary"][key] for r in runs if r["summary"].get(key) is not None]
    out = []
    for j in range(max((len(v) for v in lists), default=2)):
        values = [v[j] for v in lists if j < len(v) and v[j] is not None]
        out.append(max(values) if values else None)
    return out


def aggregate(scenario: Scenario, records: typing.Sequence[dict]) -> dict:
    """sweep.json's figures over the records of one sweep."""
    present = [r for r in records if r is not None]
    runs = [r for r in present if "summary" in r]
    errors = [r for r in present if "error" in r]
    nan_runs = [r["index"] for r in runs if r.get("nonfinite") or r.get("nonfinite_logs")
                or "non-finite" in (r["summary"].get("reason") or "")]
    status = {}
    for r in runs:
        status[r["summary"]["status"]] = status.get(r["summary"]["status"], 0) + 1
    held = [bool(r["summary"]["grasp_held"]) for r in runs]
    u = scenario.uncertainty
    return {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "samples": len(records),
        "count": len(present),
        "runs": len(runs),
        "failures": len(errors),
        "failed_samples": [{"index": r["index"], "error": r["error"],
                            "error_kind": r.get("error_kind")} for r in errors],
        "statuses": status,
        "not_completed": [r["index"] for r in runs if r["summary"]["status"] != "completed"],
        "grasp_held_fraction": (sum(held) / len(held)) if held else None,
        "grasp_lost_samples": [r["index"] for r, h in zip(runs, held) if not h],
        "nan_found": bool(nan_runs),
        "nan_runs": len(nan_runs),
        "nan_samples": nan_runs,
        "worst": {k: _worst(runs, k) for k in WORST_FIELDS},
        "mean": {k: (float(np.mean(v)) if v else None) for k, v in (
            (k, [r["summary"][k] for r in runs if r["summary"].get(k) is not None]) for k in WORST_FIELDS)},
        "bounds": {"object_mass_error": u.object_mass_error, "arm_mass_error": u.arm_mass_error,
                   "disturbance_force": list(u.disturbance_force),
                   "joint_friction": u.joint_friction,
                   "disturbance_torque": u.disturbance_torque},
        # ut_ub per axis over the samples (min, max): computed from each
        # sample's own model (its arms' model_mass_scale), it differs
        # between samples where the arms' model is drawn.
        "u_tilde_ub": runs[0]["summary"]["u_tilde_ub"] if runs else None,
        "u_tilde_ub_range": ([[float(v) if v is not None else None for v in row] for row in (
            np.nanmin(_ub_rows(runs), axis=0), np.nanmax(_ub_rows(runs), axis=0))]
                             if runs else None),
        # The worst sample's realised |u~_j| / ut_ub,j per axis (eq 92 held
        # in every sample where <= 1; metrics.summarize's u_tilde_ratio).
        "u_tilde_ratio_max": _axis_max(runs, "u_tilde_ratio"),
        "u_tilde_ratio_all_max": _axis_max(runs, "u_tilde_ratio_all"),
        "run_wall_time_s_total": float(sum(r.get("wall_time_s", 0.0) for r in present)),
    }


def plot_histograms(scenario: Scenario, records, path: Path):
    """sweep_hist.png: the distributions of the steady tracking and TIRT
    errors, slip and chatter index, and the tracking error against the
    drawn box mass."""
    runs = [r for r in records if r is not None and "summary" in r]

    def values(key, scale=1.0):
        return np.array([r["summary"][key] * scale for r in runs if r["summary"].get(key) is not None])

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels = (("tracking_error_ss_max", 1e3, "steady tracking error max [mm]"),
              ("tirt_error_ss_max", 1e3, "steady TIRT error max [mm]"),
              ("slip_max", 1e3, "slip max [mm]"))
    for ax, (key, scale, label) in zip(axes.flat, panels):
        v = values(key, scale)
        if v.size:
            ax.hist(v, bins=min(30, max(5, v.size // 5)), color="C0", alpha=0.8,
                    edgecolor="k", linewidth=0.6)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))   # counts: whole samples
    ax = axes[1, 1]
    pairs = [(r["parameters"]["object.mass"], r["summary"]["tracking_error_ss_max"] * 1e3,
              r["parameters"]["disturbance.force"][1]) for r in runs
             if r.get("parameters") and r["summary"].get("tracking_error_ss_max") is not None]
    if pairs:
        m, e, fy = np.array(pairs).T
        sc = ax.scatter(m, e, c=fy, cmap="coolwarm", s=14)
        fig.colorbar(sc, ax=ax, label="disturbance f_y [N]")
    ax.set_xlabel("true box mass [kg]")
    ax.set_ylabel("steady tracking error max [mm]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    n_err = sum(1 for r in records if r is not None and "error" in r)
    fig.suptitle(f"{scenario.name}: {len(runs)} sampled plants ({n_err} errors), "
                 f"{scenario.duration:g} s each")
    fig.tight_layout()
    outputs.save_figure(fig, path)


# ------------------------------------------------------------- command line


def add_arguments(parser, scenario_args):
    scenario_args(parser, default="robust_ramp")
    parser.add_argument("--samples", type=SAMPLES, required=True, help="number of sampled plants N")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--workers", type=WORKERS, default=1,
                        help="local worker processes (default 1; ignored with --scheduler)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the dask.distributed scheduler at ADDRESS, e.g. tcp://host:8786 "
                             "(needs the 'cluster' extra)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="re-run the samples recorded with an error")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a sweep of other settings recorded in --out")


def main(args) -> int:
    """Exit status 0 when every sample ran, completed, held the grasp and
    stayed finite; 1 otherwise (sweep.json says which); 2 bad input or a
    missing dependency."""
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    design_for(scenario)  # the grasp's geometry refused before any sample starts
    try:
        result = sweep(scenario, args.samples, args.out, workers=args.workers,
                       scheduler=args.scheduler, retry_failed=args.retry_failed, progress=True,
                       overwrite=args.overwrite)
    except (MissingDependency, ExecutorError) as e:
        print(f"dualarm-sim: error: {e}", file=sys.stderr)
        return 2
    worst = result["worst"]
    print(json.dumps({k: result[k] for k in (
        "samples", "runs", "failures", "nan_runs", "grasp_held_fraction", "wall_time_s",
        "workers", "executor", "skipped")} | {
        f"worst_{k}": (worst[k] or {}).get("value") for k in WORST_FIELDS}, indent=2))
    note(f"wrote {args.out}/sweep.json, {args.out}/sweep_hist.png")
    ok = (result["failures"] == 0 and not result["nan_found"] and not result["not_completed"]
          and result["grasp_held_fraction"] == 1.0)
    return 0 if ok else 1
