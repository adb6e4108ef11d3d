"""The run figures of a box free to turn (object.rotation = free):
time_histories.png's orientation and moment panels, and the trajectory
figure's turned box."""

import math
import types
from pathlib import Path

import numpy as np
import pytest
from matplotlib import patches
from PIL import Image

from dualarm_drake.experiments import sweep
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
    for name, min_size in (("time_histories.png", 150_000), ("fig5_trajectories.png", 30_000),
                           ("joints.png", 80_000)):
        assert (out / name).stat().st_size > min_size, name
    assert Image.open(out / "joints.png").size == (1870, 990)   # 17 x 9 in: 2 arms, 3 rows
    w, h = Image.open(out / "time_histories.png").size
    # Two columns for a free box, one for a locked one; sane either way.
    if which == "locked":
        assert w == 1210 and 2150 < h < 2350  # 11 in wide, 8 panels (with the moment)
    else:
        assert w == 2090 and 1400 < h < 1500  # 19 in wide, 2 columns of 5 panels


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
    plots.joints(again, tmp_path / "joints.png")
    assert Image.open(tmp_path / "th.png").size == Image.open(out / "time_histories.png").size
    assert Image.open(tmp_path / "joints.png").size == Image.open(out / "joints.png").size


# ------------------------------------------------------------- layout


#: An L-shaped path (right, then up), the shape a fixed inset covered.
L_WAYPOINTS = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]


def _l_run():
    """A run along L_WAYPOINTS drawn from made-up logs (the figure needs no
    simulation): the box on the path, the fingertips 0.12 m either side."""
    scenario = load_scenario("paper_ramp", ["reference.waypoints=[[0, 0], [10, 0], [10, 10]]",
                                            "reference.segment_durations=[8, 8]"], 18.0)
    t = np.linspace(0.0, 18.0, 1801)
    u = np.clip(t / 8.0, 0.0, 2.0)
    x = np.column_stack([10.0 * np.minimum(u, 1.0), 10.0 * np.maximum(u - 1.0, 0.0)])
    zero = np.zeros(len(t))
    logs = {"t": t, "x_obj": x, "x_ref": x, "x_ee0": x - [0.12, 0.0], "x_ee1": x + [0.12, 0.0],
            "theta_obj": zero, "theta_ref": zero}
    return types.SimpleNamespace(scenario=scenario, logs=logs,
                                 summary={"final_position_error": 1e-4})


def _densified(points, n=200):
    points = np.asarray(points, float)
    return np.vstack([a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
                      for a, b in zip(points[:-1], points[1:])])


def _inside(points, bounds):
    x0, y0, w, h = bounds
    return np.sum((points[:, 0] >= x0) & (points[:, 0] <= x0 + w)
                  & (points[:, 1] >= y0) & (points[:, 1] <= y0 + h))


def test_inset_corner_is_the_one_the_path_leaves_empty():
    l_path = _densified([[0.05, 0.05], [0.95, 0.05], [0.95, 0.95]])
    corner = plots.inset_corner(l_path)
    assert corner == "upper left"
    assert _inside(l_path, plots._corner_bounds(corner, plots.INSET_FOOTPRINT)) == 0
    # The paper's ramp leaves two corners empty: the tie goes to the first.
    assert plots.inset_corner(_densified([[0.05, 0.05], [0.95, 0.95]])) == "lower right"
    # Every corner holds some: the one with fewest wins.
    crowded = np.vstack([np.full((n, 2), c) for n, c in
                         ((5, [0.1, 0.1]), (3, [0.9, 0.1]), (1, [0.1, 0.9]), (4, [0.9, 0.9]))])
    assert plots.inset_corner(crowded) == "upper left"
    assert plots.inset_corner(np.full((2, 2), np.nan)) == plots.INSET_CORNERS[0]


def _check_trajectory_layout(fig, logs):
    """The inset, its title and tick labels inside the main axes and clear
    of every drawn path sample; the time labels inside the axes and clear
    of each other and of the inset; the legend outside the axes."""
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    (inset,) = ax.child_axes
    tight = inset.get_tightbbox(renderer)
    assert frame.x0 < tight.x0 and tight.x1 < frame.x1
    assert frame.y0 < tight.y0 and tight.y1 < frame.y1
    drawn = ax.transData.transform(np.vstack([logs[k] for k in ("x_obj", "x_ee0", "x_ee1")]))
    assert not np.any((drawn[:, 0] > tight.x0) & (drawn[:, 0] < tight.x1)
                      & (drawn[:, 1] > tight.y0) & (drawn[:, 1] < tight.y1))
    labels = [t.get_window_extent(renderer) for t in ax.texts if t.get_text().endswith(" s")]
    assert len(labels) >= plots.POSE_COUNT - 1
    for n, a in enumerate(labels):
        assert frame.x0 <= a.x0 and a.x1 <= frame.x1 and frame.y0 <= a.y0 and a.y1 <= frame.y1
        assert not a.overlaps(tight)
        assert not any(a.overlaps(b) for b in labels[n + 1:])
    assert not ax.get_legend().get_window_extent(renderer).overlaps(frame)


def test_trajectory_figure_on_an_l_shaped_path_leaves_the_corner_visible():
    run = _l_run()
    fig = plots.trajectories_figure(run)
    try:
        _check_trajectory_layout(fig, run.logs)
        assert len(fig.axes[0].texts) == plots.POSE_COUNT  # room for every time label
    finally:
        plots.plt.close(fig)


@pytest.mark.parametrize("which", ["turn", "locked"])
def test_trajectory_figure_layout_on_the_ramp(request, which):
    run, _ = request.getfixturevalue(which)
    fig = plots.trajectories_figure(run)
    try:
        _check_trajectory_layout(fig, run.logs)
    finally:
        plots.plt.close(fig)


@pytest.mark.parametrize("which", ["turn", "locked"])
def test_time_histories_legends_and_labels_fit(request, which):
    """Each panel's legend lies outside every panel's frame and clear of
    the other panels' titles and labels; each y label is no taller than
    its panel."""
    run, _ = request.getfixturevalue(which)
    fig = plots.time_histories_figure(run)
    try:
        renderer = fig.canvas.get_renderer()
        panels = _panels(fig)
        frames = [a.get_window_extent(renderer) for a in fig.axes if a.get_visible()]
        for name, ax in panels.items():
            legend = ax.get_legend().get_window_extent(renderer)
            assert 0 <= legend.x0 and legend.x1 <= fig.bbox.x1, name
            assert not any(legend.overlaps(f) for f in frames), name
            others = [a for a in fig.axes if a.get_visible()
                      and a.get_subplotspec() != ax.get_subplotspec()]
            assert not any(legend.overlaps(a.get_tightbbox(renderer)) for a in others), name
            label = ax.yaxis.label.get_window_extent(renderer)
            assert label.height <= ax.get_window_extent(renderer).height, name
    finally:
        plots.plt.close(fig)


def test_time_histories_labels_name_what_they_show(turn):
    run, _ = turn
    fig = plots.time_histories_figure(run)
    try:
        panels = _panels(fig)
        legend = [t.get_text() for t in panels["contact"].get_legend().get_texts()]
        assert {f"desired f_d{i}{j}" for i in "01" for j in "xy"} <= set(legend)
        share = panels["share"].get_title()
        assert "⁰" not in share and r"\hat m_0 g" in share  # the model's weight, as mathtext
    finally:
        plots.plt.close(fig)


def test_sweep_histogram_bars_have_edges(monkeypatch):
    figures = []
    monkeypatch.setattr(sweep.outputs, "save_figure", lambda fig, path: figures.append(fig))
    rng = np.random.default_rng(0)
    records = [{"summary": {"tracking_error_ss_max": e, "tirt_error_ss_max": e, "slip_max": e},
                "parameters": {"object.mass": m, "disturbance.force": [0.0, 0.1]}}
               for e, m in zip(rng.uniform(1e-4, 1e-3, 40), rng.uniform(0.8, 1.2, 40))]
    scenario = types.SimpleNamespace(name="fake", duration=1.0)
    sweep.plot_histograms(scenario, records, None)
    (fig,) = figures
    try:
        for ax in fig.axes[:3]:
            bars = [p for p in ax.patches if isinstance(p, patches.Rectangle)]
            assert bars
            for bar in bars:
                assert bar.get_linewidth() > 0 and bar.get_edgecolor()[3] > 0
                assert bar.get_edgecolor()[:3] != bar.get_facecolor()[:3]
    finally:
        plots.plt.close(fig)


# ------------------------------------------------- revolute arms, joints.png

OWN_ARM = Path(plots.__file__).parents[1] / "scenario/examples/own_arm.yaml"


@pytest.fixture(scope="module")
def own_arm(tmp_path_factory):
    """The shipped example of two arms of a user's URDF (links of 0.6 and
    0.5 m, limits +-2.9 rad, +-3 rad/s, 200 N m), 1 s."""
    out = tmp_path_factory.mktemp("own_arm")
    return simulate(scenario=load_scenario(str(OWN_ARM), duration=1.0), out_dir=out), out


def test_the_trajectory_figure_draws_revolute_links(own_arm):
    """At each marked instant each revolute arm's base, joints and fingertip
    are drawn where the plant's chain puts them at the logged q
    (PlanarChain.joint_points, to 1e-12): the base at the weld, the last
    point at the logged fingertip; the view holds the bases."""
    run, _ = own_arm
    L = run.logs
    ks = plots.pose_indices(L["t"])
    fig = plots.trajectories_figure(run)
    try:
        ax = fig.axes[0]
        for i, base in ((0, (-0.4, 0.25)), (1, (0.7, 0.25))):
            lines = [ln for ln in ax.get_lines() if ln.get_gid() == f"links{i}"]
            assert len(lines) == len(ks)
            chain = run.handles.plant_handles.kinematics[i]
            for line, k in zip(lines, ks):
                drawn = np.column_stack(line.get_data())
                np.testing.assert_allclose(drawn, chain.joint_points(L[f"q{i}"][k]), rtol=0,
                                           atol=1e-12)
                np.testing.assert_allclose(drawn[0], base, atol=1e-12)
                np.testing.assert_allclose(drawn[-1], L[f"x_ee{i}"][k], atol=1e-12)
                assert abs(np.linalg.norm(drawn[1] - drawn[0]) - 0.6) < 1e-12
            x0, x1 = ax.get_xlim()
            assert x0 < base[0] < x1
    finally:
        plots.plt.close(fig)


def _legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_joints_figure_shows_q_qd_tau_against_the_files_limits(own_arm, tmp_path):
    """joints.png of the URDF arms: q, qd and tau_act of each joint as
    logged; the file's +-2.9 rad travel drawn (within the view), its 3
    rad/s and 200 N m named in the legend with how far beyond the peak
    they lie (the curves would flatten: measured peaks 0.39 rad/s and
    20.1 N m); each title the closest approach to a limit, the log's own.
    The figure drawn again from the run folder has the same panels."""
    run, out = own_arm
    L = run.logs
    fig = plots.joints_figure(run)
    try:
        panels = _panels(fig)
        assert set(panels) == {f"arm{i}_{k}" for i in (0, 1) for k in ("q", "qd", "tau")}
        for i in (0, 1):
            series = {"q": L[f"q{i}"], "qd": L[f"qd{i}"], "tau": L["tau"][:, 2 * i:2 * i + 2]}
            for key, data in series.items():
                ax = panels[f"arm{i}_{key}"]
                curves = [ln for ln in ax.get_lines() if ln.get_label() in ("shoulder", "elbow")]
                for j, line in enumerate(curves):
                    np.testing.assert_array_equal(line.get_ydata(), data[:, j])
            q = panels[f"arm{i}_q"]
            dashed = sorted(ln.get_ydata()[0] for ln in q.get_lines() if ln.get_linestyle() == "--"
                            and len(ln.get_ydata()))
            assert dashed == [-2.9, 2.9]
            assert "limit ±2.9 rad" in _legend_texts(q)
            room = min(float(np.min(2.9 - np.abs(L[f"q{i}"]))), 5.8)
            assert f"closest to a limit {room:.3g} rad" in q.get_title()
            (qd_note,) = [t for t in _legend_texts(panels[f"arm{i}_qd"]) if "limit" in t]
            assert qd_note.startswith("limit ±3 rad/s (off the view: ")
            peak = float(np.max(np.abs(L[f"qd{i}"])))
            assert 0.2 < peak < 0.5   # measured 0.39, 0.36 rad/s
            assert f"{3.0 / peak:.3g}× the peak" in qd_note
            (tau_note,) = [t for t in _legend_texts(panels[f"arm{i}_tau"]) if "limit" in t]
            assert tau_note.startswith("limit ±200 N m (off the view: ")
    finally:
        plots.plt.close(fig)
    again = plots.joints_figure(plots.load_run(out))
    try:
        for key, ax in _panels(again).items():
            assert ax.get_title() == panels[key].get_title()
            assert _legend_texts(ax) == _legend_texts(panels[key])
    finally:
        plots.plt.close(again)


def test_joints_figure_of_the_papers_arms_and_a_scenario_effort_limit(tmp_path):
    """Prismatic arms: the scenario's +-15 m travel named off the view,
    no velocity limit; arm0.effort_limit = 80 N drawn on arm 0's tau
    (within the view: the run's forces reach 71 N) and none on arm 1's."""
    run = simulate(scenario=load_scenario("paper_ramp", ["arm0.effort_limit=80"], 0.2),
                   out_dir=tmp_path)
    fig = plots.joints_figure(run)
    try:
        panels = _panels(fig)
        (note,) = [t for t in _legend_texts(panels["arm0_q"]) if "limit" in t]
        assert note.startswith("limit ±15 m (off the view")
        assert panels["arm0_qd"].get_title() == "q̇: no limit given"
        tau0 = panels["arm0_tau"]
        dashed = sorted(ln.get_ydata()[0] for ln in tau0.get_lines() if ln.get_linestyle() == "--"
                        and len(ln.get_ydata()))
        assert dashed == [-80.0, 80.0] and "limit ±80 N" in _legend_texts(tau0)
        assert panels["arm1_tau"].get_title() == "τ_act: no limit given"
        assert 60 < float(np.max(np.abs(run.logs["tau"][:, :2]))) < 80   # measured 71 N
    finally:
        plots.plt.close(fig)
    assert (tmp_path / "joints.png").is_file()
