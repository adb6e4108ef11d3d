"""The run figures of a box free to turn (object.rotation = free):
time_histories.png's orientation and moment panels, and the trajectory
figure's turned box."""

import math

import numpy as np
import pytest
from matplotlib import patches
from PIL import Image

from dualarm_drake.report import plots
from dualarm_drake.report.animate import box_corners, face_frame
from dualarm_drake.scenario.config import load_scenario
from dualarm_drake.simulation.simulate import simulate

#: The turn_ramp run's length: theta_r reaches pi/6 * 0.3 = 0.157 rad.
TURN_DURATION = 3.0


def _run(tmp_path_factory, name, duration, *overrides):
    out = tmp_path_factory.mktemp(name)
    run = simulate(scenario=load_scenario(name, list(overrides), duration), out_dir=out)
    return run, out


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    return _run(tmp_path_factory, "free_ramp", 3.0)


@pytest.fixture(scope="module")
def turn(tmp_path_factory):
    return _run(tmp_path_factory, "turn_ramp", TURN_DURATION)


@pytest.fixture(scope="module")
def locked(tmp_path_factory):
    return _run(tmp_path_factory, "paper_ramp", 1.0)


def _panels(fig):
    return {ax.get_gid(): ax for ax in fig.axes if ax.get_gid()}


@pytest.mark.parametrize("which", ["free", "turn", "locked"])
def test_figures_are_written(request, which):
    run, out = request.getfixturevalue(which)
    assert "figure_error" not in run.summary
    for name, min_size in (("time_histories.png", 150_000), ("fig5_trajectories.png", 30_000)):
        assert (out / name).stat().st_size > min_size, name
    w, h = Image.open(out / "time_histories.png").size
    # Two columns for a free box, one for a locked one; sane either way.
    if which == "locked":
        assert w == 990 and 2150 < h < 2350  # 9 in wide, 8 panels (with the moment)
    else:
        assert w == 1760 and 1400 < h < 1500  # 16 in wide, 2 columns of 5 panels


def test_free_box_panels_show_theta_and_the_moment(turn):
    run, _ = turn
    L = run.logs
    fig = plots.time_histories_figure(run)
    try:
        panels = _panels(fig)
        assert set(panels) == set(plots.PANELS)
        lines = {ln.get_label(): ln for ln in panels["orientation"].get_lines()}
        for key, label in (("theta_ref", "θ_r (reference)"), ("theta_t", "θ_t (TIRT)"),
                           ("theta_obj", "θ (plant)")):
            np.testing.assert_array_equal(lines[label].get_ydata(), L[key])
        # theta_r: pi/6 over 10 s; the TIRT and the box follow it.
        assert L["theta_ref"][-1] == pytest.approx(math.pi / 6 * TURN_DURATION / 10, rel=1e-9)
        assert abs(L["theta_t"][-1] - L["theta_ref"][-1]) < 1e-3
        moment = {ln.get_label() for ln in panels["moment"].get_lines()}
        assert "m_d (desired)" in moment
        assert "m_contact (measured contact forces)" in moment
        assert "moment_balance = false" not in panels["moment"].get_title()
        # u and s show x and y (the theta axis has its own panel).
        assert [ln.get_label() for ln in panels["u"].get_lines()] == ["u_x", "u_y"]
        np.testing.assert_array_equal(panels["theta_axis"].get_lines()[0].get_ydata(), L["s"][:, 2])
    finally:
        plots.plt.close(fig)


def test_locked_box_omits_the_orientation_panels(locked):
    run, _ = locked
    assert not np.any(run.logs["theta_obj"]) and not np.any(run.logs["m_d"])
    fig = plots.time_histories_figure(run)
    try:
        panels = _panels(fig)
        expected = {"tracking", "u", "s", "u_tilde", "tangential", "contact", "share"}
        assert set(panels) == expected | {"moment"}
        assert "locked" in fig._suptitle.get_text()
    finally:
        plots.plt.close(fig)


def test_face_components_put_measured_forces_inside_the_turned_cones(turn):
    """On turn_ramp (theta up to 0.157 rad) the forces each arm puts on the
    box lie inside the friction cone (mu = 0.5) about its face's turned
    normal, whose tangential component is not the world's y."""
    run, _ = turn
    L = run.logs
    held = L["t"] <= TURN_DURATION
    assert L["theta_obj"][held].max() > 0.15
    for i in (0, 1):
        f = L[f"f_contact{i}"][held]
        fn, ft = plots.face_components(f, L["theta_obj"][held], i)
        n, t = face_frame(L["theta_obj"][held], i)
        np.testing.assert_allclose(fn[:, None] * n + ft[:, None] * t, f, atol=1e-12)
        assert np.all(fn > 10.0)
        assert np.max(np.abs(ft) / (0.5 * fn)) <= 1.0 + 1e-9
        if i == 0:  # the turned frame matters: f_t is not the world's f_y
            assert np.max(np.abs(ft - f[:, 1])) > 1.5  # measured 2.3 N at 0.157 rad
    fn, ft = plots.face_components(L["f_contact1"], np.zeros(len(L["t"])), 1)
    np.testing.assert_array_equal(fn, -L["f_contact1"][:, 0])
    np.testing.assert_array_equal(ft, L["f_contact1"][:, 1])


def _edge_distance(point, a, b):
    """Signed distance of point from the line a -> b (> 0 on its left)."""
    d = (b - a) / np.linalg.norm(b - a)
    return float(d[0] * (point - a)[1] - d[1] * (point - a)[0])


def test_trajectory_figure_draws_the_box_turned_with_the_fingertips_on_its_faces(turn):
    """The boxes drawn along the path are object.size at x_obj turned by
    theta_obj; while the grasp holds, each fingertip drawn beside them
    touches its face (its centre r + the contact's penetration, < 0.4 mm,
    outside the face's line), which an unturned box would miss by 0.9 mm."""
    run, _ = turn
    L, s = run.logs, run.scenario
    size, r = np.asarray(s.object.size), s.arm0.fingertip_radius
    ks = plots.pose_indices(L["t"])
    assert len(ks) == plots.POSE_COUNT and ks[0] == 0 and ks[-1] == len(L["t"]) - 1
    fig = plots.trajectories_figure(run)
    try:
        ax = fig.axes[0]
        boxes = [p for p in ax.patches if isinstance(p, patches.Polygon)]
        tips = [p for p in ax.patches if isinstance(p, patches.Circle)]
        assert len(boxes) == len(ks) and len(tips) == 2 * len(ks)
        checked, unturned_miss = 0, 0.0
        for n, k in enumerate(ks):
            corners = boxes[n].get_xy()[:4]
            np.testing.assert_allclose(corners, box_corners(L["x_obj"][k], size, L["theta_obj"][k]))
            edge = corners[1] - corners[0]  # the bottom edge turns by theta
            assert math.atan2(edge[1], edge[0]) == pytest.approx(L["theta_obj"][k], abs=1e-12)
            tip0, tip1 = tips[2 * n].center, tips[2 * n + 1].center
            np.testing.assert_array_equal(tip0, L["x_ee0"][k])
            if L["t"][k] <= TURN_DURATION:
                # Left face: corners 3 -> 0; right face: corners 1 -> 2 (counter-clockwise).
                square = box_corners(L["x_obj"][k], size, 0.0)
                for tip, (a, b) in ((tip0, (3, 0)), (tip1, (1, 2))):
                    gap = -_edge_distance(tip, corners[a], corners[b]) - r
                    assert -4e-4 < gap < 0.0
                    unturned_miss = max(unturned_miss,
                                        abs(-_edge_distance(tip, square[a], square[b]) - r))
                checked += 1
        assert checked == plots.POSE_COUNT and L["theta_obj"][ks[checked - 1]] > 0.15
        assert unturned_miss > 8e-4  # measured 0.94 mm at theta = 0.142 rad
        inset = ax.child_axes[0]  # the last instant, with the reference pose dashed
        ref = [p for p in inset.patches if isinstance(p, patches.Polygon) and p.get_linestyle() == "--"]
        np.testing.assert_allclose(ref[0].get_xy()[:4],
                                   box_corners(L["x_ref"][-1], size, L["theta_ref"][-1]))
    finally:
        plots.plt.close(fig)


def test_figures_redraw_from_the_run_folder(turn, tmp_path):
    run, out = turn
    again = plots.load_run(out)
    assert again.scenario == run.scenario and again.summary["status"] == run.summary["status"]
    np.testing.assert_array_equal(again.logs["theta_obj"], run.logs["theta_obj"])
    plots.time_histories(again, tmp_path / "th.png")
    plots.fig5_trajectories(again, tmp_path / "fig5.png")
    assert Image.open(tmp_path / "th.png").size == Image.open(out / "time_histories.png").size
