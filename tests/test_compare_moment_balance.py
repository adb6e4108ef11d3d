"""dualarm-sim compare SCENARIO --moment-balance: a box free to turn, with
the distributor's moment balance and without it (the paper's distributor,
eqs 13-14, on a free box)."""

import json

import numpy as np
import pytest
from PIL import Image

from dualarm_drake import cli
from dualarm_drake.experiments.compare import BALANCE_FIELDS, BALANCE_VARIANTS
from dualarm_drake.scenario.config import scenario_from_yaml

#: free_ramp for 2.5 s with a 0.05 N m torque step on the box from t =
#: 0.5 s, inside the bound the theta axis's ut_ub is computed from.
DURATION = 2.5
TORQUE = ["--set", "disturbance.kind=step", "--set", "disturbance.torque=0.05",
          "--set", "disturbance.start_time=0.5", "--set", "uncertainty.disturbance_torque=0.05",
          "--set", "controller.orientation.u_tilde_ub=null"]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("balance")
    status = cli.main(["compare", "free_ramp", "--moment-balance", "--duration", str(DURATION),
                       *TORQUE, "--out", str(out), "--no-figures"])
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


def test_without_the_moment_balance_the_box_turns_far_more(compared):
    """With the moment balance the torque step turns the box by 2.7 mrad at
    most and theta returns to 0; the paper's distributor (eqs 13-14)
    ignores m_d and the same step turns it by 35 mrad (measured); both
    hold the grasp over these 2.5 s (without the balance it is lost at the
    ramp's corner, t = 10.1 s, on the full run)."""
    out, _, result = compared
    with_mb, without = (result["variants"][name] for name, _ in BALANCE_VARIANTS)
    assert with_mb["status"] == without["status"] == "completed"
    assert with_mb["orientation_error_max"] < 5.5e-3
    assert abs(with_mb["theta_final"]) < 1e-6
    assert without["orientation_error_max"] > 8 * with_mb["orientation_error_max"]
    assert without["orientation_error_max"] > 0.02
    assert result["checks"]["grasp_held"]["no_moment_balance"] is True


def test_locked_box_is_refused_before_running(tmp_path, capsys):
    status = cli.main(["compare", "paper_ramp", "--moment-balance", "--out", str(tmp_path / "x")])
    assert status == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "object.rotation" in err and "must be 'free'" in err
    assert not (tmp_path / "x").exists()
