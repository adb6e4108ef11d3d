"""Ctrl-C anywhere: a SIGINT to the command's process group (what a
terminal's Ctrl-C sends) during compare --workers 2 and during sweep. Once
interrupted nothing new starts, every run already begun leaves its logs and
a summary saying interrupted (or its real end), and the command exits 130."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest


def _interrupt(argv, out, *, ready, delay=1.0, timeout=180):
    """Runs ``dualarm-sim argv --out out`` in a session of its own, sends
    SIGINT to its process group ``delay`` s after ``ready(out)`` holds, and
    returns (exit status, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "dualarm_drake", *argv, "--out", str(out)],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    start = time.time()
    while not ready(out) and time.time() - start < 120 and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(delay)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


@pytest.mark.slow
def test_ctrl_c_during_compare_with_two_workers(tmp_path):
    """Two modes run at once, the third waits: the signal ends the two
    (their summaries say interrupted, their logs are written) and the third
    never starts (no summary)."""
    out = tmp_path / "cmp"
    code, err = _interrupt(["compare", "paper_ramp", "--workers", "2", "--duration", "6"], out,
                           ready=lambda o: len(list(o.glob("*/summary.json"))) >= 2)
    assert code == 130, err
    summaries = {d.name: json.loads((d / "summary.json").read_text())
                 for d in out.iterdir() if (d / "summary.json").exists()}
    assert len(summaries) == 2, summaries.keys()
    for name, s in summaries.items():
        assert s["status"] in ("interrupted", "completed"), (name, s["status"])
        assert (out / name / "log.npz").exists()
    assert any(s["status"] == "interrupted" for s in summaries.values())


@pytest.mark.slow
def test_ctrl_c_during_a_sweep_starts_nothing_more(tmp_path):
    """A sweep of 8 samples on 2 workers, interrupted while its first ones
    run: exit 130; the samples begun are recorded, completed or interrupted;
    none starts after the signal (8 samples could not have finished)."""
    out = tmp_path / "sweep"
    code, err = _interrupt(["sweep", "robust_ramp", "--samples", "8", "--workers", "2",
                            "--duration", "6"], out, ready=lambda o: (o / "runs").exists(),
                           delay=4.0)
    assert code == 130, err
    records = [json.loads(f.read_text()) for f in (out / "runs").glob("*.json")]
    assert 0 < len(records) < 8
    statuses = [(r.get("summary") or {}).get("status") for r in records]
    assert set(statuses) <= {"completed", "interrupted"}, statuses
    assert "interrupted" in statuses
