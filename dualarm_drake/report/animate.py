"""Animate a run (arms, box, contact forces, friction cones) as a GIF or MP4.

``dualarm-sim animate RUN_DIR [--out FILE] [--fps N] [--speed X] [--quiet]``
draws, from RUN_DIR/log.npz alone (its time series and the meta_ geometry keys of
common.log_metadata), no Meshcat. Two panels: the whole workspace (the arms
on their rails, the box, the paths of the reference x_ref and the TIRT x_t)
and a close-up that follows the box, with the measured contact forces
f_contact_i (the force arm i puts on the box) as arrows at the contact
points and each contact's friction cone |f_t| <= mu f_n (eqs 23-24),
half-angle atan(mu). Frames are the logged samples nearest to
t = 0, speed/fps, 2 speed/fps, ... and the log's last sample. A run that
stopped, failed or was interrupted (RUN_DIR/summary.json's status) ends on
its last sample held for HOLD_S, with a box saying why (stop_text). Progress
goes to stderr every PROGRESS_EVERY seconds of rendering.

A box free to turn (object.rotation = free) is drawn at its logged pose
(x_obj, theta_obj), the friction cones about each face's rotated normal
(face_frame), so that they turn with the box, and the arrows start at the
logged contact points p_contact0, p_contact1 when the log holds them
(else at the fingertip's point nearest its face, tip centre + r n_i).
"""

from __future__ import annotations

import json
import math
import re
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from matplotlib import animation, patches  # noqa: E402
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # noqa: E402

from dualarm_drake.controller.laws.arm_actuation import rotate  # noqa: E402
from dualarm_drake.controller.laws.grasp_matrix import face_frames  # noqa: E402
# box_corners is re-exported: `from dualarm_drake.report.animate import
# box_corners` keeps working.
from dualarm_drake.report.common import META, atomic_path, box_corners  # noqa: E402
from dualarm_drake.report.progress import Progress  # noqa: E402
from dualarm_drake.robot.planar_chain import PlanarChain  # noqa: E402
from dualarm_drake.scenario.cli_types import FPS, SPEED  # noqa: E402
from dualarm_drake.scenario.config import ScenarioError  # noqa: E402

#: Time series the drawing reads.
LOG_KEYS = ("t", "x_ref", "x_t", "x_obj", "q0", "q1", "x_ee0", "x_ee1", "f_contact0", "f_contact1")
#: Time series it reads when present (else the box is drawn at theta = 0
#: and the arrows start at tip centre + r_i n_i): theta_obj rotates the box
#: and its cones, p_contact_i places the arrows.
OPTIONAL_KEYS = ("theta_obj", "p_contact0", "p_contact1",
                 META + "arm_base", META + "base_angle", META + "link_lengths",
                 META + "link_offsets", META + "joint_signs")
META_KEYS = tuple(META + k for k in ("arm_base_x", "link1_size", "fingertip_radius", "box_size", "mu"))
#: Most frames one animation may have: PillowWriter holds every frame in
#: memory (~1 MB each at 800 x 400), so this also guards against a tiny --speed.
MAX_FRAMES = 2000
ARM_COLORS = ("C0", "C2")
#: Seconds (of playback) the last frame of a stopped run is held, its stop
#: box shown.
HOLD_S = 1.0
#: Seconds of rendering between two progress lines on stderr.
PROGRESS_EVERY = 2.0
#: Drawing order: the links under the box, the box under the fingertips,
#: the stop box (a figure text) over both panels.
LINK_Z, BOX_Z, TIP_Z, STOP_Z = 2, 3, 4, 10
STOP_FACE = "#fff2cc"
#: The statuses of a run that ended before its duration (simulate.simulate).
STOPPED = ("stopped", "failed", "interrupted")


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ScenarioError(f"{name} = {value!r}: must be a finite number > 0")


def load_log(run_dir) -> dict:
    """The arrays of run_dir/log.npz that the drawing needs."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ScenarioError(f"RUN_DIR {run_dir}: no such folder")
    if not (run_dir / "log.npz").is_file():
        raise ScenarioError(f"RUN_DIR {run_dir}: holds no log.npz (a run folder from dualarm-sim run)")
    with np.load(run_dir / "log.npz") as f:
        missing = [k for k in LOG_KEYS + META_KEYS if k not in f.files]
        if missing:
            raise ScenarioError(f"RUN_DIR {run_dir}: log.npz lacks {', '.join(missing)} "
                                "(written by an older version? run it again)")
        return {k: f[k] for k in LOG_KEYS + META_KEYS + OPTIONAL_KEYS if k in f.files}


class _TagsIgnored(yaml.SafeLoader):
    """SafeLoader that reads a Drake tag (!Rpy in a model directive) as null."""


_TagsIgnored.add_multi_constructor("!", lambda loader, suffix, node: None)


def run_name(run_dir) -> str:
    """The scenario's name as the run wrote it (scenario.yaml's name:), or
    the folder's name for a run folder without one."""
    path = Path(run_dir) / "scenario.yaml"
    try:
        name = yaml.load(path.read_text(), Loader=_TagsIgnored).get("name")
    except (OSError, yaml.YAMLError, AttributeError):
        name = None
    return str(name) if name not in (None, "") else Path(run_dir).resolve().name


def load_summary(run_dir) -> dict:
    """run_dir/summary.json, or {} for a folder without a readable one."""
    try:
        summary = json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return {}
    return summary if isinstance(summary, dict) else {}


def stop_text(summary, t_last: float):
    """What the last frames say of a run that stopped, failed or was
    interrupted, e.g. "stopped at t = 10.150 s: grasp lost at t = 10.132 s:
    arm 1 slipped ..."; None for a completed run (or no summary). The stop
    time is the log's last sample, t_last, the time the last frame shows;
    a reason that starts with a stop time of its own ("interrupted at t =
    7.412 s", "interrupted by SIGINT at t = ...", "simulation failed at
    t = ...: ") loses it."""
    status = summary.get("status") if summary else None
    if status not in STOPPED:
        return None
    reason = re.sub(r"^(simulation )?(stopped|failed|interrupted)( by \w+)? at t = \S+ s(:\s*|$)",
                    "", str(summary.get("reason") or "").strip())
    text = f"{status} at t = {t_last:.3f} s" + (f": {reason}" if reason else "")
    return textwrap.fill(text, 110)


def frame_indices(t, fps: float, speed: float) -> np.ndarray:
    """Indices of the logged samples nearest to t = 0, speed/fps, ... <= t[-1],
    and the last sample's (len(t) - 1) when those end before it."""
    n = math.floor(t[-1] * fps / speed + 1e-9) + 1
    if n + 1 > MAX_FRAMES:  # + 1: the last sample's
        raise ScenarioError(f"--fps / --speed: {n + 1} frames; must give at most {MAX_FRAMES} "
                            "(raise --speed or lower --fps)")
    if len(t) == 1:
        return np.zeros(1, int)
    want = np.arange(n) * (speed / fps)
    k = np.clip(np.searchsorted(t, want), 1, len(t) - 1)
    k = np.where(want - t[k - 1] <= t[k] - want, k - 1, k)
    return k if k[-1] == len(t) - 1 else np.append(k, len(t) - 1)


def frame_times(t, fps: float, speed: float) -> np.ndarray:
    """The logged times the frames show (frame_indices): 0, ~speed/fps,
    ..., ending at t[-1]."""
    return np.asarray(t)[frame_indices(t, fps, speed)]


def progress_line(done: int, total: int, elapsed: float) -> str:
    """'[animate] frame 120/480 (25 %), 14 s, about 43 s left' (the
    commands' Progress line)."""
    return Progress("animate", total, unit="frame", silent=True).line(done, elapsed)


def force_scale(L) -> tuple:
    """(metres per newton, legend force [N]): the largest measured force is
    drawn about 2 box sizes long, on a 1-2-5 scale."""
    f = np.hypot(*np.vstack([L["f_contact0"], L["f_contact1"]]).T)
    f_max = np.nanmax(f[np.isfinite(f)], initial=0.0) or 1.0
    m_per_n = _nice(2.0 * L[META + "box_size"].max() / f_max)
    return m_per_n, _nice(0.5 * L[META + "box_size"].max() / m_per_n)


def _nice(x: float) -> float:
    """The largest of 1, 2, 5 times a power of ten that is <= x."""
    e = 10.0 ** math.floor(math.log10(x))
    return max(m * e for m in (1, 2, 5) if m * e <= x * (1 + 1e-12))


def face_frame(theta, i):
    """(n_i, t) of grasp_matrix.face_frames as arrays (N x 2 for N samples
    of theta): the inward normal of the face fingertip i touches and the
    face's tangent, world coordinates."""
    n, t = face_frames(np.asarray(theta, float))[i], face_frames(np.asarray(theta, float))[2]
    return np.stack(n, axis=-1), np.stack(t, axis=-1)


def contacts(L, k):
    """Contact points and inward normals (face_frame) of both fingertips at
    sample k, and the box's theta there (0 for a log without theta_obj).
    The points are the logged p_contact_i when the log holds them, else the
    point of fingertip i nearest the face it touches, tip centre + r_i n_i."""
    theta = float(L["theta_obj"][k]) if "theta_obj" in L else 0.0
    normals = tuple(face_frame(theta, i)[0] for i in (0, 1))
    if all(f"p_contact{i}" in L for i in (0, 1)):
        return [np.asarray(L[f"p_contact{i}"][k], float) for i in (0, 1)], normals, theta
    r = L[META + "fingertip_radius"]
    return [L[f"x_ee{i}"][k] + r[i] * normals[i] for i in (0, 1)], normals, theta


def cone_polygon(point, normal, mu, length):
    """Triangle of the friction cone at `point` around `normal`, half-angle
    atan(mu), `length` long along its edges."""
    a = math.atan(mu)
    return np.array([point, point + length * rotate(a, normal)[0],
                     point + length * rotate(-a, normal)[0]])


def revolute_joints(L, i, k) -> np.ndarray:
    """(n + 1) x 2: revolute arm i's base, joints and fingertip at sample
    k, from its logged q and the log's geometry (PlanarChain.joint_points)."""
    n = len(L[META + "link_lengths"][i])
    get = lambda key, default: (tuple(float(v) for v in L[META + key][i])   # noqa: E731
                                if META + key in L else default)
    chain = PlanarChain(base=tuple(float(v) for v in L[META + "arm_base"][i]),
                        angle=float(L[META + "base_angle"][i]),
                        lengths=get("link_lengths", None),
                        offsets=get("link_offsets", (0.0,) * n),
                        signs=get("joint_signs", (1.0,) * n))
    return chain.joint_points(np.asarray(L[f"q{i}"][k], float))


def _extent(L, pad=0.3):
    if META + "link_lengths" in L:   # revolute arms: every joint they take
        every = range(0, len(L["t"]), max(1, len(L["t"]) // 200))
        bases = np.vstack([revolute_joints(L, i, k) for i in (0, 1) for k in every])
        pad = 0.1
    else:
        bases = np.column_stack([L[META + "arm_base_x"], [0.0, 0.0]])
    pts = np.vstack([L["x_ee0"], L["x_ee1"], L["x_obj"], L["x_ref"], bases])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts.min(axis=0) - pad, pts.max(axis=0) + pad


class Scene:
    """The figure's artists, drawn once and moved to sample k by update(k)."""

    def __init__(self, L, title=""):
        self.L = L
        self.m_per_n, legend_n = force_scale(L)
        size = L[META + "box_size"]
        self.half = 1.6 * size.max() + L[META + "fingertip_radius"].max()
        self.cone_len = size[0]  # across the box
        self.fig, (self.ax0, self.ax1) = plt.subplots(1, 2, figsize=(10, 5), width_ratios=(1.2, 1))
        lo, hi = _extent(L)
        self.ax0.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="x [m]", ylabel="y [m]",
                     title="workspace")
        self.ax1.set(xlabel="x [m]", ylabel="y [m]", title="close-up: contact forces and friction cones")
        self.time = self.fig.suptitle("")
        self.title = title
        self.turns = "theta_obj" in L and bool(np.any(L["theta_obj"] != 0))  # say theta in the title
        self.arms = [self._arm(ax, i) for ax in (self.ax0, self.ax1) for i in (0, 1)]
        self.boxes = [ax.add_patch(patches.Polygon(np.zeros((4, 2)), fc="#d9822b", ec="k", lw=1,
                                                   zorder=BOX_Z, label="box"))
                      for ax in (self.ax0, self.ax1)]
        self.paths = [(ax.plot([], [], "k-", lw=1, label="x_ref path")[0],
                       ax.plot([], [], "m--", lw=1, label="x_t (TIRT) path")[0],
                       ax.plot([], [], "kx", ms=8, mew=2, zorder=6, label="x_ref")[0],
                       ax.plot([], [], "mo", ms=7, mfc="none", mew=1.5, zorder=6, label="x_t")[0])
                      for ax in (self.ax0, self.ax1)]
        self.ax0.plot(*L["x_ref"].T, "k:", lw=0.6, alpha=0.5)
        self.window = self.ax0.add_patch(patches.Rectangle((0, 0), 2 * self.half, 2 * self.half,
                                                           fill=False, ec="0.4", ls="--", lw=0.8))
        self.cones, self.arrows = [], []
        for i in (0, 1):
            self.cones.append(self.ax1.add_patch(patches.Polygon(
                np.zeros((3, 2)), fc=(1, 1, 1, 0.35), ec=ARM_COLORS[i], lw=1.2, zorder=3.5,
                label=f"friction cone, atan(μ = {float(L[META + 'mu']):g})" if i == 0 else None)))
            self.arrows.append(self.ax1.add_patch(patches.FancyArrowPatch(
                (0, 0), (0, 0), arrowstyle="-|>", mutation_scale=15, color="r", lw=2, zorder=5,
                label="f_contact (arm on box)" if i == 0 else None)))
        # The bar is legend_n N of arrow long, legend_n * m_per_n metres.
        self.ax1.add_artist(AnchoredSizeBar(
            self.ax1.transData, legend_n * self.m_per_n,
            f"force scale: {legend_n:g} N per {legend_n * self.m_per_n:g} m",
            "lower right", frameon=False, size_vertical=0.004))
        for ax in (self.ax0, self.ax1):
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, alpha=0.3)
        self.ax1.legend(loc="upper left", fontsize=7, framealpha=1)  # no link seen through it
        self.stop = self.fig.text(0.5, 0.94, "", ha="center", va="top", fontsize=10, color="k",
                                  zorder=STOP_Z, visible=False,
                                  bbox=dict(boxstyle="round,pad=0.4", fc=STOP_FACE, ec="#b00000", lw=2))
        # Fixed margins: a layout engine would lay out (draw) every frame twice.
        self.fig.subplots_adjust(left=0.07, right=0.99, bottom=0.11, top=0.87, wspace=0.15)

    def _arm(self, ax, i):
        """Rail along y at the base, base block, carriage (joint 1, at
        (base x, q_i1)), rod (link 2, carriage to fingertip; arm 0's drawn
        wider, as the rods may overlap) and fingertip of arm i; a revolute
        arm (META link_lengths in the log): its base, its links as one
        line through its joints, and its fingertip."""
        L, c = self.L, ARM_COLORS[i]
        if META + "link_lengths" in L:
            base = L[META + "arm_base"][i]
            if ax is self.ax0:
                ax.add_patch(patches.Rectangle(base - 0.03, 0.06, 0.06, fc="0.3", zorder=1))
            return (None, ax.plot([], [], "o-", color=c, lw=4, ms=5, mfc="k", zorder=LINK_Z)[0],
                    ax.add_patch(patches.Circle((0, 0), L[META + "fingertip_radius"][i], fc=c,
                                                ec="k", lw=0.5, zorder=TIP_Z,
                                                label=f"arm {i}" if ax is self.ax1 else None)))
        bx, (w, h) = L[META + "arm_base_x"][i], L[META + "link1_size"]
        ax.axvline(bx, color="0.6", lw=2, zorder=0)
        if ax is self.ax0:
            y0 = ax.get_ylim()[0]
            ax.add_patch(patches.Rectangle((bx - w, y0), 2 * w, 0.4 * h, fc="0.3", zorder=1))
        return (ax.add_patch(patches.Rectangle((0, 0), w, h, fc=c, ec="k", lw=0.5, zorder=LINK_Z)),
                ax.plot([], [], "-", color=c, lw=(5, 2)[i], solid_capstyle="butt", zorder=LINK_Z)[0],
                ax.add_patch(patches.Circle((0, 0), L[META + "fingertip_radius"][i], fc=c, ec="k",
                                            lw=0.5, zorder=TIP_Z,
                                            label=f"arm {i}" if ax is self.ax1 else None)))

    def update(self, k, stop=None):
        """Moves the artists to sample k; `stop` (stop_text), when given,
        shown in a box over both panels."""
        L = self.L
        w, h = L[META + "link1_size"]
        for n, (carriage, rod, tip) in enumerate(self.arms):
            i = n % 2
            if carriage is None:   # a revolute arm: its joints
                rod.set_data(*revolute_joints(L, i, k).T)
                tip.center = L[f"x_ee{i}"][k]
                continue
            base = np.array([L[META + "arm_base_x"][i], L[f"q{i}"][k, 0]])
            carriage.set_xy(base - [0.5 * w, 0.5 * h])
            rod.set_data(*np.column_stack([base, L[f"x_ee{i}"][k]]))
            tip.center = L[f"x_ee{i}"][k]
        points, normals, theta = contacts(L, k)
        for box in self.boxes:
            box.set_xy(box_corners(L["x_obj"][k], L[META + "box_size"], theta))
        for ref, tirt, ref_m, tirt_m in self.paths:
            ref.set_data(*L["x_ref"][:k + 1].T)
            tirt.set_data(*L["x_t"][:k + 1].T)
            ref_m.set_data(*L["x_ref"][k:k + 1].T)
            tirt_m.set_data(*L["x_t"][k:k + 1].T)
        for i in (0, 1):
            self.cones[i].set_xy(cone_polygon(points[i], normals[i], float(L[META + "mu"]), self.cone_len))
            self.arrows[i].set_positions(points[i], points[i] + self.m_per_n * L[f"f_contact{i}"][k])
        c = L["x_obj"][k]
        if np.all(np.isfinite(c)):
            self.ax1.set(xlim=(c[0] - self.half, c[0] + self.half), ylim=(c[1] - self.half, c[1] + self.half))
            self.window.set_xy(c - self.half)
        turned = f"   θ = {theta:+.4f} rad" if self.turns else ""
        self.time.set_text(f"{self.title}   t = {L['t'][k]:6.3f} s{turned}")
        self.stop.set_text(stop or "")
        self.stop.set_visible(bool(stop))


def animate(run_dir, out=None, fps=20, speed=1.0, quiet=False) -> Path:
    """Draws the run in run_dir (its log.npz) to `out` (default
    run_dir/animation.gif; .gif with Pillow, .mp4 with ffmpeg), one frame
    per speed/fps simulated seconds and one at the log's end, played at
    fps; a run that stopped early (summary.json) ends on its stop_text,
    held HOLD_S. An existing `out` is replaced. Progress goes to stderr
    unless `quiet`. Returns out's path. Raises ScenarioError, before
    writing anything, on bad arguments."""
    _positive("--fps", fps)
    _positive("--speed", speed)
    run_dir = Path(run_dir)
    out = run_dir / "animation.gif" if out is None else Path(out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise ScenarioError(f"--out {out}: must end in .gif or .mp4")
    if out.suffix.lower() == ".mp4" and not animation.FFMpegWriter.isAvailable():
        raise ScenarioError(f"--out {out}: an .mp4 needs ffmpeg, which is not installed (write a .gif)")
    L = load_log(run_dir)
    frames = list(frame_indices(L["t"], fps, speed))
    stop = stop_text(load_summary(run_dir), float(L["t"][-1]))
    last = len(frames) - 1
    if stop:
        frames += [frames[-1]] * min(round(HOLD_S * fps), MAX_FRAMES - len(frames))
    scene = Scene(L, title=f"{run_name(run_dir)}  (speed x{speed:g})")
    writer = (animation.PillowWriter(fps=fps) if out.suffix.lower() == ".gif"
              else animation.FFMpegWriter(fps=fps))
    out.parent.mkdir(parents=True, exist_ok=True)
    meter = Progress("animate", len(frames), every=PROGRESS_EVERY, unit="frame", silent=quiet)
    try:
        # Written beside `out` and renamed onto it: an earlier file there is
        # replaced whole, or kept whole if the drawing fails.
        with atomic_path(out) as tmp, writer.saving(scene.fig, str(tmp), dpi=80):
            for n, k in enumerate(frames):
                scene.update(k, stop if n >= last else None)
                writer.grab_frame()
                if not quiet:
                    meter.update(n + 1)
    finally:
        plt.close(scene.fig)
    return out


def add_arguments(p, _scenario_args=None):
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run's output folder (with log.npz)")
    p.add_argument("--out", type=Path, default=None, help="GIF or .mp4 file (default: RUN_DIR/animation.gif)")
    p.add_argument("--fps", type=FPS, default=20.0, help="frames per second (default: %(default)s)")
    p.add_argument("--speed", type=SPEED, default=1.0,
                   help="simulated seconds per wall-clock second (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def main(args) -> int:
    print(animate(args.run_dir, args.out, args.fps, args.speed, quiet=args.quiet))
    return 0
