"""What a run leaves behind: files, columns, status; also when it fails or
is interrupted."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dualarm_drake.cli import main

REQUIRED_LOGS = ["t", "x_ref", "x_t", "x_obj", "x_obj_est", "x_ee0", "x_ee1", "f_d", "f_d0",
                 "f_d1", "tau_prime", "tau", "f_contact0", "f_contact1", "chi", "u", "s",
                 "active_set", "kkt_residual", "feasible", "slip0", "slip1"]
REQUIRED_SUMMARY = ["scenario", "duration", "object_final_position", "tracking_error_max",
                    "tracking_error_rms", "cross_track_error_max", "slip_max", "grasp_held",
                    "kkt_residual_max", "infeasible_steps", "friction_margin_min", "energy",
                    "wall_time_s", "realtime_factor", "status"]


def test_run_writes_logs_summary_and_figures(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper_ramp", "--out", str(out), "--duration", "0.5", "--csv"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"log.npz", "log.csv", "summary.json", "fig5_trajectories.png",
            "time_histories.png", "scenario.yaml"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporaries left
    logs = np.load(out / "log.npz")
    for key in REQUIRED_LOGS:
        assert key in logs.files, key
        assert len(logs[key]) == 501
    summary = json.loads((out / "summary.json").read_text())
    for key in REQUIRED_SUMMARY:
        assert key in summary, key
    assert summary["status"] == "completed" and summary["duration"] == 0.5
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert {"t [s]", "x_obj_x [m]", "x_obj_y [m]", "tau_3 [N]", "kkt_residual [1]"} <= set(header)
    table = np.loadtxt(out / "log.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, header.index("x_obj_y [m]")], logs["x_obj"][:, 1])
    # An earlier run is not overwritten by accident...
    assert main(["run", "paper_ramp", "--out", str(out), "--duration", "0.1"]) == 2
    assert json.loads((out / "summary.json").read_text())["duration"] == 0.5
    # ...only on request.
    assert main(["run", "paper_ramp", "--out", str(out), "--duration", "0.1",
                 "--overwrite", "--no-figures"]) == 0
    assert json.loads((out / "summary.json").read_text())["duration"] == 0.1
    # ...and then none of the earlier run's files stays beside the new logs.
    assert not (out / "fig5_trajectories.png").exists()
    assert not (out / "time_histories.png").exists()


def test_an_output_folder_that_cannot_be_written_is_refused_first(tmp_path, capsys):
    """--out below a file, or at a file: one line naming --out, exit 2,
    before anything runs or is written."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for out in (blocker / "sub", blocker):
        for command in (["run", "paper_ramp"], ["diagram", "paper_ramp"],
                        ["compare", "robust_ramp"], ["bench", "paper_ramp"]):
            capsys.readouterr()
            assert main(command + ["--out", str(out)]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith(f"dualarm-sim: error: --out {out}"), err
    assert blocker.read_text() == "" and sorted(tmp_path.iterdir()) == [blocker]


def test_a_plant_drake_refuses_to_build_is_one_line_before_the_folder(tmp_path, capsys,
                                                                       monkeypatch):
    """Drake refusing to build the plant (its own checks, e.g. a spatial
    inertia it finds unphysical, stood in for here): one line, exit 2, no
    output folder made; an absurd mass is refused before, by the squeeze
    it needs."""
    import dualarm_drake.station.station as station

    def refuse(builder, scenario):
        raise RuntimeError("Spatial inertia fails SpatialInertia::IsPhysicallyValid().\n"
                           "mass = 1e+300, ...")
    monkeypatch.setattr(station, "add_plant", refuse)
    for command in ("run", "diagram"):
        out = tmp_path / command
        assert main([command, "paper_ramp", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == ["dualarm-sim: error: the scenario's plant cannot be built (object, arm0, "
                       "arm1): Spatial inertia fails SpatialInertia::IsPhysicallyValid()."], err
        assert not out.exists()
    monkeypatch.undo()
    assert main(["run", "paper_ramp", "--set", "object.mass=1e300", "--out", str(out)]) == 2
    assert "object.mass" in capsys.readouterr().err and not out.exists()


def test_a_plant_without_friction_loses_the_grasp(tmp_path):
    """A plant with no friction (contact.mu = 0) while the controller
    believes mu = 0.5 (contact.controller_mu): the design holds, the box
    slips out between the fingertips, and the run stops as "grasp lost"
    with its logs and summary. (A controller told mu = 0 is refused before
    the run: test_validation.py.)"""
    out = tmp_path / "mu0"
    code = main(["run", "paper_ramp", "--set", "contact.mu=0", "--set", "contact.controller_mu=0.5",
                 "--set", "safety.check_period=0.01", "--out", str(out), "--no-figures"])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped"
    assert summary["reason"].startswith("grasp lost at t = ")
    assert not summary["grasp_held"] and summary["slip_max"] >= 0.01
    logs = np.load(out / "log.npz")
    assert logs["t"][-1] == summary["duration"] > 0


def test_stop_on_infeasible(tmp_path):
    """Joint-force limits the box's weight fits but not the start's
    acceleration (paper_ramp, 45 N on arm 0), with distributor.on_infeasible
    = stop: the run ends at its first infeasible step, that one relaxed
    step counted and logged like any other."""
    out = tmp_path / "stop"
    code = main(["run", "paper_ramp", "--set", "arm0.effort_limit=45", "--set",
                 "distributor.on_infeasible=stop", "--out", str(out), "--no-figures"])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"].startswith("infeasible grasp at t = ")
    assert summary["infeasible_steps"] == 1
    logs = np.load(out / "log.npz")
    assert logs["feasible"][-2] == 0 and np.all(logs["feasible"][:-2] == 1)
    assert summary["first_infeasible_time"] == logs["t"][-2]


def test_a_failure_inside_the_distributor_still_leaves_logs(tmp_path, monkeypatch):
    """A non-finite input reaches the distributor at its fourth step
    (NonFiniteInput, injected: validation leaves no scenario that makes
    one): the run fails, says so, and writes its logs and summary (the run
    statistics are read from their state, not by evaluating the failed
    step again)."""
    from dualarm_drake.controller.distribution.energy_qp import NonFiniteInput
    from dualarm_drake.controller.distribution.load_distributor import LoadDistributor
    calls = []
    original = LoadDistributor.distribute

    def failing(self, v):
        calls.append(1)
        if len(calls) > 3:
            raise NonFiniteInput("LoadDistributor: non-finite input f_d = [nan, 0.0]")
        return original(self, v)
    monkeypatch.setattr(LoadDistributor, "distribute", failing)
    out = tmp_path / "nan"
    code = main(["run", "free_ramp", "--duration", "0.3", "--out", str(out), "--no-figures"])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("non-finite value from ")
    logs = np.load(out / "log.npz")
    assert logs["t"][0] == 0.0 and len(logs["t"]) >= 2
    assert np.all(np.isfinite(logs["f_d0"][:-1]))


def test_stop_on_infeasible_mid_run(tmp_path):
    """Joint-force limits the grasp can meet at rest but not once the box
    accelerates (at t = 0.5 s): "stop" checks after every step, so the run
    ends at the first infeasible step, with that one relaxed distribution
    applied and logged, however long safety.check_period is."""
    out = tmp_path / "stop_mid"
    code = main(["run", "paper_ramp", "--out", str(out), "--no-figures", "--duration", "1",
                 "--set", "arm0.effort_limit=60", "--set", "arm1.effort_limit=60",
                 "--set", "reference.start_time=0.5", "--set", "distributor.on_infeasible=stop",
                 "--set", "safety.check_period=0.1"])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped"
    assert summary["reason"].startswith("infeasible grasp at t = 0.500 s")
    assert summary["infeasible_steps"] == 1 and summary["first_infeasible_time"] == 0.5
    logs = np.load(out / "log.npz")
    assert logs["t"][-1] == 0.501
    assert np.all(logs["feasible"][logs["t"] < 0.5] == 1) and logs["feasible"][logs["t"] == 0.5] == 0


def test_sigint_leaves_readable_logs(tmp_path):
    """Ctrl-C (SIGINT to the run's process group, as a terminal sends it)
    while it simulates: exit 130, the logs and summary written, and one
    last line on stderr saying where it stopped and where its files are."""
    out = tmp_path / "int"
    # Long enough that the first progress line (after 2 s of wall time)
    # comes well before the end, however fast the host.
    proc = subprocess.Popen([sys.executable, "-m", "dualarm_drake", "run", "paper_ramp",
                             "--out", str(out), "--no-figures", "--set", "duration=120"],
                            start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Wait until it is simulating (its first progress line), then Ctrl-C.
    deadline = time.time() + 120
    line = ""
    while time.time() < deadline and "t =" not in line:
        line = proc.stderr.readline()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert "SIGINT" in summary["reason"]
    logs = np.load(out / "log.npz")
    assert 0 < logs["t"][-1] < 120.0
    assert len(logs["t"]) == len(logs["x_obj"])
    last = err.strip().splitlines()[-1]
    assert last == (f"dualarm-sim: interrupted at t = {summary['stop_time']:.2f} s; "
                    f"logs and summary in {out}/"), err


def test_nan_stops_the_run_naming_its_system(tmp_path, monkeypatch):
    """A NaN from any system ends the run, naming that system, with the
    logs up to there written. (The disturbance's C++ system is built from
    disturbance_wrench: patched, it turns NaN from t = 0.05 s.)"""
    import pydrake.symbolic as sym

    from dualarm_drake.station import disturbance
    from dualarm_drake.scenario.config import load_scenario
    from dualarm_drake.simulation.simulate import simulate
    wrench = disturbance.disturbance_wrench

    def broken(config, t):
        return wrench(config, t) + sym.if_then_else(t >= 0.05, np.nan, 0.0)

    monkeypatch.setattr(disturbance, "disturbance_wrench", broken)
    run = simulate(scenario=load_scenario("paper_ramp", duration=0.2,
                                          overrides=["disturbance.kind=constant"]),
                   out_dir=tmp_path / "nan", figures=False)
    assert run.summary["status"] == "failed"
    assert run.summary["reason"].startswith(
        "non-finite value from box_disturbance.generalized_forces at t = 0.05"), run.summary["reason"]
    summary = json.loads((tmp_path / "nan" / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert np.load(tmp_path / "nan" / "log.npz")["t"][-1] < 0.06


def test_impulse_beyond_friction_loses_the_grasp(tmp_path):
    """A 60 N downward push on the box for 50 ms, far beyond what the
    squeeze's friction can hold: the box slips and the run ends, saying
    when, with the logs up to there."""
    code = main(["run", "paper_ramp", "--out", str(tmp_path / "kick"), "--no-figures",
                 "--duration", "2", "--set", "disturbance.kind=impulse",
                 "--set", "disturbance.force=[0, -60]", "--set", "disturbance.start_time=0.5",
                 "--set", "disturbance.duration=0.05", "--set", "safety.check_period=0.01"])
    assert code == 1  # (checked every 10 ms: the run ends while the push lasts)
    summary = json.loads((tmp_path / "kick" / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"].startswith("grasp lost at t = 0.5")
    logs = np.load(tmp_path / "kick" / "log.npz")
    assert np.all(logs["f_disturbance"][logs["t"] < 0.5] == 0)
    assert logs["f_disturbance"][-1][1] == -60
    # The run is checked every safety.check_period, but the reason gives the
    # first logged sample beyond safety.max_slip, and the run stops within
    # one check period of it.
    from dualarm_drake.scenario.config import load_scenario, replace
    from dualarm_drake.simulation.simulate import check_period
    scenario = replace(load_scenario("paper_ramp"), **{"safety.check_period": 0.01})
    max_slip = scenario.safety.max_slip
    beyond = np.flatnonzero((np.abs(logs["slip0"]) > max_slip) | (np.abs(logs["slip1"]) > max_slip))
    assert summary["reason"].startswith(f"grasp lost at t = {logs['t'][beyond[0]]:.3f} s")
    assert 0 <= logs["t"][-1] - logs["t"][beyond[0]] <= check_period(scenario) + 1e-9


def test_derived_logs_equal_the_ports():
    """chi, s and the certificate's parts are logged through other signals
    (so logging evaluates no extra Python port): at the last sample they
    equal what the systems' own ports give at the final context, bit for
    bit, and the reported grasp-loss time is that of the first logged
    sample beyond safety.max_slip."""
    from dualarm_drake.controller.distribution.certificate import split_certificate
    from dualarm_drake.controller.laws.chi import chi_from_forces
    from dualarm_drake.scenario.config import load_scenario, replace
    from dualarm_drake.simulation.simulate import simulate
    run = simulate(scenario=replace(load_scenario("robust_ramp"), duration=0.3), figures=False)
    L, h, ctx = run.logs, run.handles, run.context
    dist, sl = h.systems["distributor"], h.systems["sliding"]
    dctx, sctx = dist.GetMyContextFromRoot(ctx), sl.GetMyContextFromRoot(ctx)
    np.testing.assert_array_equal(L["s"][-1], sl.GetOutputPort("s").Eval(sctx))
    f = np.r_[dist.GetOutputPort("f_d0").Eval(dctx), dist.GetOutputPort("f_d1").Eval(dctx)]
    chi = chi_from_forces(f, dist.GetInputPort("f_d").Eval(dctx), dist.internal_force)[0]
    np.testing.assert_array_equal(L["chi"][-1][np.isfinite(chi)], chi[np.isfinite(chi)])
    np.testing.assert_array_equal(np.isfinite(L["chi"][-1]), np.isfinite(chi))
    parts = split_certificate(dist.GetOutputPort("certificate").Eval(dctx))
    np.testing.assert_array_equal(L["active_set"][-1], parts["active_set"])
    np.testing.assert_array_equal(L["kkt"][-1], parts["kkt"])
    assert L["kkt_residual"][-1] == parts["kkt"][0] and L["case_id"][-1] == parts["status"][3]
