"""The robust controller against a wrong model and a disturbance (section
6, eqs 82-104): modes sat / sign / off compared on robust_ramp, the boundary
layer's error bound and trade-off (eqs 97-104), and the seeded Monte Carlo
sweep over the uncertainty bounds, locally and on dask."""

import json
import math

import numpy as np
import pytest

from dualarm_drake import cli
from dualarm_drake.experiments.compare import MODES, compare, error_bounds, error_gains, tradeoff
from dualarm_drake.scenario.config import dump_scenario, load_scenario, replace, scenario_from_yaml
from dualarm_drake.experiments.sweep import MissingDependency, draw_sample, make_executor, run_sample, sweep

#: robust_ramp on a 2 m ramp: 2 s of motion, 1.5 s of hold; steady
#: samples are t in [1, 2) and [3, 3.5].
SHORT = {"reference.waypoints": [[0.0, 0.0], [2.0, 2.0]],
         "reference.segment_durations": [2.0], "duration": 3.5}


def short_robust_ramp(**changes):
    return replace(load_scenario("robust_ramp"), **{**SHORT, **changes})


# ------------------------------------------------------------- the bound


def test_error_gain_of_the_sliding_surface():
    """max_w |jw / (C - w^2 + jwB)| = 1/B at w = sqrt(C); the L1 norm of
    the impulse response is 4 / (e B) when critically damped."""
    for B, C in ((20.0, 100.0), (10.0, 100.0), (4.0, 1.0)):
        w = np.logspace(-3, 4, 200001)
        gain = np.abs(1j * w / (C - w ** 2 + 1j * w * B))
        # measured on the grid: 1.1e-9 below 1/B, the peak 2.3e-5 off sqrt(C)
        # (half the grid's step of 8e-5)
        assert gain.max() == pytest.approx(1.0 / B, rel=2e-9)
        assert w[np.argmax(gain)] == pytest.approx(math.sqrt(C), rel=5e-5)
        assert error_gains([B], [C])["peak"] == [pytest.approx(1.0 / B, rel=1e-12)]
    # measured 1.4e-9 off (the impulse response's numerical L1 norm)
    assert error_gains([20.0], [100.0])["l1"][0] == pytest.approx(4.0 / (math.e * 20.0), rel=3e-9)
    b = error_bounds([0.1, 0.2], [20.0, 20.0], [100.0, 100.0])
    assert b["peak_gain"] == pytest.approx([0.005, 0.01], rel=1e-12)
    assert b["peak_gain_norm"] == pytest.approx(math.hypot(0.005, 0.01), rel=1e-12)


def test_robust_ramp_bounds_hold_for_its_true_plant():
    """ut_ub is computed (null in the file), and the declared bounds hold
    for the plant's true errors."""
    s = load_scenario("robust_ramp")
    assert s.controller.u_tilde_ub is None
    m_model, m_true = s.model_object_mass(), s.object.mass
    assert abs(m_model - m_true) / m_true <= s.uncertainty.object_mass_error + 1e-12
    assert np.all(np.abs(s.disturbance.force) <= np.asarray(s.uncertainty.disturbance_force))
    assert np.all(np.asarray(s.controller.omega_max) * s.control_period() <= 0.5)
    assert scenario_from_yaml(dump_scenario(s)) == s  # survives the trip to a worker


# ------------------------------------------------------------- compare


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    return out, compare(short_robust_ramp(), out, workers=2, figures=False)


@pytest.mark.slow
def test_compare_writes_every_output(comparison):
    out, result = comparison
    for m in MODES:
        assert (out / m / "log.npz").is_file() and (out / m / "summary.json").is_file()
        assert json.loads((out / m / "summary.json").read_text())["mode"] == m
        assert result["modes"][m]["status"] == "completed"
        for key in ("tracking_error_ss_max", "tracking_error_rms", "chatter_index",
                    "boundary_layer_fraction", "slip_max", "grasp_held", "energy"):
            assert key in result["modes"][m]
    assert json.loads((out / "compare.json").read_text()) == result
    md = (out / "compare.md").read_text()
    assert all(f"| {m} |" in md for m in MODES) and "phi/B" in md
    for fig in ("compare_tracking_error.png", "compare_u.png", "compare_s.png"):
        assert (out / fig).stat().st_size > 10_000


@pytest.mark.slow
def test_sat_beats_off_tenfold_and_stays_inside_phi_over_B(comparison):
    """Measured on the 2 m ramp (3.5 s): steady tracking error 0.185 mm
    (sat) against 5.37 mm (off), 29 times; steady TIRT error 0.122 mm
    against 5.35 mm, 44 times."""
    _, result = comparison
    sat, off = result["modes"]["sat"], result["modes"]["off"]
    bound = result["steady_error_bound"]
    assert sat["steady_samples"] > 1000
    assert 15 * sat["tracking_error_ss_max"] <= off["tracking_error_ss_max"]  # measured 29x
    assert 22 * sat["tirt_error_ss_max"] <= off["tirt_error_ss_max"]          # measured 44x
    assert result["checks"]["off_over_sat_tracking_error_ss"] >= 15
    assert result["checks"]["off_over_sat_tirt_error_ss"] >= 22
    assert sat["tracking_error_ss_max"] < 3.7e-4                   # measured 0.185 mm
    assert sat["tirt_error_ss_max"] < 2.5e-4                       # measured 0.122 mm
    # The boundary layer: |s| <= phi all steady long, hence |e| <= phi / B
    # per axis (the plant's box and the controller's estimate alike).
    assert sat["boundary_layer_fraction"] == 1.0
    assert np.all(np.asarray(sat["s_ss_axis_max"]) <= np.asarray(bound["phi"]))
    assert np.all(np.asarray(sat["tirt_error_ss_axis_max"]) <= np.asarray(bound["peak_gain"]))
    assert np.all(np.asarray(sat["controller_error_ss_axis_max"]) <= np.asarray(bound["peak_gain"]))
    assert sat["tracking_error_ss_max"] <= bound["peak_gain_norm"]
    assert result["checks"]["sat_within_bound"]
    # ...and well inside: measured |s| [4.4e-3, 4.7e-2] of phi [0.11, 0.18];
    # TIRT error [0.041, 0.115] mm, the controller's [7.6e-3, 1.35e-2] mm, of
    # phi / B = [5.6, 9.1] mm (0.7 % and 1.3 % of it).
    assert np.all(np.asarray(sat["s_ss_axis_max"]) < [9e-3, 9.5e-2])
    assert np.all(np.asarray(sat["tirt_error_ss_axis_max"]) < [8.5e-5, 2.3e-4])
    assert np.all(np.asarray(sat["controller_error_ss_axis_max"]) < [1.5e-5, 2.7e-5])
    assert max(result["checks"]["sat_tirt_error_over_bound"]) < 0.025  # measured 0.0126


@pytest.mark.slow
def test_sign_chatters_tenfold_more_than_sat(comparison):
    _, result = comparison
    sat, sign = result["modes"]["sat"], result["modes"]["sign"]
    # measured 4.77e4 against 9.87 m/s^3: 4800 times
    assert sign["chatter_index"] >= 2400 * sat["chatter_index"]
    assert result["checks"]["sign_over_sat_chatter"] >= 2400
    assert sat["chatter_index"] < 20.0                             # measured 9.87 m/s^3
    # sign's tracking stays comparable: measured 0.252 mm steady
    assert sign["tracking_error_ss_max"] < 5e-4


@pytest.mark.slow
def test_grasp_held_in_every_mode(comparison):
    _, result = comparison
    for m in MODES:
        assert result["modes"][m]["grasp_held"], m
    assert result["checks"]["grasp_held_all"]
    # measured slip 0.182 mm (sat), 0.094 mm (sign), 0.737 mm (off)
    slip_limit = {"sat": 3.6e-4, "sign": 1.9e-4, "off": 1.5e-3}
    for m in MODES:
        assert result["modes"][m]["slip_max"] < slip_limit[m], m


@pytest.mark.slow
def test_robust_ramp_as_the_readme_gives_it(tmp_path):
    """The README's robust_ramp table: the 12 s run in the three modes,
    each figure to about twice what it measured."""
    result = compare(load_scenario("robust_ramp"), tmp_path / "full", workers=2, figures=False)
    sat, sign, off = (result["modes"][m] for m in MODES)
    # measured: steady tracking 0.185 / 0.252 / 5.38 mm
    assert sat["tracking_error_ss_max"] < 3.7e-4
    assert sign["tracking_error_ss_max"] < 5e-4
    assert 2.7e-3 < off["tracking_error_ss_max"] < 1.1e-2
    assert result["checks"]["off_over_sat_tracking_error_ss"] >= 15      # measured 29
    # measured: sat's steady TIRT error (0.041, 0.145) mm
    assert np.all(np.asarray(sat["tirt_error_ss_axis_max"]) < [8.2e-5, 2.9e-4])
    # measured: chatter 2.9 (sat) and 4.8e4 m/s^3 (sign), 16,000 times
    assert sat["chatter_index"] < 6.0
    assert result["checks"]["sign_over_sat_chatter"] >= 8000
    # measured: slip 0.22 / 0.13 / 0.77 mm, the grasp held in every mode
    assert result["checks"]["grasp_held_all"]
    for m, limit in (("sat", 4.4e-4), ("sign", 2.6e-4), ("off", 1.6e-3)):
        assert result["modes"][m]["slip_max"] < limit, m


@pytest.mark.slow
def test_tradeoff_thinner_layer_tracks_better(tmp_path):
    """eqs 101-104: a larger omega_max thins phi and the steady error."""
    s = short_robust_ramp(duration=1.5)
    result = tradeoff(s, tmp_path, omegas=[50.0, 500.0], etas=[0.5], workers=2)
    assert (tmp_path / "tradeoff.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "tradeoff.json").read_text()) == result
    thick, thin = sorted(result["points"], key=lambda p: p["omega_max"][0])
    assert thin["phi_norm"] == pytest.approx(thick["phi_norm"] / 10)
    # measured steady TIRT error 0.175 mm (50 rad/s) and 0.103 mm (500 rad/s):
    # 0.59 of it; the chatter index 8.9 and 40.9 m/s^3: 4.6 times
    assert thin["tirt_error_ss_max"] < 0.8 * thick["tirt_error_ss_max"]
    assert thick["tirt_error_ss_max"] < 3.5e-4 and thin["tirt_error_ss_max"] < 2.1e-4
    assert thin["chatter_index"] > 2.5 * thick["chatter_index"]
    for p in (thick, thin):
        assert p["tirt_error_ss_max"] <= p["bound_peak_gain_norm"]
        assert p["grasp_held"] and p["status"] == "completed"


# ------------------------------------------------------------- sweep


def test_draw_sample_stays_within_the_bounds():
    base = replace(load_scenario("robust_ramp"), **{
        "uncertainty.arm_mass_error": 0.05, "uncertainty.joint_friction": 0.2})
    u = base.uncertainty
    draws = [draw_sample(base, i)[1] for i in range(200)]
    for p in draws:
        m0, m_model = p["object.mass"], p["controller.model_object_mass"]
        assert abs(m_model - m0) <= u.object_mass_error * m0 + 1e-12
        for arm in ("arm0", "arm1"):
            assert abs(p[f"{arm}.model_mass_scale"] - 1.0) <= u.arm_mass_error
            # friction force at 1.5 x the path's 1 m/s within the bound
            assert 0 <= p[f"{arm}.joint_damping"] * 1.5 <= u.joint_friction + 1e-12
        assert np.all(np.abs(p["disturbance.force"]) <= np.asarray(u.disturbance_force))
    masses = [p["object.mass"] for p in draws]
    assert min(masses) < 0.6 and max(masses) > 0.95  # spans [0.54, 1.0]
    scenario, again = draw_sample(base, 7)
    assert again == draws[7] and scenario.seed == base.seed + 7
    assert scenario.object.mass == again["object.mass"]


def test_run_sample_records_an_invalid_scenario():
    record = run_sample("controller: {mode: fast}\n", 3)
    assert record["index"] == 3 and "summary" not in record
    assert record["error_kind"] == "run" and "controller.mode" in record["error"]


def fail_on_index_4(scenario_yaml, index):
    """A per-sample function that raises for sample 4 (a forced failure)."""
    if index == 4:
        raise RuntimeError("forced failure of sample 4")
    return run_sample(scenario_yaml, index)


def must_not_run(scenario_yaml, index):
    raise AssertionError(f"sample {index} was run again")


def sweep_scenario():
    return short_robust_ramp(duration=1.5)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    return out, sweep(sweep_scenario(), 4, out, workers=2)


@pytest.mark.slow
def test_sweep_completes_finite(local_sweep):
    out, result = local_sweep
    assert result["samples"] == result["runs"] == 4 and result["failures"] == 0
    assert not result["nan_found"] and result["nan_runs"] == 0
    assert result["grasp_held_fraction"] == 1.0 and result["statuses"] == {"completed": 4}
    # measured over the 4 samples: worst steady tracking error 0.159 mm,
    # TIRT error 0.095 mm, slip 0.120 mm; u~ at [0.36, 0.26] of ut_ub
    worst = result["worst"]
    assert worst["tracking_error_ss_max"]["value"] < 3.2e-4
    assert worst["tirt_error_ss_max"]["value"] < 1.9e-4
    assert worst["slip_max"]["value"] < 2.4e-4
    assert np.all(np.asarray(result["u_tilde_ratio_max"][:2]) < [0.7, 0.5])
    assert result["u_tilde_ratio_max"][2] is None  # a locked box has no theta axis
    assert result["workers"] == 2 and result["executor"].startswith("ProcessPoolExecutor")
    assert json.loads((out / "sweep.json").read_text()) == result
    assert (out / "sweep_hist.png").stat().st_size > 10_000
    masses = set()
    for i in range(4):
        record = json.loads((out / "runs" / f"{i}.json").read_text())
        assert record["index"] == i and record["seed"] == i
        assert record["summary"]["status"] == "completed"
        masses.add(record["parameters"]["object.mass"])
        assert record["summary"]["tracking_error_ss_max"] <= result["worst"]["tracking_error_ss_max"]["value"]
    assert len(masses) == 4


@pytest.mark.slow
def test_sweep_rerun_skips_and_failure_is_recorded(local_sweep):
    out, _ = local_sweep
    again = sweep(sweep_scenario(), 4, out, workers=2, work=must_not_run)
    assert again["ran"] == 0 and again["skipped"] == 4 and again["failures"] == 0
    # One more sample, forced to fail: recorded, and sweep.json says so.
    extended = sweep(sweep_scenario(), 5, out, workers=2, work=fail_on_index_4)
    assert extended["ran"] == 1 and extended["skipped"] == 4
    assert extended["failures"] == 1 and extended["runs"] == 4
    assert extended["failed_samples"][0]["index"] == 4
    record = json.loads((out / "runs" / "4.json").read_text())
    assert "forced failure" in record["error"] and record["error_kind"] == "run"
    # An error is final unless retried; retried, sample 4 runs for real.
    assert sweep(sweep_scenario(), 5, out, workers=1, work=must_not_run)["failures"] == 1
    retried = sweep(sweep_scenario(), 5, out, workers=1, retry_failed=True)
    assert retried["ran"] == 1 and retried["failures"] == 0 and retried["runs"] == 5


@pytest.mark.slow
def test_sweep_refuses_another_scenario_in_the_same_folder(local_sweep):
    from dualarm_drake.scenario.config import ScenarioError
    out, _ = local_sweep
    with pytest.raises(ScenarioError, match="holds a sweep of (another scenario|the same "
                                            "scenario with duration)"):
        sweep(short_robust_ramp(duration=1.0), 4, out, work=must_not_run)


def test_sweep_overwrite_replaces_a_sweep_of_other_settings(tmp_path):
    """Only the duration differs: the refusal says so; --overwrite
    replaces the recorded sweep (its records and its summary go)."""
    from dualarm_drake.scenario.config import ScenarioError
    first = sweep(short_robust_ramp(duration=0.2), 2, tmp_path)
    assert first["runs"] == 2
    with pytest.raises(ScenarioError, match="the same scenario with duration 0.2 s, not 0.1 s"):
        sweep(short_robust_ramp(duration=0.1), 1, tmp_path)
    again = sweep(short_robust_ramp(duration=0.1), 1, tmp_path, overwrite=True)
    assert again["runs"] == 1 and again["ran"] == 1
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["0.json"]


@pytest.mark.slow
def test_sweep_on_a_dask_cluster_gives_the_same_samples(local_sweep, tmp_path):
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster
    local_out, _ = local_sweep
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        result = sweep(sweep_scenario(), 2, tmp_path, scheduler=cluster.scheduler_address)
    assert result["executor"].startswith("dask.distributed") and result["workers"] == 2
    assert result["runs"] == 2 and result["failures"] == 0 and not result["nan_found"]
    for i in range(2):
        here = json.loads((tmp_path / "runs" / f"{i}.json").read_text())
        there = json.loads((local_out / "runs" / f"{i}.json").read_text())
        # The same plant and, bit for bit, the same result: the default
        # distributor path computes in plain Python floats, whatever the
        # process's memory layout.
        assert here["parameters"] == there["parameters"]
        for key in ("tracking_error_ss_max", "slip_max", "chatter_index", "energy"):
            assert here["summary"][key] == there["summary"][key], key


def test_missing_dask_names_the_cluster_extra(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(MissingDependency, match=r"pip install -e \.\[cluster\]"):
        make_executor(1, "tcp://127.0.0.1:1")


@pytest.mark.slow
def test_cli_registers_compare_and_sweep(tmp_path, capsys):
    args = cli._parser().parse_args(["compare", "--out", str(tmp_path), "--tradeoff"])
    assert args.scenario == "robust_ramp" and args.tradeoff
    status = cli.main(["sweep", "robust_ramp", "--samples", "1", "--out", str(tmp_path / "s"),
                       "--duration", "0.5", "--set", "reference.waypoints=[[0,0],[2,2]]",
                       "--set", "reference.segment_durations=[2.0]"])
    assert status == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["runs"] == 1 and printed["failures"] == 0
    assert cli.main(["sweep", "--samples", "0", "--out", str(tmp_path / "z")]) == cli.EXIT_BAD_INPUT


@pytest.mark.slow
def test_sweep_replaces_its_pool_and_finishes(tmp_path, monkeypatch, local_sweep):
    """With one sample per worker before a fresh pool, a sweep of 3 runs on
    2 pools and finishes with the same records as the single pool."""
    import dualarm_drake.experiments.sweep as sweep_module
    monkeypatch.setattr(sweep_module, "MAX_TASKS_PER_CHILD", 1)
    result = sweep(sweep_scenario(), 3, tmp_path, workers=2)
    assert result["runs"] == 3 and result["failures"] == 0
    local_out, _ = local_sweep
    for i in range(3):
        here = json.loads((tmp_path / "runs" / f"{i}.json").read_text())
        there = json.loads((local_out / "runs" / f"{i}.json").read_text())
        assert here["summary"]["energy"] == there["summary"]["energy"]
