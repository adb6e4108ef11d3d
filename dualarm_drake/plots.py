"""Figures of a run (matplotlib, Agg: no display needed)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm_drake.outputs import atomic_path  # noqa: E402


def _save(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def fig5_trajectories(run, path):
    """The paper's Fig. 5: paths of arm 0's and arm 1's end-effectors and of
    the object, with the reference line."""
    L = run.logs
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    wp = np.asarray(run.scenario.reference.waypoints)
    ax.plot(wp[:, 0], wp[:, 1], "k:", lw=1, label="reference path $x_r$")
    ax.plot(L["x_ee0"][:, 0], L["x_ee0"][:, 1], "C0-", lw=2, label="arm 0 end-effector")
    ax.plot(L["x_ee1"][:, 0], L["x_ee1"][:, 1], "C2-", lw=2, label="arm 1 end-effector")
    ax.plot(L["x_obj"][:, 0], L["x_obj"][:, 1], "C1--", lw=2, label="object (plant)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    s = run.summary
    ax.set_title(f"{run.scenario.name}: mode {run.scenario.controller.mode}, "
                 f"final error {1e3 * s['final_position_error']:.3f} mm")
    _save(fig, path)


#: Share plots mask samples whose |f_d,j| is below this fraction of the
#: box's modelled weight m^0 g: f_di,j / f_d,j is meaningless near 0.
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


def time_histories(run, path):
    """Tracking error, u and s with the boundary layer, the realised
    perturbation u~ against +-ut_ub, the arms' forces against their
    friction-cone bounds, measured against desired contact forces, and
    each arm's share of f_dy (chi, which spikes to ~1e4 where f_dx
    crosses 0, is left to the logs)."""
    L, s = run.logs, run.scenario
    t = L["t"]
    phi = np.asarray(run.summary["boundary_layer"])
    ub = np.asarray(run.summary["u_tilde_ub"])
    mu_qp = s.controller_mu() / s.distributor.friction_safety_factor
    fig, axes = plt.subplots(7, 1, figsize=(9, 18), sharex=True)

    ax = axes[0]
    ax.semilogy(t, np.maximum(L["tracking_error"], 1e-12), label="|x_r - x_obj|")
    ax.semilogy(t, np.maximum(L["tirt_error"], 1e-12), label="|x_t - x_obj| (TIRT error)")
    ax.set_ylabel("tracking error [m]")
    ax.legend(loc="upper right")

    ax = axes[1]
    for j, axis in enumerate("xy"):
        ax.plot(t, L["u"][:, j], label=f"u_{axis}")
    ax.set_ylabel("u [m/s²]")
    ax.legend(loc="upper right")

    ax = axes[2]
    for j, axis in enumerate("xy"):
        ax.plot(t, L["s"][:, j], label=f"s_{axis}")
    ax.axhline(phi[0], color="k", ls="--", lw=0.8, label="±φ (boundary layer)")
    ax.axhline(-phi[0], color="k", ls="--", lw=0.8)
    lim = 5 * np.max(phi)
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("s [m/s]")
    ax.legend(loc="upper right")

    ax = axes[3]
    for j, (axis, c) in enumerate((("x", "C0"), ("y", "C1"))):
        ax.plot(t, L["u_tilde"][:, j], c, lw=1,
                label=rf"$\tilde u_{axis} = a'_{axis} - \ddot x_{axis}$")
        ax.axhline(ub[j], color=c, ls="--", lw=0.8, label=rf"$\pm\tilde u^{{ub}}_{axis}$")
        ax.axhline(-ub[j], color=c, ls="--", lw=0.8)
    lim = 1.3 * max(float(np.max(ub)), 1e-3)
    peak = np.nanmax(np.abs(L["u_tilde"])) if np.any(np.isfinite(L["u_tilde"])) else 0.0
    ax.set_ylim(-lim, lim)
    ax.set_ylabel(r"$\tilde u$ [m/s²]")
    note = f" (contact transients up to {peak:.3g} clipped)" if peak > lim else ""
    ax.set_title(f"realised perturbation (eq 82) against its bound (eq 92){note}", fontsize=9)
    ax.legend(loc="upper right", ncol=2, fontsize=8)

    ax = axes[4]
    ax.plot(t, L["f_d0"][:, 1], "C0", label="f_d0y")
    ax.plot(t, L["f_d1"][:, 1], "C2", label="f_d1y")
    ax.plot(t, mu_qp * L["f_d0"][:, 0], "C0--", lw=0.8, label="±μ/SF f_d0x (cone)")
    ax.plot(t, -mu_qp * L["f_d0"][:, 0], "C0--", lw=0.8)
    ax.plot(t, -mu_qp * L["f_d1"][:, 0], "C2--", lw=0.8, label="±μ/SF |f_d1x| (cone)")
    ax.plot(t, mu_qp * L["f_d1"][:, 0], "C2--", lw=0.8)
    ax.set_ylabel("tangential force [N]")
    ax.legend(loc="upper right", ncol=2)

    ax = axes[5]
    for key, c in (("0", "C0"), ("1", "C2")):
        for j, ls in ((0, "-"), (1, ":")):
            ax.plot(t, L[f"f_contact{key}"][:, j], c, ls=ls, lw=1.5,
                    label=f"measured f_arm{key}{'xy'[j]}")
            ax.plot(t, L[f"f_d{key}"][:, j], "k", ls=ls, lw=0.6,
                    label=f"desired f_d{key}{'xy'[j]}" if key == "0" else None)
    ax.set_ylabel("contact force [N]")
    ax.legend(loc="upper right", ncol=3, fontsize=7)

    ax = axes[6]
    # Along x the squeeze dominates f_dix (the share is far outside
    # [0, 1] whenever defined; the contact-force panel shows it).
    min_force = SHARE_MIN_FRACTION * s.model_object_mass() * s.plant.gravity
    for key, c in (("0", "C0"), ("1", "C2")):
        share = load_shares(L["f_d"], L[f"f_d{key}"], min_force)
        ax.plot(t, share[:, 1], c, lw=1.5, label=f"f_d{key}y / f_dy (arm {key})")
    ax.set_ylim(SHARE_RANGE[0] - 0.05, SHARE_RANGE[1] + 0.05)
    ax.set_ylabel("share of f_dy")
    ax.set_title(f"each arm's share of the vertical load, where |f_dy| >= {min_force:.3g} N "
                 f"({SHARE_MIN_FRACTION:g} m⁰g), clipped to [{SHARE_RANGE[0]:g}, "
                 f"{SHARE_RANGE[1]:g}]; along x the squeeze dominates; χ is in the logs",
                 fontsize=8)
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", ncol=4, fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{s.name}: mode {s.controller.mode}")
    fig.tight_layout()
    _save(fig, path)
