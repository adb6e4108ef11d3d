"""Property-based: every input runs or is refused in one line.

Every scenario field is drawn at least MIN_DRAWS times (stratified, in a
scenario where it acts: fuzz_scenarios.py), invalid (refused naming it),
at the valid extremes validation accepts, the timing fields at one
period, two and the longest allowed; every command's counts, times and
grids at both ends of their ranges and beyond; random edits of one to
three fields for the interactions. Each draw runs through the command
line on a pool of worker processes (recycled: Python LeafSystems are not
collected on Python 3.11, drake#23930; a C++ abort kills only its worker,
and is reported), under a time bound. Each must end in a summary that is
completed or stopped (failed, a non-finite signal or a solver error in a
validated scenario, is a defect), or in one error line with exit 2 and
nothing written in --out; never a traceback, an abort, a hang or a
memory error.

FUZZ_SEED (environment) changes the draws: the values each field takes,
the fields that share a run, the random edits (default 2026).
"""

import os

import pytest

from dualarm_drake.experiments.sweep import run_all

from fuzz_scenarios import (MIN_DRAWS, TIMING, command_draws, field_draws, problems,
                            random_draws, run_draws, tally, work_items)

#: The most one draw may take [s] (a short run; a hang shows here), and
#: in the slow set (the longest path validation admits: its TIRT walk of
#: MAX_STEPS control periods, ~50 s in Python).
MAX_SECONDS, MAX_SECONDS_COSTLY = 60.0, 300.0
SEED = int(os.environ.get("FUZZ_SEED", "2026"))


def _check(draws, workers: int = 2, max_seconds: float = MAX_SECONDS):
    items = work_items(draws)
    results, _, _ = run_all(run_draws, [(item, max_seconds) for item in items], workers=workers)
    records = []
    for item, result in zip(items, results):   # (a dead worker's item: only its error)
        for k, d in enumerate(item):
            r = result[k] if isinstance(result, list) else dict(result)
            r.setdefault("argv", d.argv)
            r.setdefault("fields", d.fields)
            records.append(r)
    bad = [(r["argv"], p) for r in records if (p := problems(r, max_seconds))]
    assert not bad, "\n".join(f"draw {' '.join(a)[:400]}: {p}" for a, p in bad)
    codes = [r.get("code") for r in records]
    # both ends are exercised: many draws run, many are refused
    assert codes.count(2) > 0.2 * len(codes) and sum(c in (0, 1) for c in codes) > 0.1 * len(codes)
    return records


def test_every_field_and_command_runs_or_is_refused():
    """The fast set (~400 draws; 21-27 s measured on 2 cores): every field
    of paper_ramp (or of the scenario where it acts) at least MIN_DRAWS
    times, every command's refusals and a tiny run of each cheap one, 20
    random edits."""
    draws = field_draws(SEED) + command_draws() + random_draws(20, SEED)
    records = _check(draws)
    counts = tally(records)
    few = {k: c["drawn"] for k, c in counts.items() if c["drawn"] < MIN_DRAWS}
    assert not few, few
    # every field reaches a run at least once (its value near the scenario's, a
    # valid extreme, a model file of one's own), every timing field three times
    # (one period, two, a long time)
    unrun = [k for k, c in counts.items() if c["ran"] < (3 if k in TIMING else 1)]
    assert not unrun, unrun


@pytest.mark.slow
def test_every_field_on_free_and_revolute_scenarios_and_the_costly_commands():
    """The slow set (~460 draws; 3 min 10 s measured on 2 cores): the
    fields drawn again with other values on a box free to turn and
    revolute arms, with the costly valid extremes (the longest path and
    wait, the smallest plant step, the slowest TIRT: walks of MAX_STEPS
    control periods), 150 random edits across the shipped scenarios, and
    the commands' costlier runs (compare, a linearisation, sweep at the
    most workers, envelope and compare's trade-off on two workers, a root
    locus, bench, an animation at 100 frames/s)."""
    scenarios = ["free_ramp", "revolute_ramp", "revolute_turn", "turn_ramp"]
    draws = (field_draws(SEED + 1, scenarios=scenarios, costly=True) + command_draws(costly=True)
             + random_draws(150, SEED + 1, scenarios=scenarios + ["paper_ramp", "robust_ramp"]))
    _check(draws, max_seconds=MAX_SECONDS_COSTLY)
