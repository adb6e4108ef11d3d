"""dualarm-sim bench end to end, on a short run: every figure it prints is
measured, and each per-system ablation retraces the full loop's motion."""

import json

from dualarm_drake.cli import main


def test_bench_runs_end_to_end_and_its_ablations_retrace_the_loop(tmp_path):
    out = tmp_path / "bench"
    assert main(["bench", "paper_ramp", "--duration", "0.4", "--repeats", "1", "--no-sweep",
                 "--no-memory", "--out", str(out)]) == 0
    result = json.loads((out / "bench.json").read_text())
    for key in ("physics_only_us_per_step", "closed_loop_us_per_step",
                "physics_replay_us_per_step", "distributor_us_median"):
        assert result[key] > 0, key
    assert 0 < result["closed_loop_over_replay"] < 1  # the physics is the smaller part
    # The replays of each block's logged outputs drive the same motion, bit for bit.
    assert result["per_system_retraced"] and all(result["per_system_retraced"].values())
    # The certified distributor and Clarabel on the run's logged problems.
    assert result["distributor_vs_clarabel_path_max_force_difference"] < 1e-9
