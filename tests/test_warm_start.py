"""The distributor's C++ warm start (control/warm_start.py): it solves and
certifies a step on the held active set exactly where the Python solver
would, refuses every step it cannot certify, and leaves the closed loop's
figures where the Python solver puts them."""

import numpy as np
import pytest

from arms import PAPER_J
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits
from dualarm_drake.controller.laws.grasp_matrix import squeeze
from dualarm_drake.controller.distribution.load_distributor import LoadDistribution, split_packed
from dualarm_drake.controller.distribution.warm_start import WarmStart, active_set_code, working_sets
from distribution_contexts import held, held_context

G = 9.81
LIMITS = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0)
EFFORT = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                     effort_limits=[70.0, 70.0, 70.0, 70.0], tangential_margin=(0.3, 0.4),
                     normal_margin=(0.2, 0.1))
PAPER_G = [3 * G, 0.0, 2 * G, 0.0]


def _steps(n, seed):
    """Random (f_d, tau', previous forces) of the size the ramps see."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-40, 40, 2),
               np.r_[rng.uniform(10, 60), rng.uniform(-10, 10), rng.uniform(10, 60),
                     rng.uniform(-10, 10)],
               np.r_[rng.uniform(5, 30), rng.uniform(-5, 5), -rng.uniform(5, 30),
                     rng.uniform(-5, 5)])


def _warm(system, f_d, tau_prime, forces, active_set, theta=0.0):
    context = system.CreateDefaultContext()
    system.GetInputPort("grasp").FixValue(context, [-0.1, 0.0, 0.1, 0.0, theta])
    system.GetInputPort("f_d").FixValue(context, f_d)
    system.GetInputPort("tau_prime0").FixValue(context, tau_prime[:2])
    system.GetInputPort("tau_prime1").FixValue(context, tau_prime[2:])
    system.GetInputPort("previous").FixValue(context, held(forces, active_set))
    return system.GetOutputPort("packed").Eval(context).copy()


def test_working_sets_are_the_independent_pairs_of_grasp_rows():
    """The paper's rows: no row, each of h3..h8, and the 15 pairs but the
    three that are parallel in the plane of feasible forces (h3 with h4,
    h5 with h8, h6 with h7): 1 + 6 + 12 = 19 sets, each code distinct.
    Effort rows never enter a working set."""
    sets = working_sets(EnergyQP(LIMITS, PAPER_J, solver="active_set"))
    assert len(sets) == 19
    pairs = {tuple(j for j, s in enumerate(side) if s) for side in sets if sum(map(abs, side)) == 2}
    assert not pairs & {(0, 1), (2, 5), (3, 4)} and len(pairs) == 12
    assert all(s in (0, 1) for side in sets for s in side)
    qp = EnergyQP(EFFORT, PAPER_J, solver="active_set")
    assert all(not any(side[6:]) for side in working_sets(qp)) and len(working_sets(qp)) == 19
    codes = [active_set_code(list(map(float, side)) + [0.0] * 4) for side in sets]
    assert len(set(codes)) == len(codes)


@pytest.mark.parametrize("limits, options", [
    (LIMITS, {}),
    (LIMITS, {"release": 0.2, "paper_g": PAPER_G}),
    (EFFORT, {"release": 0.2}),
])
def test_warm_start_equals_the_python_solver_on_the_held_active_set(limits, options):
    """Held active set = this step's optimal one (the common step): the C++
    warm start certifies it (KKT residual <= 5e-15, measured 1.3e-15), its
    forces are the Python solver's to 1e-13 of the force scale (two
    numerical paths, C++ symbolic expressions and Python floats: measured
    1.3e-15, 100 times that for another CPU's rounding), its active set,
    case and chi flags are the same, python = 0.
    Held active set not the optimal one: certified = 0, whatever the forces
    it computed. A turned box (theta != 0) is never certified here."""
    qp = EnergyQP(limits, PAPER_J, solver="active_set")
    system = WarmStart(qp, **options)
    leaf = LoadDistribution(qp, paper_g=None if "paper_g" not in options else
                            [PAPER_G[:2], PAPER_G[2:]],
                            release_rate=1e3 * options.get("release", 0.0) or None).leaf
    hits = misses = 0
    for f_d, tau_prime, forces in _steps(200, 3):
        floor = min(forces[0], -forces[2]) - options["release"] if "release" in options else None
        d = qp.solve(f_d, tau_prime, cost_tau_prime=options.get("paper_g"),
                     min_normal=None if floor is None else (floor, floor))
        if not d.feasible:                          # the effort rows cannot all hold
            continue
        assert d.certified
        python = np.array(leaf.distribute(
            np.r_[f_d, 0.0, tau_prime, 0.0, 0.0, 0.0, 0.0, 0.0, held(forces, d.active_set)].tolist()))
        out = _warm(system, f_d, tau_prime, forces, d.active_set)
        parts, reference = split_packed(out), split_packed(python)
        scale = 1 + np.abs(d.f).max()
        if not any(d.side[6:]):                     # no effort row active
            hits += 1
            assert parts["status"][1] == 1 and parts["kkt"][0] <= 5e-15
            np.testing.assert_allclose(parts["f"], d.f, rtol=0, atol=1e-13 * scale)
            np.testing.assert_array_equal(parts["active_set"], reference["active_set"])
            np.testing.assert_array_equal(parts["status"][[0, 2, 3, 4, 5]],
                                          reference["status"][[0, 2, 3, 4, 5]])
            assert parts["status"][6] == 0 and reference["status"][6] == 1
            np.testing.assert_allclose(parts["kkt"], reference["kkt"], rtol=0, atol=5e-15)
            turned = _warm(system, f_d, tau_prime, forces, d.active_set, theta=0.1)
            assert split_packed(turned)["status"][1] == 0
        else:
            assert parts["status"][1] == 0
        # A wrong held active set: a row of this step's optimum dropped, or
        # an inactive one added, never certifies.
        wrong = np.array(d.active_set, float)
        active = np.flatnonzero(wrong[:6])
        wrong[active[0] if len(active) else 0] = 0.0 if len(active) else 1.0
        out = _warm(system, f_d, tau_prime, forces, wrong)
        if split_packed(out)["status"][1] == 1:
            # Only where the dropped row was weakly active (zero multiplier).
            np.testing.assert_allclose(split_packed(out)["f"], d.f, atol=1e-9 * scale)
        else:
            misses += 1
    assert hits >= 100 and misses >= 100


def test_load_distribution_applies_the_python_step_where_the_warm_start_fails():
    """Through LoadDistribution (PortSwitch): a held active set that is
    this step's gives the warm start's forces (python = 0); one that is not
    gives the Python leaf's packed output bit for bit (python = 1); both
    are certified, and the two systems built with and without the warm
    start agree to 1e-13 of the force scale (measured 1.0e-15: two
    numerical paths, as above)."""
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    with_warm = LoadDistribution(qp, release_rate=200.0)
    without = LoadDistribution(qp, release_rate=200.0, compiled_warm_start=False)
    assert with_warm.warm_start is not None and without.warm_start is None
    served = {0.0: 0, 1.0: 0}
    for f_d, tau_prime, forces in _steps(60, 5):
        for side in (qp.solve(f_d, tau_prime).active_set, [0.0] * 10):
            applied = []
            for system in (with_warm, without):
                context = held_context(system, f_d, tau_prime, forces, side)
                applied.append(system.applied.Eval(
                    system.applied.get_system().GetMyContextFromRoot(context)).copy())
                if system is with_warm:
                    leaf = system.leaf.get_output_port().Eval(
                        system.leaf.GetMyContextFromRoot(context))
            warm, python = (split_packed(v) for v in applied)
            served[warm["status"][6]] += 1
            assert warm["status"][1] == 1 and python["status"][6] == 1
            np.testing.assert_allclose(warm["f"], python["f"], rtol=0,
                                       atol=1e-13 * (1 + np.abs(python["f"]).max()))
            if warm["status"][6] == 1:
                np.testing.assert_array_equal(applied[0], leaf)
    assert served[0.0] >= 30 and served[1.0] >= 30


def test_non_finite_or_turned_steps_are_not_the_warm_starts():
    """A NaN or infinite tau' or f_d is never certified by the warm start:
    the Python leaf takes the step and refuses it (NonFiniteInput). A
    turned grasp (theta != 0) on a QP of level rows goes to the Python leaf
    too, which solves it with the turned rows."""
    from dualarm_drake.controller.distribution.load_distributor import NonFiniteInput
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    system = LoadDistribution(qp, release_rate=200.0)
    f_d, tau_prime = np.array([2.0, G]), np.array([3 * G, 0.0, 3 * G, 0.0])
    d = qp.solve(f_d, tau_prime)
    forces = d.f
    for bad in (np.array([np.nan, 0.0, 3 * G, 0.0]), np.array([np.inf, 0.0, 3 * G, 0.0])):
        context = held_context(system, f_d, bad, forces, d.active_set)
        warm = system.warm_start.GetOutputPort("packed").Eval(
            system.warm_start.GetMyContextFromRoot(context))
        assert split_packed(warm)["status"][1] == 0
        with pytest.raises(NonFiniteInput):
            system.GetOutputPort("f_d0").Eval(context)
    context = held_context(system, [2.0, np.inf], tau_prime, forces, d.active_set)
    with pytest.raises(NonFiniteInput):
        system.GetOutputPort("f_d0").Eval(context)
    turned = held_context(system, f_d, tau_prime, forces, d.active_set, theta=0.3)
    out = system.solution(turned)
    grasp = [-0.1, 0.0, 0.1, 0.0, 0.3]
    floor = squeeze(forces.tolist(), 0.3) - 0.2          # in the turned faces' frames
    expected = qp.solve(f_d, tau_prime, grasp=grasp, min_normal=(floor, floor))
    assert out["status"][6] == 1 and out["status"][1] == 1
    np.testing.assert_allclose(out["f"], expected.f, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_paper_ramp_with_the_warm_start_is_the_python_solvers_run():
    """paper_ramp, 12 s: the C++ warm start serves all but a handful of
    the 12000 steps (measured: 5, the steps where the active set changes
    and no held set is this step's); the run's figures are the Python
    solver's (compiled_warm_start = false) to rounding, and paper_ramp's
    (final error 0.1041 mm, slip 0.0472 mm; README: 0.10, 0.047 mm).

    Two numerical paths, not one: each step's forces agree to rounding
    (1.3e-15 of the force scale, test_warm_start_equals_the_python_solver_on_
    the_held_active_set), and the closed loop carries that rounding on.
    The paths stay 1e-15 m apart for 2 s, then drift apart, and a
    stick-slip step of the box on its faces (SAP's friction) falls one
    plant step earlier in one run than in the other (t = 3.103 s here):
    the box's path differs by up to 4.1e-8 m, the forces by 2.9e-4 N (of
    up to 44 N), the final error by 1.4e-12 m, the slip by 3.1e-12 m
    (measured on an AMD EPYC; another CPU measured 7e-11 m on the path).
    A rounding-sized nudge does the same: the Python run with the box
    started 1e-15 m to the right lands 4.1e-8 m, 2.9e-4 N, 1.4e-12 m and
    3.1e-12 m from it, with 1e-16 m up 6.2e-11 m, with the box 1 ulp
    heavier 4.8e-11 m. The tolerances are 100 times the largest of these
    (the rounding of another CPU shifts such an event by a step or two,
    not by orders of magnitude): the path 4e-6 m, the forces 3e-2 N, the
    final error and the slip 3e-10 m, between the two runs and against
    the figures above."""
    from dualarm_drake.scenario.config import load_scenario, replace
    from dualarm_drake.simulation.simulate import simulate
    runs = [simulate(scenario=replace(load_scenario("paper_ramp"),
                                      **{"distributor.compiled_warm_start": flag}), figures=False)
            for flag in (True, False)]
    (warm, python) = (r.summary for r in runs)
    assert warm["python_steps"] <= 10 and python["python_steps"] == 12000
    assert warm["distributor_steps"] == python["distributor_steps"] == 12000
    for s in (warm, python):
        assert s["status"] == "completed" and s["grasp_held"]
        assert s["infeasible_steps"] == s["uncertified_steps"] == 0
        assert s["kkt_residual_max"] <= 5e-15              # measured 1.7e-15, 9.6e-16
        assert s["final_position_error"] == pytest.approx(1.0407311e-4, abs=3e-10)
        assert s["slip_max"] == pytest.approx(4.7219307e-5, abs=3e-10)
    assert warm["final_position_error"] == pytest.approx(python["final_position_error"], abs=3e-10)
    assert warm["slip_max"] == pytest.approx(python["slip_max"], abs=3e-10)
    np.testing.assert_allclose(runs[0].logs["x_obj"], runs[1].logs["x_obj"], rtol=0, atol=4e-6)
    np.testing.assert_allclose(runs[0].logs["f_d0"], runs[1].logs["f_d0"], rtol=0, atol=3e-2)


def test_generic_helpers_are_pythons_own_on_floats():
    """generic.py on floats is Python's max, min and conditional, NaN
    ordering included (max(a, b) is a unless b > a); on symbolic operands
    the pydrake counterpart, which evaluates to the same number."""
    import math
    import pydrake.symbolic as sym
    from dualarm_drake.controller.generic import finite_constant, largest, maximum, minimum, where
    nan = math.nan
    for a, b in ((1.0, 2.0), (2.0, 1.0), (-0.0, 0.0), (nan, 1.0), (1.0, nan), (-math.inf, 3.0)):
        assert repr(maximum(a, b)) == repr(max(a, b)) and repr(minimum(a, b)) == repr(min(a, b))
    assert largest([3.0, 7.0, -1.0]) == 7.0
    assert where(1.0 > 2.0, "a", "b") == "b" and where(2.0 > 1.0, "a", "b") == "a"
    assert finite_constant(1.0) and not finite_constant(math.inf)
    x, y = sym.Variable("x"), sym.Variable("y")
    env = {x: 2.5, y: -4.0}
    assert maximum(x, y).Evaluate(env) == 2.5 and minimum(x, 1.0).Evaluate(env) == 1.0
    assert where(x > y, x, y).Evaluate(env) == 2.5 and finite_constant(x)


def test_symbolic_certificate_is_the_float_certificate():
    """kkt_certificate built on symbolic inputs (as the warm start does)
    evaluates to the float certificate of the same numbers, to rounding,
    for optimal and for perturbed (wrong) points, effort rows included."""
    import pydrake.symbolic as sym
    from dualarm_drake.controller.distribution.kkt import kkt_certificate
    qp = EnergyQP(EFFORT, PAPER_J, solver="active_set")
    A = [tuple(r) for r in qp.A.tolist()]
    m = len(A)
    f, y_eq, y = (list(sym.MakeVectorVariable(n, name)) for n, name in ((4, "f"), (2, "ye"), (m, "y")))
    b, beq = list(sym.MakeVectorVariable(4, "b")), list(sym.MakeVectorVariable(2, "beq"))
    lb_v, ub_v = list(sym.MakeVectorVariable(m, "lb")), list(sym.MakeVectorVariable(m, "ub"))
    lb0, ub0 = qp.bounds(np.zeros(4))
    lb = [lb_v[j] if np.isfinite(lb0[j]) else -np.inf for j in range(m)]
    ub = [ub_v[j] if np.isfinite(ub0[j]) else np.inf for j in range(m)]
    expressions = kkt_certificate(b, beq, A, lb, ub, f, y_eq, y)
    rng = np.random.default_rng(4)
    checked = 0
    for f_d, tau_prime, _ in _steps(60, 11):
        d = qp.solve(f_d, tau_prime)
        if not d.feasible:
            continue
        lbn, ubn = qp.bounds(tau_prime)
        bn = list(qp.linear_term(tau_prime))
        for scale in (0.0, 1e-3):
            fn = d.f + scale * rng.normal(size=4)
            yn = d.y + scale * rng.normal(size=m)
            floats = kkt_certificate(bn, list(f_d), A, lbn.tolist(), ubn.tolist(), fn.tolist(),
                                     d.y_eq.tolist(), yn.tolist())
            env = dict(zip(f + y_eq + y + b + beq, list(fn) + list(d.y_eq) + list(yn) + bn
                           + list(f_d)))
            env.update({v: lbn[j] for j, v in enumerate(lb_v) if np.isfinite(lbn[j])})
            env.update({v: ubn[j] for j, v in enumerate(ub_v) if np.isfinite(ubn[j])})
            values = [e.Evaluate(env) for e in expressions]
            np.testing.assert_allclose(values, list(floats), rtol=1e-10, atol=1e-15)
            checked += 1
    assert checked >= 60
