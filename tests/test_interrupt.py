"""Ctrl-C anywhere: a SIGINT to the command's process group (what a
terminal's Ctrl-C sends) during sweep, compare --workers 2 and envelope,
at moments from the command's first second (imports, the pool's workers
starting) to the sweep's last samples. Once interrupted nothing new
starts, every run already begun leaves its record (a summary saying
interrupted, at which t and why, or its real end), and the command exits
130.

No assertion depends on the host's speed: the moments are readiness
conditions read from the output folder (a sweep sample's worker writes
its record as the sample starts, sweep.STARTED_ERROR), or fixed delays
after launch where the delay is the point, and what is asserted holds
whatever the command was doing at that moment."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake.experiments.sweep import STARTED_ERROR, sweep
from dualarm_drake.scenario.config import load_scenario

#: The sweep interrupted: few short samples on two workers (4 x 3 s of
#: robust_ramp, ~1.2 s each here, 2-3 s with a busy loop on one core).
SAMPLES, WORKERS, DURATION = 4, 2, 3


def _launch(argv, out: Path):
    """``dualarm-sim argv --out out`` in a session (process group) of its own."""
    return subprocess.Popen([sys.executable, "-m", "dualarm_drake", *argv, "--out", str(out)],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_until(proc, ready, limit=120.0) -> bool:
    """Polls ``ready()`` every 10 ms until it holds; False if the command
    ended first (or after ``limit`` s: a hang)."""
    deadline = time.time() + limit
    while time.time() < deadline and proc.poll() is None:
        if ready():
            return True
        time.sleep(0.01)
    return False


def _records(runs: Path) -> dict:
    """The sweep's records by sample index (written atomically: whole)."""
    out = {}
    for f in runs.glob("*.json") if runs.exists() else ():
        try:
            out[int(f.stem)] = json.loads(f.read_text())
        except (OSError, ValueError):   # renamed away meanwhile
            pass
    return out


def _begun(record) -> bool:
    """A sample's record written by its worker as it started (still running)."""
    return record.get("error") == STARTED_ERROR


def _after_launch(seconds):
    def ready(proc, runs, t0):
        return time.time() - t0 >= seconds
    return ready


def _first_sample_built(proc, runs, t0):
    """A sample has begun (its worker wrote its record): it is being built."""
    return any(_begun(r) for r in _records(runs).values())


def _running(runs, share, which):
    """Readiness: a sample ``which(index)`` accepts, begun after the first
    sample ended, has been running for ``share`` of the shortest
    simulation so far (a summary's wall_time_s: the run's loop, not its
    build, which a worker's first sample pays most for). A lower bound
    only, on this host's own times, so that a slow or loaded host does not
    miss it: a sample built and run in all in less than ``share`` of an
    earlier one's loop alone would."""
    records = _records(runs)
    ended = {i: r for i, r in records.items() if "summary" in r}
    if not ended:
        return False
    first_end = min((runs / f"{i}.json").stat().st_mtime for i in ended)
    shortest = min(r["summary"]["wall_time_s"] for r in ended.values())
    for i, r in records.items():
        if _begun(r) and which(i):
            begun = (runs / f"{i}.json").stat().st_mtime
            if begun > first_end and time.time() - begun > share * shortest:
                return True
    return False


def _mid_run(proc, runs, t0):
    """A sample begun after the first ended has run for 0.4 of the
    shortest loop (its build takes a quarter or so of it): it is
    simulating."""
    return _running(runs, 0.4, lambda i: True)


def _near_the_end(proc, runs, t0):
    """The last sample is late in its run (0.7 of the shortest loop in)."""
    return _running(runs, 0.7, lambda i: i == SAMPLES - 1)


MOMENTS = {"0.3 s after launch": _after_launch(0.3),
           "1.0 s after launch": _after_launch(1.0),
           "first samples being built": _first_sample_built,
           "mid-run": _mid_run,
           "near the end": _near_the_end}


@pytest.mark.slow
@pytest.mark.parametrize("moment", list(MOMENTS))
def test_a_sweep_interrupted_records_every_sample_begun(tmp_path, moment):
    """A sweep of 4 samples on 2 workers, SIGINT to its process group at
    one of five moments: exit 130, no traceback; every sample begun at
    the signal has its record, interrupted (its summary says so, by
    SIGINT, at which t) or at its end, and none is an error; samples not
    begun have none, and none starts after the signal: those running at
    the signal and those begun at its very instant are at most one per
    worker. Near the end, the sweep again runs only the samples not
    completed. (Measured with a busy loop on one core: 0.3 s and 1.0 s
    after launch, nothing begun, nothing recorded; the first sample being
    built, interrupted at t = 0; mid-run, 2 completed and 2 interrupted at
    t = 0.6-1.9 s; near the end, 2 completed and 2 interrupted at t =
    1.2-2.5 s of 3; once a run reached its end at its last check, 3.000 s.)"""
    out = tmp_path / "sweep"
    runs = out / "runs"
    argv = ["sweep", "robust_ramp", "--samples", str(SAMPLES), "--workers", str(WORKERS),
            "--duration", str(DURATION)]
    t0 = time.time()
    proc = _launch(argv, out)
    ready = MOMENTS[moment]
    assert _wait_until(proc, lambda: ready(proc, runs, t0)), (
        f"the sweep ended (exit {proc.wait()}) before the moment: {proc.communicate()[1]}")
    at_signal = _records(runs)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.rstrip().endswith("dualarm-sim: interrupted"), err
    after = _records(runs)
    print(f"{moment}: at the signal", sorted((i, "begun" if _begun(r) else "ended")
                                             for i, r in at_signal.items()),
          "after", sorted((i, r["summary"]["status"], r["summary"]["stop_time"],
                           round(r["wall_time_s"], 2)) for i, r in after.items() if "summary" in r))
    assert set(at_signal) <= set(after), "a sample begun lost its record"
    for i, r in after.items():
        assert "error" not in r and "summary" in r, (i, r.get("error"))
        s = r["summary"]
        assert s["status"] in ("completed", "interrupted"), (i, s["status"])
        if s["status"] == "interrupted":
            assert re.match(r"interrupted by SIGINT at t = \d+\.\d{3} s", s["reason"]), s["reason"]
            # (at its last check a run may have reached its end: 3.000 s, seen)
            assert s["stop_time"] is not None and 0.0 <= s["stop_time"] <= DURATION
        else:
            assert s["duration"] == DURATION
    running = [i for i, r in at_signal.items() if _begun(r)]
    new = set(after) - set(at_signal)
    assert len(running) + len(new) <= WORKERS, (running, new)
    if moment != "near the end":
        return
    # The sweep again: the completed samples are kept, the rest asked for.
    completed = {i for i, r in after.items() if r["summary"]["status"] == "completed"}
    again = sweep(load_scenario("robust_ramp", [], float(DURATION)), SAMPLES, out, work=asked)
    assert again["skipped"] == len(completed) and again["ran"] == SAMPLES - len(completed)
    assert {r["index"] for r in _records(runs).values() if r.get("error") == "asked"} == (
        set(range(SAMPLES)) - completed)


def asked(scenario_yaml, index):
    """The re-run's work: says which samples it was asked for (run by a
    pool worker, which imports it from here)."""
    return {"index": index, "error": "asked", "error_kind": "run"}


@pytest.mark.slow
def test_ctrl_c_during_compare_with_two_workers(tmp_path):
    """Two modes run at once, the third waits: the signal, once both have
    begun (their summary.json, written as a run starts, exists), ends the
    two and the third never starts (no summary). Each summary is the one
    written at the run's end, not its start's: its logs were written
    (``files``), its samples and stop time are those of its log.npz, and an
    interrupted one says SIGINT. The progress lines name the modes."""
    out = tmp_path / "cmp"
    proc = _launch(["compare", "paper_ramp", "--workers", "2", "--duration", "6"], out)
    assert _wait_until(proc, lambda: len(list(out.glob("*/summary.json"))) >= 2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    summaries = {d.name: json.loads((d / "summary.json").read_text())
                 for d in out.iterdir() if (d / "summary.json").exists()}
    assert len(summaries) == 2, summaries.keys()
    for name, s in summaries.items():
        assert s["status"] in ("interrupted", "completed"), (name, s["status"])
        assert s["files"] in ("logs", "complete"), (name, s["files"])
        t = np.load(out / name / "log.npz")["t"]
        assert s["samples"] == len(t) >= 1 and s["duration"] == pytest.approx(t[-1])
        if s["status"] == "interrupted":
            assert "SIGINT" in s["reason"] and s["stop_time"] == pytest.approx(t[-1])
        assert re.search(rf"^\[compare\] {name}: {s['status']}", err, re.M), err
    assert any(s["status"] == "interrupted" for s in summaries.values())


@pytest.mark.slow
@pytest.mark.parametrize("argv", [
    ["compare", "paper_ramp", "--workers", "2", "--duration", "2"],
    ["envelope", "paper_ramp", "--x", "object.mass=0.5:2:2", "--y", "contact.mu=0.5:1.0:2",
     "--workers", "2", "--duration", "2"]], ids=["compare", "envelope"])
def test_ctrl_c_in_the_first_second_of_compare_and_envelope(tmp_path, argv):
    """SIGINT 1.0 s after launch (the command loading, or its pool's
    workers starting): exit 130, no traceback, and whatever is written is
    a run's end: a compare mode's summary says its logs were written, an
    envelope's cells are outcomes, none "error"."""
    out = tmp_path / "out"
    proc = _launch(argv, out)
    t0 = time.time()
    assert _wait_until(proc, lambda: time.time() - t0 >= 1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.rstrip().endswith("dualarm-sim: interrupted"), err
    for f in out.glob("*/summary.json"):
        assert json.loads(f.read_text())["files"] in ("logs", "complete"), f
    if (out / "envelope.json").exists():
        cells = json.loads((out / "envelope.json").read_text())["cells"]
        assert all(c["outcome"] != "error" for c in cells), cells


@pytest.mark.slow
def test_ctrl_c_during_an_envelope_keeps_the_cells_begun(tmp_path):
    """A 3 x 2 envelope on 2 workers, interrupted once its first cell has
    ended (its progress line, naming the cell): exit 130; envelope.json
    says incomplete and holds exactly the cells reported ended, those
    that ended and those the signal interrupted, none a cell that never
    started (an "error"), and not all six: none started after the
    signal."""
    out = tmp_path / "env"
    proc = _launch(["envelope", "paper_ramp", "--x", "object.mass=0.5:2:3",
                    "--y", "contact.mu=0.5:1.0:2", "--workers", str(WORKERS),
                    "--duration", "2"], out)
    lines = []
    cell = re.compile(r"^\[envelope\] object\.mass = [\d.]+, contact\.mu = [\d.]+: \w+", re.M)

    def first_cell_ended():
        lines.append(proc.stderr.readline())
        return cell.match(lines[-1]) is not None
    assert _wait_until(proc, first_cell_ended), "".join(lines)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = "".join(lines) + err
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    result = json.loads((out / "envelope.json").read_text())
    assert result["complete"] is False
    outcomes = [c["outcome"] for c in result["cells"]]
    assert set(outcomes) <= {"held", "relaxed", "lost", "refused", "interrupted"}, outcomes
    # (set: the heartbeat may repeat a cell's line on a slow host)
    assert 1 <= len(outcomes) == len(set(cell.findall(err))) < 6, (outcomes, err)
