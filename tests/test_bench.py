"""dualarm-sim bench end to end, on a short run: every figure it prints is
measured, each per-system ablation retraces the full loop's motion, each
ratio has one key that reads numerator over denominator, and each
per-system cost is printed beside its noise."""

import json

from dualarm_drake.cli import main


def test_bench_runs_end_to_end_and_its_ablations_retrace_the_loop(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", "paper_ramp", "--duration", "0.4", "--repeats", "1", "--no-sweep",
                 "--no-memory", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads((out / "bench.json").read_text())
    for key in ("physics_only_us_per_step", "closed_loop_us_per_step",
                "physics_replay_us_per_step", "distributor_us_median"):
        assert result[key] > 0, key
    # Speed is measured, never asserted (replay_over_closed_loop measured
    # 0.38 here): what is asserted is structure, the figures' arithmetic
    # and the replays retracing the loop bit for bit (below; the physics
    # replay's in test_closed_loop).
    assert result["control_stack_us_per_step"] == (result["closed_loop_us_per_step"]
                                                   - result["physics_replay_us_per_step"])
    # One key per ratio, named numerator over denominator.
    ratios = {"physics_over_closed_loop": ("physics_only_us_per_step", "closed_loop_us_per_step"),
              "replay_over_closed_loop": ("physics_replay_us_per_step", "closed_loop_us_per_step"),
              "fresh_over_distributor": ("fresh_program_us_median", "distributor_us_median")}
    assert sorted(k for k in result if "_over_" in k) == sorted(ratios)
    for key, (num, den) in ratios.items():
        assert result[key] == result[num] / result[den], key
        assert sum(line.split()[0] == key for line in printed.splitlines()) == 1, key
    # The replays of each block's logged outputs drive the same motion, bit for bit.
    assert result["per_system_retraced"] and all(result["per_system_retraced"].values())
    # Each named system's cost beside its noise, printed with why a cost can be negative.
    spread = result["per_system_spread_us"]
    assert set(spread) == set(result["per_system_us"]) - {"rest"}
    assert all(v >= 0 for v in spread.values())
    assert "can come out negative" in printed
    for name, cost in result["per_system_us"].items():
        row = [line for line in printed.splitlines() if line.split()[:1] == [name]]
        assert len(row) == 1 and f"{cost:8.1f}" in row[0], (name, row)
        if name != "rest" and abs(cost) <= spread[name]:
            assert row[0].endswith("(within the noise)"), row
    # The certified distributor and Clarabel on the run's logged problems:
    # the same KKT vertex, to rounding (measured 1.3e-15 of the force
    # scale; 1e-12 is Clarabel's own tolerances, its polish aside).
    assert result["distributor_vs_clarabel_path_max_force_difference"] < 1e-12
