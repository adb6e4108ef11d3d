"""ActiveSetQP (control/fast_qp.py) against EnergyQP's certified Clarabel
solves, on the distributor's real rows (grasp rows, with and without the
friction rows, with and without effort rows)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from arms import PAPER_J
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits, grasp_rows, joint_map

J_BLOCK = joint_map(PAPER_J).T
from dualarm_drake.controller.distribution.fast_qp import ActiveSetQP, Solution

BASE = dict(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0)
AEQ = np.hstack([np.eye(2), np.eye(2)])
#: Agreement with the reference, relative to 1 + max(|b|, |beq|, |f|).
MATCH = 1e-9
#: ActiveSetQP's own certificate.
CERTIFIED = 1e-10

#: name -> (limits, separate cost tau'). With the cost's tau' equal to the
#: bounds' tau' the energy optimum keeps the joint torques small, so the
#: effort rows bind almost only where the problem is infeasible; an
#: independent cost tau' (the paper's eq. 46) makes them bind, upper bounds
#: included.
CONFIGS = {
    "grasp": (GraspLimits(**BASE), False),
    "no_friction": (GraspLimits(**BASE, friction_constraints=False), False),
    "grasp_effort": (GraspLimits(**BASE, effort_limits=[60.0] * 4), False),
    "grasp_effort_cost": (GraspLimits(**BASE, effort_limits=[45.0] * 4), True),
    "no_friction_effort_cost": (GraspLimits(**BASE, friction_constraints=False,
                                            effort_limits=[30.0] * 4), True),
}


def scale_of(b, beq, f):
    return 1.0 + max(np.max(np.abs(b)), np.max(np.abs(beq)), np.max(np.abs(f)))


def draw(rng, separate_cost):
    f_d = rng.uniform(-50, 50, 2)
    tau_prime = rng.uniform(-20, 20, 4)
    cost_tau = rng.uniform(-50, 50, 4) if separate_cost else None
    return f_d, tau_prime, cost_tau


def licq(A, lb, ub, f, scale):
    """Whether the rows at a bound at f (gap <= 1e-9 scale), stacked on
    Aeq, are linearly independent: then y_eq, y and the active sides are
    unique. Where they are not (a degenerate vertex, e.g. h3 and h4 with
    f_dx = 0) only f is unique."""
    Af = A @ f
    at_bound = (np.abs(Af - lb) <= 1e-9 * scale) | (np.abs(ub - Af) <= 1e-9 * scale)
    G = np.vstack([AEQ, A[at_bound]])
    return G.shape[0] <= 4 and np.linalg.matrix_rank(G, tol=1e-9) == G.shape[0]


def test_rows_are_the_distributors():
    A, lb, ub, names = grasp_rows(GraspLimits(**BASE))
    assert A.shape == (6, 4) and names[0] == "h3"
    qp = EnergyQP(CONFIGS["grasp_effort"][0], PAPER_J)
    assert qp.A.shape == (10, 4)
    assert ActiveSetQP(qp.A).A == tuple(tuple(r) for r in qp.A.tolist())


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_matches_certified_clarabel(name):
    limits, separate_cost = CONFIGS[name]
    # kkt_tolerance far below Clarabel's own accuracy: the reference is the
    # KKT solve on Clarabel's active set, exact to rounding.
    ref = EnergyQP(limits, PAPER_J, solver="clarabel", kkt_tolerance=1e-12)
    fast = ActiveSetQP(ref.A)
    rng = np.random.default_rng(sum(map(ord, name)))
    compared = unique = infeasible = 0
    sides_seen, upper_seen = set(), 0
    warm = None
    for _ in range(500):
        f_d, tau_prime, cost_tau = draw(rng, separate_cost)
        Q, b, Aeq, beq, A, lb, ub = ref.problem(f_d, tau_prime, cost_tau_prime=cost_tau)
        out = fast.solve(b, beq, lb, ub, warm)  # warm from the previous draw
        warm = None if out is None else out.side
        try:
            d = ref.solve(f_d, tau_prime, cost_tau_prime=cost_tau)
        except RuntimeError:                    # Clarabel gave up: no reference
            assert out is None or out.certificate.residual <= CERTIFIED
            continue
        if not d.feasible:
            infeasible += 1
            assert out is None, f"infeasible problem solved: f_d={f_d}, tau'={tau_prime}"
            continue
        assert out is not None, f"not certified: f_d={f_d}, tau'={tau_prime}"
        f, y_eq, y, side, cert, _ = out
        assert all(type(v) is float for v in f + y_eq + y + list(cert))
        assert all(type(s) is int and s in (-1, 0, 1) for s in side)
        f, y_eq, y, side = map(np.array, (f, y_eq, y, side))
        assert cert.residual <= CERTIFIED
        # The residuals, recomputed from their definitions in numpy (an
        # independent check of kkt.kkt_certificate, which both paths use).
        scale = scale_of(b, beq, f)
        Af = A @ f
        stat = np.max(np.abs(f + b - Aeq.T @ y_eq - A.T @ y)) / scale
        primal = max(np.max(np.abs(Aeq @ f - beq)), np.max(lb - Af), np.max(Af - ub), 0) / scale
        assert cert.stationarity == pytest.approx(stat, rel=1e-6, abs=1e-15)
        assert cert.primal == pytest.approx(primal, rel=1e-6, abs=1e-15)
        assert np.all(y[side > 0] >= 0) and np.all(y[side < 0] <= 0)
        assert np.max(np.abs(y * np.where(side > 0, Af - lb, np.where(side < 0, ub - Af, 0))),
                      initial=0) / scale ** 2 == pytest.approx(cert.complementarity, abs=1e-15)
        assert d.certificate.residual <= 1e-11, "the reference is not exact"
        scale = scale_of(b, beq, d.f)
        assert np.max(np.abs(f - d.f)) <= MATCH * scale
        compared += 1
        if licq(A, lb, ub, d.f, scale):
            unique += 1
            assert np.max(np.abs(y_eq - d.y_eq)) <= MATCH * scale
            assert np.max(np.abs(y - d.y)) <= MATCH * scale
            strict = np.abs(d.y) > 1e-9 * scale      # the row is strictly active
            assert np.array_equal(side[strict], d.side[strict])
            # Off the working set the multiplier is exactly zero.
            assert np.all(y[side == 0] == 0.0)
        sides_seen.add(tuple(side))
        upper_seen += bool(np.any(side < 0))
    assert compared >= 150 and unique >= 0.95 * compared
    assert len(sides_seen) >= 3
    if name.endswith("_cost"):
        assert upper_seen >= 5 and infeasible >= 10


def test_degenerate_vertex_h3_h4():
    """f_dx = 0 puts h3 (f_d0x >= N) and h4 (-f_d1x >= N) on the same line;
    with |f_dy| small (no friction need) the squeeze is often what binds,
    both rows are active and only y3 + y4 is unique. f must still match and
    the solution must certify."""
    limits = GraspLimits(**BASE)
    ref = EnergyQP(limits, PAPER_J, solver="clarabel", kkt_tolerance=1e-12)
    fast = ActiveSetQP(ref.A)
    rng = np.random.default_rng(7)
    degenerate = 0
    for _ in range(60):
        f_d = np.array([0.0, rng.uniform(-0.5, 0.5)])
        tau_prime = rng.uniform(-20, 20, 4)
        Q, b, Aeq, beq, A, lb, ub = ref.problem(f_d, tau_prime)
        out = fast.solve(b, beq, lb, ub)
        d = ref.solve(f_d, tau_prime)
        assert out is not None and out.certificate.residual <= CERTIFIED
        f, y_eq, y, side = map(np.asarray, out[:4])
        scale = scale_of(b, beq, f)
        degenerate += not licq(A, lb, ub, f, scale)
        # Clarabel is not polished on a dependent active set: good to its
        # own tolerance, not to rounding.
        assert np.max(np.abs(f - d.f)) <= 1e-6 * scale
        assert y[0] + y[1] == pytest.approx(d.y[0] + d.y[1], abs=1e-6 * scale)
        assert np.max(np.abs(y[2:] - d.y[2:])) <= 1e-6 * scale
        assert np.count_nonzero(side[:2]) <= 1       # a working set stays independent
    assert degenerate >= 10


@pytest.mark.parametrize("f_dy", [1.0, -3.0, 25.0])
def test_infeasible_returns_none(f_dy):
    """mu = 0: h5-h8 force f_d0y = f_d1y = 0, so f_d0y + f_d1y = f_dy != 0
    cannot hold."""
    A, lb, ub, _ = grasp_rows(GraspLimits(mu=0.0, min_normal_force=1.0))
    fast = ActiveSetQP(A)
    rng = np.random.default_rng(3)
    for _ in range(20):
        b = J_BLOCK @ rng.uniform(-20, 20, 4)
        for warm in (None, [1, 0, 1, 0, 0, 1], [0, 0, 0, 0, 0, 0]):
            assert fast.solve(b, [rng.uniform(-50, 50), f_dy], lb, ub, warm_side=warm) is None
    # f_dy = 0 is feasible (and degenerate: all four friction rows active);
    # the failures before leave nothing behind: the same as a fresh solver.
    b = J_BLOCK @ rng.uniform(-20, 20, 4)
    out = fast.solve(b, [10.0, 0.0], lb, ub)
    assert out == ActiveSetQP(A).solve(b, [10.0, 0.0], lb, ub)
    assert out is not None and out.certificate.residual <= CERTIFIED
    assert out.f[1] == pytest.approx(0.0, abs=1e-12) and out.f[3] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", ["grasp", "grasp_effort_cost"])
def test_warm_start_is_one_kkt_solve(name):
    limits, separate_cost = CONFIGS[name]
    ref = EnergyQP(limits, PAPER_J)
    rng = np.random.default_rng(11)
    solved = 0
    fast = ActiveSetQP(ref.A)
    for _ in range(100):
        f_d, tau_prime, cost_tau = draw(rng, separate_cost)
        _, b, _, beq, _, lb, ub = ref.problem(f_d, tau_prime, cost_tau_prime=cost_tau)
        first = fast.solve(b, beq, lb, ub)      # cold: no memory of the last draw
        if first is None:
            continue
        solved += 1
        assert first == ActiveSetQP(ref.A).solve(b, beq, lb, ub)
        # Warm started from its own active set: one KKT solve, the same
        # answer bit for bit (the order of the rows does not matter).
        again = fast.solve(b, beq, lb, ub, warm_side=first.side)
        assert again.iterations == 1 and again[:5] == first[:5]
        assert first.iterations >= 1 + (sum(map(abs, first.side)) > 0)
        # A wrong warm start costs iterations, never the answer.
        wrong = rng.integers(-1, 2, len(lb)).tolist()
        other = fast.solve(b, beq, lb, ub, warm_side=wrong)
        assert other is not None and other.iterations <= fast.max_iterations
        assert np.allclose(other.f, first.f, rtol=0, atol=1e-12 * scale_of(b, beq, first.f))
    assert solved >= 30


def test_small_trajectory_mostly_one_solve():
    """Along a smooth path of f_d the active set rarely changes."""
    ref = EnergyQP(GraspLimits(**BASE), PAPER_J)
    fast = ActiveSetQP(ref.A)
    ones, warm = 0, None
    ts = np.linspace(0.0, 2 * np.pi, 400)
    for t in ts:
        _, b, _, beq, _, lb, ub = ref.problem([40 * np.cos(t), 40 * np.sin(t)],
                                              10 * np.sin(t + np.arange(4)))
        out = fast.solve(b, beq, lb, ub, warm)
        assert isinstance(out, Solution)
        ones += out.iterations == 1
        warm = out.side
    assert ones >= 0.9 * len(ts)


def test_general_rows_two_sided_bounds():
    """Random rows with finite lower and upper bounds (any direction in the
    plane of f_0, both sides active) against Clarabel on the same program."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        m = 8
        A = rng.normal(size=(m, 4))
        center = rng.normal(size=4) * 5
        width = rng.uniform(0.5, 5.0, m)
        lb, ub = A @ center - width, A @ center + width
        lb[rng.random(m) < 0.2] = -np.inf
        beq = AEQ @ center
        b = rng.normal(size=4) * 20
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(4)
        prog.AddQuadraticCost(np.eye(4), b, x, is_convex=True)
        prog.AddLinearEqualityConstraint(AEQ, beq, x)
        prog.AddLinearConstraint(A, lb, ub, x)
        result = ClarabelSolver().Solve(prog)
        assert result.is_success()       # feasible: center meets every row
        out = ActiveSetQP(A).solve(b, beq, lb, ub)
        assert out is not None and out.certificate.residual <= CERTIFIED
        f = np.array(out.f)
        assert np.max(np.abs(f - result.GetSolution(x))) <= 1e-6 * scale_of(b, beq, f)
        checked += 1
    assert checked == 60


def test_input_checks():
    with pytest.raises(ValueError):
        ActiveSetQP([[1.0, 0.0, 0.0]])


def test_the_metric_active_set_equals_clarabel_with_a_hessian_not_I():
    """With Q = blockdiag(J_i J_i^T) != I (J_i the revolute arms' contact
    Jacobians along revolute_ramp's path, effort rows on), the fast path
    (MetricActiveSetQP, warm started along the path as the distributor
    runs it) returns Clarabel's forces to 1e-9 relative, certified, on at
    least 95 % of the steps (measured 100 %)."""
    from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits
    from dualarm_drake.controller.distribution.fast_qp import MetricActiveSetQP
    from dualarm_drake.robot.planar_chain import PlanarChain
    chains = (PlanarChain((-0.3, 0.15), 0.0, (0.5, 0.45), 1.0, 0.02, 1.0),
              PlanarChain((0.6, 0.15), np.pi, (0.5, 0.45), 1.0, 0.02, -1.0))
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                         effort_limits=[40.0, 40.0, 40.0, 40.0], tangential_margin=(3.0, 3.0))
    J0 = tuple(c.contact_jacobian(c.joint_positions([-0.12, 0.0] if i == 0 else [0.12, 0.0]))
               for i, c in enumerate(chains))
    qp = EnergyQP(limits, J0, varying_jacobians=True, solver="active_set")
    clarabel = EnergyQP(limits, J0, varying_jacobians=True, solver="clarabel")
    metric = MetricActiveSetQP(tol=1e-8)
    rng = np.random.default_rng(2)
    side, served, n = None, 0, 0
    for s in np.linspace(0.0, 1.0, 200):
        box = np.array([0.3 * s, 0.3 * s])
        J = np.concatenate([np.ravel(c.contact_jacobian(c.joint_positions(
            box + ([-0.12, 0.0] if i == 0 else [0.12, 0.0])))) for i, c in enumerate(chains)])
        f_d = np.array([0.5, 9.81]) + rng.normal(0, 2, 2)
        tau = rng.uniform(-3, 3, 4)
        step = qp.step_data(f_d, tau, jacobians=J)
        found = metric.solve(step[0], step[1], step[2], step[3], step[4], step[6], side)
        c = clarabel.solve(f_d, tau, jacobians=J)
        assert c.certified
        n += 1
        if found is None:
            side = None
            continue
        served += 1
        side = found.side
        assert found.certificate.residual <= 1e-9
        np.testing.assert_allclose(found.f, c.f, rtol=0, atol=1e-9 * (1 + np.abs(c.f).max()))
    assert served >= 0.95 * n, (served, n)
