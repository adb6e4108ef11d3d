"""The closed loop's spectrum with its contact: linearise the one-step map at a run's state.

``dualarm-sim stability SCENARIO [--at T] [--rest] [--out DIR] [--set ...]
[--sweep KEY=a:b:n] [--impulse]`` runs the scenario to T (default 1 s),
then linearises the closed loop's one-step map x_{k+1} = Phi(x_k) over every
discrete state of the diagram (simulation/linearize.py): the plant (the
box, every joint, positions and velocities), the TIRT, the sliding law's
integral, the distributor's held step (its forces, active set and the
set's code) and the run's counters, with the station's holds when the
controller is slower than the plant.

The distributor is held on the active set it applies at T
(LoadDistribution.hold_active_set): on a fixed active set its solution is
linear in the step's data (the KKT equations, EnergyQP.solve_step_on), so
Phi is smooth there, and the spectrum is that piece's. At rest a grasp
sits on the boundary between two pieces (the two fingertips' friction rows
equally loaded): a difference across it would average the two
(docs/theory.md, "The closed loop's spectrum").

The Jacobian is taken by central differences at two steps (1e-6 and 1e-7
of each state's scale); their spectra agreeing is the check, reported as
``step_agreement``. Each eigenvalue lambda gives a rate log|lambda| / T
[1/s], a frequency arg(lambda) / (2 pi T) [Hz] and its mode's
participation by named state. Modes are

- structural: a held copy or a counter, exactly 0 or 1 by construction
  (the held active set, the previous step's forces, the steps counted);
- neutral: |rate| <= 0.01 /s, a continuum of rest states (a stuck contact
  holds the box at any nearby position, and the controller, which measures
  the box through the leader's fingertip, does not see the offset);
- stable or unstable otherwise.

Outputs in DIR: stability.json (``eigenvalues`` as [re, im] pairs,
``modes`` each with ``rate``, ``frequency``, ``structural``, ``neutral``,
``kind``, ``reason`` and ``participation``), stability.png (the eigenvalues
against the unit circle, a zoom near 1, the rates). --sweep adds
locus.json and root_locus.png: the leading modes against one parameter.
--impulse adds the check against simulation: a 0.002 N m torque impulse of
10 ms at 0.5 s, the tilt's difference from the same run without it, its
envelope's decay fitted over 1.0-2.0 s, beside the slowest mode that moves
theta.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time
import typing
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # as report.plots: no display needed
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from dualarm_drake.controller.distribution.load_distributor import STATISTICS  # noqa: E402
from dualarm_drake.report import files as outputs  # noqa: E402
from dualarm_drake.report.common import save_figure  # noqa: E402
from dualarm_drake.report.progress import Progress, note  # noqa: E402
from dualarm_drake.experiments.sweep import run_all  # noqa: E402
from dualarm_drake.scenario.cli_types import SECONDS, TORQUE, WORKERS  # noqa: E402
from dualarm_drake.scenario.config import (Scenario, ScenarioError, dump_scenario,  # noqa: E402
                                           load_scenario, replace, scenario_from_yaml,
                                           validate_scenario)
from dualarm_drake.simulation.linearize import (OneStepMap, central_jacobian,  # noqa: E402
                                                hybrid_jacobian, spectrum, unread_states)
from dualarm_drake.station.plant import add_plant  # noqa: E402
from dualarm_drake.simulation.simulate import simulate  # noqa: E402

#: The difference steps (relative to each state's scale max(1, |x_j|)).
STEPS = (1e-6, 1e-7)
#: |rate| [1/s] at or below which a mode is neutral.
NEUTRAL_RATE = 0.01
#: |rate| [1/s] above which a mode counts as "not neutral" for the
#: slowest theta mode (the issue's threshold).
SLOW_RATE = 0.1
#: The impulse check: torque [N m], start [s], width [s], the fit's window
#: [s] and the runs' length [s].
IMPULSE = dict(torque=0.002, start=0.5, width=0.01, window=(1.0, 2.0), duration=2.0)

#: The state categories that are memory and counters, never dynamics.
STRUCTURAL = ("counter", "held_set", "memory", "hold", "noise")
_TIRT = ("x_t", "y_t", "theta_t", "xd_t", "yd_t", "thetad_t")
_AXES = ("x", "y", "theta")
_HELD = ("f_d0x", "f_d0y", "f_d1x", "f_d1y")


# ------------------------------------------------------------ the state


def state_labels(slots) -> typing.List[typing.Tuple[str, str]]:
    """(label, category) of every entry of x (linearize.state_slots): the
    plant's states by body and joint, the TIRT's, the integral's per axis,
    the distributor's held step, the counters, the station's holds."""
    out = []
    for slot in slots:
        leaf = slot.system.split("/")[-1]
        if leaf == "plant":
            out.append((_plant_label(slot.name), "plant"))
        elif leaf == "tirt":
            out.append((f"TIRT {_TIRT[slot.index]}" if slot.index < 6 else f"TIRT {slot.index}",
                        "tirt"))
        elif leaf == "sliding_law":
            out.append((f"integral {_AXES[slot.index]}", "integral"))
        elif leaf == "previous_step":
            if slot.index < 4:
                out.append((f"held {_HELD[slot.index]}", "memory"))
            elif slot.index < 14:
                out.append((f"held active set [{slot.index - 4}]", "held_set"))
            else:
                out.append(("held active-set code", "held_set"))
        elif leaf == "run_statistics":
            out.append((f"counter {STATISTICS[slot.index]}", "counter"))
        else:
            parent = slot.system.split("/")[-2] if "/" in slot.system else ""
            path = slot.system.lower()
            category = ("noise" if any(w in path for w in ("noise", "random", "sensor"))
                        else "hold" if "hold" in leaf else "other")
            out.append((f"{parent}/{leaf}[{slot.index}]" if parent else f"{leaf}[{slot.index}]",
                        category))
    return out


def _plant_label(name: str) -> str:
    """'box_theta_q' -> 'box theta', 'box_x_v' -> 'box xd', 'arm0_joint1_x'
    -> 'arm0 q1', 'arm0_joint1_w' -> 'arm0 qd1'."""
    joint, kind = name.rsplit("_", 1)
    rate = kind in ("v", "w")
    if joint.startswith("box_"):
        axis = joint[4:]
        return f"box {axis}{'d' if rate else ''}"
    if "_joint" in joint:
        arm, j = joint.split("_joint", 1)
        return f"{arm} q{'d' if rate else ''}{j}"
    return name


# -------------------------------------------------------------- the map


def at_rest(scenario: Scenario) -> Scenario:
    """The scenario held at its first waypoint (the same box, grasp and
    controller, a reference that does not move) for its duration."""
    r = scenario.reference
    w0 = list(r.waypoints[0])
    changes = {"reference.waypoints": [w0, list(w0)],
               "reference.segment_durations": [float(scenario.duration)]}
    if r.orientations is not None:
        changes["reference.orientations"] = [r.orientations[0], r.orientations[0]]
    return replace(scenario, **changes)


def linearize(scenario: Scenario, at: float, steps=STEPS) -> dict:
    """Runs ``scenario`` to ``at`` and linearises its one-step map there
    (module docstring). Returns stability.json's content, with the two
    Jacobians under "_jacobians" (not written)."""
    if not at > 0:
        raise ScenarioError(f"--at {at}: must be > 0")
    s = replace(scenario, duration=float(at))
    run = simulate(scenario=s, figures=False)
    if run.summary["status"] == "interrupted":
        raise KeyboardInterrupt
    if run.summary["status"] != "completed":
        raise RunEnded(f"the run to T = {at:g} s ended early ({run.summary['status']}: "
                       f"{run.summary['reason']}); linearise at an earlier --at")
    root = run.context
    run.handles.systems["distributor"].hold_active_set(root)
    start = time.perf_counter()
    # (the control period, a whole number of plant steps: every update of
    # the diagram repeats within it)
    phi = OneStepMap(run.handles.diagram, root, period=s.control_period())
    labels = state_labels(phi.slots)
    plant = run.handles.station.plant_handles.plant
    plant_path = next(sl.system for sl in phi.slots if sl.system.endswith("station/plant"))
    differences = [central_jacobian(phi, h) for h in steps]
    if phi.unique_period:
        # The plant's rows by AutoDiffXd: the contact solve's derivatives
        # at its converged solution (two differences of SAP's solves see
        # its stopping tolerance; simulation/linearize.hybrid_jacobian).
        builder = DiagramBuilder()
        add_plant(builder, s)
        ad = builder.Build().ToAutoDiffXd()
        jacobians = [hybrid_jacobian(phi, plant, plant_path, ad, h, D)
                     for h, D in zip(steps, differences)]
        method = "autodiff"
    else:
        jacobians, method = differences, "differences"
    wall = time.perf_counter() - start
    unread = unread_states(jacobians[0])
    spectra = [spectrum(J, phi.period, unread) for J in jacobians]
    modes = classify(spectra[0], labels, unread)
    agreement = step_agreement(spectra, modes)
    theta = slowest_theta_mode(modes)
    versus = None
    if method == "autodiff":
        versus = compare_jacobians(jacobians[0], spectra[0].eigenvalues, differences,
                                   phi.period, unread)
    return {
        "scenario": s.name, "at": float(at), "period": phi.period, "states": len(phi.x0),
        "state_names": [name for name, _ in labels],
        "jacobian": method, "steps": list(steps), "step_agreement": agreement,
        "autodiff_vs_differences": versus,
        "linearisation_wall_time_s": wall,
        "eigenvalues": [[float(v.real), float(v.imag)] for v in spectra[0].eigenvalues],
        "modes": modes,
        "counts": {kind: sum(m["kind"] == kind for m in modes)
                   for kind in ("structural", "neutral", "stable", "unstable")},
        "slowest_theta_mode": theta,
        "largest_rate": max((m["rate"] for m in modes if m["kind"] in ("stable", "unstable")),
                            default=None),
        "_jacobians": jacobians,
    }


def compare_jacobians(J, eigenvalues, differences, period, unread) -> dict:
    """The hybrid (AutoDiffXd) Jacobian J, of ``eigenvalues``, against the
    central differences' of the two steps: its entries (the largest
    difference relative to max(|J_ij|, 1), and in Frobenius norm), the
    eigenvalues (each of J's to the nearest of the differences'), and the
    differences' own agreement between their two steps (their trust)."""
    a = eigenvalues
    out = {}
    for name, D in zip(("step0", "step1"), differences):
        b = spectrum(D, period, unread).eigenvalues
        out[name] = {
            "entry_max_relative": float(np.max(np.abs(J - D) / np.maximum(np.abs(J), 1.0))),
            "frobenius_relative": float(np.linalg.norm(J - D) / np.linalg.norm(J)),
            "eigenvalue_max_difference": float(max(np.min(np.abs(b - lam)) for lam in a))}
    D0, D1 = differences
    out["differences_between_steps_frobenius_relative"] = float(
        np.linalg.norm(D0 - D1) / np.linalg.norm(D0))
    return out


class RunEnded(ScenarioError):
    """The run stopped or failed before the linearisation's time."""


def classify(sp, labels, unread) -> typing.List[dict]:
    """Each mode of the Spectrum ``sp`` with its kind and why (module
    docstring), its rate, frequency and participation by label."""
    unread = set(int(j) for j in unread)
    modes = []
    for k, lam in enumerate(sp.eigenvalues):
        p = sp.participation[k]
        top = int(np.argmax(p))
        name, category = labels[top]
        mag = abs(lam)
        rate = float(sp.rates[k]) if mag > 0 else None
        share_unread = float(sum(p[j] for j in unread))
        share_held = float(sum(p[j] for j, (_, c) in enumerate(labels) if c in STRUCTURAL))
        if share_held >= 0.99 or (share_unread >= 0.99 and category != "plant"):
            kind, reason = "structural", _structural_reason(category, name, mag,
                                                            read=share_unread < 0.99)
        elif mag <= 1e-9:
            kind, reason = "structural", _structural_reason(category, name, mag, read=True)
        elif abs(rate) <= NEUTRAL_RATE:
            kind, reason = "neutral", _neutral_reason(category, name)
        else:
            kind = "stable" if rate < 0 else "unstable"
            reason = ""
        shares = {labels[j][0]: round(float(p[j]), 4) for j in np.argsort(-p) if p[j] >= 1e-3}
        modes.append({"eigenvalue": [float(lam.real), float(lam.imag)],
                      "magnitude": float(mag), "rate": rate,
                      "frequency": float(sp.frequencies[k]),
                      "structural": kind == "structural", "neutral": kind == "neutral",
                      "kind": kind, "reason": reason, "participation": shares})
    return modes


def _structural_reason(category, name, mag, *, read) -> str:
    if category == "counter":
        return (f"{name}: a run counter or statistic that no state reads; its eigenvalue is "
                "its own update's derivative (1 for a count; a max() at its kink reads 0.5 "
                "across it)")
    if category == "held_set":
        how = ("passed on by the warm start pinned to it, eigenvalue 1" if mag > 0.5 else
               "whole numbers, rounded where they are read, eigenvalue 0")
        return (f"{name}: the active set held from the previous step (the distributor solves "
                f"on it here): {how}")
    if category == "memory":
        return (f"{name}: the previous step's forces, a copy of this step's: its next value "
                "reads other states only, eigenvalue 0")
    if category == "hold":
        return f"{name}: a zero-order hold's copy of the plant: eigenvalue 0"
    if category == "noise":
        return (f"{name}: a sensor's noise sample, held between its draws (the map holds the "
                "draw): eigenvalue 1 or 0, by construction")
    if category == "integral" and not read:
        return (f"{name}: an integral no state reads (the theta axis without the moment "
                "balance, whose m_d the distributor does not use): its own eigenvalue 1")
    what = "no state reads it" if not read else "its next value reads other states only"
    return f"{name}: {what}: eigenvalue {mag:.3g}"


def _neutral_reason(category, name) -> str:
    if category == "plant" and not (name.endswith("d") or " qd" in name):   # a position
        return (f"{name}: stiction: a stuck contact holds the box, and the arms with it, at any "
                "nearby position (a continuum of rest states, |lambda| = 1); the controller "
                "measures the box through the leader's fingertip and does not see the offset")
    return f"{name}: |lambda| = 1 to within the neutral rate: a direction of rest states"


def step_agreement(spectra, modes) -> dict:
    """How closely the two steps' spectra agree: the leading non-structural,
    non-neutral eigenvalue's distance to the other step's nearest, and the
    largest such distance over those modes."""
    a, b = spectra
    for k, m in enumerate(modes):   # each mode's own
        m["step_difference"] = float(np.min(np.abs(b.eigenvalues - a.eigenvalues[k])))
    dynamic = [k for k, m in enumerate(modes) if m["kind"] in ("stable", "unstable")]
    if not dynamic:
        return {"leading": None, "largest": None}
    distances = [modes[k]["step_difference"] for k in dynamic]
    lead = max(dynamic, key=lambda k: abs(a.eigenvalues[k]))
    return {"leading": distances[dynamic.index(lead)],
            "leading_eigenvalue": [float(a.eigenvalues[lead].real), float(a.eigenvalues[lead].imag)],
            "largest": max(distances)}


def slowest_theta_mode(modes) -> typing.Optional[dict]:
    """The slowest mode that moves the box's theta (its theta and
    thetad shares at least 0.1) and is neither structural nor neutral
    (|rate| > SLOW_RATE); None for a box that cannot turn."""
    def theta_share(m):
        return m["participation"].get("box theta", 0.0) + m["participation"].get("box thetad", 0.0)
    moving = [m for m in modes if m["kind"] in ("stable", "unstable")
              and abs(m["rate"]) > SLOW_RATE and theta_share(m) >= 0.1]
    if not moving:
        return None
    m = max(moving, key=lambda m: m["rate"])
    return {"rate": m["rate"], "frequency": m["frequency"], "theta_share": theta_share(m),
            "eigenvalue": m["eigenvalue"]}


# --------------------------------------------------- the check by impulse


def check_impulse(scenario: Scenario, torque: float) -> None:
    """--impulse's refusals (ScenarioError, one line), before anything runs."""
    if not (math.isfinite(torque) and torque != 0):
        raise ScenarioError(f"--impulse {torque}: must be a finite, non-zero torque")
    if scenario.object.rotation != "free":
        raise ScenarioError("--impulse: object.rotation must be free (a torque turns the box)")


def impulse_decay(scenario: Scenario, torque=IMPULSE["torque"], start=IMPULSE["start"],
                  width=IMPULSE["width"], window=IMPULSE["window"],
                  duration=IMPULSE["duration"], on_run=None) -> dict:
    """The tilt a torque impulse leaves, against the same run without it:
    Delta theta(t) over ``window`` fitted, by least squares, as an offset
    (the rest state it moved to: stiction's continuum) plus one damped
    oscillation c + a e^(sigma t) cos(2 pi f t + phi) (fit_damped_mode);
    sigma is the decay rate [1/s], beside the residual's share of the
    signal's variance it leaves. on_run(k) is called as run k (0: without
    the impulse, 1: with it) ends."""
    check_impulse(scenario, torque)
    base = replace(scenario, duration=duration)
    kicked = replace(base, **{"disturbance.kind": "impulse", "disturbance.torque": torque,
                              "disturbance.force": [0.0, 0.0],
                              "disturbance.start_time": start, "disturbance.duration": width})
    runs = []
    for k, s in enumerate((base, kicked)):
        runs.append(simulate(scenario=s, figures=False))
        if runs[-1].summary["status"] == "interrupted":
            raise KeyboardInterrupt
        if on_run is not None:
            on_run(k)
    t = runs[0].logs["t"]
    dtheta = runs[1].logs["theta_obj"] - runs[0].logs["theta_obj"]
    inside = (t >= window[0]) & (t <= window[1])
    rate, frequency, residual = fit_damped_mode(t[inside], dtheta[inside])
    return {"torque": torque, "start": start, "width": width, "window": list(window),
            "peak_tilt": float(np.max(np.abs(dtheta))), "rate": rate, "frequency": frequency,
            "fit_residual": residual, "t": t.tolist(), "dtheta": dtheta.tolist()}


def fit_damped_mode(t, y, rates=np.arange(-20.0, 0.0001, 0.05),
                    frequencies=np.arange(0.0, 3.0001, 0.02), keep=16):
    """(sigma, f, relative residual) of the least-squares fit y ~ c + e^(sigma
    (t - t0)) (a cos 2 pi f t + b sin 2 pi f t) over a grid of sigma and f
    (c, a, b linear), the residual's RMS over y's standard deviation.

    Every grid point's residual is first had at once from its normal
    equations (the sums over the samples as matrix products, y centred so
    that c drops out), only to rank them; the ``keep`` best are then
    fitted by lstsq one by one, and the least of those residuals wins (the
    first on the grid, sigma-major, among equals): the fit of every point
    by lstsq, 100 times faster."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    rates, frequencies = np.asarray(rates, float), np.asarray(frequencies, float)
    n = len(t)
    yc = y - y.mean()
    E = np.exp(np.outer(rates, t - t[0]))              # (sigma, sample)
    W = 2.0 * math.pi * np.outer(t, frequencies)       # (sample, f)
    C, S = np.cos(W), np.sin(W)
    Ec, Es, E2 = E @ C, E @ S, E * E                   # the columns' sums, centred below
    uu = E2 @ (C * C) - Ec * Ec / n
    vv = E2 @ (S * S) - Es * Es / n
    uv = E2 @ (C * S) - Ec * Es / n
    uy, vy, yy = (E * yc) @ C, (E * yc) @ S, float(yc @ yc)
    with np.errstate(divide="ignore", invalid="ignore"):
        two = yy - (vv * uy * uy - 2 * uv * uy * vy + uu * vy * vy) / (uu * vv - uv * uv)
        one = yy - uy * uy / uu                        # f = 0: no sine column
    approx = np.where(frequencies[None, :] > 0, two, one)
    approx = np.where(np.isfinite(approx), approx, np.inf)
    best = (math.inf, None, None)
    for flat in sorted(np.argsort(approx, axis=None, kind="stable")[:keep]):
        sigma, f = rates[flat // len(frequencies)], frequencies[flat % len(frequencies)]
        e = np.exp(sigma * (t - t[0]))
        w = 2.0 * math.pi * f
        cols = [np.ones_like(t), e * np.cos(w * t)] + ([e * np.sin(w * t)] if f > 0 else [])
        M = np.column_stack(cols)
        c, *_ = np.linalg.lstsq(M, y, rcond=None)
        r = float(np.sum((M @ c - y) ** 2))
        if r < best[0]:
            best = (r, float(sigma), float(f))
    spread = float(np.sum((y - y.mean()) ** 2))
    return best[1], best[2], (math.sqrt(best[0] / spread) if spread > 0 else None)


# ------------------------------------------------------------- the files


def write_stability(result: dict, out_dir: Path, impulse: typing.Optional[dict] = None) -> None:
    """stability.json and stability.png in out_dir."""
    out_dir = outputs.writable_dir(Path(out_dir))
    content = {k: v for k, v in result.items() if not k.startswith("_")}
    if impulse is not None:
        content["impulse"] = {k: v for k, v in impulse.items() if k not in ("t", "dtheta")}
    outputs.write_json(out_dir / "stability.json", outputs.finite_or_none(content))
    plot_spectrum([result], out_dir / "stability.png")


_COLOURS = {"structural": "0.6", "neutral": "tab:orange", "stable": "tab:blue",
            "unstable": "tab:red"}


def plot_spectrum(results, path: Path, titles=None) -> None:
    """spectrum_figure written to ``path``."""
    save_figure(spectrum_figure(results, titles), path)


def spectrum_figure(results, titles=None):
    """The eigenvalues against the unit circle, a zoom near 1, and the
    rates against frequency, one row per result (side by side when
    several), no two x tick labels touching."""
    n = len(results)
    fig, axes = plt.subplots(n, 3, figsize=(13, 4.0 * n), squeeze=False)
    circle = np.linspace(0, 2 * math.pi, 400)
    for row, result in enumerate(results):
        ax_all, ax_zoom, ax_rate = axes[row]
        title = (titles[row] if titles else f"{result['scenario']} at t = {result['at']:g} s")
        for kind, colour in _COLOURS.items():
            ms = [m for m in result["modes"] if m["kind"] == kind]
            if not ms:
                continue
            z = np.array([m["eigenvalue"] for m in ms])
            for ax in (ax_all, ax_zoom):
                ax.plot(z[:, 0], z[:, 1], "o", ms=4, color=colour, label=f"{kind} ({len(ms)})",
                        mfc="none" if kind == "structural" else colour)
            rated = [m for m in ms if m["rate"] is not None and kind != "structural"]
            if rated:
                ax_rate.plot([m["frequency"] for m in rated], [m["rate"] for m in rated], "o",
                             ms=4, color=colour, label=kind)
        for ax in (ax_all, ax_zoom):
            ax.plot(np.cos(circle), np.sin(circle), "k-", lw=0.6)
            ax.set_xlabel("Re lambda")
            ax.set_ylabel("Im lambda")
            ax.grid(alpha=0.3)
        ax_all.set_aspect("equal")
        ax_all.set_title(f"{title}: one-step map (T = {result['period'] * 1e3:g} ms)", fontsize=9)
        ax_all.legend(fontsize=7, loc="lower left")
        near = [m["eigenvalue"] for m in result["modes"]
                if m["kind"] != "structural" and m["magnitude"] > 0.9]
        lo = min([v[0] for v in near] + [0.97])
        spread = max([abs(v[1]) for v in near] + [0.01])
        ax_zoom.set_xlim(lo - 0.005, 1.005)
        ax_zoom.set_ylim(-1.2 * spread, 1.2 * spread)
        ax_zoom.set_title("near 1 (structural modes hollow)", fontsize=9)
        ax_rate.set_xlabel("frequency [Hz]")
        ax_rate.set_ylabel("rate log|lambda| / T [1/s]")
        ax_rate.set_yscale("symlog", linthresh=1.0)
        ax_rate.axhline(0.0, color="k", lw=0.6)
        theta = result.get("slowest_theta_mode")
        if theta:
            ax_rate.plot(theta["frequency"], theta["rate"], "s", ms=9, mfc="none", color="k",
                         label=f"slowest theta mode {theta['rate']:.2f} /s")
        ax_rate.legend(fontsize=7, loc="lower right")
        ax_rate.grid(alpha=0.3)
        ax_rate.set_title("rates (neutral and dynamic modes)", fontsize=9)
    fig.tight_layout()
    spaced_x_ticks(fig, axes.flat)
    return fig


def spaced_x_ticks(fig, axes, gap_px: float = 4.0) -> None:
    """Fewer x ticks on each of ``axes`` until no two of its labels, as
    drawn, come closer than ``gap_px`` (the zoom near 1 spans a few
    thousandths: at matplotlib's default count its five-digit labels run
    into each other)."""
    axes = list(axes)
    bins = {id(ax): iter((8, 6, 5, 4, 3, 2)) for ax in axes}
    while True:
        fig.canvas.draw()
        crowded = [ax for ax in axes if tick_labels_overlap(fig, ax, gap_px, draw=False)]
        fewer = [(ax, next(bins[id(ax)], None)) for ax in crowded]
        if not any(n for _, n in fewer):
            return
        for ax, n in fewer:
            if n:
                ax.xaxis.set_major_locator(MaxNLocator(nbins=n))


def tick_labels_overlap(fig, ax, gap_px: float = 0.0, draw: bool = True) -> bool:
    """Whether two of ``ax``'s visible x tick labels, as drawn, lie within
    ``gap_px`` of each other (``draw``: the figure drawn first)."""
    if draw:
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    lo, hi = ax.get_xlim()
    boxes = sorted((label.get_window_extent(renderer) for tick, label in
                    zip(ax.xaxis.get_major_ticks(), ax.get_xticklabels())
                    if label.get_visible() and label.get_text()
                    and min(lo, hi) <= tick.get_loc() <= max(lo, hi)), key=lambda b: b.x0)
    return any(b.x0 - a.x1 < gap_px for a, b in zip(boxes, boxes[1:]))


# ------------------------------------------------------------ root locus


def parse_range(text: str, flag: str):
    """KEY=a:b:n -> (KEY, n values from a to b)."""
    if "=" not in text:
        raise ScenarioError(f"{flag} {text!r}: expected KEY=a:b:n, e.g. contact.mu=0.2:1.0:5")
    key, spec = text.split("=", 1)
    parts = spec.split(":")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        raise ScenarioError(f"{flag} {text!r}: expected KEY=a:b:n with numbers a, b and a "
                            "count n") from None
    if len(parts) != 3 or not (math.isfinite(a) and math.isfinite(b)) or not 2 <= n <= 50:
        raise ScenarioError(f"{flag} {text!r}: expected KEY=a:b:n, finite a and b, "
                            "2 <= n <= 50")
    return key.strip(), np.linspace(a, b, n)


def with_value(scenario: Scenario, key: str, value: float) -> Scenario:
    """The scenario with ``key`` set to ``value`` (a scalar field), or to
    [value, value] for a per-axis pair (controller.kp = 30 sets both)."""
    out = copy.deepcopy(scenario)
    *parents, leaf = key.split(".")
    holder = out
    try:
        for p in parents:
            holder = getattr(holder, p)
        current = getattr(holder, leaf)
    except AttributeError:
        raise ScenarioError(f"unknown key '{key}'") from None
    v = float(value)
    new = [v] * len(current) if isinstance(current, list) else v
    return replace(scenario, **{key: new})


def _locus_point(scenario_yaml: str, key: str, value: float, at: float) -> dict:
    """One root-locus point (a top-level function of plain data, for the
    sweep's process pool)."""
    s = with_value(scenario_from_yaml(scenario_yaml), key, value)
    try:
        r = linearize(s, at)
    except ScenarioError as e:
        return {"value": value, "error": str(e)}
    # (the TIRT's modes are the reference's own, which no gain of the loop
    # moves: left out of the locus)
    leading = [m for m in r["modes"] if m["kind"] in ("stable", "unstable")
               and not next(iter(m["participation"]), "").startswith("TIRT")]
    leading.sort(key=lambda m: -m["rate"])
    return {"value": value, "largest_rate": r["largest_rate"],
            "slowest_theta_mode": r["slowest_theta_mode"],
            "leading": [{"eigenvalue": m["eigenvalue"], "rate": m["rate"],
                         "frequency": m["frequency"],
                         "top": next(iter(m["participation"]), "")} for m in leading[:8]],
            "step_agreement": r["step_agreement"]}


def root_locus(scenario: Scenario, key: str, values, at: float, out_dir: Path, *,
               workers: int = 1, progress: bool = False) -> dict:
    """The leading modes at each value of ``key`` (locus.json,
    root_locus.png in out_dir)."""
    for v in values:   # every value refused up front, before any run
        with_value(scenario, key, v)
    text = dump_scenario(scenario)
    done = {}
    try:
        run_all(_locus_point, [(text, key, float(v), at) for v in values], workers=workers,
                progress="root locus" if progress else None,
                labels=[f"{key} = {float(v):g}" for v in values],
                on_result=lambda i, r: done.__setitem__(i, r))
    except KeyboardInterrupt:   # what was done is kept
        _write_locus(scenario, key, at, [done[i] for i in sorted(done)], out_dir, True)
        raise
    return _write_locus(scenario, key, at, [done[i] for i in sorted(done)], out_dir, False)


def _write_locus(scenario, key, at, points, out_dir, interrupted) -> dict:
    result = {"scenario": scenario.name, "key": key, "at": at, "points": points,
              "interrupted": interrupted}
    outputs.write_json(Path(out_dir) / "locus.json", outputs.finite_or_none(result))
    plot_locus(result, Path(out_dir) / "root_locus.png")
    return result


def plot_locus(result: dict, path: Path) -> None:
    """The leading eigenvalues in the plane, coloured by the parameter,
    and the leading rates against it."""
    points = [p for p in result["points"] if "error" not in p]
    if not points:
        return
    fig, (ax_z, ax_r) = plt.subplots(1, 2, figsize=(12, 4.5))
    values = np.array([p["value"] for p in points])
    cmap = plt.get_cmap("viridis")
    span = (values.max() - values.min()) or 1.0
    for p in points:
        colour = cmap((p["value"] - values.min()) / span)
        z = np.array([m["eigenvalue"] for m in p["leading"]])
        if len(z):
            ax_z.plot(z[:, 0], z[:, 1], "o", ms=4, color=colour)
    for rank in range(4):
        rates = [p["leading"][rank]["rate"] if len(p["leading"]) > rank else np.nan
                 for p in points]
        ax_r.plot(values, rates, "o-", ms=3, label=f"mode {rank + 1} (slowest first)")
    theta = [p["slowest_theta_mode"]["rate"] if p["slowest_theta_mode"] else np.nan
             for p in points]
    if np.isfinite(theta).any():
        ax_r.plot(values, theta, "ks--", ms=5, mfc="none", label="slowest theta mode")
    every = np.array([m["eigenvalue"] for p in points for m in p["leading"]] or [[1.0, 0.0]])
    lo, spread = float(every[:, 0].min()), float(np.abs(every[:, 1]).max())
    arc = np.linspace(-0.3, 0.3, 2000)
    ax_z.plot(np.cos(arc), np.sin(arc), "k-", lw=0.6, label="unit circle")
    ax_z.set_xlim(lo - 0.1 * (1.0 - lo) - 1e-3, 1.0 + 0.05 * (1.0 - lo) + 1e-4)
    ax_z.set_ylim(-1.5 * spread - 1e-3, 1.5 * spread + 1e-3)
    ax_z.legend(fontsize=7, loc="lower left")
    ax_z.set_xlabel("Re lambda")
    ax_z.set_ylabel("Im lambda")
    ax_z.set_title(f"leading eigenvalues, {result['key']} from {values.min():g} (dark) to "
                   f"{values.max():g} (light)", fontsize=9)
    ax_z.grid(alpha=0.3)
    ax_r.set_xlabel(result["key"])
    ax_r.set_ylabel("rate [1/s]")
    ax_r.axhline(0.0, color="k", lw=0.6)
    ax_r.grid(alpha=0.3)
    ax_r.legend(fontsize=7, loc="best")
    ax_r.set_title(f"{result['scenario']} at t = {result['at']:g} s", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


# ------------------------------------------------------------------ CLI


def add_arguments(parser, scenario_args):
    scenario_args(parser, default="free_ramp", duration=False)
    # (parsed to be refused: each run here has its own length, --at)
    parser.add_argument("--duration", type=float, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--at", type=SECONDS, default=1.0,
                        help="the time T of the run's state to linearise at [s] (default 1)")
    parser.add_argument("--rest", action="store_true",
                        help="hold the box at rest at its first waypoint instead of the path")
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    parser.add_argument("--sweep", default=None, metavar="KEY=a:b:n",
                        help="a root locus: the leading modes at n values of KEY from a to b")
    parser.add_argument("--workers", type=WORKERS, default=1,
                        help="worker processes for --sweep (default 1)")
    parser.add_argument("--impulse", type=TORQUE, nargs="?", const=IMPULSE["torque"],
                        default=None, metavar="TORQUE",
                        help="also fit the decay a torque impulse of 10 ms at 0.5 s leaves in "
                             "simulation (default 0.002 N m)")


def check_arguments(args) -> None:
    """stability's options, refused in one line before anything is read,
    built or written; an option this command would ignore is refused too."""
    if args.duration is not None:
        raise ScenarioError(f"--duration {args.duration:g}: stability takes none (it runs to "
                            "--at T, and --impulse's runs are 2 s long)")
    if any(item.split("=", 1)[0].strip() == "duration" for item in args.overrides):
        raise ScenarioError("--set duration: stability takes none (it runs to --at T, and "
                            "--impulse's runs are 2 s long)")
    if args.workers != 1 and args.sweep is None:
        raise ScenarioError(f"--workers {args.workers}: only with --sweep (the root locus's "
                            "points run on the workers; one linearisation does not)")
    if not (args.at > 0 and math.isfinite(args.at)):
        raise ScenarioError(f"--at {args.at}: must be a finite time > 0")
    if args.impulse is not None and not (math.isfinite(args.impulse) and args.impulse != 0):
        raise ScenarioError(f"--impulse {args.impulse}: must be a finite, non-zero torque")


def main(args) -> int:
    """Exit status 0 with no growing mode (no rate above +0.01 /s), 1 with
    one, 2 bad input or a run that ended before --at."""
    check_arguments(args)
    sweep = parse_range(args.sweep, "--sweep") if args.sweep else None
    scenario = load_scenario(args.scenario, args.overrides)
    if args.impulse is not None:
        check_impulse(scenario, args.impulse)
    if args.rest:
        scenario = at_rest(replace(scenario, duration=max(args.at, IMPULSE["duration"])))
    validate_scenario(scenario)
    if sweep is not None:   # every value refused before anything runs
        for v in sweep[1]:
            with_value(scenario, sweep[0], v)
    out = Path(args.out) if args.out else None
    if out is not None:
        outputs.writable_dir(out)
    start = time.perf_counter()
    # The work in seconds: the linearisation's, measured, then the
    # impulse's two runs at the rate the run to T took (no estimate before).
    with Progress("stability", 1.0, counts=False) as meter:
        meter.update(0, f"running {scenario.name} to T = {args.at:g} s and linearising",
                     force=True)
        result = linearize(scenario, args.at)
        impulse = None
        spent = time.perf_counter() - start
        if args.impulse is not None:
            run_s = ((spent - result["linearisation_wall_time_s"]) / args.at
                     * IMPULSE["duration"])
            total = spent + 2 * run_s

            def ran(k):
                meter.update(spent + (k + 1) * run_s, f"the impulse's runs: {k + 1}/2 done",
                             total=total, current=run_s, force=True)
            meter.update(spent, "the impulse's runs: 0/2 done", total=total, current=run_s,
                         force=True)
            impulse = impulse_decay(scenario, torque=args.impulse, on_run=ran)
        summary = {k: result[k] for k in ("scenario", "at", "period", "states", "counts",
                                          "largest_rate", "slowest_theta_mode", "step_agreement")}
        if impulse is not None:
            summary["impulse"] = {k: impulse[k] for k in ("torque", "rate", "frequency",
                                                          "fit_residual", "peak_tilt")}
        summary["neutral"] = [m["reason"] for m in result["modes"] if m["kind"] == "neutral"]
        if out is not None:
            write_stability(result, out, impulse)
        summary["wall_time_s"] = time.perf_counter() - start
        meter.update(meter.total, "done", force=True)
    print(json.dumps(outputs.finite_or_none(summary), indent=2))
    if out is not None:
        note(f"wrote {out}/stability.json, {out}/stability.png")
    if sweep is not None:
        key, values = sweep
        locus_dir = out if out is not None else Path(".")
        root_locus(scenario, key, values, args.at, locus_dir, workers=args.workers,
                   progress=True)
        note(f"wrote {locus_dir}/locus.json, {locus_dir}/root_locus.png")
    grows = result["largest_rate"] is not None and result["largest_rate"] > NEUTRAL_RATE
    return 1 if grows else 0
