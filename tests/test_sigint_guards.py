"""The Ctrl-C guards of report/files.py, in this process: HeldSigint (a
command's main thread keeps SIGINT while it runs many runs),
sigint_blocked (a pool's processes start with it held back), SigintFlag
inside them; a SIGINT while the command line loads its modules (exit
130), and one while compare's first run is being built (that run ends
interrupted at its first step, with its logs; nothing more starts)."""

import json
import os
import signal
import threading

import numpy as np
import pytest

from dualarm_drake import cli
from dualarm_drake.experiments import compare
from dualarm_drake.report import files
from dualarm_drake.scenario.config import dump_scenario, load_scenario, replace
from dualarm_drake.simulation import simulate as simulate_module


def _sigint_self():
    os.kill(os.getpid(), signal.SIGINT)


def test_held_sigint_keeps_the_signal_and_restores_the_handler():
    calls = []
    with files.HeldSigint(forward=lambda: calls.append(1)):
        assert not files.sigint_seen()
        _sigint_self()          # no KeyboardInterrupt
        assert files.sigint_seen() and calls == [1]
        with files.SigintFlag() as flag:
            assert flag.requested   # seen before the flag: it starts requested
        _sigint_self()
        assert calls == [1, 1]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not files.sigint_seen()
    with pytest.raises(KeyboardInterrupt):
        _sigint_self()


def test_a_sigint_while_blocked_is_delivered_at_the_block_end():
    """(Sent to this thread: one sent to the process may go to another
    thread, whose handler call the main thread then makes; the block is
    for the processes started meanwhile, which inherit it.)"""
    with files.HeldSigint():
        with files.sigint_blocked():
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            assert not files.sigint_seen()
        assert files.sigint_seen()


def test_a_sigint_while_the_command_line_loads_exits_130(monkeypatch, capsys, tmp_path):
    """The signal comes while the subcommands' modules are imported
    (cli._parser): the command ends with 130 and one line, nothing run.
    (Sent to the main thread: in the command's own process every thread
    starts while the signal is blocked, so that it waits for the main
    thread; in pytest's, another thread could take it at once.)"""
    real = cli._parser

    def parser():
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        return real()
    monkeypatch.setattr(cli, "_parser", parser)
    assert cli.main(["run", "paper_ramp", "--out", str(tmp_path / "r")]) == 130
    assert capsys.readouterr().err.strip() == "dualarm-sim: interrupted"
    assert not (tmp_path / "r").exists()


def test_compare_in_process_a_sigint_while_the_first_run_is_built(monkeypatch, tmp_path):
    """compare --workers 1, the signal while its first run (sat) is being
    built, before simulate's own flag is in place: sat ends interrupted at
    t = 0 with its logs and the summary of its end; sign never starts."""
    real = simulate_module.build_diagram

    def build(*args, **kwargs):
        _sigint_self()
        return real(*args, **kwargs)
    monkeypatch.setattr(simulate_module, "build_diagram", build)
    s = load_scenario("paper_ramp", [], 0.5)
    jobs = [(dump_scenario(replace(s, **{"controller.mode": m})), str(tmp_path / m), True, False)
            for m in ("sat", "sign")]
    with pytest.raises(KeyboardInterrupt):
        compare._run_all(jobs, workers=1)
    summary = json.loads((tmp_path / "sat" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["files"] == "logs"
    assert summary["reason"].startswith("interrupted by SIGINT at t = 0.000 s")
    assert summary["stop_time"] == 0.0 and summary["samples"] == 1
    assert len(np.load(tmp_path / "sat" / "log.npz")["t"]) == 1
    assert not (tmp_path / "sign").exists()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_run_a_sigint_while_it_is_built_ends_it_at_t_0_with_its_logs(monkeypatch, tmp_path,
                                                                      capsys):
    """dualarm-sim run, the signal while the diagram is built (before
    simulate's own flag is in place): the run ends interrupted at its first
    step with its logs and the summary of its end, says so in one line and
    exits 130."""
    real = simulate_module.build_diagram

    def build(*args, **kwargs):
        _sigint_self()
        return real(*args, **kwargs)
    monkeypatch.setattr(simulate_module, "build_diagram", build)
    out = tmp_path / "run"
    assert cli.main(["run", "paper_ramp", "--duration", "0.5", "--out", str(out),
                     "--no-figures", "--quiet"]) == cli.EXIT_INTERRUPTED
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["files"] == "logs"
    assert summary["stop_time"] == 0.0 and summary["samples"] == 1
    assert len(np.load(out / "log.npz")["t"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == \
        f"dualarm-sim: interrupted at t = 0.00 s; logs and summary in {out}/"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
