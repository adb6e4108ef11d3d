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


def time_histories(run, path):
    """Tracking error, u and s with the boundary layer, the arms' forces
    against their friction-cone bounds, measured against desired contact
    forces, chi."""
    L, s = run.logs, run.scenario
    t = L["t"]
    phi = np.asarray(run.summary["boundary_layer"])
    mu_qp = s.controller_mu() / s.distributor.friction_safety_factor
    fig, axes = plt.subplots(6, 1, figsize=(9, 16), sharex=True)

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
    ax.plot(t, L["f_d0"][:, 1], "C0", label="f_d0y")
    ax.plot(t, L["f_d1"][:, 1], "C2", label="f_d1y")
    ax.plot(t, mu_qp * L["f_d0"][:, 0], "C0--", lw=0.8, label="±μ/SF f_d0x (cone)")
    ax.plot(t, -mu_qp * L["f_d0"][:, 0], "C0--", lw=0.8)
    ax.plot(t, -mu_qp * L["f_d1"][:, 0], "C2--", lw=0.8, label="±μ/SF |f_d1x| (cone)")
    ax.plot(t, mu_qp * L["f_d1"][:, 0], "C2--", lw=0.8)
    ax.set_ylabel("tangential force [N]")
    ax.legend(loc="upper right", ncol=2)

    ax = axes[4]
    for key, c in (("0", "C0"), ("1", "C2")):
        for j, ls in ((0, "-"), (1, ":")):
            ax.plot(t, L[f"f_contact{key}"][:, j], c, ls=ls, lw=1.5,
                    label=f"measured f_arm{key}{'xy'[j]}")
            ax.plot(t, L[f"f_d{key}"][:, j], "k", ls=ls, lw=0.6,
                    label=f"desired f_d{key}{'xy'[j]}" if key == "0" else None)
    ax.set_ylabel("contact force [N]")
    ax.legend(loc="upper right", ncol=3, fontsize=7)

    ax = axes[5]
    for j, name in enumerate(("λ0x", "λ0y", "λ1x", "λ1y")):
        ax.plot(t, L["chi"][:, j], label=name)
    finite = L["chi"][np.isfinite(L["chi"])]
    if finite.size:
        lo, hi = np.percentile(finite, [1, 99])
        ax.set_ylim(lo - 0.5, hi + 0.5)
    ax.set_ylabel("χ (where F is invertible)")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", ncol=4)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{s.name}: mode {s.controller.mode}")
    fig.tight_layout()
    _save(fig, path)
