"""Compare the robust controller's modes sat, sign and off (or, --moment-balance, the distributor's moment balance) on one scenario.

``dualarm-sim compare [SCENARIO] --out DIR`` runs the scenario three times,
with controller.mode = "sat" (boundary layer, eq 97), "sign" (exact
switching, eq 94) and "off" (u = 0, the object law of eq 3 alone), each a
full run in DIR/<mode>/ (log.npz, summary.json, figures), and writes

- DIR/compare.json: per mode the figures of merit below, the predicted
  steady error bound of the boundary layer and the checks of :func:`checks`;
- DIR/compare.md: the same as a markdown table;
- DIR/compare_tracking_error.png: |x_r - x| and |x_t - x| against time, log
  scale, the three modes;
- DIR/compare_u.png: u(t), whole run and a 0.2 s zoom on steady motion,
  where sign's chatter shows;
- DIR/compare_s.png: s(t) per axis against the boundary layer +-phi;
- with ``--tradeoff``, DIR/tradeoff.json and DIR/tradeoff.png (see
  :func:`tradeoff`).

``dualarm-sim compare SCENARIO --moment-balance --out DIR`` runs instead a
box free to turn (object.rotation = free) twice, with
distributor.moment_balance true (G f = [f_d; m_d]) and false (the paper's
two force rows, eqs 13-14: the distributor ignores m_d, so nothing controls
theta), in DIR/moment_balance/ and DIR/no_moment_balance/, and writes
DIR/compare.json and DIR/compare.md (per variant: status, reason, grasp
held, slip, orientation errors, final position error, infeasible steps,
KKT residual; see :func:`compare_moment_balance`) and
DIR/compare_theta.png (theta(t) of both).

"Steady". Every ``*_ss_*`` figure is taken over the samples of
:func:`dualarm_drake.monitoring.metrics.steady_mask`: at least metrics.SETTLE_TIME
(1 s) after the latest corner of the reference path (its start, each
waypoint, its end). The path's velocity steps at the corners and the TIRT
(eq 83) turns each step into a transient of its own; the steady samples
are those where that transient has died out and the robust loop's work
shows. Two errors are reported: the tracking error |x_r - x| (summary's
tracking_error_*), what a user sees, and the TIRT error e_t = x_t - x (eq
85, summary's tirt_error_*), what the sliding controller regulates; their
difference x_r - x_t is the TIRT's own, designed, response to the path.

The predicted steady error bound. The sliding surface (eq 87) is, per axis,
s = ed + B e + C int_0^t e. With zero initial integral its Laplace
transform reads S(p) = (p + B + C/p) E(p), so the error is the sliding
variable filtered by

    G(p) = E(p) / S(p) = p / (p^2 + B p + C),

stable for B, C > 0 (Routh-Hurwitz, eq 87). Its frequency response obeys

    |G(jw)| = w / sqrt((C - w^2)^2 + B^2 w^2) <= w / (B w) = 1 / B,

with equality at w = sqrt(C) only, so max_w |G(jw)| = 1/B. Inside the
boundary layer |s| <= phi (eqs 97-98, phi of eq 104) a sliding variable
oscillating at any frequency therefore gives, once the initial transient
of G has decayed, the steady error

    |e| <= phi * max_w |G(jw)| = phi / B.

This is the bound the checks test. It is the peak frequency gain; the
strict worst case over every signal with |s| <= phi (not only sinusoids)
is phi * ||g||_1, g(t) the impulse response of G: for the critically
damped B = 2 sqrt(C) of the shipped scenarios, g(t) = (1 - w0 t) exp(-w0
t), w0 = B/2, and ||g||_1 = 4 / (e B) = 1.47 / B. compare.json gives both
(:func:`error_bounds`). Both bound the controller's own error x_t - x^
(x^ the leader's estimate of the box, eq 87 is computed from it);
the plant's box differs from x^ by the estimator's error (the fingertip's
penetration into the box), reported as well.
"""

from __future__ import annotations

import math
import typing
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # as report.plots: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

from dualarm_drake.controller.laws.reference import PiecewiseLinearPath  # noqa: E402
from dualarm_drake.controller.laws.sliding import MODES  # noqa: E402  (compared, in this table order)
from dualarm_drake.monitoring.metrics import SETTLE_TIME, steady_mask  # noqa: E402
from dualarm_drake.experiments.sweep import run_all  # noqa: E402
from dualarm_drake.report import files as outputs  # noqa: E402
from dualarm_drake.report.progress import Progress, note  # noqa: E402
from dualarm_drake.scenario.cli_types import SECONDS, WORKERS  # noqa: E402
from dualarm_drake.scenario.config import (Scenario, ScenarioError, dump_scenario,  # noqa: E402
                                           load_scenario, replace, scenario_from_yaml,
                                           validate_scenario)
from dualarm_drake.simulation.diagram import design_for  # noqa: E402
from dualarm_drake.simulation.simulate import simulate  # noqa: E402

#: Figures of merit copied from each run's summary.json.
SUMMARY_FIELDS = ("status", "reason", "tracking_error_ss_max", "tracking_error_rms",
                  "tirt_error_ss_max", "chatter_index", "boundary_layer_fraction",
                  "slip_max", "grasp_held", "contact_lost_samples", "energy",
                  "infeasible_steps", "wall_time_s")
#: Width of the zoom on u(t) in compare_u.png [s].
ZOOM_WIDTH = 0.2
#: The trade-off grid (eqs 101-104): omega_max as fractions of the largest
#: value the control rate allows (0.5 / control_period), eta as multiples of
#: the scenario's eta.
TRADEOFF_OMEGA_FRACTIONS = (0.1, 0.2, 0.4, 0.7, 1.0)
TRADEOFF_ETA_FACTORS = (0.2, 1.0, 5.0)
#: Simulated time of a trade-off run unless given [s].
TRADEOFF_DURATION = 4.0


# ------------------------------------------------------------- the bound


def error_gains(B, C) -> typing.Dict[str, list]:
    """Per axis, the gains from s to e of G(p) = p / (p^2 + B p + C):
    ``peak`` = max_w |G(jw)| = 1/B (at w = sqrt(C)) and ``l1`` = the
    integral of |g(t)|, g the impulse response (the module docstring)."""
    peak, l1 = [], []
    for b, c in zip(np.atleast_1d(B).astype(float), np.atleast_1d(C).astype(float)):
        peak.append(float(1.0 / b))
        roots = np.roots([1.0, b, c]).astype(complex)
        slowest = float(np.min(-roots.real))
        t = np.linspace(0.0, 40.0 / slowest, 400001)
        if abs(roots[0] - roots[1]) < 1e-6 * abs(roots[0]):
            r = roots[0].real
            g = (1.0 + r * t) * np.exp(r * t)
        else:
            r1, r2 = roots
            g = ((r1 * np.exp(r1 * t) - r2 * np.exp(r2 * t)) / (r1 - r2)).real
        l1.append(float(np.trapezoid(np.abs(g), t)))
    return {"peak": peak, "l1": l1}


def error_bounds(phi, B, C) -> dict:
    """The steady error bounds of the boundary layer |s| <= phi, per axis
    [m]: ``peak_gain`` = phi / B and ``l1`` = phi ||g||_1, with their
    Euclidean norms (to compare with the norm-valued summary errors)."""
    gains = error_gains(B, C)
    phi = np.asarray(phi, float)
    peak = phi * np.asarray(gains["peak"])
    l1 = phi * np.asarray(gains["l1"])
    return {"phi": phi.tolist(), "peak_gain": peak.tolist(), "l1": l1.tolist(),
            "peak_gain_norm": float(np.linalg.norm(peak)), "l1_norm": float(np.linalg.norm(l1)),
            "gain_peak": gains["peak"], "gain_l1": gains["l1"]}


# ------------------------------------------------------------- running


def _run_job(scenario_yaml: str, out_dir: typing.Optional[str], overwrite: bool,
             figures: bool, progress: bool = False) -> dict:
    """One simulate() call from plain data (a top-level function, so that a
    process pool can run it); returns the run's summary."""
    run = simulate(scenario=scenario_from_yaml(scenario_yaml),
                   out_dir=None if out_dir is None else Path(out_dir),
                   overwrite=overwrite, figures=figures, progress=progress)
    return run.summary


def _run_all(jobs: typing.Sequence[tuple], workers: int,
             labels: typing.Optional[typing.Sequence[str]] = None) -> list:
    """_run_job(*job) for every job, in order; in this process when
    workers <= 1, else on the sweep's pool of fresh (spawned) processes
    (sweep.run_all). ``labels`` name the jobs in the progress lines
    (default: each job's folder name, the mode). A Ctrl-C at any moment
    starts nothing more and leaves every run begun with its summary,
    interrupted or at its end; then KeyboardInterrupt is raised. In this
    process the signal is held (files.HeldSigint) from the first run to
    the last, so that one coming while a run is being built ends that run
    at its first step (interrupted, its logs and summary written), not
    the command before the run's summary exists."""
    if labels is None:
        labels = [Path(job[1]).name if job[1] else f"run {k + 1}" for k, job in enumerate(jobs)]
    if workers <= 1 or len(jobs) <= 1:
        summaries = []
        with Progress("compare", len(jobs)) as meter, outputs.HeldSigint():
            for k, (job, label) in enumerate(zip(jobs, labels)):
                if outputs.sigint_seen():
                    raise KeyboardInterrupt
                meter.update(k, f"running {label}", force=True)
                summaries.append(_run_job(*job, True))
                meter.update(k + 1, f"{label}: {summaries[-1]['status']}", force=True)
                if summaries[-1]["status"] == "interrupted" or outputs.sigint_seen():
                    raise KeyboardInterrupt
        return summaries
    summaries, _, _ = run_all(_run_job, list(jobs), workers=min(workers, len(jobs)),
                              progress="compare", labels=labels)
    for s in summaries:
        if "error" in s:
            raise RuntimeError(f"a compare run raised: {s['error']}")
    return summaries


def _steady_axis_max(values, steady):
    a = np.abs(np.asarray(values, float)[steady])
    return np.max(a, axis=0).tolist() if len(a) else [None, None]


def mode_figures(scenario: Scenario, summary: dict, logs) -> dict:
    """The figures of merit of one mode: those of SUMMARY_FIELDS and, per
    axis over the steady samples, the TIRT error of the plant's box
    (x_t - x), the controller's own error (x_t - x^) and |s|."""
    path = PiecewiseLinearPath.from_config(scenario.reference)
    steady = steady_mask(logs["t"], path)
    out = {k: summary.get(k) for k in SUMMARY_FIELDS}
    out["tirt_error_ss_axis_max"] = _steady_axis_max(logs["x_t"] - logs["x_obj"], steady)
    out["controller_error_ss_axis_max"] = _steady_axis_max(logs["x_t"] - logs["x_obj_est"], steady)
    out["s_ss_axis_max"] = _steady_axis_max(logs["s"][:, :2], steady)
    out["steady_samples"] = int(np.sum(steady))
    return out


def compare(scenario: Scenario, out_dir: Path, *, overwrite: bool = False,
            workers: int = 1, figures: bool = True) -> dict:
    """Runs ``scenario`` in the three MODES into out_dir/<mode>/ and writes
    compare.json, compare.md and the comparison figures; returns
    compare.json's content."""
    out_dir = outputs.writable_dir(Path(out_dir))
    scenarios = {m: replace(scenario, **{"controller.mode": m}) for m in MODES}
    for m in MODES:  # refuse before anything runs
        outputs.prepare_out_dir(out_dir / m, overwrite=overwrite)
    summaries = _run_all([(dump_scenario(scenarios[m]), str(out_dir / m), True, figures)
                          for m in MODES], workers)
    logs = {m: dict(np.load(out_dir / m / "log.npz")) for m in MODES}
    sat = summaries[0]
    # The x, y axes (the summary's lists run over [x, y, theta]).
    bound = error_bounds(sat["boundary_layer"][:2], scenario.controller.B, scenario.controller.C)
    modes = {m: mode_figures(scenarios[m], s, logs[m]) for m, s in zip(MODES, summaries)}
    for m, f in modes.items():
        f["within_bound"] = bool(all(
            e is not None and e <= b for e, b in zip(f["tirt_error_ss_axis_max"], bound["peak_gain"])))
    result = {
        "scenario": scenario.name,
        "duration": scenario.duration,
        "steady": "metrics.steady_mask: >= metrics.SETTLE_TIME after the latest corner of the path",
        "u_tilde_ub": sat["u_tilde_ub"][:2],
        "eta": list(scenario.controller.eta),
        "omega_max": list(scenario.controller.omega_max),
        "B": list(scenario.controller.B),
        "C": list(scenario.controller.C),
        "steady_error_bound": bound,
        "modes": modes,
        "checks": checks(modes, bound),
    }
    result = outputs.finite_or_none(result)
    outputs.write_json(out_dir / "compare.json", result)
    outputs.write_text(out_dir / "compare.md", markdown(result))
    plot_compare(scenarios, logs, bound, out_dir)
    return result


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def checks(modes: dict, bound: dict) -> dict:
    """The robust controller's claims as numbers: sat against off (>= 10x
    smaller steady error), sat inside phi/B, sign's chatter against sat's
    (>= 10x), the grasp held in every mode."""
    sat, sign, off = (modes[m] for m in MODES)
    return {
        "off_over_sat_tracking_error_ss": _ratio(off["tracking_error_ss_max"], sat["tracking_error_ss_max"]),
        "off_over_sat_tirt_error_ss": _ratio(off["tirt_error_ss_max"], sat["tirt_error_ss_max"]),
        "sat_within_bound": sat["within_bound"],
        "sat_tirt_error_over_bound": [_ratio(e, b) for e, b in
                                      zip(sat["tirt_error_ss_axis_max"], bound["peak_gain"])],
        "sign_over_sat_chatter": _ratio(sign["chatter_index"], sat["chatter_index"]),
        "grasp_held_all": all(bool(modes[m]["grasp_held"]) for m in MODES),
    }


def _fmt(v, spec=".3g"):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x, spec) for x in v)
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


#: compare.md's columns: (key in a mode's figures, heading, scale, unit).
TABLE = (("tracking_error_ss_max", "steady tracking error max", 1e3, "mm"),
         ("tracking_error_rms", "tracking error rms", 1e3, "mm"),
         ("tirt_error_ss_axis_max", "steady TIRT error max x, y", 1e3, "mm"),
         ("chatter_index", "chatter index", 1.0, "m/s³"),
         ("boundary_layer_fraction", "in boundary layer", 1.0, ""),
         ("slip_max", "slip max", 1e3, "mm"),
         ("grasp_held", "grasp held", None, ""),
         ("energy", "energy", 1.0, "N²s"),
         ("status", "status", None, ""))


def _scaled(v, k):
    """v (a number or a list of them, None kept) times k; v itself for
    k None, a bool or None."""
    if k is None or v is None or isinstance(v, bool):
        return v
    return [None if x is None else x * k for x in v] if isinstance(v, list) else v * k


def _table(first: str, entries: dict, columns) -> list:
    """Markdown table lines: a row per entry (name -> its figures), a
    column per (key, heading, scale, unit) of columns."""
    head = f"| {first} | " + " | ".join(f"{h} [{u}]" if u else h for _, h, _, u in columns) + " |"
    rows = [head, "|" + "---|" * (len(columns) + 1)]
    for name, f in entries.items():
        rows.append(f"| {name} | " + " | ".join(_fmt(_scaled(f[k], s)) for k, _, s, _ in columns) + " |")
    return rows


def markdown(result: dict) -> str:
    """compare.json as markdown: the table, the bound, the checks."""
    scaled = _scaled
    rows = _table("mode", result["modes"], TABLE)
    b, c = result["steady_error_bound"], result["checks"]
    lines = [f"# {result['scenario']}: controller modes compared", "",
             f"{result['duration']:g} s simulated; steady = {result['steady']}.", ""] + rows + [
        "",
        f"ut_ub = [{_fmt(result['u_tilde_ub'])}] m/s², eta = [{_fmt(result['eta'])}] m/s², "
        f"omega_max = [{_fmt(result['omega_max'])}] rad/s, boundary layer "
        f"phi = [{_fmt(b['phi'])}] m/s.",
        f"Predicted steady TIRT error bound phi/B = [{_fmt(scaled(b['peak_gain'], 1e3))}] mm "
        f"(strict L1 bound phi·‖g‖₁ = [{_fmt(scaled(b['l1'], 1e3))}] mm).", "",
        "| check | value |", "|---|---|",
        f"| off / sat steady tracking error | {_fmt(c['off_over_sat_tracking_error_ss'])} |",
        f"| off / sat steady TIRT error | {_fmt(c['off_over_sat_tirt_error_ss'])} |",
        f"| sat steady TIRT error / (phi/B), x, y | {_fmt(c['sat_tirt_error_over_bound'])} |",
        f"| sat inside phi/B | {_fmt(c['sat_within_bound'])} |",
        f"| sign / sat chatter index | {_fmt(c['sign_over_sat_chatter'])} |",
        f"| grasp held in all modes | {_fmt(c['grasp_held_all'])} |", ""]
    return "\n".join(lines)


# ------------------------------------------------------------- figures


def _zoom_window(t, xd_ref, steady):
    """[t0, t0 + ZOOM_WIDTH] in the middle of the steady motion (the
    reference moving), or of the steady samples if it never moves."""
    moving = steady & (np.linalg.norm(xd_ref, axis=1) > 0)
    pick = t[moving] if np.any(moving) else t[steady] if np.any(steady) else t
    mid = float(np.median(pick))
    return mid - ZOOM_WIDTH / 2, mid + ZOOM_WIDTH / 2


def plot_compare(scenarios: dict, logs: dict, bound: dict, out_dir: Path):
    """compare_tracking_error.png, compare_u.png and compare_s.png."""
    colors = {"sat": "C0", "sign": "C3", "off": "C7"}
    name = scenarios["sat"].name
    path = PiecewiseLinearPath.from_config(scenarios["sat"].reference)

    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for m in MODES:
        L = logs[m]
        axes[0].semilogy(L["t"], np.maximum(L["tracking_error"], 1e-9), colors[m], lw=1, label=m)
        axes[1].semilogy(L["t"], np.maximum(L["tirt_error"], 1e-9), colors[m], lw=1, label=m)
    axes[1].axhline(bound["peak_gain_norm"], color="k", ls="--", lw=0.8, label="|φ/B| (bound)")
    for ax in axes:
        ax.set_ylim(bottom=1e-6)
        for tc in path.corner_times:
            ax.axvspan(tc, tc + SETTLE_TIME, color="0.9", lw=0)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper right", ncol=4)
    axes[0].set_ylabel("|x_r − x| [m]")
    axes[1].set_ylabel("|x_t − x| (TIRT error) [m]")
    axes[1].set_xlabel("t [s] (grey: settling, not steady)")
    fig.suptitle(f"{name}: tracking error by controller mode")
    fig.tight_layout()
    outputs.save_figure(fig, out_dir / "compare_tracking_error.png")

    L = logs["sat"]
    t0, t1 = _zoom_window(L["t"], L["xd_ref"], steady_mask(L["t"], path))
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j, axis in enumerate("xy"):
        for m in ("sign", "sat", "off"):
            L = logs[m]
            zoom = (L["t"] >= t0) & (L["t"] <= t1)
            axes[0, j].plot(L["t"], L["u"][:, j], colors[m], lw=0.6, label=m)
            axes[1, j].step(L["t"][zoom], L["u"][zoom, j], colors[m], where="post", lw=0.8, label=m)
        axes[0, j].axvspan(t0, t1, color="gold", alpha=0.4, lw=0)
        axes[0, j].set_title(f"u_{axis}, whole run (zoom shaded)")
        axes[1, j].set_title(f"u_{axis}, {ZOOM_WIDTH:g} s of steady motion")
        axes[1, j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.set_ylabel(f"u_{axis} [m/s²]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", ncol=3)
    fig.suptitle(f"{name}: u(t); sign switches ±(ut_ub + η) every few samples")
    fig.tight_layout()
    outputs.save_figure(fig, out_dir / "compare_u.png")

    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for j, axis in enumerate("xy"):
        phi = bound["phi"][j]
        ax = axes[j]
        for m in MODES:
            ax.plot(logs[m]["t"], logs[m]["s"][:, j], colors[m], lw=0.8, label=m)
        ax.axhline(phi, color="k", ls="--", lw=0.8, label="±φ")
        ax.axhline(-phi, color="k", ls="--", lw=0.8)
        ax.set_ylim(-3 * phi, 3 * phi)
        ax.set_ylabel(f"s_{axis} [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", ncol=4)
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"{name}: sliding variable s against the boundary layer (off leaves it)")
    fig.tight_layout()
    outputs.save_figure(fig, out_dir / "compare_s.png")


# ------------------------------------------------------------- moment balance

#: The variants of ``compare --moment-balance``: (name, distributor.moment_balance).
#: false is the paper's distributor (eqs 13-14) on a box free to turn: the
#: object law still computes m_d from the orientation gains, the
#: distributor ignores it, so nothing controls theta.
BALANCE_VARIANTS = (("moment_balance", True), ("no_moment_balance", False))
#: Figures of merit copied from each variant's summary.json.
BALANCE_FIELDS = ("status", "reason", "duration", "grasp_held", "slip_max",
                  "orientation_error_max", "orientation_error_ss_max", "orientation_final_error",
                  "final_position_error", "infeasible_steps", "kkt_residual_max")
#: compare.md's columns for the variants: (key, heading, scale, unit).
BALANCE_TABLE = (("moment_balance", "moment balance", None, ""),
                 ("status", "status", None, ""),
                 ("duration", "simulated", 1.0, "s"),
                 ("grasp_held", "grasp held", None, ""),
                 ("slip_max", "slip max", 1e3, "mm"),
                 ("orientation_error_max", "θ error max", 1e3, "mrad"),
                 ("orientation_final_error", "θ error final", 1e3, "mrad"),
                 ("final_position_error", "final position error", 1e3, "mm"),
                 ("infeasible_steps", "infeasible steps", None, ""),
                 ("kkt_residual_max", "KKT residual max", 1.0, ""),
                 ("m_contact_ss_mean_abs", "steady mean m_contact magnitude", 1.0, "N m"))


def variant_figures(scenario: Scenario, summary: dict, logs) -> dict:
    """The figures of merit of one variant: those of BALANCE_FIELDS, its
    distributor.moment_balance, the box's final theta [rad] and, when the
    log holds m_contact (the measured contact forces' moment about the box
    centre), its mean magnitude over the steady samples [N m], the
    summary's contact_moment_ss_mean_abs (None when not logged or no
    sample is steady)."""
    out = {k: summary.get(k) for k in BALANCE_FIELDS}
    out["moment_balance"] = scenario.moment_balance()
    out["theta_final"] = float(logs["theta_obj"][-1]) if len(logs["t"]) else None
    out["m_contact_ss_mean_abs"] = (summary.get("contact_moment_ss_mean_abs")
                                    if "m_contact" in logs else None)
    return out


def compare_moment_balance(scenario: Scenario, out_dir: Path, *, overwrite: bool = False,
                           workers: int = 1, figures: bool = True) -> dict:
    """Runs ``scenario`` (a box free to turn) twice, with
    distributor.moment_balance true and false (BALANCE_VARIANTS), each a
    full run in out_dir/<variant>/, and writes out_dir/compare.json (per
    variant the figures of variant_figures), compare.md and
    compare_theta.png (theta(t) of both against theta_r, and |theta_r -
    theta|). A variant that loses the grasp stops there (safety.max_slip)
    and is reported as it ended: a result, not an error. Returns
    compare.json's content. Raises ScenarioError, before running anything,
    for a locked box or an unusable out_dir."""
    out_dir = Path(out_dir)
    if scenario.object.rotation != "free":
        raise ScenarioError(
            f"--moment-balance: scenario {scenario.name} has object.rotation = "
            f"'{scenario.object.rotation}'; must be 'free' (e.g. free_ramp, or --set object.rotation=free)")
    out_dir = outputs.writable_dir(out_dir)
    scenarios = {name: replace(scenario, **{"distributor.moment_balance": mb})
                 for name, mb in BALANCE_VARIANTS}
    for name in scenarios:  # refuse before anything runs
        outputs.prepare_out_dir(out_dir / name, overwrite=overwrite)
    summaries = _run_all([(dump_scenario(sc), str(out_dir / name), True, figures)
                          for name, sc in scenarios.items()], workers)
    logs = {name: dict(np.load(out_dir / name / "log.npz")) for name in scenarios}
    variants = {name: variant_figures(scenarios[name], summary, logs[name])
                for name, summary in zip(scenarios, summaries)}
    on, off = (variants[name] for name, _ in BALANCE_VARIANTS)
    result = outputs.finite_or_none({
        "scenario": scenario.name,
        "duration": scenario.duration,
        "compared": "distributor.moment_balance: true (G f = [f_d; m_d]) against false "
                    "(f_d0 + f_d1 = f_d, eqs 13-14: the distributor ignores m_d)",
        "variants": variants,
        "checks": {
            "off_over_on_orientation_error_max": _ratio(off["orientation_error_max"],
                                                        on["orientation_error_max"]),
            "grasp_held": {name: bool(f["grasp_held"]) for name, f in variants.items()},
        },
    })
    outputs.write_json(out_dir / "compare.json", result)
    outputs.write_text(out_dir / "compare.md", markdown_moment_balance(result))
    plot_moment_balance(logs, variants, out_dir / "compare_theta.png", scenario.name)
    return result


def markdown_moment_balance(result: dict) -> str:
    """compare.json of compare_moment_balance as markdown."""
    lines = [f"# {result['scenario']}: distributor.moment_balance true against false", "",
             f"{result['duration']:g} s requested; {result['compared']}.", ""]
    lines += _table("variant", result["variants"], BALANCE_TABLE)
    lines += ["", f"Orientation error max, false / true: "
                  f"{_fmt(result['checks']['off_over_on_orientation_error_max'])}.", ""]
    for name, f in result["variants"].items():
        if f["reason"]:
            lines.append(f"- {name}: {f['status']}: {f['reason']}")
    return "\n".join(lines) + "\n"


def plot_moment_balance(logs: dict, variants: dict, path: Path, name: str):
    """compare_theta.png: theta(t) of each variant with theta_r, and
    |theta_r - theta| on a log scale; a variant that stopped ends in an x."""
    # The first variant drawn wide and solid, the second thin and dashed:
    # both show where they coincide.
    style = dict(zip((n for n, _ in BALANCE_VARIANTS), (("C0", "-", 2.5), ("C3", "--", 1.2))))
    colors = {n: c for n, (c, _, _) in style.items()}
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for n, L in logs.items():
        f = variants[n]
        c, ls, lw = style[n]
        label = f"distributor.moment_balance = {str(f['moment_balance']).lower()}"
        if f["status"] != "completed":
            label += f", {f['status']} at t = {L['t'][-1]:.3f} s"
        axes[0].plot(L["t"], L["theta_obj"], color=c, ls=ls, lw=lw, label=label)
        axes[1].semilogy(L["t"], np.maximum(np.abs(L["orientation_error"]), 1e-9), color=c, ls=ls,
                         lw=lw, label=n)
        if f["status"] != "completed" and len(L["t"]):
            axes[0].plot(L["t"][-1], L["theta_obj"][-1], "x", color=colors[n], ms=10, mew=2)
            axes[1].plot(L["t"][-1], max(abs(L["orientation_error"][-1]), 1e-9), "x",
                         color=colors[n], ms=10, mew=2)
    longest = max(logs.values(), key=lambda L: len(L["t"]))
    axes[0].plot(longest["t"], longest["theta_ref"], "k--", lw=1, label="θ_r (reference)")
    axes[0].set_ylabel("θ [rad]")
    axes[1].set_ylabel("|θ_r − θ| [rad]")
    axes[1].set_ylim(bottom=1e-6)
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{name}: the box's orientation with and without the moment balance")
    fig.tight_layout()
    outputs.save_figure(fig, path)


# ------------------------------------------------------------- trade-off


def tradeoff_grid(scenario: Scenario, omegas=None, etas=None):
    """(omega_max values, eta values) of the trade-off: by default
    TRADEOFF_OMEGA_FRACTIONS of 0.5 / control_period (the largest omega_max
    the validation admits) and TRADEOFF_ETA_FACTORS times the scenario's
    eta (per axis)."""
    w_max = 0.5 / scenario.control_period()
    if omegas is None:
        omegas = [f * w_max for f in TRADEOFF_OMEGA_FRACTIONS]
    if etas is None:
        etas = [[f * e for e in scenario.controller.eta] for f in TRADEOFF_ETA_FACTORS]
    omegas = [[float(w)] * 2 if np.isscalar(w) else [float(v) for v in w] for w in omegas]
    etas = [[float(e)] * 2 if np.isscalar(e) else [float(v) for v in e] for e in etas]
    return omegas, etas


def tradeoff_runs(scenario: Scenario, omegas=None, etas=None,
                  duration: typing.Optional[float] = None):
    """(duration, grid of (omega_max, eta), the scenario of each cell) of
    the trade-off (tradeoff), each cell validated (ScenarioError, one
    line), so that the command refuses a bad --tradeoff-duration before
    it runs anything."""
    duration = min(scenario.duration, TRADEOFF_DURATION) if duration is None else duration
    omegas, etas = tradeoff_grid(scenario, omegas, etas)
    grid = [(w, e) for e in etas for w in omegas]
    runs = [replace(scenario, **{"controller.mode": "sat", "controller.omega_max": w,
                                 "controller.eta": e, "duration": duration})
            for w, e in grid]
    for run in runs:
        validate_scenario(run)
    return duration, grid, runs


def tradeoff(scenario: Scenario, out_dir: Path, *, omegas=None, etas=None,
             duration: typing.Optional[float] = None, workers: int = 1) -> dict:
    """The performance/robustness trade-off of eqs (101)-(104): runs mode
    sat over a grid of omega_max (the break frequency, eq 103) and eta (the
    reaching margin, eq 90) for ``duration`` (default TRADEOFF_DURATION, at
    most the scenario's) and writes out_dir/tradeoff.json and
    out_dir/tradeoff.png (steady tracking and TIRT errors and chatter_index
    against phi). phi = (ut_ub + eta) / omega_max (eq 104) thins as omega_max
    grows and thickens with eta (which also raises ut_ub, eq 92 through
    uncertainty.py when ut_ub is computed). Returns tradeoff.json's content.
    """
    out_dir = outputs.writable_dir(Path(out_dir))
    duration, grid, runs = tradeoff_runs(scenario, omegas, etas, duration)
    summaries = _run_all([(dump_scenario(s), None, False, False) for s in runs], workers,
                         [f"omega_max {_axes_text(w)} rad/s, eta {_axes_text(e)} m/s²"
                          for w, e in grid])
    B, C = scenario.controller.B, scenario.controller.C
    points = []
    for (w, e), s in zip(grid, summaries):
        phi = s["boundary_layer"][:2]  # x, y
        bound = error_bounds(phi, B, C)
        points.append({"omega_max": w, "eta": e, "u_tilde_ub": s["u_tilde_ub"][:2],
                       "phi": phi, "phi_norm": float(np.linalg.norm(phi)),
                       "bound_peak_gain_norm": bound["peak_gain_norm"],
                       **{k: s.get(k) for k in ("tracking_error_ss_max", "tirt_error_ss_max",
                                                "chatter_index", "boundary_layer_fraction",
                                                "slip_max", "grasp_held", "status")}})
    result = outputs.finite_or_none({"scenario": scenario.name, "duration": duration,
                              "mode": "sat", "B": list(B), "C": list(C), "points": points})
    outputs.write_json(out_dir / "tradeoff.json", result)
    plot_tradeoff(result, out_dir / "tradeoff.png")
    return result


def _axes_text(values) -> str:
    """A per-axis pair as one number when its axes agree, else [x, y]."""
    if all(v == values[0] for v in values):
        return f"{values[0]:g}"
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def plot_tradeoff(result: dict, path: Path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    etas = sorted({tuple(p["eta"]) for p in result["points"]})
    for k, eta in enumerate(etas):
        pts = sorted((p for p in result["points"] if tuple(p["eta"]) == eta),
                     key=lambda p: p["phi_norm"])
        phi = [p["phi_norm"] for p in pts]
        label = f"η = {_axes_text(eta)}"
        c = f"C{k}"
        tracking = [p["tracking_error_ss_max"] or np.nan for p in pts]
        tirt = [p["tirt_error_ss_max"] or np.nan for p in pts]
        chatter = [max(p["chatter_index"] or 0.0, 1e-6) for p in pts]
        axes[0].loglog(phi, tracking, c + "o-", label=f"|x_r − x|, {label}")
        axes[0].loglog(phi, tirt, c + "s:", label=f"|x_t − x|, {label}")
        axes[1].loglog(phi, chatter, c + "o-", label=label)
        for p, x, y in zip(pts, phi, chatter):
            axes[1].annotate(f"{p['omega_max'][0]:g}", (x, y), fontsize=7,
                             textcoords="offset points", xytext=(3, 3))
    allphi = np.array(sorted(p["phi_norm"] for p in result["points"]))
    axes[0].loglog(allphi, allphi / np.asarray(result["B"], float).min(), "k--", lw=0.8,
                   label="|φ|/B (bound)")
    axes[0].set_ylabel("steady error max [m]")
    axes[1].set_ylabel("chatter index [m/s³] (labels: ω_max rad/s)")
    for ax in axes:
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("|φ| = |(ut_ub + η) / ω_max| [m/s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{result['scenario']}: boundary-layer trade-off (eqs 101-104), "
                 f"{result['duration']:g} s runs")
    fig.tight_layout()
    outputs.save_figure(fig, path)


# ------------------------------------------------------------- command line


def add_arguments(parser, scenario_args):
    scenario_args(parser, default="robust_ramp")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--overwrite", action="store_true", help="replace earlier runs in --out")
    parser.add_argument("--workers", type=WORKERS, default=1,
                        help="processes running the modes (and the trade-off) at once (default 1)")
    parser.add_argument("--no-figures", action="store_true", help="skip each run's own figures")
    parser.add_argument("--moment-balance", action="store_true",
                        help="instead of the modes, run a free box with distributor.moment_balance "
                             "true and false: compare.json, compare.md, compare_theta.png")
    parser.add_argument("--tradeoff", action="store_true",
                        help="also sweep omega_max x eta (eqs 101-104): tradeoff.json, tradeoff.png")
    parser.add_argument("--tradeoff-duration", type=SECONDS, default=None,
                        help=f"simulated time of a trade-off run [s] (default {TRADEOFF_DURATION:g})")


def main(args) -> int:
    """Exit status 0 when the three runs completed, 1 when one stopped or
    failed (its summary says why). With --moment-balance: 0 when both
    variants ran to their end, completed or stopped (a lost grasp is a
    result), 1 when one failed or was interrupted."""
    if args.tradeoff_duration is not None and not (math.isfinite(args.tradeoff_duration)
                                                   and args.tradeoff_duration > 0):
        raise ScenarioError(f"--tradeoff-duration {args.tradeoff_duration}: must be a finite "
                            "time > 0 [s]")
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    design_for(scenario)  # the grasp's geometry refused before any run starts
    if args.tradeoff:   # and the trade-off's runs (--tradeoff-duration)
        tradeoff_runs(scenario, duration=args.tradeoff_duration)
    if args.moment_balance:
        result = compare_moment_balance(scenario, args.out, overwrite=args.overwrite,
                                        workers=args.workers, figures=not args.no_figures)
        print(markdown_moment_balance(result))
        note(f"wrote {args.out}/compare.json, compare.md, compare_theta.png")
        if args.tradeoff:
            tradeoff(scenario, args.out, duration=args.tradeoff_duration, workers=args.workers)
            note(f"wrote {args.out}/tradeoff.json, {args.out}/tradeoff.png")
        statuses = [f["status"] for f in result["variants"].values()]
        return 0 if all(s in ("completed", "stopped") for s in statuses) else 1
    result = compare(scenario, args.out, overwrite=args.overwrite, workers=args.workers,
                     figures=not args.no_figures)
    print(markdown(result))
    if args.tradeoff:
        tradeoff(scenario, args.out, duration=args.tradeoff_duration, workers=args.workers)
        note(f"wrote {args.out}/tradeoff.json, {args.out}/tradeoff.png")
    note(f"wrote {args.out}/compare.json, compare.md and figures")
    statuses = [f["status"] for f in result["modes"].values()]
    return 0 if all(s == "completed" for s in statuses) else 1
