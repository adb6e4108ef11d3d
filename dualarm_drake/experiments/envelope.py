"""The grasp envelope: a grid of runs over two parameters, against the design's prediction.

``dualarm-sim envelope SCENARIO --x KEY=a:b:n --y KEY=a:b:n --out DIR
[--workers N | --scheduler ADDRESS] [--set ...] [--duration T]`` runs the
scenario at every (x, y) of the grid, on the sweep's process pool or dask
(sweep.run_all), and classifies each cell's outcome:

- ``held``: the run completed, the grasp held, every distributor step
  feasible;
- ``relaxed``: held, with infeasible steps (the distributor applied its
  least-violating split: the grasp's rows could not all hold);
- ``lost``: the grasp was lost (or the run failed);
- ``refused``: the scenario was refused before the run (validation or the
  design: effort limits too low for the static hold, a path out of
  reach);
- ``error``: the cell's work raised (reported, not scored).

Each cell's prediction (predict) is the design's own QP, with friction and
the effort limits, at the static hold (f_d = m^0 g, tau'_i = g_i) and at
the path's peak accelerations (the TIRT's largest |xdd_t| per axis, every
sign: f_d = m^0 (a + g e_y), tau'_i = H_i J_i^-1 a + g_i): feasible at all
of them, or not. Predicted feasible agrees with ``held``; predicted
infeasible agrees with ``relaxed``, ``lost`` or ``refused``.
envelope.json holds ``cells`` (x, y, ``outcome``, ``predicted`` and why),
``agreement`` (the share of cells where the two agree) and
``disagreements``; envelope.png shows the cells coloured by outcome with
the predicted boundary drawn over them.
"""

from __future__ import annotations

import inspect
import itertools
import json
import math
import re
import sys
import time
import typing
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # as report.plots: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm_drake.controller.arm_design import arm_designs  # noqa: E402
from dualarm_drake.controller.design import grasp_limits, make_energy_qp, u_tilde_ub  # noqa: E402
from dualarm_drake.controller.uncertainty import max_tirt_acceleration  # noqa: E402
from dualarm_drake.experiments.stability import parse_range, with_value  # noqa: E402
from dualarm_drake.experiments.sweep import (ExecutorError, MissingDependency,  # noqa: E402
                                             run_all)
from dualarm_drake.report import files as outputs  # noqa: E402
from dualarm_drake.report.common import save_figure  # noqa: E402
from dualarm_drake.report.progress import note  # noqa: E402
from dualarm_drake.scenario.cli_types import WORKERS  # noqa: E402
from dualarm_drake.scenario.config import (Scenario, ScenarioError, dump_scenario,  # noqa: E402
                                           load_scenario, scenario_from_yaml)
from dualarm_drake.simulation.simulate import simulate  # noqa: E402

OUTCOMES = ("held", "relaxed", "lost", "refused")
_COLOURS = {"held": "#4c9f50", "relaxed": "#f0b429", "lost": "#d64545", "refused": "#888888"}


def predict(scenario: Scenario) -> dict:
    """The design's QP at the static hold and the path's peak
    accelerations (module docstring): {"feasible": bool, "why": ...}."""
    arms = arm_designs(scenario)
    limits = grasp_limits(scenario, u_tilde_ub(scenario, arms), arms)
    qp = make_energy_qp(scenario, limits, arms)
    m0, g = scenario.model_object_mass(), scenario.plant.gravity
    peak = max_tirt_acceleration(scenario)[:2]
    cases = [("static hold", np.zeros(2))]
    cases += [(f"peak acceleration [{sx * peak[0]:+.2f}, {sy * peak[1]:+.2f}] m/s^2",
               np.array([sx * peak[0], sy * peak[1]])) for sx, sy in itertools.product((1, -1), (1, -1))]
    # each arm's J at its grasp of the box at the start (q0: the prismatic
    # arms' constant one); J^+ for a 3-joint arm (its task-space part)
    inverses = [np.linalg.pinv(np.asarray(arm.kinematics.jacobian(arm.q0), float))
                for arm in arms]
    for name, a in cases:
        f_d = m0 * (a + np.array([0.0, g]))
        tau = np.concatenate([arm.H @ (Jinv @ a) + arm.g for arm, Jinv in zip(arms, inverses)])
        if not qp.solve(f_d, tau).feasible:
            return {"feasible": False, "why": f"no split meets the grasp's rows at the {name}"}
    return {"feasible": True, "why": "every case feasible"}


def run_cell(scenario_yaml: str, x_key: str, x: float, y_key: str, y: float) -> dict:
    """One cell: its prediction and its run's outcome (plain data, for the
    process pool)."""
    cell = {"x": x, "y": y}
    try:
        s = with_value(with_value(scenario_from_yaml(scenario_yaml), x_key, x), y_key, y)
    except ScenarioError as e:
        return {**cell, "outcome": "refused", "reason": str(e), "predicted": False,
                "predicted_why": "refused by validation"}
    try:
        p = predict(s)
    except ScenarioError as e:
        p = {"feasible": False, "why": f"refused by the design: {e}"}
    cell.update(predicted=p["feasible"], predicted_why=p["why"])
    try:
        run = simulate(scenario=s, figures=False)
    except ScenarioError as e:
        return {**cell, "outcome": "refused", "reason": str(e)}
    summary = run.summary
    if summary["status"] == "interrupted":
        return {**cell, "outcome": "interrupted", "reason": summary["reason"]}
    held = summary["grasp_held"] and summary["status"] == "completed"
    outcome = ("lost" if not held else "relaxed" if summary["infeasible_steps"] else "held")
    return {**cell, "outcome": outcome, "reason": summary["reason"],
            "infeasible_steps": summary["infeasible_steps"],
            "first_infeasible_time": summary.get("first_infeasible_time"),
            "slip_max": summary["slip_max"], "status": summary["status"]}


def agrees(cell: dict) -> bool:
    return cell["predicted"] == (cell["outcome"] == "held")


def envelope(scenario: Scenario, x, y, out_dir: Path, *, workers: int = 1,
             scheduler: typing.Optional[str] = None, progress: bool = False) -> dict:
    """The grid's cells (module docstring); envelope.json and envelope.png
    in out_dir."""
    (x_key, xs), (y_key, ys) = x, y
    out_dir = outputs.writable_dir(Path(out_dir))
    text = dump_scenario(scenario)
    items = [(text, x_key, float(a), y_key, float(b)) for b in ys for a in xs]
    start = time.perf_counter()
    done = {}
    try:
        _, description, n = run_all(run_cell, items, workers=workers, scheduler=scheduler,
                                    progress="envelope" if progress else None,
                                    on_result=lambda i, c: done.__setitem__(i, c),
                                    labels=[f"{x_key} = {a:g}, {y_key} = {b:g}"
                                            for _, _, a, _, b in items])
    except KeyboardInterrupt:   # the cells begun are kept, interrupted or at their end
        _write_envelope(scenario, x_key, y_key, xs, ys, items, done, start, "interrupted", 0,
                        out_dir)
        raise
    return _write_envelope(scenario, x_key, y_key, xs, ys, items, done, start, description, n,
                           out_dir)


def _write_envelope(scenario, x_key, y_key, xs, ys, items, done, start, description, n,
                    out_dir) -> dict:
    cells = []
    for i, item in enumerate(items):
        if i not in done:
            continue
        cell = done[i]
        if "error" in cell:   # the work raised (or never started): keep where
            cell = {**cell, "x": item[2], "y": item[4], "outcome": "error", "predicted": None,
                    "reason": cell["error"]}
        cells.append(cell)
    scored = [c for c in cells if c.get("predicted") is not None and c["outcome"] in OUTCOMES]
    result = {"scenario": scenario.name, "x_key": x_key, "y_key": y_key,
              "x": [float(v) for v in xs], "y": [float(v) for v in ys], "cells": cells,
              "counts": {o: sum(c["outcome"] == o for c in cells) for o in OUTCOMES},
              "unscored": [c for c in cells if c not in scored],
              "complete": len(cells) == len(items) and description != "interrupted",
              "agreement": (sum(agrees(c) for c in scored) / len(scored)) if scored else None,
              "disagreements": [c for c in scored if not agrees(c)],
              "wall_time_s": time.perf_counter() - start, "executor": description,
              "workers": n}
    outputs.write_json(out_dir / "envelope.json", outputs.finite_or_none(result))
    plot_envelope(result, out_dir / "envelope.png")
    return result


#: Units of the scenario fields whose own comment in scenario/config.py
#: does not give one alone (field_unit): the dimensionless ones ("-") and
#: those a comment shares with the next field ("Kp [1/s^2], Kv [1/s]").
#: "arm*" stands for arm0 and arm1.
FIELD_UNITS = {"contact.mu": "-", "contact.controller_mu": "-", "arm*.model_mass_scale": "-",
         "uncertainty.object_mass_error": "-", "uncertainty.arm_mass_error": "-",
         "distributor.friction_safety_factor": "-",
         "controller.kp": "1/s^2", "controller.kv": "1/s",
         "controller.B": "1/s", "controller.C": "1/s^2",
         "controller.orientation.kp": "1/s^2", "controller.orientation.kv": "1/s",
         "controller.orientation.B": "1/s", "controller.orientation.C": "1/s^2",
         "arm*.posture_kp": "1/s^2", "arm*.posture_kv": "1/s"}
#: A unit as scenario/config.py's comments write one: SI symbols with
#: powers, joined by spaces or "/" (kg, m/s^2, kg m^2, 1/s).
_UNIT_TOKEN = re.compile(r"^(kg|m|s|N|rad|Hz|Pa|1)(\^-?\d+)?$")


def field_unit(key: str) -> typing.Optional[str]:
    """The unit of scenario field ``key`` for an axis label: FIELD_UNITS', else
    the one [unit] of the comment right above the field in
    scenario/config.py (object.mass: "kg"); None when neither says."""
    table = FIELD_UNITS.get(re.sub(r"^arm[01]\.", "arm*.", key))
    if table is not None:
        return table
    *parents, leaf = key.split(".")
    holder = Scenario()
    try:
        for p in parents:
            holder = getattr(holder, p)
        lines = inspect.getsource(type(holder)).splitlines()
    except (AttributeError, TypeError, OSError):
        return None
    for k, line in enumerate(lines):
        if re.match(rf"\s+{re.escape(leaf)}\s*:", line):
            comment = []
            for above in reversed(lines[:k]):
                if not above.strip().startswith("#"):
                    break
                comment.insert(0, above.strip().lstrip("#"))
            brackets = re.findall(r"\[([^\]]+)\]", " ".join(comment))
            units = [u for u in brackets
                     if all(_UNIT_TOKEN.match(t) for t in re.split(r"[ /]", u.strip()) if t)]
            return units[0] if len(units) == 1 else None
    return None


def axis_label(key: str) -> str:
    """``key [unit]``, or the key alone when its unit is unknown."""
    unit = field_unit(key)
    return f"{key} [{unit}]" if unit else key


#: The most tick labels along an axis of envelope.png (every k-th value beyond).
MAX_TICK_LABELS = 12


def _value_ticks(ax_axis, values) -> None:
    """Ticks at the grid's indices, labelled with the sampled values (at
    most MAX_TICK_LABELS of them labelled)."""
    step = max(1, math.ceil(len(values) / MAX_TICK_LABELS))
    ax_axis.set_ticks(range(len(values)))
    ax_axis.set_ticklabels([f"{v:.3g}" if k % step == 0 else "" for k, v in enumerate(values)])


def plot_envelope(result: dict, path: Path) -> None:
    """Cells coloured by outcome; the predicted-feasible cells' boundary
    drawn over them; disagreements marked. The cells stand on the grid's
    indices, one per sampled value: the ticks are the sampled values and
    the axes end half a cell beyond the first and last (no value that was
    not sampled, such as a negative mass, is on an axis); the labels give
    each key's unit (field_unit)."""
    xs, ys = np.array(result["x"]), np.array(result["y"])
    fig, ax = plt.subplots(figsize=(7.5, 6))
    pred = np.zeros((len(ys), len(xs)))
    for c in result["cells"]:
        i, j = int(np.argmin(np.abs(ys - c["y"]))), int(np.argmin(np.abs(xs - c["x"])))
        ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1.0, 1.0,
                                   color=_COLOURS.get(c["outcome"], "white"), ec="white", lw=0.5))
        pred[i, j] = 1.0 if c.get("predicted") else 0.0
        if c.get("predicted") is not None and not agrees(c):
            ax.plot(j, i, "kx", ms=7)
    for i in range(len(ys)):   # the boundary along the cells' edges
        for j in range(len(xs)):
            if j + 1 < len(xs) and pred[i, j] != pred[i, j + 1]:
                ax.plot([j + 0.5] * 2, [i - 0.5, i + 0.5], "k-", lw=2.5)
            if i + 1 < len(ys) and pred[i, j] != pred[i + 1, j]:
                ax.plot([j - 0.5, j + 0.5], [i + 0.5] * 2, "k-", lw=2.5)
    for o in OUTCOMES:
        ax.plot([], [], "s", color=_COLOURS[o], ms=10, label=f"{o} ({result['counts'][o]})")
    ax.plot([], [], "k-", lw=2, label="predicted boundary")
    ax.plot([], [], "kx", label="disagreement")
    _value_ticks(ax.xaxis, xs)
    _value_ticks(ax.yaxis, ys)
    ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_ylim(-0.5, len(ys) - 0.5)
    ax.set_xlabel(axis_label(result["x_key"]))
    ax.set_ylabel(axis_label(result["y_key"]))
    agreement = result["agreement"]
    ax.set_title(f"{result['scenario']}: grasp envelope, prediction agrees in "
                 f"{'-' if agreement is None else f'{100 * agreement:.0f}'} % of cells", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    save_figure(fig, path)


def add_arguments(parser, scenario_args):
    scenario_args(parser)
    parser.add_argument("--x", required=True, metavar="KEY=a:b:n", help="the grid's x axis")
    parser.add_argument("--y", required=True, metavar="KEY=a:b:n", help="the grid's y axis")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--workers", type=WORKERS, default=1,
                        help="local worker processes (default 1; ignored with --scheduler)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the dask.distributed scheduler at ADDRESS (the 'cluster' extra)")


def main(args) -> int:
    """Exit status 0 when every cell ran (whatever its outcome), 1 when one
    raised, 2 bad input."""
    x, y = parse_range(args.x, "--x"), parse_range(args.y, "--y")
    scenario = load_scenario(args.scenario, args.overrides, args.duration)
    for key, values in (x, y):   # a key that is not a scalar field refused up front
        with_value(scenario, key, values[0])
    try:
        result = envelope(scenario, x, y, args.out, workers=args.workers,
                          scheduler=args.scheduler, progress=True)
    except (MissingDependency, ExecutorError) as e:
        print(f"dualarm-sim: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({k: result[k] for k in ("scenario", "counts", "agreement", "wall_time_s",
                                              "workers")} | {
        "disagreements": [f"{c['x']:g}, {c['y']:g}: {c['outcome']} (predicted "
                          f"{'feasible' if c['predicted'] else 'infeasible'}: "
                          f"{c['predicted_why']}; {c.get('reason', '')})"
                          for c in result["disagreements"]]}, indent=2))
    note(f"wrote {args.out}/envelope.json, {args.out}/envelope.png")
    return 1 if any(c["outcome"] == "error" for c in result["cells"]) else 0
