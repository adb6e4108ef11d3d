"""dualarm-sim compare SCENARIO --moment-balance (issue 10): a box free to
turn, with the distributor's moment balance and without it (the paper's
distributor, eqs 13-14, on a free box)."""

import json

import numpy as np
import pytest
from PIL import Image

from dualarm_drake import cli
from dualarm_drake.compare import BALANCE_FIELDS, BALANCE_VARIANTS
from dualarm_drake.scenario import scenario_from_yaml

#: free_ramp for 2.5 s: without the moment balance the box turns and the
#: grasp is lost at t = 2.07 s (slip > safety.max_slip), which the
#: comparison reports as a result.
DURATION = 2.5


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("balance")
    status = cli.main(["compare", "free_ramp", "--moment-balance", "--duration", str(DURATION),
                       "--out", str(out), "--no-figures"])
    return out, status, json.loads((out / "compare.json").read_text())


def test_writes_both_variants_and_their_figures(compared):
    out, status, result = compared
    assert status == 0  # a lost grasp is a result, not an error
    assert list(result["variants"]) == [name for name, _ in BALANCE_VARIANTS]
    for name, mb in BALANCE_VARIANTS:
        f = result["variants"][name]
        scenario = scenario_from_yaml((out / name / "scenario.yaml").read_text())
        assert scenario.distributor.moment_balance is mb and f["moment_balance"] is mb
        summary = json.loads((out / name / "summary.json").read_text())
        assert {k: f[k] for k in BALANCE_FIELDS} == {k: summary.get(k) for k in BALANCE_FIELDS}
        with np.load(out / name / "log.npz") as log:
            assert f["theta_final"] == log["theta_obj"][-1]
            assert f["orientation_error_max"] == np.max(np.abs(log["theta_ref"] - log["theta_obj"]))
            assert (f["m_contact_ss_mean_abs"] is None) == ("m_contact" not in log.files)
    md = (out / "compare.md").read_text()
    for name, _ in BALANCE_VARIANTS:
        assert f"| {name} | " in md
    assert md.count("\n|") == 4  # heading, rule, two variants: no stray | in a cell
    assert Image.open(out / "compare_theta.png").size == (990, 770)
    assert (out / "compare_theta.png").stat().st_size > 30_000


def test_without_the_moment_balance_the_free_box_is_lost(compared):
    """The paper's distributor ignores m_d: nothing holds theta, the box
    turns 0.4 rad by 1.5 s and slips out at 2.07 s (measured); the run
    stops there and the comparison says so."""
    out, _, result = compared
    f = result["variants"]["no_moment_balance"]
    assert f["status"] == "stopped" and f["grasp_held"] is False
    assert f["reason"].startswith("grasp lost at t = ")
    assert f["orientation_error_max"] > 1.0 and f["slip_max"] > 0.01  # measured 1.42 rad, 10.7 mm
    assert 1.5 < f["duration"] < DURATION and f["infeasible_steps"] == 0
    assert result["checks"]["grasp_held"]["no_moment_balance"] is False
    assert "no_moment_balance: stopped: grasp lost" in (out / "compare.md").read_text()


def test_locked_box_is_refused_before_running(tmp_path, capsys):
    status = cli.main(["compare", "paper_ramp", "--moment-balance", "--out", str(tmp_path / "x")])
    assert status == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "object.rotation" in err and "must be 'free'" in err
    assert not (tmp_path / "x").exists()
