"""The experiments' figures, checked on the figure objects (not by eye):
envelope.png's axes (ticks at the sampled values, limits just around
them, units in the labels), sweep_hist.png's whole-sample counts; and the
progress lines of run_all naming each item."""

import types

import numpy as np
import pytest
from matplotlib import patches

from dualarm_drake.experiments import envelope as env
from dualarm_drake.experiments import sweep
from dualarm_drake.report import plots


def _captured(monkeypatch, module):
    """The figures ``module`` saves, kept open instead of written."""
    figures = []
    monkeypatch.setattr(module, "save_figure", lambda fig, path: figures.append(fig))
    return figures


@pytest.mark.parametrize("key, unit", [
    ("object.mass", "kg"), ("contact.mu", "-"), ("object.inertia", "kg m^2"),
    ("plant.gravity", "m/s^2"), ("controller.kp", "1/s^2"), ("controller.kv", "1/s"),
    ("controller.orientation.C", "1/s^2"), ("arm1.model_mass_scale", "-"),
    ("contact.stiffness", "N/m"), ("disturbance.torque", "N m"), ("seed", None)])
def test_field_units_come_from_the_scenario_comments_or_the_table(key, unit):
    assert env.field_unit(key) == unit
    assert env.axis_label(key) == (f"{key} [{unit}]" if unit else key)


def _envelope_result(xs, ys):
    """An envelope.json of a grid, every cell held and predicted so, but
    one relaxed (a disagreement)."""
    cells = [{"x": float(x), "y": float(y), "outcome": "held", "predicted": True,
              "predicted_why": ""} for y in ys for x in xs]
    cells[-1]["outcome"] = "relaxed"
    return {"scenario": "fake", "x_key": "object.mass", "y_key": "contact.mu",
            "x": list(xs), "y": list(ys), "cells": cells,
            "counts": {o: sum(c["outcome"] == o for c in cells) for o in env.OUTCOMES},
            "agreement": 1 - 1 / len(cells)}


def test_envelope_axes_are_the_sampled_values_with_units(monkeypatch):
    """A coarse grid (mass 0.5, 2.5 kg; mu 0.1, 0.5, 0.9), whose half-cell
    margins in value space reached a mass of -0.5 kg and a mu of -0.1: a
    tick per sampled value, labelled with it, the axes ending half a cell
    beyond the first and last, each cell centred on its tick, the units
    in the labels."""
    figures = _captured(monkeypatch, env)
    xs, ys = [0.5, 2.5], [0.1, 0.5, 0.9]
    env.plot_envelope(_envelope_result(xs, ys), None)
    (fig,) = figures
    try:
        (ax,) = fig.axes
        fig.canvas.draw()
        for axis, values, lim in ((ax.xaxis, xs, ax.get_xlim()), (ax.yaxis, ys, ax.get_ylim())):
            ticks = axis.get_ticklocs()
            assert list(ticks) == list(range(len(values)))
            assert [t.get_text() for t in axis.get_ticklabels()] == [f"{v:g}" for v in values]
            assert lim == (-0.5, len(values) - 0.5)
        assert ax.get_xlabel() == "object.mass [kg]" and ax.get_ylabel() == "contact.mu [-]"
        cells = [p for p in ax.patches if isinstance(p, patches.Rectangle)]
        assert len(cells) == 6
        centres = {(p.get_x() + p.get_width() / 2, p.get_y() + p.get_height() / 2) for p in cells}
        assert centres == {(j, i) for i in range(3) for j in range(2)}
        marks = [line for line in ax.lines if line.get_marker() == "x" and len(line.get_xdata())]
        assert [(m.get_xdata()[0], m.get_ydata()[0]) for m in marks] == [(1, 2)]
    finally:
        plots.plt.close(fig)


def test_envelope_labels_a_fine_grid_sparsely(monkeypatch):
    """50 values along an axis: a tick at each, at most MAX_TICK_LABELS labelled."""
    figures = _captured(monkeypatch, env)
    xs = np.linspace(0.5, 5.0, 50)
    env.plot_envelope(_envelope_result(xs, [0.5, 1.0]), None)
    (fig,) = figures
    try:
        labels = [t.get_text() for t in fig.axes[0].xaxis.get_ticklabels()]
        assert len(labels) == 50 and 0 < sum(bool(t) for t in labels) <= env.MAX_TICK_LABELS
        assert labels[0] == "0.5"
    finally:
        plots.plt.close(fig)


def test_sweep_histograms_count_whole_samples(monkeypatch):
    """Seven samples (bar heights of 1 to 3, where matplotlib's default
    ticks are 0, 0.5, 1, ... 3): every tick of the three histograms'
    count axes is a whole number."""
    figures = _captured(monkeypatch, sweep.outputs)
    rng = np.random.default_rng(1)
    records = [{"index": k, "summary": {"tracking_error_ss_max": e, "tirt_error_ss_max": e,
                                        "slip_max": e},
                "parameters": {"object.mass": m, "disturbance.force": [0.0, 0.1]}}
               for k, (e, m) in enumerate(zip(rng.uniform(1e-4, 1e-3, 7),
                                              rng.uniform(0.8, 1.2, 7)))]
    sweep.plot_histograms(types.SimpleNamespace(name="fake", duration=1.0), records, None)
    (fig,) = figures
    try:
        fig.canvas.draw()
        for ax in fig.axes[:3]:
            assert ax.get_ylabel() == "samples"
            heights = [p.get_height() for p in ax.patches if isinstance(p, patches.Rectangle)]
            assert max(heights) >= 2
            ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
            assert len(ticks) >= 2 and all(float(t).is_integer() for t in ticks), ticks
    finally:
        plots.plt.close(fig)


def echo(value):
    """run_all's work in the progress test (a pool worker imports it from here)."""
    return {"status": f"status {value}"}


def test_run_all_names_each_item_in_its_progress_lines(capsys):
    """The progress lines name the item (labels) and how it ended, not
    "item 1 done"."""
    results, _, _ = sweep.run_all(echo, [(1,), (2,)], progress="demo",
                                  labels=["first cell", "second cell"])
    err = capsys.readouterr().err
    assert results == [{"status": "status 1"}, {"status": "status 2"}]
    assert "[demo] first cell: status 1: " in err and "[demo] second cell: status 2: " in err, err
    assert "item" not in err
