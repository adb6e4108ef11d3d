"""The speculative run loop (run_loop.py): with the warm start pinned and
each chunk checked, a run is the diagram's own run, bit for bit, where the
warm start misses a step inside a chunk, at a chunk's end and at the
run's last sample; a pinned context applies the warm start, certified or
not, without evaluating the Python solver."""

import numpy as np
import pytest

from arms import PAPER_J
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits
from dualarm_drake.controller.distribution.load_distributor import STATISTICS, LoadDistribution, split_packed
from dualarm_drake.simulation.run_loop import _merge
from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate
from distribution_contexts import held_context


def _same_run(a, b):
    """Every log, the raw log and the final state equal, bit for bit."""
    assert a.logs.keys() == b.logs.keys()
    for key in a.logs:
        np.testing.assert_array_equal(a.logs[key], b.logs[key], err_msg=key)
    la, lb = (r.handles.logger.FindLog(r.context) for r in (a, b))
    np.testing.assert_array_equal(la.sample_times(), lb.sample_times())
    np.testing.assert_array_equal(la.data(), lb.data())
    xa, xb = a.context.get_discrete_state(), b.context.get_discrete_state()
    assert a.context.get_time() == b.context.get_time()
    for i in range(xa.num_groups()):
        np.testing.assert_array_equal(xa.get_vector(i).CopyToVector(), xb.get_vector(i).CopyToVector())


# paper_ramp's warm start misses the steps at t = 8 ms and 18 ms (the
# Python solver takes them): inside a 10 ms chunk; with 8 ms chunks, at
# the first chunk's end (logged pinned, then run again); and at the last
# sample of a run that ends there. robust_ramp also misses t = 0.
@pytest.mark.parametrize("name, overrides, rollbacks", [
    ("paper_ramp", {"duration": 0.05}, 1),            # both misses in the first chunk
    ("paper_ramp", {"duration": 0.03, "safety.check_period": 0.008}, 2),
    ("paper_ramp", {"duration": 0.008, "safety.check_period": 0.008}, 0),  # taken at finish
    ("robust_ramp", {"duration": 0.05}, 1),
])
def test_speculative_run_is_the_diagrams_run(name, overrides, rollbacks):
    s = replace(load_scenario(name), **overrides)
    checked = simulate(scenario=s, figures=False, speculate=False)
    fast = simulate(scenario=s, figures=False, speculate=True)
    _same_run(checked, fast)
    assert checked.summary["rollbacks"] == 0
    assert fast.summary["python_steps"] == checked.summary["python_steps"]
    log = fast.handles.logger.FindLog(fast.context)
    python = log.data()[fast.handles.log_layout["status"]][6]
    assert python.sum() >= 1  # a logged step is the Python solver's
    stats = dict(zip(STATISTICS, fast.logs["meta_statistics"]))
    assert stats["warm_start_misses"] == stats["python_steps"]
    assert fast.summary["rollbacks"] == rollbacks


@pytest.mark.parametrize("name, check_period, duration", [
    ("robust_ramp", 0.05, 0.05), ("paper_ramp", None, 0.1)])
def test_noisy_sensors_are_rolled_back_too(name, check_period, duration):
    """The noise generators are state (abstract, RandomSource): a chunk
    run again draws the same noise, so a noisy run is the diagram's own;
    also with one-step chunks, whose every end is a logged sample (the
    sample of t_k reads the draw the updates of t_k apply, noise.WhiteNoise:
    read straight from the source, paper_ramp's log at t = 42 ms showed a
    warm-start distribution no step applied)."""
    s = replace(load_scenario(name), duration=duration,
                **{"sensors.position_noise": 1e-5 if name == "robust_ramp" else 1e-4,
                   "sensors.velocity_noise": 1e-4 if name == "robust_ramp" else 0.0,
                   "sensors.object_pose_noise": [1e-5, 1e-4, 1e-4, 1e-3],
                   "safety.check_period": check_period})
    fast = simulate(scenario=s, figures=False)
    checked = simulate(scenario=s, figures=False, speculate=False)
    _same_run(checked, fast)
    assert fast.summary["rollbacks"] >= 1
    # every step logged is one the loop applied: certified, at rounding
    assert np.all(checked.logs["certified"] == 1.0)
    assert np.nanmax(checked.logs["kkt_residual"]) < 1e-13


def test_free_box_has_nothing_to_speculate_on():
    """Without a warm start (rows that turn) the checked diagram runs alone."""
    s = replace(load_scenario("free_ramp"), duration=0.02)
    run = simulate(scenario=s, figures=False)
    assert run.summary["rollbacks"] == 0
    assert run.summary["python_steps"] == run.summary["distributor_steps"]


def test_a_pinned_context_applies_the_warm_start_unevaluated_python():
    """pin_warm_start: on a step whose held active set is not this step's,
    the unpinned distributor applies the Python solve (python = 1), the
    pinned one the warm start's uncertified output (certified = 0,
    python = 0) without evaluating the Python leaf."""
    qp = EnergyQP(GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0), PAPER_J,
                  solver="active_set")
    system = LoadDistribution(qp, release_rate=200.0)
    calls = []
    leaf_calc = system.leaf.distribute
    system.leaf.distribute = lambda v: calls.append(1) or leaf_calc(v)
    f_d, tau_prime = np.array([2.0, 9.81]), np.array([29.4, 0.0, 29.4, 0.0])
    side = [0.0] * 10  # not this step's active set: the warm start cannot certify
    forces = qp.solve(f_d, tau_prime).f
    out = {}
    for pinned in (False, True):
        context = held_context(system, f_d, tau_prime, forces, side)
        if pinned:
            system.pin_warm_start(context)
        calls.clear()
        out[pinned] = split_packed(system.applied.Eval(
            system.applied.get_system().GetMyContextFromRoot(context)))
        assert len(calls) == (0 if pinned else 1)
    assert out[False]["status"][6] == 1 and out[False]["status"][1] == 1
    assert out[True]["status"][6] == 0 and out[True]["status"][1] == 0
    without = LoadDistribution(qp, compiled_warm_start=False)
    with pytest.raises(ValueError, match="no C\\+\\+ warm start"):
        without.pin_warm_start(without.CreateDefaultContext())


def test_merge_keeps_the_checked_sample_of_each_time():
    """_merge: at each time the last checked sample, else the last pinned
    one; times ascending."""
    pinned = (np.array([0.0, 1.0, 2.0, 3.0]), np.array([[0.0, 1.0, 2.0, 3.0]]), False)
    checked = (np.array([1.0, 2.0, 3.0]), np.array([[10.0, 20.0, 30.0]]), True)
    again = (np.array([3.0, 4.0]), np.array([[33.0, 4.0]]), False)
    times, data = _merge([pinned, checked, again])
    np.testing.assert_array_equal(times, [0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(data, [[0.0, 10.0, 20.0, 30.0, 4.0]])


def test_a_distribution_held_over_plant_steps_is_checked():
    """A control period of 4 plant steps holds each distribution over
    them, applied before the statistics count it; chunks of 6 steps end
    inside such holds (a review found the run diverging there from
    t = 12 ms): the run is still the diagram's own."""
    s = replace(load_scenario("paper_ramp"), duration=0.06,
                **{"controller.control_period": 0.004, "safety.check_period": 0.006})
    fast = simulate(scenario=s, figures=False)
    _same_run(simulate(scenario=s, figures=False, speculate=False), fast)
    assert fast.summary["rollbacks"] >= 1


def test_a_failure_in_a_chunk_run_again_ends_the_log_there(monkeypatch):
    """The Python solver raising in a chunk run again (standing in for a
    solver failure): the run fails where the diagram's does, and its log
    ends there too (no pinned sample past the failure)."""
    from dualarm_drake.controller.distribution import load_distributor
    s = replace(load_scenario("paper_ramp"), duration=0.03)
    calls = {"n": 0}
    distribute = load_distributor.LoadDistributor.distribute

    def failing(self, v):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("solver failure")
        return distribute(self, v)

    runs = []
    for speculate in (False, True):
        calls["n"] = 0
        monkeypatch.setattr(load_distributor.LoadDistributor, "distribute", failing)
        runs.append(simulate(scenario=s, figures=False, speculate=speculate))
    checked, fast = runs
    assert checked.status == fast.status == "failed"
    assert checked.summary["reason"] == fast.summary["reason"]
    _same_run(checked, fast)
