"""dualarm-sim animate: a run drawn from its log.npz alone."""

import math
import shutil

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from dualarm_drake.report import animate as anim
from dualarm_drake.cli import main
from dualarm_drake.report.files import csv_columns
from dualarm_drake.scenario.config import load_scenario
from dualarm_drake.simulation.simulate import simulate

BOX_RGB = np.array([0xD9, 0x82, 0x2B])  # the box's face colour in animate.Scene


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ramp2")
    simulate(scenario=load_scenario("paper_ramp", duration=2.0), out_dir=out, figures=False,
             csv=True)
    return out


@pytest.fixture(scope="module")
def gif(run_dir):
    return anim.animate(run_dir)


def _frames(path):
    im = Image.open(path)
    for k in range(im.n_frames):
        im.seek(k)
        yield np.asarray(im.convert("RGB"), int)


def _box_centroid(frame, width):
    """Mean pixel (col, row) of the box's colour in the left (workspace) panel."""
    left = frame[:, : width // 2]
    rows, cols = np.nonzero(np.all(np.abs(left - BOX_RGB) < 30, axis=2))
    return np.array([cols.mean(), rows.mean()]), len(rows)


def test_log_holds_the_geometry_and_csv_skips_it(run_dir):
    s = load_scenario("paper_ramp")
    with np.load(run_dir / "log.npz") as f:
        logs = dict(f)
    np.testing.assert_array_equal(logs["meta_box_size"], s.object.size)
    np.testing.assert_array_equal(logs["meta_fingertip_radius"], [0.02, 0.02])
    np.testing.assert_array_equal(logs["meta_arm_base_x"], [-1.0, 1.0])
    np.testing.assert_array_equal(logs["meta_link1_size"], [0.1, 0.1])
    assert float(logs["meta_mu"]) == s.contact.mu
    header = (run_dir / "log.csv").read_text().splitlines()[0].split(",")
    assert not [h for h in header if h.startswith("meta")]
    # also when read back from log.npz (each header "name [unit]")
    assert csv_columns(logs)[0] == [h.rsplit(" [", 1)[0] for h in header]


def test_gif_frames_follow_fps_and_speed(run_dir, gif):
    assert gif == run_dir / "animation.gif" and gif.is_file()
    im = Image.open(gif)
    assert im.n_frames == math.floor(2.0 * 20 / 1.0) + 1 == 41
    assert im.info["duration"] == 50  # ms, 20 fps
    out = anim.animate(run_dir, run_dir.parent / "slow" / "a.gif", fps=10, speed=3.0)
    im = Image.open(out)
    # t = 0, 0.3, ..., 1.8 and the log's end, 2.0
    assert im.n_frames == math.floor(2.0 * 10 / 3.0) + 2 == 8 and im.info["duration"] == 100
    t = np.load(run_dir / "log.npz")["t"]
    k = anim.frame_indices(t, 10, 3.0)
    np.testing.assert_allclose(t[k], np.append(0.3 * np.arange(7), 2.0), atol=0.5e-3)  # nearest 1 ms sample


def test_box_moves_along_the_logged_path(run_dir, gif):
    """The box's drawing in the workspace panel moves up and right by equal
    amounts, as the logged box does (0, 0) -> (2, 2)."""
    frames = list(_frames(gif))
    width = frames[0].shape[1]
    (c0, n0), (c1, n1) = _box_centroid(frames[0], width), _box_centroid(frames[-1], width)
    assert n0 > 100 and abs(n1 - n0) < 0.2 * n0  # the same box, drawn to scale
    dx, dy = c1 - c0
    assert dx > 100 and dy < -100 and abs(dx + dy) < 0.05 * dx  # image rows grow downwards
    assert all(np.any(a != b) for a, b in zip(frames, frames[1:]))


def test_contacts_on_the_faces_and_arrows_to_scale(run_dir):
    L = anim.load_log(run_dir)
    w = L["meta_box_size"][0]
    for k in (0, 1000, 2000):
        points, normals, theta = anim.contacts(L, k)
        assert theta == 0.0
        # Penetration f_n / k is 0.2 mm at most (20 N, k = 1e5 N/m).
        assert abs(points[0][0] - (L["x_obj"][k, 0] - w / 2)) < 5e-4
        assert abs(points[1][0] - (L["x_obj"][k, 0] + w / 2)) < 5e-4
        tri = anim.cone_polygon(points[0], normals[0], float(L["meta_mu"]), w)
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        angle = math.acos(e1 @ e2 / (np.linalg.norm(e1) * np.linalg.norm(e2)))
        assert angle == pytest.approx(2 * math.atan(0.5), rel=1e-12)
    m_per_n, legend = anim.force_scale(L)
    f_max = np.max(np.hypot(*np.vstack([L["f_contact0"], L["f_contact1"]]).T))
    assert 0.8 * w <= m_per_n * f_max <= 2.0 * w  # longest arrow: 1-2 box sizes
    assert (m_per_n, legend) == (0.005, 20.0)  # 200 N/m: the squeeze with its tangential reserve


@pytest.mark.parametrize("extra, names", [
    (["--fps", "0"], "--fps"), (["--fps", "-5"], "--fps"), (["--fps", "nan"], "--fps"),
    (["--fps", "inf"], "--fps"), (["--speed", "0"], "--speed"), (["--speed", "-1"], "--speed"),
    (["--speed", "nan"], "--speed"), (["--out", "{run}/a.png"], "--out"),
    (["--speed", "1e-6"], "--speed"),
])
def test_bad_arguments_exit_2_writing_nothing(run_dir, capsys, extra, names):
    before = sorted(p.name for p in run_dir.iterdir())
    argv = ["animate", str(run_dir)] + [a.format(run=run_dir) for a in extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and names in err and "must" in err
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_mp4_needs_ffmpeg(run_dir, capsys):
    if shutil.which("ffmpeg"):
        pytest.skip("ffmpeg is installed")
    assert main(["animate", str(run_dir), "--out", str(run_dir / "a.mp4")]) == 2
    assert "ffmpeg" in capsys.readouterr().err and not (run_dir / "a.mp4").exists()


def test_missing_folder_log_or_meta_exit_2(tmp_path, run_dir, capsys):
    assert main(["animate", str(tmp_path / "nowhere")]) == 2
    assert "RUN_DIR" in capsys.readouterr().err and not (tmp_path / "nowhere").exists()
    assert main(["animate", str(tmp_path)]) == 2
    assert "no log.npz" in capsys.readouterr().err and not list(tmp_path.iterdir())
    with np.load(run_dir / "log.npz") as f:  # a log from before the meta_ keys
        np.savez(tmp_path / "log.npz", **{k: f[k] for k in f.files if not k.startswith("meta_")})
    assert main(["animate", str(tmp_path)]) == 2
    assert "lacks meta_arm_base_x" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["log.npz"]


def test_run_animate_writes_animation_beside_figures(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper_ramp", "--duration", "0.3", "--out", str(out), "--animate"]) == 0
    assert (out / "fig5_trajectories.png").is_file()
    assert Image.open(out / "animation.gif").n_frames == 7  # t = 0, 0.05, ..., 0.3
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_title_labels_and_scale_say_what_they_are(run_dir, tmp_path):
    assert run_dir.name != "paper_ramp" and anim.run_name(run_dir) == "paper_ramp"
    (tmp_path / "scenario.yaml").write_text(
        "name: 'my: run'\ndirectives:\n- add_frame:\n    X_PF:\n      rotation: !Rpy {deg: [0, 0, 90]}\n")
    assert anim.run_name(tmp_path) == "my: run"  # quoted, beside a Drake tag
    assert anim.run_name(tmp_path / "nowhere") == "nowhere"
    scene = anim.Scene(anim.load_log(run_dir), title="t")
    try:
        assert scene.ax1.get_ylabel() == scene.ax0.get_ylabel() == "y [m]"
        bar, = [a for a in scene.ax1.artists if hasattr(a, "txt_label")]
        # force_scale: 0.005 m/N, the bar 20 N long
        assert bar.txt_label.get_text() == "force scale: 20 N per 0.1 m"
    finally:
        anim.plt.close(scene.fig)


def test_frame_times_end_at_the_last_sample():
    """A run interrupted at 7.4 s (frames 0.4 s apart) ended on its 7.2 s
    frame, one stopped at 10.15 s (0.2 s apart) on 10.0 s."""
    for end, fps, speed in ((7.4, 10, 4.0), (10.15, 10, 2.0), (0.03, 20, 1.0)):
        t = np.round(np.arange(round(end * 1000) + 1) * 1e-3, 9)
        times = anim.frame_times(t, fps, speed)
        step = speed / fps
        n = math.floor(end / step + 1e-9) + 1
        np.testing.assert_allclose(times, np.append(step * np.arange(n), end), atol=1e-12)
        assert times[-1] == t[-1] and np.all(np.diff(times) > 0)
    t = np.arange(2001) * 1e-3  # the grid ends on the last sample: not twice
    assert len(anim.frame_times(t, 20, 1.0)) == 41 and anim.frame_times(t, 20, 1.0)[-1] == t[-1]
    np.testing.assert_array_equal(anim.frame_indices(np.zeros(1), 20, 1.0), [0])


def test_stop_text_uses_the_last_sample_time():
    reason = "grasp lost at t = 10.132 s: arm 1 slipped +0.0102 m (safety.max_slip = 0.01 m)"
    assert (anim.stop_text({"status": "stopped", "reason": reason}, 10.15)
            == "stopped at t = 10.150 s: grasp lost at t = 10.132 s: arm 1 slipped +0.0102 m "
               "(safety.max_slip = 0.01 m)")
    assert anim.stop_text({"status": "interrupted", "reason": "interrupted at t = 7.412 s"},
                          7.4) == "interrupted at t = 7.400 s"
    assert anim.stop_text({"status": "interrupted", "reason": "interrupted by SIGINT at t = 7.412 s"},
                          7.4) == "interrupted at t = 7.400 s"
    assert anim.stop_text({"status": "failed", "reason": "simulation failed at t = 3.201 s: boom"},
                          3.2) == "failed at t = 3.200 s: boom"
    assert anim.stop_text({"status": "completed", "reason": ""}, 2.0) is None
    assert anim.stop_text({}, 2.0) is None


def test_progress_line():
    assert (anim.progress_line(120, 480, 14.2)
            == "[animate] frame 120/480 (25 %), 14 s, about 43 s left")


# ------------------------------------------------------------- a run that stops early


@pytest.fixture(scope="module")
def stopped_dir(tmp_path_factory):
    """mu = 0 under a controller that counts on mu = 0.5: the grasp is lost,
    the run stopped at t = 0.030 s."""
    out = tmp_path_factory.mktemp("stopped")
    simulate(scenario=load_scenario("paper_ramp", ["contact.mu=0", "contact.controller_mu=0.5",
                                                   "safety.check_period=0.01"], 1.0),
             out_dir=out, figures=False)
    return out


def _stop_box_pixels(frame):
    """Pixels of the stop box's face colour."""
    face = 255 * np.array(to_rgb(anim.STOP_FACE))
    return int(np.sum(np.all(np.abs(frame - face) < 4, axis=2)))


def test_stopped_run_ends_on_its_last_sample_with_the_stop_drawn(stopped_dir, capsys, monkeypatch):
    summary = anim.load_summary(stopped_dir)
    t = anim.load_log(stopped_dir)["t"]
    assert summary["status"] == "stopped" and "grasp lost" in summary["reason"] and t[-1] < 1.0
    assert anim.frame_times(t, 5, 1.0)[-1] == t[-1]
    text = anim.stop_text(summary, t[-1])
    assert text.startswith(f"stopped at t = {t[-1]:.3f} s: grasp lost")

    monkeypatch.setattr(anim, "PROGRESS_EVERY", 0.0)  # a line after every frame
    assert main(["animate", str(stopped_dir), "--fps", "5"]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(stopped_dir / "animation.gif")
    lines = err.splitlines()
    # t = 0, t[-1], then t[-1] held 1 s (5 frames at 5 fps)
    assert len(lines) == 7 and all(line.startswith("[animate] frame ") for line in lines)
    assert lines[-1].startswith("[animate] frame 7/7 (100 %), ")
    im = Image.open(stopped_dir / "animation.gif")
    durations = []
    for k in range(im.n_frames):  # Pillow merges the held (equal) frames into one
        im.seek(k)
        durations.append(im.info["duration"])
    assert durations == [200, 1200]
    first, last = _frames(stopped_dir / "animation.gif")
    assert _stop_box_pixels(first) == 0 and _stop_box_pixels(last) > 5000

    scene = anim.Scene(anim.load_log(stopped_dir), title="s")
    try:
        scene.update(len(t) - 1, text)
        assert scene.stop.get_visible() and scene.stop.get_text() == text
        assert f"t = {t[-1]:6.3f} s" in scene.time.get_text()  # the same stop time
        scene.update(0)
        assert not scene.stop.get_visible()
    finally:
        anim.plt.close(scene.fig)


def test_quiet_and_an_existing_file_replaced(stopped_dir, capsys, monkeypatch):
    monkeypatch.setattr(anim, "PROGRESS_EVERY", 0.0)
    target = stopped_dir / "named.gif"
    target.write_bytes(b"an older animation")
    assert main(["animate", str(stopped_dir), "--out", str(target), "--fps", "2", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert Image.open(target).n_frames == 2  # t = 0 and t[-1], held
    assert not [p for p in stopped_dir.iterdir() if p.name.startswith(".")]


def test_revolute_links_under_the_box_and_the_stop_box(tmp_path):
    simulate(scenario=load_scenario("revolute_ramp", [], 0.02), out_dir=tmp_path, figures=False)
    scene = anim.Scene(anim.load_log(tmp_path), title="r")
    try:
        scene.update(0, "stopped at t = 0.020 s")
        links = [rod for carriage, rod, tip in scene.arms]
        assert all(carriage is None for carriage, rod, tip in scene.arms)  # revolute
        assert max(a.get_zorder() for a in links) < min(b.get_zorder() for b in scene.boxes)
        # The stop box is the figure's, drawn after (over) both panels.
        assert scene.stop in scene.fig.texts
        assert scene.stop.get_zorder() > max(a.get_zorder() for a in (scene.ax0, scene.ax1))
        assert scene.stop.get_bbox_patch().get_facecolor()[3] == 1.0  # opaque
    finally:
        anim.plt.close(scene.fig)


# ------------------------------------------------------------- a box free to turn


@pytest.fixture(scope="module")
def turning_dir(tmp_path_factory):
    """turn_ramp: by t = 1.5 s the box has turned 0.079 rad (pi/6 over
    10 s)."""
    out = tmp_path_factory.mktemp("turn")
    simulate(scenario=load_scenario("turn_ramp", [], 1.5), out_dir=out, figures=False)
    return out


def test_cones_and_contacts_turn_with_the_box(turning_dir):
    """At every sample the friction cones open about each face's turned
    normal (n_0 = R(theta) e_x, n_1 = -n_0), and the contact points (the
    logged p_contact_i, or tip + r n_i on an older log) lie on the turned
    faces, within the contact's penetration (< 0.4 mm)."""
    L = anim.load_log(turning_dir)
    w, mu = L["meta_box_size"][0], float(L["meta_mu"])
    assert L["theta_obj"][-1] > 0.075
    for k in range(0, len(L["t"]), 50):
        points, normals, theta = anim.contacts(L, k)
        assert theta == L["theta_obj"][k]
        n0 = np.array([math.cos(theta), math.sin(theta)])
        np.testing.assert_allclose(normals[0], n0, atol=1e-15)
        np.testing.assert_allclose(normals[1], -n0, atol=1e-15)
        for i in (0, 1):
            if f"p_contact{i}" in L:
                np.testing.assert_array_equal(points[i], L[f"p_contact{i}"][k])
            depth = normals[i] @ (points[i] - L["x_obj"][k]) + w / 2  # > 0: inside the box
            assert 0.0 <= depth < 6e-4  # f_n / k: measured 0.42 mm
            tri = anim.cone_polygon(points[i], normals[i], mu, w)
            axis = (tri[1] + tri[2]) / 2 - tri[0]
            np.testing.assert_allclose(axis / np.linalg.norm(axis), normals[i], atol=1e-12)


def test_scene_draws_the_turned_box(turning_dir):
    L = anim.load_log(turning_dir)
    scene = anim.Scene(L, title="turn")
    try:
        k = len(L["t"]) - 1
        scene.update(k)
        corners = anim.box_corners(L["x_obj"][k], L["meta_box_size"], L["theta_obj"][k])
        for box in scene.boxes:
            np.testing.assert_allclose(box.get_xy()[:4], corners)
        edge = corners[1] - corners[0]
        assert math.atan2(edge[1], edge[0]) == pytest.approx(L["theta_obj"][k], abs=1e-12)
        points, normals, _ = anim.contacts(L, k)
        for i in (0, 1):
            start, end = scene.arrows[i]._posA_posB
            np.testing.assert_allclose(start, points[i])
            np.testing.assert_allclose(end, points[i] + scene.m_per_n * L[f"f_contact{i}"][k])
        assert f"θ = {L['theta_obj'][k]:+.4f} rad" in scene.time.get_text()
    finally:
        anim.plt.close(scene.fig)
