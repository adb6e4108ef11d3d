"""Property-based: every input runs or is refused in one line. Random --set
edits of every scenario field (fuzz_scenarios.py), each run through the
command line on a pool of worker processes (recycled: Python LeafSystems
are not collected on Python 3.11, drake#23930; a C++ abort kills only its
worker, and is reported): each draw ends in a summary (completed, stopped,
failed) or in one error line with exit 2 and nothing written; never a
traceback, an abort, a hang or a memory error."""

import pytest

from dualarm_drake.experiments.sweep import run_all

from fuzz_scenarios import problems, run_draw

#: The most one draw may take [s] (a short run; a hang shows here).
MAX_SECONDS = 60.0


def _check(scenario: str, draws: range, duration: float, workers: int = 2):
    records, _, _ = run_all(run_draw, [(i, scenario, duration) for i in draws], workers=workers)
    found = {r.get("index", i): (r.get("overrides"), problems(r, MAX_SECONDS))
             for i, r in zip(draws, records)}
    bad = {i: v for i, v in found.items() if v[1]}
    assert not bad, "\n".join(f"draw {i} {o}: {p}" for i, (o, p) in bad.items())
    codes = [r.get("code") for r in records]
    # both ends are exercised: some draws run, some are refused
    assert codes.count(2) > 0.1 * len(codes) and sum(c in (0, 1) for c in codes) > 0.1 * len(codes)


def test_two_hundred_random_edits_of_paper_ramp_run_or_are_refused():
    _check("paper_ramp", range(200), duration=0.02)


@pytest.mark.slow
def test_three_hundred_more_on_a_free_box_and_revolute_arms():
    for k, scenario in enumerate(("free_ramp", "revolute_ramp", "revolute_turn")):
        _check(scenario, range(1000 + 100 * k, 1100 + 100 * k), duration=0.02)
