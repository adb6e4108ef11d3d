"""Figures of a run (matplotlib, Agg: no display needed)."""

from __future__ import annotations

import json
import types
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches, ticker, transforms  # noqa: E402

from dualarm_drake.controller.laws.grasp_matrix import face_components  # noqa: E402
from dualarm_drake.report.animate import revolute_joints  # noqa: E402
from dualarm_drake.report.common import META, box_corners, log_metadata, save_figure  # noqa: E402
from dualarm_drake.robot.planar_chain import model_file_name  # noqa: E402
from dualarm_drake.scenario.config import scenario_from_yaml  # noqa: E402


def load_run(run_dir):
    """A run folder (log.npz, summary.json, scenario.yaml) as an object with
    the .scenario, .logs, .summary and .meta the figures read, so that they
    can be drawn again without simulating (the meta_ keys, the geometry and
    the joint limits, in .meta, not in .logs)."""
    run_dir = Path(run_dir)
    with np.load(run_dir / "log.npz") as f:
        logs = {k: f[k] for k in f.files if not k.startswith(META)}
        meta = {k: f[k] for k in f.files if k.startswith(META)}
    return types.SimpleNamespace(scenario=scenario_from_yaml((run_dir / "scenario.yaml").read_text()),
                                 logs=logs, summary=json.loads((run_dir / "summary.json").read_text()),
                                 meta=meta)


def run_meta(run) -> dict:
    """The run's meta_ keys (common.log_metadata: the arms' geometry and
    joint limits): a loaded run's own, else made from its design; {} for a
    run that has neither (made-up logs)."""
    if getattr(run, "meta", None) is not None:
        return run.meta
    handles = getattr(run, "handles", None)
    if handles is None:
        return {}
    return log_metadata(run.scenario, handles.design)


def revolute_links(run, meta, k):
    """Each revolute arm's base, joints and fingertip at sample k,
    (n + 1) x 2 (animate.revolute_joints: PlanarChain.joint_points at the
    logged q), or () for the paper's prismatic arms."""
    if META + "link_lengths" not in meta:
        return ()
    L = {**run.logs, **meta}
    return tuple(revolute_joints(L, i, k) for i in (0, 1))


#: Instants at which the trajectory figure draws the box and the fingertips
#: (evenly spaced in time over the run, the first and last sample included).
POSE_COUNT = 6
BOX_COLOR = "#d9822b"  # animate.Scene's box
ARM_COLORS = ("C0", "C2")


def pose_indices(t, count=POSE_COUNT):
    """Indices of the logged samples nearest to `count` instants evenly
    spaced over [t[0], t[-1]] (fewer when the log is shorter)."""
    t = np.asarray(t, float)
    if len(t) == 0:
        return np.zeros(0, int)
    want = np.linspace(t[0], t[-1], count)
    return np.unique(np.clip(np.searchsorted(t, want), 0, len(t) - 1))


def _draw_pose(ax, L, k, size, radii, *, alpha=0.35, zorder=3, label=True):
    """The box (object.size at x_obj, turned by theta_obj) and both
    fingertips at sample k; returns the box's patch."""
    box = ax.add_patch(patches.Polygon(box_corners(L["x_obj"][k], size, L["theta_obj"][k]),
                                       closed=True, fc=BOX_COLOR, ec="k", lw=0.8, alpha=alpha,
                                       zorder=zorder, label="box at the marked instants" if label else None))
    for i in (0, 1):
        ax.add_patch(patches.Circle(L[f"x_ee{i}"][k], radii[i], fc=ARM_COLORS[i], ec="k", lw=0.5,
                                    zorder=zorder + 0.5,
                                    label=f"fingertip {i}" if label else None))
    return box


#: Corners of the trajectory axes the inset may take, in the order ties go.
INSET_CORNERS = ("lower right", "upper left", "upper right", "lower left")
#: The inset's side and the square its title and tick labels take at a
#: corner (axes fraction): inset_corner counts the points in the latter.
INSET_SIZE, INSET_FOOTPRINT = 0.38, 0.46
#: Gap between the inset's labels and the main axes' spines [pixels at
#: the figure's dpi].
INSET_PAD = 4.0


def _corner_bounds(corner, width, height=None):
    """[x0, y0, width, height] (axes fraction) of the rectangle at `corner`
    (one of INSET_CORNERS)."""
    height = width if height is None else height
    vertical, horizontal = corner.split()
    return [1.0 - width if horizontal == "right" else 0.0,
            1.0 - height if vertical == "upper" else 0.0, width, height]


def inset_corner(points, footprint=INSET_FOOTPRINT):
    """The corner of the axes (one of INSET_CORNERS) whose footprint x
    footprint square holds the fewest of `points` ((n, 2), axes fraction;
    non-finite rows ignored); ties go to the earlier in INSET_CORNERS."""
    points = np.asarray(points, float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]

    def count(corner):
        x0, y0, w, h = _corner_bounds(corner, footprint)
        return int(np.sum((points[:, 0] >= x0) & (points[:, 0] <= x0 + w)
                          & (points[:, 1] >= y0) & (points[:, 1] <= y0 + h)))

    return min(INSET_CORNERS, key=count)


def _stretched(xlim, ylim, corner, d):
    """The view (xlim, ylim) grown by d towards ``corner`` on both axes
    (a square view stays square)."""
    (x0, x1), (y0, y1) = xlim, ylim
    vertical, horizontal = corner.split()
    return (((x0, x1 + d) if horizontal == "right" else (x0 - d, x1)),
            ((y0, y1 + d) if vertical == "upper" else (y0 - d, y1)))


def clear_corner(points, xlim, ylim, footprint=INSET_FOOTPRINT):
    """(corner, (xlim, ylim)): the inset's corner and the view that leaves
    its footprint clear of every drawn point (``points``, (n, 2), data
    coordinates): inset_corner's where one is clear already, else the
    corner that the least growth of the view towards it clears (the links
    of revolute arms fan out over every corner), bisected to 0.1 % of the
    view."""
    points = np.asarray(points, float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]

    def held(corner, d):
        (x0, x1), (y0, y1) = _stretched(xlim, ylim, corner, d)
        frac = (points - [x0, y0]) / [x1 - x0, y1 - y0]
        bx, by, w, h = _corner_bounds(corner, footprint)
        return int(np.sum((frac[:, 0] >= bx) & (frac[:, 0] <= bx + w)
                          & (frac[:, 1] >= by) & (frac[:, 1] <= by + h)))

    span = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    first = inset_corner((points - [xlim[0], ylim[0]]) / [xlim[1] - xlim[0], ylim[1] - ylim[0]],
                         footprint)
    if held(first, 0.0) == 0:
        return first, (tuple(xlim), tuple(ylim))
    growth = {}
    for corner in INSET_CORNERS:
        lo, hi = 0.0, 1.01 * span * footprint / (1.0 - footprint)   # (hi clears it)
        while hi - lo > 1e-3 * span:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if held(corner, mid) == 0 else (mid, hi)
        growth[corner] = hi
    corner = min(INSET_CORNERS, key=lambda c: growth[c])
    return corner, _stretched(xlim, ylim, corner, growth[corner])


def _densify(path, step):
    """The polyline `path` ((n, 2)) resampled at spacing <= step (its
    corners kept), so that a long segment counts where it passes."""
    path = np.asarray(path, float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def _draw_inset(ax, bounds, L, k, size, radii):
    """The close-up of sample k at bounds (axes fraction): the box, both
    fingertips and the reference pose dashed."""
    inset = ax.inset_axes(bounds)
    _draw_pose(inset, L, k, size, radii, alpha=0.8, label=False)
    inset.add_patch(patches.Polygon(box_corners(L["x_ref"][k], size, L["theta_ref"][k]),
                                    closed=True, fill=False, ec="k", ls="--", lw=1, zorder=5))
    half = 0.75 * size.max() + max(radii) + 0.02
    c = L["x_obj"][k]
    inset.set(xlim=(c[0] - half, c[0] + half), ylim=(c[1] - half, c[1] + half), aspect="equal")
    inset.tick_params(labelsize=6)
    inset.xaxis.set_major_locator(ticker.MaxNLocator(3, steps=[1, 2, 5, 10]))  # room for the labels
    inset.set_title(f"t = {L['t'][k]:.3g} s; dashed: reference pose (x_r, θ_r)", fontsize=7)
    return inset


def _place_inset(ax, renderer, corner, L, k, size, radii):
    """The inset at `corner`, moved in so that its title and tick labels
    stay INSET_PAD inside the main axes' spines: a first inset measures
    how far they reach beyond its frame, the second is drawn in place."""
    probe = _draw_inset(ax, _corner_bounds(corner, INSET_SIZE), L, k, size, radii)
    probe.apply_aspect()
    frame, tight = probe.get_window_extent(renderer), probe.get_tightbbox(renderer)
    probe.remove()
    box = ax.get_window_extent(renderer)
    left, right = frame.x0 - tight.x0 + INSET_PAD, tight.x1 - frame.x1 + INSET_PAD
    below, above = frame.y0 - tight.y0 + INSET_PAD, tight.y1 - frame.y1 + INSET_PAD
    # aspect = "equal" shrinks the frame inside its bounds: the side kept
    # is the one measured.
    w, h = frame.width / box.width, frame.height / box.height
    vertical, horizontal = corner.split()
    x0 = 1.0 - right / box.width - w if horizontal == "right" else left / box.width
    y0 = 1.0 - above / box.height - h if vertical == "upper" else below / box.height
    return _draw_inset(ax, [x0, y0, w, h], L, k, size, radii)


def _label_instants(ax, renderer, L, ks, offset, avoid):
    """Annotates each box drawn at the samples ks with its time, at the
    first of four places beside it (lower right, upper left, upper right,
    lower left) whose text stays inside the axes and clear of the labels
    already placed and of the window extents `avoid`; an instant with no
    such place goes unlabelled. Returns the annotations."""
    box = ax.get_window_extent(renderer)
    taken, placed = list(avoid), []
    for k in ks:
        for sx, sy in ((1, -1), (-1, 1), (1, 1), (-1, -1)):
            text = ax.annotate(f"{L['t'][k]:.3g} s", L["x_obj"][k] + offset * np.array([sx, sy]),
                               fontsize=7, ha="left" if sx > 0 else "right",
                               va="top" if sy < 0 else "bottom")
            extent = text.get_window_extent(renderer)
            inside = (extent.x0 >= box.x0 and extent.x1 <= box.x1
                      and extent.y0 >= box.y0 and extent.y1 <= box.y1)
            if inside and not any(extent.overlaps(other) for other in taken):
                taken.append(extent)
                placed.append(text)
                break
            text.remove()
    return placed


def trajectories_figure(run):
    """The paper's Fig. 5: paths of arm 0's and arm 1's end-effectors and of
    the object, with the reference line; beyond the paper, the box drawn to
    scale (object.size at x_obj, turned by theta_obj) with both fingertips
    at POSE_COUNT instants, and an inset close-up of the last instant with
    the box's reference pose (x_r, theta_r) outlined, at the corner of the
    axes that holds the fewest path points (inset_corner). The legend sits
    below the axes, where it covers nothing. Returns the figure (the
    caller saves or closes it)."""
    L, sc = run.logs, run.scenario
    size = np.asarray(sc.object.size, float)
    radii = (sc.arm0.fingertip_radius, sc.arm1.fingertip_radius)
    fig, ax = plt.subplots(figsize=(6.4, 6.8))
    wp = np.asarray(sc.reference.waypoints)
    ax.plot(wp[:, 0], wp[:, 1], "k:", lw=1, label="reference path $x_r$")
    ax.plot(L["x_ee0"][:, 0], L["x_ee0"][:, 1], "C0-", lw=2, label="arm 0 end-effector")
    ax.plot(L["x_ee1"][:, 0], L["x_ee1"][:, 1], "C2-", lw=2, label="arm 1 end-effector")
    ax.plot(L["x_obj"][:, 0], L["x_obj"][:, 1], "C1--", lw=2, label="object (plant)")
    ks = [k for k in pose_indices(L["t"]) if np.all(np.isfinite(L["x_obj"][k]))
          and np.isfinite(L["theta_obj"][k])]
    for n, k in enumerate(ks):
        _draw_pose(ax, L, k, size, radii, label=n == 0)
    meta = run_meta(run)
    links = [revolute_links(run, meta, k) for k in ks
             if np.all(np.isfinite(L["q0"][k])) and np.all(np.isfinite(L["q1"][k]))] \
        if "q0" in L else []
    for n, arms in enumerate(links):
        for i, points in enumerate(arms):
            ax.plot(points[:, 0], points[:, 1], "-", color=ARM_COLORS[i], lw=2.5, alpha=0.45,
                    solid_capstyle="round", zorder=2, gid=f"links{i}",
                    label=f"arm {i} links at the marked instants" if n == 0 else None)
            ax.plot(points[:-1, 0], points[:-1, 1], "o", color=ARM_COLORS[i], mec="k", mew=0.5,
                    ms=4, alpha=0.8, zorder=2.5)
    # The view holds what the run reached (a short or stopped run covers
    # part of the path; the rest of the reference line leaves the view),
    # and the arms' links where they are drawn.
    pts = np.vstack([L["x_ee0"], L["x_ee1"], L["x_obj"], L["x_ref"]]
                    + [p for arms in links for p in arms])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts):  # a square view, to scale
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
        half += max(0.05 * half, 1.5 * float(size.max()))
        ax.set(xlim=(c[0] - half, c[0] + half), ylim=(c[1] - half, c[1] + half))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8)
    s = run.summary
    title = (f"{sc.name}: mode {sc.controller.mode}, "
             f"final error {1e3 * s['final_position_error']:.3f} mm")
    if sc.object.rotation == "free":
        err = s.get("orientation_final_error")
        title += (f"\nθ final {L['theta_obj'][-1]:+.4f} rad, |θ_r − θ| final "
                  f"{'-' if err is None else format(1e3 * err, '.3g')} mrad")
    else:
        title += "\n(object.rotation = locked: the box does not turn)"
    ax.set_title(title, fontsize=10)
    # Twice: the first pass measures the axes before aspect = "equal"
    # shrinks them, and leaves the legend below the figure's edge.
    fig.tight_layout()
    ax.apply_aspect()
    fig.tight_layout()
    ax.apply_aspect()
    renderer = fig.canvas.get_renderer()
    avoid = []
    if ks:
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        drawn = [_densify(wp, 0.005 * (x1 - x0))] + [L[key] for key in ("x_ee0", "x_ee1", "x_obj")]
        drawn += [_densify(p, 0.005 * (x1 - x0)) for arms in links for p in arms]
        drawn += [box_corners(L["x_obj"][k], size, L["theta_obj"][k]) for k in ks]
        corner, (xlim, ylim) = clear_corner(np.vstack(drawn), (x0, x1), (y0, y1))
        ax.set(xlim=xlim, ylim=ylim)
        ax.apply_aspect()
        inset = _place_inset(ax, renderer, corner, L, ks[-1], size, radii)
        avoid.append(inset.get_tightbbox(renderer))
    _label_instants(ax, renderer, L, ks, 0.6 * size.max(), avoid)
    return fig


def fig5_trajectories(run, path):
    """trajectories_figure(run), saved to path."""
    save_figure(trajectories_figure(run), path)


#: Share plots mask samples whose |f_d,j| is below this fraction of the
#: box's modelled weight m^0 g (m0_hat g in docs/theory.md): f_di,j / f_d,j is meaningless near 0.
SHARE_MIN_FRACTION = 0.1
#: Share axis range: a share outside it (an arm pushing against the other
#: more than the axis needs) is drawn at the edge.
SHARE_RANGE = (-0.5, 1.5)


def load_shares(f_d, f_di, min_force):
    """f_di,j / f_d,j per axis, NaN where |f_d,j| < min_force, clipped to
    SHARE_RANGE: arm i's share of the load along each axis (chi of eq 9
    without the internal force, which the QP absorbs), readable where chi
    spikes as f_d,j crosses 0."""
    f_d, f_di = np.asarray(f_d, float), np.asarray(f_di, float)
    big = np.abs(f_d) >= min_force
    share = np.divide(f_di, f_d, out=np.full(f_d.shape, np.nan), where=big)
    return np.clip(share, *SHARE_RANGE)


def _clipped_note(values, lim, what="transients"):
    """' (<what> up to <peak> clipped)' when |values| exceeds lim, else ''."""
    finite = np.asarray(values, float)[np.isfinite(values)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    return f" ({what} up to {peak:.3g} clipped)" if peak > lim else ""


def _legend(ax, handles=None, labels=None, fontsize=8):
    """The panel's legend outside it, right of the axes, where it covers
    no curve (time_histories_figure moves it clear of a twin y axis)."""
    args = () if handles is None else (handles, labels)
    return ax.legend(*args, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=fontsize)


def _panel_tracking(ax, run):
    L = run.logs
    ax.semilogy(L["t"], np.maximum(L["tracking_error"], 1e-12), label="|x_r - x_obj|")
    ax.semilogy(L["t"], np.maximum(L["tirt_error"], 1e-12), label="|x_t - x_obj| (TIRT error)")
    ax.set_ylabel("tracking error [m]")
    _legend(ax)


def _panel_u(ax, run):
    L = run.logs
    for j, axis in enumerate("xy"):
        ax.plot(L["t"], L["u"][:, j], label=f"u_{axis}")
    ax.set_ylabel("u [m/s²]")
    _legend(ax)


def _panel_s(ax, run):
    L = run.logs
    phi = np.asarray(run.summary["boundary_layer"])
    for j, (axis, c) in enumerate((("x", "C0"), ("y", "C1"))):
        ax.plot(L["t"], L["s"][:, j], c, label=f"s_{axis}")
        ax.axhline(phi[j], color=c, ls="--", lw=0.8, label=f"±φ_{axis} (boundary layer)")
        ax.axhline(-phi[j], color=c, ls="--", lw=0.8)
    lim = 5 * np.max(phi[:2])
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("s [m/s]")
    _legend(ax)


def _panel_u_tilde(ax, run):
    L = run.logs
    ub = np.asarray(run.summary["u_tilde_ub"])
    for j, (axis, c) in enumerate((("x", "C0"), ("y", "C1"))):
        ax.plot(L["t"], L["u_tilde"][:, j], c, lw=1,
                label=rf"$\tilde u_{axis} = a'_{axis} - \ddot x_{axis}$")
        ax.axhline(ub[j], color=c, ls="--", lw=0.8, label=rf"$\pm\tilde u^{{ub}}_{axis}$")
        ax.axhline(-ub[j], color=c, ls="--", lw=0.8)
    lim = 1.3 * max(float(np.max(ub[:2])), 1e-3)
    ax.set_ylim(-lim, lim)
    ax.set_ylabel(r"$\tilde u$ [m/s²]")
    ax.set_title("realised perturbation (eq 82) against its bound (eq 92)"
                 + _clipped_note(L["u_tilde"][:, :2], lim, "contact transients"),
                 fontsize=9)
    _legend(ax)


def _panel_orientation(ax, run):
    """theta_r, theta_t, theta (plant) [rad]; theta_r - theta on a twin axis [mrad]."""
    L = run.logs
    t = L["t"]
    ax.plot(t, L["theta_ref"], "k-", lw=0.8, label="θ_r (reference)")
    ax.plot(t, L["theta_t"], "m--", lw=1.2, label="θ_t (TIRT)")
    ax.plot(t, L["theta_obj"], "C1", lw=1.8, label="θ (plant)")
    ax.set_ylabel("orientation [rad]")
    twin = ax.twinx()
    twin.plot(t, 1e3 * L["orientation_error"], "C3", lw=0.8, alpha=0.8, label="θ_r − θ (right)")
    twin.set_ylabel("θ_r − θ [mrad]", color="C3")
    twin.tick_params(axis="y", colors="C3")
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    _legend(ax, lines[0] + more[0], lines[1] + more[1])
    ax.set_title("box orientation (beyond the paper: object.rotation = free)", fontsize=9)


def _panel_theta_axis(ax, run):
    """The theta axis's sliding controller: s_theta against +-phi_theta
    (left) and u_theta, u~_theta against +-ut_ub_theta (right, rad/s^2)."""
    L = run.logs
    t = L["t"]
    phi = float(np.asarray(run.summary["boundary_layer"])[2])
    ub = float(np.asarray(run.summary["u_tilde_ub"])[2])
    ax.plot(t, L["s"][:, 2], "C4", lw=1.2, label="s_θ (left)")
    ax.axhline(phi, color="C4", ls="--", lw=0.8, label="±φ_θ")
    ax.axhline(-phi, color="C4", ls="--", lw=0.8)
    s_lim = 5 * phi
    ax.set_ylim(-s_lim, s_lim)
    ax.set_ylabel("s_θ [rad/s]", color="C4")
    ax.tick_params(axis="y", colors="C4")
    twin = ax.twinx()
    twin.plot(t, L["u"][:, 2], "C5", lw=1.2, label="u_θ (right)")
    twin.plot(t, L["u_tilde"][:, 2], "C8", lw=0.8, label=r"$\tilde u_\theta$ (right)")
    twin.axhline(ub, color="C8", ls=":", lw=1, label=r"$\pm\tilde u^{ub}_\theta$")
    twin.axhline(-ub, color="C8", ls=":", lw=1)
    finite_u = L["u"][:, 2][np.isfinite(L["u"][:, 2])]
    u_lim = 1.3 * max(ub, float(np.max(np.abs(finite_u), initial=0.0)), 1e-3)
    twin.set_ylim(-u_lim, u_lim)
    twin.set_ylabel("u_θ, ũ_θ [rad/s²]")
    lines, more = ax.get_legend_handles_labels(), twin.get_legend_handles_labels()
    _legend(ax, lines[0] + more[0], lines[1] + more[1])
    notes = [n for n in (_clipped_note(L["s"][:, 2], s_lim, "s_θ")[2:-1],
                         _clipped_note(L["u_tilde"][:, 2], u_lim, "ũ_θ")[2:-1]) if n]
    ax.set_title("θ axis: s_θ and u_θ (eqs 87, 97), ũ_θ against its bound (eq 92)"
                 + (f" ({'; '.join(notes)})" if notes else ""), fontsize=9)


def _panel_moment(ax, run):
    """m_d (the object law's desired moment), the measured contact forces'
    moment about the box centre m_contact and the applied torque
    disturbance (when any)."""
    L, sc = run.logs, run.scenario
    t = L["t"]
    ax.plot(t, L["m_d"], "C3", lw=1.2, label="m_d (desired)")
    ax.plot(t, L["m_contact"], "C0", lw=1, label="m_contact (measured contact forces)")
    if np.any(L["torque_disturbance"] != 0):
        ax.plot(t, L["torque_disturbance"], "k:", lw=1, label="torque disturbance")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("moment [N m]")
    notes = []
    if sc.object.rotation == "locked":
        notes.append("object.rotation = locked: the rails absorb the moment")
    elif not sc.moment_balance():
        notes.append("distributor.moment_balance = false: the distributor ignores m_d")
    ax.set_title("moment on the box about its centre" + (f" ({'; '.join(notes)})" if notes else ""),
                 fontsize=9)
    _legend(ax)


def _panel_tangential(ax, run):
    """Each arm's desired tangential force against its friction cone, in the
    frame of the face it touches (face_components; turned by the plant's
    theta_obj, so for a locked box f_t = f_y and f_n = +-f_x as before)."""
    L, s = run.logs, run.scenario
    t = L["t"]
    mu_qp = s.controller_mu() / s.distributor.friction_safety_factor
    for i, c in ((0, "C0"), (1, "C2")):
        fn, ft = face_components(L[f"f_d{i}"], L["theta_obj"], i)
        ax.plot(t, ft, c, label=f"f_d{i},t (along the face)")
        ax.plot(t, mu_qp * fn, c + "--", lw=0.8, label=f"±μ/SF f_d{i},n (cone)")
        ax.plot(t, -mu_qp * fn, c + "--", lw=0.8)
    ax.set_ylabel("tangential force [N]")
    if s.object.rotation == "free":
        ax.set_title("desired forces in each face's frame (turned by θ)", fontsize=9)
    _legend(ax)


def _panel_contact(ax, run):
    L = run.logs
    for key, c in (("0", "C0"), ("1", "C2")):
        for j, ls in ((0, "-"), (1, ":")):
            ax.plot(L["t"], L[f"f_contact{key}"][:, j], c, ls=ls, lw=1.5,
                    label=f"measured f_arm{key}{'xy'[j]}")
            ax.plot(L["t"], L[f"f_d{key}"][:, j], "k", ls=ls, lw=0.6,
                    label=f"desired f_d{key}{'xy'[j]}")
    ax.set_ylabel("contact force [N]")
    _legend(ax, fontsize=7)


def _panel_share(ax, run):
    L, s = run.logs, run.scenario
    # Along x the squeeze dominates f_dix (the share is far outside
    # [0, 1] whenever defined; the contact-force panel shows it).
    min_force = SHARE_MIN_FRACTION * s.model_object_mass() * s.plant.gravity
    for key, c in (("0", "C0"), ("1", "C2")):
        share = load_shares(L["f_d"], L[f"f_d{key}"], min_force)
        ax.plot(L["t"], share[:, 1], c, lw=1.5, label=f"f_d{key}y / f_dy (arm {key})")
    ax.set_ylim(SHARE_RANGE[0] - 0.05, SHARE_RANGE[1] + 0.05)
    ax.set_ylabel("share of f_dy")
    ax.set_title(f"each arm's share of the vertical load, where |f_dy| >= {min_force:.3g} N "
                 rf"(${SHARE_MIN_FRACTION:g}\,\hat m_0 g$, the model's weight),"
                 f"\nclipped to [{SHARE_RANGE[0]:g}, {SHARE_RANGE[1]:g}]; "
                 "along x the squeeze dominates; χ is in the logs", fontsize=8)
    _legend(ax)


#: The panels of time_histories.png: (name, drawing function).
PANELS = {"tracking": _panel_tracking, "u": _panel_u, "s": _panel_s, "u_tilde": _panel_u_tilde,
          "orientation": _panel_orientation, "theta_axis": _panel_theta_axis,
          "moment": _panel_moment, "tangential": _panel_tangential,
          "contact": _panel_contact, "share": _panel_share}

def panel_layout(run):
    """The panels time_histories draws, as columns of PANELS names.

    A box free to turn (object.rotation = free): two columns, the
    translation's (tracking error, u, s, u~, load share) and the
    orientation's and forces' (theta, the theta axis's s, u, u~, the
    moment, the tangential and contact forces). A locked box (theta = 0
    throughout, the paper's model): one column without the orientation
    panels (zeros at full scale say nothing), with the moment panel (the
    moment the rails absorb, m_d being 0)."""
    if run.scenario.object.rotation == "free":
        return [["tracking", "u", "s", "u_tilde", "share"],
                ["orientation", "theta_axis", "moment", "tangential", "contact"]]
    return [["tracking", "u", "s", "u_tilde", "tangential", "contact", "share", "moment"]]


def time_histories_figure(run):
    """Tracking error, u and s with the boundary layer, the realised
    perturbation u~ against +-ut_ub, the arms' forces against their
    friction-cone bounds, measured against desired contact forces, and
    each arm's share of f_dy (chi, which spikes to ~1e4 where f_dx
    crosses 0, is left to the logs); for a free box also theta_r, theta_t
    and theta with the orientation error, the theta axis's s, u and u~,
    and the moment (m_d, m_contact when logged). panel_layout says which
    panels go where. Each panel's legend sits right of it (_legend),
    beyond its twin y axis when it has one. Returns the figure (the caller
    saves or closes it)."""
    columns = panel_layout(run)
    nrows, ncols = max(len(c) for c in columns), len(columns)
    width = 11.0 if ncols == 1 else 19.0
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, 0.8 + 2.45 * nrows), sharex=True,
                             squeeze=False)
    for j, names in enumerate(columns):
        for i in range(nrows):
            ax = axes[i, j]
            if i >= len(names):
                ax.set_visible(False)
                continue
            PANELS[names[i]](ax, run)
            ax.grid(True, alpha=0.3)
            ax.set_gid(names[i])  # names the panel (tests find it by this)
        axes[len(names) - 1, j].set_xlabel("t [s]")
        axes[len(names) - 1, j].xaxis.set_tick_params(labelbottom=True)
    s = run.scenario
    rotation = ("box free to turn" if s.object.rotation == "free"
                else "box locked (θ = 0: orientation panels omitted)")
    height = fig.get_figheight()
    fig.suptitle(f"{s.name}: mode {s.controller.mode}, {rotation}")
    rect = (0.0, 0.0, 1.0, 1.0 - 0.3 / height)  # room for the suptitle
    fig.tight_layout(rect=rect)
    _clear_twin_axes(fig)
    fig.tight_layout(rect=rect)
    return fig


def _clear_twin_axes(fig):
    """Moves the legend of each panel with a twin y axis right of the
    twin's tick labels and label, by their width in points (which the
    layout does not change)."""
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend()
        twins = [other for other in fig.axes if other is not ax
                 and other.get_subplotspec() == ax.get_subplotspec()]
        if legend is None or not twins:
            continue
        reach = max(twin.get_tightbbox(renderer).x1 for twin in twins) - ax.bbox.x1
        shift = transforms.offset_copy(ax.transAxes, fig=fig, units="points",
                                       x=reach * 72.0 / fig.dpi)
        legend.set_bbox_to_anchor((1.01, 1.0), transform=shift)


def time_histories(run, path):
    """time_histories_figure(run), saved to path."""
    save_figure(time_histories_figure(run), path)


#: How far beyond the data a limit may lie and still be drawn in the view,
#: as a multiple of the data's largest magnitude (or spread): a farther
#: one (a URDF's 100 rad/s beside 0.5 rad/s) would flatten the curves, and
#: is named in the legend with its distance instead.
LIMIT_VIEW = 3.0
#: The joints figure's rows: (log key, quantity, prismatic unit, revolute
#: unit, meta key of the limits).
JOINT_ROWS = (("q", "q", "m", "rad", "position_limits"),
              ("qd", "q̇", "m/s", "rad/s", "velocity_limits"),
              ("tau", "τ_act", "N", "N m", "effort_limits"))


def joint_series(run, i):
    """Arm i's logged q, qd and tau_act (samples x joints), by JOINT_ROWS'
    keys."""
    L = run.logs
    n0 = L["q0"].shape[1]
    n = L[f"q{i}"].shape[1]
    tau = L["tau"][:, :n0] if i == 0 else L["tau"][:, n0:n0 + n]
    return {"q": L[f"q{i}"], "qd": L[f"qd{i}"], "tau": tau}


def joint_limit_lines(meta, i, key, n):
    """Arm i's limits of JOINT_ROWS' ``key`` per joint, (lower, upper) with
    None for a side without one (meta_*_limits{i}); all None when the log
    has none."""
    values = meta.get(f"{META}{key}{i}")
    if values is None:
        return [(None, None)] * n
    values = np.asarray(values, float)
    if values.ndim == 1:   # an effort limit: |tau| <= e
        values = np.column_stack([-values, values])
    return [tuple(None if not np.isfinite(v) else float(v) for v in row) for row in values]


def _limit_text(a, b, unit):
    """'±3 rad/s', '[-2.9, 2.5] rad', '<= 3 rad/s' of a (lower, upper)
    pair (None: no limit on that side)."""
    if a is not None and b is not None:
        return f"±{b:g} {unit}" if a == -b else f"[{a:g}, {b:g}] {unit}"
    return f">= {a:g} {unit}" if b is None else f"<= {b:g} {unit}"


def _panel_joint(ax, t, data, limits, names, unit, quantity):
    """One arm's one quantity for every joint (colour C_j) and its limits
    (dashed: black when every joint has the same, else the joint's
    colour), drawn where they lie within LIMIT_VIEW of the curves' scale
    (their largest magnitude or spread), else named in the legend with how
    far beyond the peak they are; the closest approach to a limit (its
    headroom, negative beyond it) in the title."""
    finite = data[np.isfinite(data)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
    peak = max(abs(lo), abs(hi), 1e-12)
    scale = max(peak, hi - lo)
    view = [lo, hi]
    closest = None
    for j, name in enumerate(names):
        ax.plot(t, data[:, j], color=f"C{j}", lw=1.3, label=name)
        column = data[:, j][np.isfinite(data[:, j])]
        a, b = limits[j]
        for room in ([float(np.min(column - a))] if a is not None and column.size else []) + \
                ([float(np.min(b - column))] if b is not None and column.size else []):
            if closest is None or room < closest[0]:
                closest = (room, name)
    groups = {}
    for j, pair in enumerate(limits):
        if pair != (None, None):
            groups.setdefault(pair, []).append(j)
    shared = len(groups) == 1 and len(next(iter(groups.values()))) == len(names)
    for (a, b), joints in groups.items():
        colour = "k" if shared else f"C{joints[0]}"
        who = "limit" if shared else ", ".join(names[j] for j in joints) + " limit"
        inside = [v for v in (a, b) if v is not None and abs(v) <= LIMIT_VIEW * scale]
        for v in inside:
            ax.axhline(v, color=colour, ls="--", lw=1.0)
        view += inside
        far = [v for v in (a, b) if v is not None and v not in inside]
        note = (f" (off the view: {max(abs(v) for v in far) / peak:.3g}× the peak)" if far
                else "")
        ax.plot([], [], color=colour, ls="--", lw=1.0,
                label=f"{who} {_limit_text(a, b, unit)}{note}")
    pad = 0.08 * max(max(view) - min(view), 1e-9)
    ax.set_ylim(min(view) - pad, max(view) + pad)
    ax.set_ylabel(f"{quantity} [{unit}]")
    if closest is None:
        ax.set_title(f"{quantity}: no limit given", fontsize=9)
    else:
        ax.set_title(f"{quantity}: closest to a limit {closest[0]:.3g} {unit} ({closest[1]})"
                     + ("; BEYOND it" if closest[0] < 0 else ""), fontsize=9)
    _legend(ax, fontsize=7)


def joints_figure(run):
    """Every joint of each arm (a column each) against time: q, qd and
    tau_act (the commanded actuation, the load distributor's tau' + J_c^T
    f_d), each with its limits (design.joint_limits, meta_*_limits: the
    scenario's joint_lower/upper and effort_limit, or the model file's
    travel, velocity and effort limits) where one exists (joint_limit_lines,
    _panel_joint). The figure to look at first on a revolute arm or an arm
    of the user's file. Returns the figure (the caller saves or closes
    it)."""
    meta, L, sc = run_meta(run), run.logs, run.scenario
    fig, axes = plt.subplots(len(JOINT_ROWS), 2, figsize=(17.0, 9.0), sharex=True,
                             squeeze=False)
    for i in (0, 1):
        series = joint_series(run, i)
        a = getattr(sc, f"arm{i}")
        n = series["q"].shape[1]
        names = [str(v) for v in meta.get(f"{META}joint_names{i}", [f"joint {j + 1}"
                                                                    for j in range(n)])]
        for row, (key, quantity, unit_p, unit_r, limit_key) in enumerate(JOINT_ROWS):
            ax = axes[row, i]
            unit = unit_p if a.kind == "prismatic" else unit_r
            _panel_joint(ax, L["t"], np.asarray(series[key], float),
                         joint_limit_lines(meta, i, limit_key, n), names, unit, quantity)
            ax.grid(True, alpha=0.3)
            ax.set_gid(f"arm{i}_{key}")   # names the panel (tests find it by this)
        source = f", {model_file_name(a)}" if a.directives else ""
        axes[0, i].annotate(f"arm {i} ({a.kind}{source})", (0.5, 1.22), xycoords="axes fraction",
                            ha="center", fontsize=10, weight="bold")
        axes[-1, i].set_xlabel("t [s]")
    fig.suptitle(f"{sc.name}: joints against their limits (dashed)")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    return fig


def joints(run, path):
    """joints_figure(run), saved to path."""
    save_figure(joints_figure(run), path)
