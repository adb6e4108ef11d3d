"""The load distributor's QP: physics (friction cones, contact), optimality
(KKT, duals), and the paper's closed form."""

import math
import numpy as np
import pytest

from arms import PAPER_J
from dualarm_drake.controller.distribution.certificate import case_id, split_certificate
from dualarm_drake.controller.laws.chi import chi_from_forces
from dualarm_drake.controller.laws.closed_form import paper_closed_form
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits, joint_map
from dualarm_drake.controller.distribution.kkt import kkt_certificate, solve_on_active_set
from dualarm_drake.controller.distribution.load_distributor import LoadDistribution, NonFiniteInput
from dualarm_drake.controller.distribution.warm_start import active_set_code
from distribution_contexts import LEVEL, fixed_context

G = 9.81
LIMITS = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0)


def random_problems(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        f_d = rng.uniform(-40, 40, 2)
        tau_prime = np.r_[rng.uniform(10, 60), rng.uniform(-10, 10),
                          rng.uniform(10, 60), rng.uniform(-10, 10)]
        yield f_d, tau_prime


@pytest.mark.parametrize("solver", ["clarabel", "osqp", "active_set"])
def test_forces_inside_friction_cones_and_certified(solver):
    qp = EnergyQP(LIMITS, PAPER_J, solver=solver)
    mu = LIMITS.mu_eff
    for f_d, tau_prime in random_problems(200, 1):
        d = qp.solve(f_d, tau_prime)
        f = d.f
        assert d.feasible and d.certified, d.certificate
        # certified reads residual <= 1e-8; every solver's polish reaches
        # rounding (measured <= 2.6e-15)
        assert d.certificate.residual <= 1e-13
        np.testing.assert_allclose(f[:2] + f[2:], f_d, rtol=0, atol=1e-9 * (1 + abs(f_d).max()))
        tol = 1e-8 * (1 + abs(f).max())
        assert f[0] >= 1.0 - tol and -f[2] >= 1.0 - tol  # pushes, at least N_min
        assert abs(f[1]) <= mu * f[0] + tol
        assert abs(f[3]) <= -mu * f[2] + tol


def test_solvers_agree():
    qps = {s: EnergyQP(LIMITS, PAPER_J, solver=s) for s in ("clarabel", "osqp", "active_set")}
    for f_d, tau_prime in random_problems(200, 2):
        ref = qps["clarabel"].solve(f_d, tau_prime).f
        for name in ("osqp", "active_set"):
            f = qps[name].solve(f_d, tau_prime).f
            np.testing.assert_allclose(f, ref, rtol=1e-9, atol=1e-9 * (1 + abs(ref).max()),
                                       err_msg=name)


def test_kkt_certificate_detects_a_wrong_point():
    qp = EnergyQP(LIMITS, PAPER_J)
    f_d, tau_prime = np.array([3.0, 9.81]), np.array([29.43, 0, 29.43, 0])
    d = qp.solve(f_d, tau_prime)
    b, beq, lb, ub = qp.step_data(f_d, tau_prime)[:4]
    A = qp.A.tolist()
    assert kkt_certificate(b, beq, A, lb, ub, d.f, d.y_eq, d.y).residual <= 1e-12
    wrong = d.f + np.array([0.1, -0.1, -0.1, 0.1])
    cert = kkt_certificate(b, beq, A, lb, ub, wrong, d.y_eq, d.y)
    assert cert.stationarity > 1e-3 or cert.complementarity > 1e-3
    negative = d.y.copy()
    negative[np.argmax(d.y)] *= -1
    assert kkt_certificate(b, beq, A, lb, ub, d.f, d.y_eq, negative).dual > 1e-3
    # A point off the equality or a row: primal; NaN: no certificate at all.
    assert kkt_certificate(b, beq, A, lb, ub, d.f + [0.1, 0, 0, 0], d.y_eq, d.y).primal > 1e-3
    nan_y = d.y.copy()
    nan_y[0] = np.nan
    assert np.isnan(kkt_certificate(b, beq, A, lb, ub, d.f, d.y_eq, nan_y).residual)
    assert np.isnan(kkt_certificate(b, beq, A, lb, ub, d.f * np.nan, d.y_eq, d.y).residual)


EFFORT_LIMITS = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                            effort_limits=[45.0] * 4)


@pytest.mark.parametrize("solver", ["active_set", "clarabel"])
def test_bound_perturbation_moves_the_cost_by_the_dual(solver):
    """d(optimal cost)/d(bound) = dual (Drake's convention: y >= 0 on an
    active lower bound, y <= 0 on an active upper bound), for every active
    row and for the equalities (h1, h2), as Drake's own QP dual tests
    check: the cost's central difference over bound +- delta equals the
    dual to 1e-7 (relative; measured 6.9e-9). The grasp rows have only
    lower bounds; the effort rows |tau' + J^T f| <= 45 N, with a cost tau'
    of its own (the paper's eq. 46 style), bring active upper bounds."""
    delta = 1e-4
    LB, UB, BEQ = 5, 6, 3  # positions of lb, ub and beq in problem()'s tuple

    def moved(data, which, j, step):
        data = list(data)
        data[which] = data[which].copy()
        data[which][j] += step
        return tuple(data)

    def slope(qp, data, which, j):
        """Central difference of the optimal cost over entry j of bound
        `which` moved by +-delta."""
        up, down = (qp.solve_problem(moved(data, which, j, sign * delta)).cost
                    for sign in (1, -1))
        return (up - down) / (2 * delta)

    checked = {LB: 0, UB: 0, BEQ: 0}
    rng = np.random.default_rng(5)
    for limits, problems in ((LIMITS, random_problems(60, 4)),
                             (EFFORT_LIMITS, random_problems(150, 5))):
        qp = EnergyQP(limits, PAPER_J, solver=solver)
        for f_d, tau_prime in problems:
            cost_tau = None if limits is LIMITS else rng.uniform(-30, 30, 4)
            data = qp.problem(f_d, tau_prime, cost_tau_prime=cost_tau)
            base = qp.solve_problem(data)
            if not base.feasible:      # effort rows no split can meet: relaxed
                continue
            assert base.certified
            cases = [(LB if base.side[j] > 0 else UB, j, base.y[j])
                     for j in np.flatnonzero(base.side)]
            cases += [(BEQ, k, base.y_eq[k]) for k in range(2)]
            for which, j, dual in cases:
                assert (dual >= 0.0) if which == LB else (dual <= 0.0) if which == UB else True
                assert abs(slope(qp, data, which, j) - dual) <= 1e-7 * max(1.0, abs(dual))
                checked[which] += 1
    # measured: 198 lower bounds, 17 upper bounds (effort rows) and 226
    # equalities (113 of the 210 problems are feasible)
    assert checked[LB] >= 180 and checked[UB] >= 12 and checked[BEQ] >= 200


def _paper_masses(rng):
    return rng.uniform(0.5, 5.0, 4)  # m01, m02, m11, m12


def test_no_friction_rows_equals_the_papers_cases_2_and_3():
    """Friction rows removed, N_min = 0, tau'_i = g_i (eq 46): the QP equals
    Cases 2 / 3 (eqs 68-81, docs/theory.md §10) to 1e-9 relative, for
    1000 random non-degenerate (f_d, masses, Phi_d)."""
    qp = EnergyQP(GraspLimits(mu=0.5, min_normal_force=0.0, friction_constraints=False), PAPER_J)
    rng = np.random.default_rng(5)
    cases = set()
    for _ in range(1000):
        f_d = rng.uniform(-50, 50, 2)
        while np.min(np.abs(f_d)) < 0.5:
            f_d = rng.uniform(-50, 50, 2)
        m01, m02, m11, m12 = _paper_masses(rng)
        phi = rng.uniform(-20, 20, 2)
        g0, g1 = np.array([(m01 + m02) * G, 0]), np.array([(m11 + m12) * G, 0])
        d = qp.solve(f_d, np.r_[g0, g1])
        cf = paper_closed_form(f_d, (m01, m02, m11, m12), G, phi)
        chi, defined = chi_from_forces(d.f, f_d, phi)
        assert all(defined)
        np.testing.assert_allclose(chi, cf.chi, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.f, cf.f, rtol=1e-9, atol=1e-9 * abs(f_d).max())
        # The multipliers (eqs 72-74 / 79-81; v2 corrected) match Drake's
        # duals: y_eq = (-v1/f_dx, -v2/f_dy), y_h3 = v3, y_h4 = v4.
        assert d.certified
        v = cf.multipliers
        np.testing.assert_allclose(d.y_eq, [-v["v1"] / f_d[0], -v["v2"] / f_d[1]], rtol=1e-9)
        np.testing.assert_allclose(d.y, [v.get("v3", 0.0), v.get("v4", 0.0)],
                                   rtol=1e-9, atol=1e-9 * abs(f_d).max())
        cases.add(cf.case)
    assert cases == {2, 3}


def test_cases_1_and_4_have_no_kkt_point():
    qp = EnergyQP(GraspLimits(mu=0.5, min_normal_force=0.0, friction_constraints=False), PAPER_J)
    rng = np.random.default_rng(6)
    for _ in range(200):
        f_d = rng.uniform(-50, 50, 2)
        while abs(f_d[0]) < 0.5:
            f_d = rng.uniform(-50, 50, 2)
        m = _paper_masses(rng)
        tau = np.r_[(m[0] + m[1]) * G, 0, (m[2] + m[3]) * G, 0]
        data = qp.problem(f_d, tau)
        # Case 1: v3 = v4 = 0 (h3, h4 inactive): the stationary point
        # violates one of them, h3 = h4 = -f_dx / 2 in force terms.
        f, y_eq, y = solve_on_active_set(*data, np.array([0, 0]))
        A, lb = data[4], data[5]
        assert np.min(A @ f - lb) < -1e-6
        np.testing.assert_allclose(f[[0, 2]], [f_d[0] / 2] * 2)
        # Case 4: h3 = h4 = 0 and f_d0x + f_d1x = f_dx cannot all hold.
        assert solve_on_active_set(*data, np.array([1, 1])) is None


def test_special_case_fdx_zero_is_well_posed():
    """f_dx = 0 (constant-velocity ramp): the paper's Psi is singular; in the
    forces the QP has one answer, and chi_x is reported as undefined."""
    qp = EnergyQP(LIMITS, PAPER_J)
    d = qp.solve([0.0, G], [3 * G, 0, 3 * G, 0])
    assert d.certified
    np.testing.assert_allclose(d.f, [1.5 * G, G / 2, -1.5 * G, G / 2], rtol=1e-9)
    chi, defined = chi_from_forces(d.f, [0.0, G], [5.0, 0.0])
    assert not defined[0] and defined[1]
    chi = np.array(chi)
    assert np.isnan(chi[[0, 2]]).all() and np.isfinite(chi[[1, 3]]).all()


def test_infeasible_grasp_is_flagged_and_least_violating():
    qp = EnergyQP(GraspLimits(mu=0.0, min_normal_force=1.0), PAPER_J)
    d = qp.solve([0.0, G], [3 * G, 0, 3 * G, 0])
    assert not d.feasible and not d.certified and d.method == "relaxed"
    # Not a KKT point of the grasp's QP: no certificate (NaN), never zeros.
    assert np.isnan(d.certificate.residual)
    # The weight has to go somewhere: still f_d0 + f_d1 = f_d, split evenly
    # (the least-squares violation of the friction rows).
    np.testing.assert_allclose(d.f[[1, 3]], [G / 2, G / 2], rtol=1e-4)


def test_effort_limits_are_rows():
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                         effort_limits=[35.0, 40.0, 60.0, 40.0])
    qp = EnergyQP(limits, PAPER_J)
    tau_prime = np.array([3 * G, 0.0, 3 * G, 0.0])
    # Unlimited, each arm would lift 7.5 N: tau01 = 3 g + 7.5 > 35.
    d = qp.solve([2.0, 15.0], tau_prime)
    tau = tau_prime + joint_map(PAPER_J) @ d.f
    assert np.all(np.abs(tau) <= np.array([35, 40, 60, 40]) + 1e-7)
    np.testing.assert_allclose(tau[0], 35.0, rtol=1e-9)
    assert d.certified
    assert any(name.startswith("tau") and side != 0 for name, side in zip(d.row_names, d.side))


def test_tangential_margin_reserves_friction_capacity():
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                         tangential_margin=(2.0, 3.0))
    d = EnergyQP(limits, PAPER_J).solve([0.0, G], [3 * G, 0, 3 * G, 0])
    mu = limits.mu_eff
    assert mu * d.f[0] - abs(d.f[1]) >= 2.0 - 1e-8
    assert -mu * d.f[2] - abs(d.f[3]) >= 3.0 - 1e-8


#: The ContactGeometry signal of a level grasp (theta = 0).


def test_load_distributor_system_outputs():
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    system = LoadDistribution(qp, internal_force=[5.0, 0.0])
    tau_prime = np.array([3 * G, 0.0, 3 * G, 0.0])
    context = fixed_context(system, [2.0, G], tau_prime)
    d = EnergyQP(LIMITS, PAPER_J).solve([2.0, G], tau_prime)   # Clarabel, polished
    f0 = system.GetOutputPort("f_d0").Eval(context)
    f1 = system.GetOutputPort("f_d1").Eval(context)
    np.testing.assert_allclose(np.r_[f0, f1], d.f, rtol=0, atol=1e-12 * (1 + np.abs(d.f).max()))
    chi, defined = chi_from_forces(np.r_[f0, f1], [2.0, G], system.internal_force)
    # the equality f_d0 + f_d1 = f_d read in chi (eqs 17-18 with Phi_d1 = -Phi_d0)
    np.testing.assert_allclose(chi[0] + chi[2], 1.0, rtol=1e-12)  # h1
    np.testing.assert_allclose(chi[1] + chi[3], 1.0, rtol=1e-12)  # h2
    parts = split_certificate(system.GetOutputPort("certificate").Eval(context))
    status, active, kkt = parts["status"], parts["active_set"], parts["kkt"]
    assert status[0] == 1 and status[1] == 1 and status[2] == 0
    assert status[4] == 1 and status[5] == 1 and all(defined)
    assert status[3] == case_id(active) == sum(1 << j for j in range(6) if active[j] != 0)
    assert case_id(active) == case_id(np.array([active]))[0]
    assert kkt[0] == max(kkt[1:]) and kkt[0] <= 1e-12
    np.testing.assert_array_equal(active, d.active_set)
    np.testing.assert_array_equal(active[:len(qp.row_names)], d.side)
    assert np.count_nonzero(active) >= 1


@pytest.mark.parametrize("solver", ["active_set", "clarabel"])
def test_distributor_equals_the_qp_solved_directly(solver):
    """The system alone (FixValue + Eval) gives the QP's own solution, bit
    for bit, on 100 random steps: forces, KKT residuals, active set, case;
    with the squeeze release limit and the paper's cost tau' (eq. 46) the
    QP is solved with min_normal and cost_tau_prime."""
    qp = EnergyQP(LIMITS, PAPER_J, solver=solver)
    g = [np.array([3 * G, 0.0]), np.array([2 * G, 0.0])]
    for options in ({}, {"release_rate": 200.0, "paper_g": g}):
        system = LoadDistribution(qp, **options)
        leaf = system.leaf
        rng = np.random.default_rng(8)
        for f_d, tau_prime in random_problems(100, 9):
            previous = np.r_[rng.uniform(5, 30), rng.uniform(-5, 5), -rng.uniform(5, 30),
                             rng.uniform(-5, 5), rng.integers(-1, 2, 10)]
            previous = np.r_[previous, active_set_code(previous[4:])]
            context = leaf.CreateDefaultContext()
            leaf.get_input_port().FixValue(context, np.r_[f_d, 0.0, tau_prime, LEVEL, previous])
            out = leaf.get_output_port().Eval(context)
            min_normal = None
            if options:
                squeeze = min(previous[0], -previous[2]) - 200.0 * 1e-3
                min_normal = (squeeze, squeeze)
            d = qp.solve(f_d, tau_prime, cost_tau_prime=np.concatenate(g) if options else None,
                         min_normal=min_normal, warm_side=previous[4:4 + len(qp.row_names)])
            assert d.certified
            np.testing.assert_array_equal(out[:4], d.f)
            parts = split_certificate(out[4:])
            np.testing.assert_array_equal(parts["kkt"], [d.certificate.residual, *d.certificate])
            np.testing.assert_array_equal(parts["active_set"], d.active_set)
            assert parts["status"][3] == case_id(d.active_set)
            if min_normal is not None:
                assert out[0] >= min_normal[0] - 1e-9 and -out[2] >= min_normal[1] - 1e-9


def test_distributor_has_no_hidden_memory():
    """Everything a step depends on is in the Context: two contexts and a
    cloned context give the same outputs bit for bit, whatever was
    evaluated before; advancing a context advances only its own state."""
    from pydrake.systems.analysis import Simulator
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    static = qp.solve([0.0, G], [3 * G, 0, 3 * G, 0])
    system = LoadDistribution(qp, release_rate=200.0, initial_forces=static.f,
                              initial_side=static.side)
    assert system.initial_previous == static.f.tolist() + static.active_set
    names = ("f_d0", "f_d1", "certificate", "statistics")

    def outputs(context):
        return [system.GetOutputPort(n).Eval(context).copy() for n in names]

    a = fixed_context(system, [2.0, G], [3 * G, 0, 3 * G, 0])
    first = outputs(a)
    # Other solves in between (another context, other data, a cold start)
    # change nothing.
    other = fixed_context(system, [-30.0, 25.0], [40.0, 5.0, 20.0, -5.0])
    outputs(other)
    qp.solve([7.0, -3.0], [1.0, 2.0, 3.0, 4.0])
    b = fixed_context(system, [2.0, G], [3 * G, 0, 3 * G, 0])
    clone = a.Clone()
    for ctx in (a, b, clone):
        for x, y in zip(outputs(ctx), first):
            np.testing.assert_array_equal(x, y)
    # The squeeze release limit reads the held forces: the squeeze
    # -f_d1x falls by r T = 0.2 N per step from the static hold's 1.5 G.
    assert -first[1][0] == pytest.approx(1.5 * G - 0.2, abs=1e-12)
    # Advance one context 50 steps: its own statistics and held previous
    # step move (the squeeze released down to the QP's optimum), the
    # clone's do not.
    sim = Simulator(system, a)
    sim.AdvanceTo(0.0495)
    assert system.GetOutputPort("statistics").Eval(a)[0] == 50
    free = qp.solve([2.0, G], [3 * G, 0, 3 * G, 0]).f
    np.testing.assert_allclose(system.GetOutputPort("f_d1").Eval(a), free[2:], rtol=1e-12)
    assert -free[2] < -first[1][0] - 0.5
    for x, y in zip(outputs(clone), first):
        np.testing.assert_array_equal(x, y)
    assert system.GetOutputPort("statistics").Eval(clone)[0] == 0


def test_statistics_count_an_infeasible_step():
    """mu = 0 makes f_dy != 0 infeasible: a relaxed step, NaN kkt part, and
    the run statistics count it (steps, infeasible, times) while
    kkt_residual_max stays the max over the feasible steps, finite."""
    from pydrake.systems.analysis import Simulator
    qp = EnergyQP(GraspLimits(mu=0.0, min_normal_force=1.0), PAPER_J, solver="active_set")
    system = LoadDistribution(qp)
    context = fixed_context(system, [0.0, 0.0], [3 * G, 0, 3 * G, 0])
    stats = system.GetOutputPort("statistics")
    before = stats.Eval(context)
    assert before[:4].tolist() == [0, 0, 0, 0] and np.isnan(before[4:7]).all()
    assert before[7] == 0                                  # python_steps
    sim = Simulator(system, context)
    sim.AdvanceTo(0.0025)                                  # steps at 0, 1, 2 ms: feasible
    s = stats.Eval(context)
    assert s[:4].tolist() == [3, 0, 0, 0] and 0 <= s[4] <= 1e-12 and np.isnan(s[5:7]).all()
    feasible_max = s[4]
    system.GetInputPort("f_d").FixValue(context, [0.0, G])  # infeasible from 3 ms on
    parts = system.solution(context)
    assert parts["status"][0] == 0 and parts["status"][1] == 0
    assert np.isnan(parts["kkt"]).all()
    assert system.infeasible_steps(context) == 0
    sim.AdvanceTo(0.0055)                                  # steps at 3, 4, 5 ms: infeasible
    s = stats.Eval(context)
    assert s[:4].tolist() == [6, 3, 0, 0]
    assert s[4] == feasible_max                            # NaN residuals left out
    assert s[5] == pytest.approx(0.003) and s[6] == pytest.approx(0.005)
    assert system.infeasible_steps(context) == 3
    assert system.first_infeasible_time(context) == s[5]
    assert 3 <= s[7] <= 6                                  # the relaxed steps are Python's
    system.GetInputPort("f_d").FixValue(context, [5.0, 0.0])  # feasible again
    sim.AdvanceTo(0.0075)
    s = stats.Eval(context)
    assert s[:2].tolist() == [8, 3] and np.isfinite(s[4]) and s[6] == pytest.approx(0.005)


def test_distributor_refuses_a_nan_input():
    system = LoadDistribution(EnergyQP(LIMITS, PAPER_J, solver="active_set"))
    context = fixed_context(system, [np.nan, G], [3 * G, 0, 3 * G, 0])
    with pytest.raises(NonFiniteInput, match="non-finite input"):
        system.GetOutputPort("f_d0").Eval(context)


def test_chi_of_logged_samples_is_the_steps_chi():
    """chi_from_forces on N x 4 forces and N x 2 f_d equals the per-step
    call row by row, NaN where F is singular."""
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    rows, f_ds = [], []
    for f_d, tau_prime in random_problems(50, 10):
        f_d = f_d.copy()
        if len(rows) % 10 == 0:
            f_d[len(rows) % 20 // 10] = 0.0
        rows.append(qp.solve(f_d, tau_prime).f)
        f_ds.append(f_d)
    chi, defined = chi_from_forces(np.array(rows), np.array(f_ds), [5.0, -1.0])
    assert chi.shape == (50, 4) and defined.shape == (50, 2) and not defined.all()
    for k in range(50):
        c, d = chi_from_forces(rows[k], f_ds[k], [5.0, -1.0])
        np.testing.assert_array_equal(chi[k], c)
        np.testing.assert_array_equal(defined[k], d)


def test_active_set_takes_numpy_data_and_the_papers_cost():
    """The active-set path from numpy problem data (solve_problem, as the
    bound-perturbation and polishing code call it) and with the paper's
    cost tau' (eq. 46, cost_tau_prime) gives the Clarabel path's forces."""
    fast, ref = EnergyQP(LIMITS, PAPER_J, solver="active_set"), EnergyQP(LIMITS, PAPER_J, solver="clarabel")
    rng = np.random.default_rng(3)
    for _ in range(50):
        f_d = np.array([rng.uniform(-20, 20), rng.uniform(0, 40)])
        tp = rng.uniform(-10, 10, 4)
        g = rng.uniform(-10, 10, 4)
        a = fast.solve_problem(fast.problem(f_d, tp))
        assert a.method == "active_set" and a.certified
        np.testing.assert_array_equal(a.f, fast.solve(f_d.tolist(), tp.tolist()).f)
        np.testing.assert_allclose(a.f, ref.solve(f_d, tp).f, rtol=0, atol=1e-9 * (1 + np.abs(f_d).max()))
        b = fast.solve(f_d, tp, cost_tau_prime=g)
        np.testing.assert_allclose(b.f, ref.solve(f_d, tp, cost_tau_prime=g).f, rtol=0,
                                   atol=1e-9 * (1 + np.abs(f_d).max()))
        assert b.side.dtype.kind == "i" and a.side.dtype.kind == "i"


# ------------------------------------------------ the box free to turn
# (grasp_matrix.py: the grasp rows in the faces' frames, the moment row)

def rotated_problems(n, seed, m_d_range=1.5):
    """(f_d, tau', grasp, m_d): the box turned by theta in [-0.6, 0.6], the
    contacts on its faces up to 1 cm off the centre's height (lever arms
    -+(8..10 cm) along the face normal), m_d in [-m_d_range, m_d_range]."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        theta = rng.uniform(-0.6, 0.6)
        R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        half = rng.uniform(0.08, 0.1)
        r0 = R @ [-half, rng.uniform(-0.01, 0.01)]
        r1 = R @ [half, rng.uniform(-0.01, 0.01)]
        f_d, tau_prime = next(random_problems(1, rng.integers(1 << 30)))
        yield f_d, tau_prime, np.r_[r0, r1, theta], rng.uniform(-m_d_range, m_d_range)


def grasp_G(grasp):
    r0x, r0y, r1x, r1y = grasp[:4]
    return np.array([[1, 0, 1, 0], [0, 1, 0, 1], [-r0y, r0x, -r1y, r1x]], float)


MOMENT_LIMITS = {
    "grasp": LIMITS,
    "grasp_margins_effort": GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                                        tangential_margin=(0.5, 1.0), normal_margin=(0.3, 0.2),
                                        effort_limits=[70.0, 70.0, 70.0, 70.0]),
}


@pytest.mark.parametrize("name", sorted(MOMENT_LIMITS))
def test_moment_balance_fast_path_equals_clarabel(name):
    """With the moment row (G f = w_d, 3 equalities) the fast path's 1-D QP
    along the squeeze (fast_qp.LineQP) gives Clarabel's forces to 1e-9 on
    random turned problems, both certified to 1e-9 by the one certificate
    (general Aeq = G), both with G f = w_d; infeasible steps are relaxed by
    both (the fast path hands them over)."""
    limits = MOMENT_LIMITS[name]
    fast = EnergyQP(limits, PAPER_J, solver="active_set", moment_balance=True)
    ref = EnergyQP(limits, PAPER_J, solver="clarabel", moment_balance=True)
    osqp = EnergyQP(limits, PAPER_J, solver="osqp", moment_balance=True)
    compared = infeasible = bound = 0
    for f_d, tau_prime, grasp, m_d in rotated_problems(200, 11):
        a = fast.solve(f_d, tau_prime, grasp=grasp, m_d=m_d)
        d = ref.solve(f_d, tau_prime, grasp=grasp, m_d=m_d)
        if not d.feasible:
            infeasible += 1
            assert not a.feasible and a.method == "relaxed"
            continue
        assert a.method == "line" and a.certified and d.certified
        # both at rounding (measured <= 9.4e-15); the forces to the 1e-9 target
        assert a.certificate.residual <= 1e-13 and d.certificate.residual <= 1e-13
        scale = 1 + max(np.abs(d.f).max(), np.abs(f_d).max())
        assert np.abs(a.f - d.f).max() <= 1e-9 * scale
        o = osqp.solve(f_d, tau_prime, grasp=grasp, m_d=m_d)
        assert o.certified and np.abs(o.f - d.f).max() <= 1e-9 * scale
        G = grasp_G(grasp)
        np.testing.assert_allclose(G @ a.f, np.r_[f_d, m_d], rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a.y_eq, d.y_eq, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(a.y, d.y, rtol=0, atol=1e-8 * scale)
        bound += np.count_nonzero(a.side) > 0
        compared += 1
    # Measured: 200 / 200 and 125 / 200 feasible, a row bound on each.
    assert compared >= 110 and bound >= 0.95 * compared
    if name == "grasp_margins_effort":
        assert infeasible >= 50


def test_moment_perturbation_moves_the_cost_by_its_dual():
    """d(optimal cost)/d m_d = y_eq[2] (Drake's convention): the central
    difference (cost(m_d + h) - cost(m_d - h)) / 2h over the fast path and
    over Clarabel equals the dual, to 1e-9 relative (measured 1.5e-11:
    the cost is quadratic in m_d on an active set, so the central
    difference is exact but for rounding)."""
    h = 1e-4
    checked = 0
    for solver in ("active_set", "clarabel"):
        qp = EnergyQP(LIMITS, PAPER_J, solver=solver, moment_balance=True)
        for f_d, tau_prime, grasp, m_d in rotated_problems(40, 12):
            base = qp.solve(f_d, tau_prime, grasp=grasp, m_d=m_d)
            up, down = (qp.solve(f_d, tau_prime, grasp=grasp, m_d=m_d + s * h) for s in (1, -1))
            assert base.certified and up.certified and down.certified
            slope = (up.cost - down.cost) / (2 * h)
            assert abs(slope - base.y_eq[2]) <= 1e-9 * max(1.0, abs(base.y_eq[2]))
            checked += abs(base.y_eq[2]) > 1.0
    assert checked == 80             # every moment dual is > 1 N


@pytest.mark.parametrize("moment_balance", [True, False])
def test_turned_friction_cones_hold_at_the_optimum(moment_balance):
    """Each f_i lies in the cone of half-angle atan(mu_eff) around its
    face's normal n_i, with the margins: n_i . f_i >= N_min and |t . f_i|
    <= mu_eff n_i . f_i - delta_i, the grasp rows written in the turned
    frame (with and without the moment row). Many optima lie outside the
    world-frame cones, which the level rows would have imposed."""
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                         tangential_margin=(0.5, 1.0))
    mu = limits.mu_eff
    outside_level = 0
    for solver in ("active_set", "clarabel"):
        qp = EnergyQP(limits, PAPER_J, solver=solver, moment_balance=moment_balance)
        for f_d, tau_prime, grasp, m_d in rotated_problems(150, 13):
            d = qp.solve(f_d, tau_prime, grasp=grasp, m_d=m_d)
            assert d.feasible and d.certified
            theta = grasp[4]
            n0 = np.array([np.cos(theta), np.sin(theta)])
            t = np.array([-np.sin(theta), np.cos(theta)])
            tol = 1e-9 * (1 + np.abs(d.f).max())
            for f_i, n_i, delta in ((d.f[:2], n0, 0.5), (d.f[2:], -n0, 1.0)):
                normal, tangential = f_i @ n_i, f_i @ t
                assert normal >= 1.0 - tol
                assert abs(tangential) <= mu * normal - delta + tol
                angle = np.arctan2(abs(tangential), normal)
                assert angle <= np.arctan(mu) + 1e-9
            f0, f1 = d.f[:2], d.f[2:]
            outside_level += abs(f0[1]) > mu * f0[0] or abs(f1[1]) > -mu * f1[0]
    assert outside_level >= 200      # measured 236 (moment row) and 272 of 300


def test_turned_rows_without_moment_balance_fast_path_equals_clarabel():
    """The paper's equality on a turned box: ActiveSetQP takes the turned
    rows per call (no precomputed inverses) and gives Clarabel's forces to
    1e-9, both certified to rounding."""
    fast = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    ref = EnergyQP(LIMITS, PAPER_J, solver="clarabel")
    for f_d, tau_prime, grasp, _ in rotated_problems(200, 14):
        step = fast.step_data(f_d, tau_prime, grasp=grasp)
        assert step[4] is not None and step[5] is None       # turned rows A, Aeq = [I I]
        a = fast.solve(f_d, tau_prime, grasp=grasp)
        d = ref.solve(f_d, tau_prime, grasp=grasp)
        # both at rounding (measured <= 2.4e-15); the forces to the 1e-9 target
        assert a.method == "active_set" and a.certificate.residual <= 1e-13
        assert d.certified and d.certificate.residual <= 1e-13
        scale = 1 + max(np.abs(d.f).max(), np.abs(f_d).max())
        assert np.abs(a.f - d.f).max() <= 1e-9 * scale


def test_level_box_without_moment_balance_is_the_papers_path_bit_for_bit():
    """theta = 0 exactly without the moment balance: the step uses the
    precomputed rows (A = None), whatever the lever arms and m_d, and gives
    the same bits as a solve without any geometry; the per-call rows path
    given the same rows gives the same bits too."""
    qp = EnergyQP(LIMITS, PAPER_J, solver="active_set")
    for f_d, tau_prime in random_problems(100, 15):
        step = qp.step_data(f_d, tau_prime, grasp=[-0.09, 0.004, 0.1, -0.003, 0.0], m_d=0.7)
        assert step[4] is None and step[5] is None           # A = qp.A, Aeq = [I I]
        assert step == qp.step_data(f_d, tau_prime)
        a = qp._fast.solve(*step[:4])
        b = qp._fast.solve(*step[:4], None, qp.A.tolist())
        assert a == b


def test_distributor_with_moment_balance_equals_the_qp():
    """The leaf with m_d and grasp in its packed input gives the QP's own
    solve bit for bit; without the moment balance m_d is not read."""
    for moment_balance in (True, False):
        qp = EnergyQP(LIMITS, PAPER_J, solver="active_set", moment_balance=moment_balance)
        system = LoadDistribution(qp, release_rate=200.0)
        leaf = system.leaf
        for f_d, tau_prime, grasp, m_d in rotated_problems(50, 16):
            previous = np.r_[20.0, 0.0, -20.0, 0.0, np.zeros(10), 0.0]   # code 0: none active
            outs = []
            for moment in (m_d, m_d + 0.5):
                context = leaf.CreateDefaultContext()
                leaf.get_input_port().FixValue(context,
                                               np.r_[f_d, moment, tau_prime, grasp, previous])
                outs.append(leaf.get_output_port().Eval(context).copy())
            # The previous forces' squeeze in this step's face frames.
            squeeze = 20.0 * math.cos(grasp[4]) - 0.2
            d = qp.solve(f_d, tau_prime, min_normal=(squeeze, squeeze), grasp=grasp, m_d=m_d,
                         warm_side=np.zeros(len(qp.row_names)))
            np.testing.assert_array_equal(outs[0][:4], d.f)
            parts = split_certificate(outs[0][4:])
            np.testing.assert_array_equal(parts["kkt"], [d.certificate.residual, *d.certificate])
            np.testing.assert_array_equal(parts["active_set"], d.active_set)
            if moment_balance:
                assert not np.array_equal(outs[0][:4], outs[1][:4])
            else:
                np.testing.assert_array_equal(outs[0], outs[1])
        # The diagram's inputs.
        context = fixed_context(system, [2.0, G], [3 * G, 0, 3 * G, 0], m_d=0.1,
                         grasp=[-0.09, 0.0, 0.09, 0.0, 0.2])
        assert system.solution(context)["status"][1] == 1


def test_moment_the_friction_cannot_give_is_relaxed():
    """mu = 0 leaves no tangential force, so contacts level with the centre
    can give no moment: m_d != 0 is infeasible, the fast path hands it to
    the relaxed program, which keeps G f = w_d and is flagged."""
    qp = EnergyQP(GraspLimits(mu=0.0, min_normal_force=1.0), PAPER_J, solver="active_set",
                  moment_balance=True)
    grasp = [-0.09, 0.0, 0.09, 0.0, 0.0]
    ok = qp.solve([0.0, 0.0], [3 * G, 0, 3 * G, 0], grasp=grasp, m_d=0.0)
    assert ok.feasible and ok.certified and ok.method == "line"
    d = qp.solve([0.0, 0.0], [3 * G, 0, 3 * G, 0], grasp=grasp, m_d=0.3)
    assert not d.feasible and not d.certified and d.method == "relaxed"
    assert np.isnan(d.certificate.residual)
    np.testing.assert_allclose(grasp_G(grasp) @ d.f, [0.0, 0.0, 0.3], rtol=0, atol=1e-7)
    with pytest.raises(NonFiniteInput, match="m_d"):
        qp.solve([0.0, 0.0], [3 * G, 0, 3 * G, 0], grasp=grasp, m_d=np.nan)
