"""Every command reads one way: the diagram drawn to the depth asked, the
scenarios listed with what each is, log.csv only on request and with its
units, --quiet silent on stderr but for warnings and errors, options a
command would ignore refused before anything is computed, and progress
that never goes quiet (report/progress.py's heartbeat) with an estimate
from the rates measured."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake import cli
from dualarm_drake.cli import main
from dualarm_drake.experiments import bench, stability
from dualarm_drake.report import progress
from dualarm_drake.report.files import UNITS, csv_units
from dualarm_drake.report.progress import Progress
from dualarm_drake.scenario.config import SCENARIO_DIR, load_scenario, shipped_scenarios
from dualarm_drake.simulation.simulate import simulate

#: The systems the project is built from, as the default diagram names them.
NAMED = ("LoadDistribution", "BoundaryLayerSlidingController", "ReferenceTrajectory",
         "ObjectForceLaw", "ArmActuation", "MultibodyPlant")


def test_the_diagram_shows_the_systems_inside_both_halves(tmp_path, capsys):
    """diagram (default --depth 2) names the distributor, the sliding
    controller, the reference, the object law, the arm laws and the plant;
    --depth 1 only the two halves; --depth 0 is refused, nothing written."""
    assert main(["diagram", "paper_ramp", "--out", str(tmp_path / "d")]) == 0
    dot = (tmp_path / "d" / "diagram.dot").read_text()
    for name in NAMED:
        assert name in dot, name
    assert main(["diagram", "paper_ramp", "--depth", "1", "--out", str(tmp_path / "d1")]) == 0
    halves = (tmp_path / "d1" / "diagram.dot").read_text()
    assert "Station" in halves and "Controller" in halves
    assert not [name for name in NAMED if name in halves]
    capsys.readouterr()
    assert main(["diagram", "paper_ramp", "--depth", "0", "--out", str(tmp_path / "d0")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualarm-sim: error: --depth 0:") and "\n" not in err
    assert not (tmp_path / "d0").exists()


def test_bench_writes_to_out_bench_by_default():
    """The README's `dualarm-sim bench revolute_ramp --duration 1 --repeats
    3` parses, and its folder is out/bench/revolute_ramp."""
    args = cli._parser().parse_args(["bench", "revolute_ramp", "--duration", "1",
                                     "--repeats", "3"])
    assert args.out is None
    assert bench.out_dir(args, load_scenario("revolute_ramp")) == Path("out/bench/revolute_ramp")
    args = cli._parser().parse_args(["bench", "--out", "elsewhere"])
    assert bench.out_dir(args, load_scenario("paper_ramp")) == Path("elsewhere")


def test_bench_progress_estimates_from_the_measured_rates():
    """BenchProgress on a fake clock: physics runs costing 1 s per
    simulated second, closed-loop runs 3 s. Before anything is measured no
    estimate; after one of each, the time left is the two runs left at
    their own measured costs (1 + 3 s), not at a share fixed beforehand."""
    now = [0.0]
    Phase = bench.BenchProgress.Phase
    meter = bench.BenchProgress({"physics": Phase("physics only", "physics", [1.0, 1.0]),
                                 "closed": Phase("closed loop", "closed", [1.0, 1.0])},
                                clock=lambda: now[0])
    lines = []
    for k in range(2):
        with meter.item("physics"):
            if k == 0:
                lines.append(meter.meter.status())
            now[0] += 1.0
        with meter.item("closed"):
            now[0] += 3.0
        lines.append(meter.meter.status())
    meter.finish()
    assert "left" not in lines[0], lines           # nothing measured yet
    assert lines[1].endswith("(50 %), 4 s, about 4 s left"), lines
    assert lines[2].endswith("(100 %), 8 s, about 0 s left"), lines


def test_progress_credits_the_work_under_way_at_the_measured_rate():
    """Progress's estimate: elapsed (total - done) / done, the item under
    way credited at the measured rate up to 90 % of it, so that the line
    of a long item counts down rather than up."""
    now = [0.0]
    meter = Progress("demo", 10.0, clock=lambda: now[0])
    now[0] = 4.0
    meter.update(2.0, "item 3", current=1.0)
    assert meter.status() == "[demo] item 3: 2/10 (20 %), 4 s, about 16 s left"
    now[0] = 5.0   # half an item at 2 items / 4 s: 2.5 done, 7.5 left at 2 / s
    assert meter.status() == "[demo] item 3: 2/10 (20 %), 5 s, about 15 s left"
    now[0] = 40.0  # at most 0.9 of the item: 2.9 done
    assert meter.status().endswith(f"about {40 * 7.1 / 2.9:.0f} s left")
    meter.close()


def test_the_heartbeat_repeats_the_line_until_closed(monkeypatch, capsys):
    """With a 0.1 s heartbeat a Progress that printed once prints again
    while its work goes on without an update, and stops once closed;
    --quiet prints nothing at all."""
    monkeypatch.setenv("DUALARM_SIM_HEARTBEAT", "0.1")
    meter = Progress("demo", 4.0)
    meter.update(1.0, "long item", force=True)
    lines, deadline = [], time.monotonic() + 30   # however slow the host: 4 lines
    while len(lines) < 4 and time.monotonic() < deadline:
        time.sleep(0.05)
        lines += capsys.readouterr().err.splitlines()
    meter.close()
    time.sleep(0.3)
    lines += capsys.readouterr().err.splitlines()
    time.sleep(0.3)
    assert capsys.readouterr().err == ""           # closed: silent
    assert len(lines) >= 4 and all(line.startswith("[demo] long item: 1/4 (25 %)")
                                   for line in lines), lines
    progress.set_quiet(True)
    try:
        quiet = Progress("demo", 4.0)
        quiet.update(1.0, "long item", force=True)
        time.sleep(0.3)
        quiet.close()
    finally:
        progress.set_quiet(False)
    assert capsys.readouterr().err == ""


def _stderr_times(argv, env):
    """(exit status, [(seconds since start, line)] of stderr) of
    ``python -m dualarm_drake argv``."""
    proc = subprocess.Popen([sys.executable, "-m", "dualarm_drake", *argv], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    start, lines = time.perf_counter(), []
    reader = threading.Thread(target=lambda: lines.extend(
        (time.perf_counter() - start, line) for line in iter(proc.stderr.readline, "")))
    reader.start()
    proc.stdout.read()
    proc.wait(timeout=600)
    reader.join(timeout=60)
    return proc.returncode, lines


def test_stability_never_goes_quiet(tmp_path):
    """stability's linearisation is one long step with no update of its
    own: with a 0.25 s heartbeat it repeats its line (at least 3 lines
    while it linearises; without the heartbeat 2 lines in all, 5.6 s
    apart), never more than 10 s apart (measured: 0.62 s at most, 23
    lines in 6 s here), and the last progress line ends the work
    ("done")."""
    env = {**os.environ, "DUALARM_SIM_HEARTBEAT": "0.25"}
    code, lines = _stderr_times(["stability", "free_ramp", "--rest", "--at", "0.3",
                                 "--out", str(tmp_path / "st")], env)
    assert code == 0, lines
    meter = [(t, line) for t, line in lines if line.startswith("[stability]")]
    linearising = [line for _, line in meter if "linearising" in line]
    assert len(linearising) >= 3, meter
    gaps = [b - a for (a, _), (b, _) in zip(meter, meter[1:])]
    assert max(gaps) < 10.0, lines   # the promise; 40 heartbeats, whatever the host's load
    assert meter[-1][1].startswith("[stability] done (100 %)"), meter


def test_quiet_prints_nothing_but_the_result(tmp_path, capsys):
    """run --quiet: stderr empty (no progress, no "wrote"), the JSON
    result on stdout; a warning still says its line."""
    out = tmp_path / "q"
    assert main(["run", "paper_ramp", "--duration", "0.05", "--quiet", "--no-figures",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert json.loads(captured.out)["status"] == "completed"
    assert main(["run", "paper_ramp", "--duration", "0.05", "--quiet", "--no-figures",
                 "--overwrite", "--set", "disturbance.force=[1, 0]", "--out", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err and all(line.startswith("dualarm-sim: warning: ") for line in err), err


def test_scenarios_lists_each_with_what_it_is(capsys):
    """scenarios: each shipped scenario beside its YAML's leading comment's
    first sentence (cut at a comma or bracket after 110 characters);
    --show prints the YAML as shipped."""
    assert main(["scenarios"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert [r.split()[0] for r in rows] == shipped_scenarios()
    for row in rows:
        name, description = row.split(None, 1)
        comment = " ".join(line.lstrip("#").strip() for line in
                           (SCENARIO_DIR / f"{name}.yaml").read_text().splitlines()
                           if line.startswith("#"))
        assert len(description) > 20 and comment.startswith(description.removesuffix(" ...")), row
    assert "paper_ramp     The paper's experiment (section 6, Fig. 5): the box follows" in rows[1]
    assert main(["scenarios", "--show", "turn_ramp"]) == 0
    assert capsys.readouterr().out == (SCENARIO_DIR / "turn_ramp.yaml").read_text()
    assert main(["scenarios", "--show", "nope"]) == 2
    assert capsys.readouterr().err.startswith("dualarm-sim: error: unknown scenario 'nope'")


def test_the_csv_is_written_on_request_with_its_units(tmp_path):
    """run writes log.npz alone by default; --csv adds log.csv, every
    column's unit in its header; a revolute arm's joints in rad and N m."""
    assert main(["run", "paper_ramp", "--duration", "0.05", "--no-figures",
                 "--out", str(tmp_path / "a")]) == 0
    assert (tmp_path / "a" / "log.npz").exists() and not (tmp_path / "a" / "log.csv").exists()
    assert main(["run", "revolute_ramp", "--duration", "0.05", "--no-figures", "--csv",
                 "--out", str(tmp_path / "b")]) == 0
    header = (tmp_path / "b" / "log.csv").read_text().splitlines()[0].split(",")
    assert all(h.endswith("]") and " [" in h for h in header), header
    assert {"t [s]", "x_obj_x [m]", "q0_x [rad]", "qd1_y [rad/s]", "tau_3 [N m]", "f_contact1_y [N]",
            "u_theta [rad/s^2]", "s_x [m/s]", "integral_x [m s]", "jacobian0_0 [m/rad]",
            "kkt_residual [1]"} <= set(header), header


@pytest.mark.parametrize("name", ["paper_ramp", "revolute_ramp"])
def test_every_logged_signal_has_a_unit(name):
    """UNITS covers every signal a run logs (a new one without a unit
    fails here, not in a user's run --csv)."""
    run = simulate(scenario=load_scenario(name, duration=0.01), figures=False)
    units = csv_units(run.logs, run.handles.design.kinematics)
    assert len(units) == sum(1 if np.ndim(v) == 1 else np.shape(v)[1]
                             for k, v in run.logs.items() if not k.startswith("meta_"))
    assert set(run.logs) - {k for k in run.logs if k.startswith("meta_")} <= set(UNITS)


@pytest.mark.parametrize("argv, message", [
    (["free_ramp", "--duration", "3"], "--duration 3: stability takes none"),
    (["free_ramp", "--set", "duration=3"], "--set duration: stability takes none"),
    (["free_ramp", "--workers", "2"], "--workers 2: only with --sweep"),
    (["paper_ramp", "--impulse"], "--impulse: object.rotation must be free"),
])
def test_stability_refuses_what_it_would_ignore_before_anything(tmp_path, capsys, monkeypatch,
                                                                  argv, message):
    """One line, exit 2, no folder, no run: the linearisation is never
    reached (it raises here if it is)."""
    def never(*_, **__):
        raise AssertionError("linearised before refusing")
    monkeypatch.setattr(stability, "linearize", never)
    assert main(["stability", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualarm-sim: error: ") and message in err and "\n" not in err, err
    assert not (tmp_path / "o").exists()


def _mode(re, im, kind):
    mag = abs(complex(re, im))
    return {"eigenvalue": [re, im], "magnitude": mag, "kind": kind,
            "rate": None if mag == 0 else float(np.log(mag) / 1e-3),
            "frequency": abs(float(np.angle(complex(re, im)))) / (2 * np.pi * 1e-3)}


def test_the_spectrum_figures_tick_labels_do_not_touch():
    """stability.png's zoom near 1 (free_ramp at rest: real parts 0.98 to
    1): at matplotlib's default tick count its labels 0.965 ... 1.005 run
    into each other (checked first, so that the data exercises it); as
    drawn, no two x tick labels of any panel come within 4 px."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import AutoLocator
    modes = [_mode(0.0, 0.0, "structural"), _mode(0.5, 0.0, "structural"),
             _mode(0.9804, 0.0027, "stable"), _mode(0.9804, -0.0027, "stable"),
             _mode(0.991, 0.0098, "stable"), _mode(0.991, -0.0098, "stable"),
             _mode(0.9953, 0.0, "stable"), _mode(1.0, 0.0, "neutral"),
             _mode(0.68, 0.23, "stable"), _mode(0.68, -0.23, "stable")]
    result = {"scenario": "free_ramp", "at": 1.0, "period": 1e-3, "modes": modes,
              "slowest_theta_mode": None}
    fig = stability.spectrum_figure([result])
    try:
        axes = fig.axes[:3]
        assert not [ax for ax in axes if stability.tick_labels_overlap(fig, ax, 4.0)]
        zoom = axes[1]
        assert len([t for t in zoom.get_xticks() if 0.97 <= t <= 1.005]) >= 3
        zoom.xaxis.set_major_locator(AutoLocator())
        assert stability.tick_labels_overlap(fig, zoom, 4.0)
    finally:
        plt.close(fig)
