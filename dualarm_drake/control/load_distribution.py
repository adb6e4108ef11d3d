"""The load distributor: the energy QP of section 5 with the grasp
constraints of section 3, solved every control step and certified by its
KKT conditions."""

from __future__ import annotations

import dataclasses
import math
import time
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.solvers import (ClarabelSolver, MathematicalProgram, OsqpSolver,
                             SolutionResult, SolverOptions)
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from dualarm_drake.control.fast_qp import ActiveSetQP
from dualarm_drake.control.kkt import (Certificate, detect_active,
                                       kkt_certificate, solve_on_active_set)
from dualarm_drake.plant.model import J

#: Names of the grasp rows, in the paper's numbering (eqs 52-57).
GRASP_ROWS = ("h3", "h4", "h5", "h6", "h7", "h8")
#: Names of the optional joint-force rows.
EFFORT_ROWS = ("tau01", "tau02", "tau11", "tau12")
SOLVERS = ("clarabel", "osqp", "active_set")
_INFEASIBLE = (SolutionResult.kInfeasibleConstraints, SolutionResult.kInfeasibleOrUnbounded)


class NonFiniteInput(ArithmeticError):
    """The distributor was asked to split a NaN or infinite force."""


@dataclasses.dataclass
class GraspLimits:
    """The grasp margin and actuator limits the distributor enforces.

    Args:
        mu: friction coefficient the controller believes in.
        friction_safety_factor: the QP uses mu / friction_safety_factor.
        min_normal_force: each fingertip presses with at least this [N].
        friction_constraints: include h5-h8 (false: the paper's simplified
            problem of eqs 64-81).
        effort_limits: |tau_act| bound per joint [tau01, tau02, tau11,
            tau12], or None.
        tangential_margin: [delta_0, delta_1] [N]: the friction rows keep
            this much tangential capacity in reserve, mu f_n - |f_t| >=
            delta_i, for tangential loads the controller cannot see (the
            arms' own model errors, joint friction).
        normal_margin: [n_0, n_1] [N] added to min_normal_force on each
            contact row: the normal force a perturbation of the object's
            acceleration can take from fingertip i (uncertainty.
            normal_margin).
    """

    mu: float
    friction_safety_factor: float = 1.0
    min_normal_force: float = 0.0
    friction_constraints: bool = True
    effort_limits: typing.Optional[typing.Sequence[float]] = None
    tangential_margin: typing.Sequence[float] = (0.0, 0.0)
    normal_margin: typing.Sequence[float] = (0.0, 0.0)

    @property
    def mu_eff(self) -> float:
        return self.mu / self.friction_safety_factor


def grasp_rows(limits: GraspLimits):
    """(A, lb, ub, names) of the constant grasp rows lb <= A f <= ub.

    h3: f_d0x >= N_min + n_0           (contact, eq 19/21)
    h4: -f_d1x >= N_min + n_1          (contact, eq 20/22)
    h5: mu f_d0x + f_d0y >= delta_0    (friction, eq 25)
    h6: mu f_d0x - f_d0y >= delta_0    (eq 26)
    h7: -mu f_d1x + f_d1y >= delta_1   (eq 27)
    h8: -mu f_d1x - f_d1y >= delta_1   (eq 28)

    with mu = limits.mu_eff, n = limits.normal_margin and delta =
    limits.tangential_margin (N_min = n = delta = 0 in the paper).
    """
    mu, n = limits.mu_eff, limits.min_normal_force
    d0, d1 = limits.tangential_margin
    A = np.array([[1, 0, 0, 0], [0, 0, -1, 0],
                  [mu, 1, 0, 0], [mu, -1, 0, 0],
                  [0, 0, -mu, 1], [0, 0, -mu, -1]], dtype=float)
    n0, n1 = limits.normal_margin
    lb = np.array([n + n0, n + n1, d0, d0, d1, d1], dtype=float)
    names = list(GRASP_ROWS)
    if not limits.friction_constraints:
        A, lb, names = A[:2], lb[:2], names[:2]
    return A, lb, np.full(len(lb), np.inf), names


#: tau_act = tau' + JT f, JT = blockdiag(J0^T, J1^T).
JT = np.block([[J[0].T, np.zeros((2, 2))], [np.zeros((2, 2)), J[1].T]])
#: b = [J0 tau'_0; J1 tau'_1] = JT^T tau'.
J_BLOCK = JT.T


@dataclasses.dataclass
class Distribution:
    """One solve's result: the forces, their multipliers and certificate."""

    f: np.ndarray          # [f_d0x, f_d0y, f_d1x, f_d1y]
    y_eq: np.ndarray       # multipliers of f_d0 + f_d1 = f_d (h1, h2)
    y: np.ndarray          # multipliers of the inequality rows
    side: np.ndarray       # +1 lower bound active, -1 upper, 0 inactive
    certificate: Certificate
    feasible: bool         # the grasp constraints can all be met
    certified: bool        # KKT residual <= tolerance
    refined: bool          # the certificate needed the active-set refinement
    method: str            # which solver produced f
    cost: float            # 1/2 |f + b|^2 - 1/2 |b|^2 = 1/2 f^T f + b^T f
    row_names: typing.List[str]
    f_d: np.ndarray        # the distributed force
    outputs: typing.Optional[dict] = None  # LoadDistributor's port values

    @property
    def case_id(self) -> int:
        """The paper's case: bit j set where h_(j+3) is active (0..63)."""
        return case_id(self.row_names, self.side.tolist())


def case_id(row_names, side) -> int:
    """The paper's case of an active set: bit j set where h_(j+3) is active."""
    return sum(1 << GRASP_ROWS.index(name)
               for name, s in zip(row_names, side) if name in GRASP_ROWS and s != 0)


class EnergyQP:
    """The distributor's optimisation, posed in the per-arm forces:

        minimise   E = 1/2 sum_i |tau_act,i|^2 = 1/2 sum_i |f_di + J_i tau'_i|^2
        over       f = [f_d0; f_d1]
        subject to f_d0 + f_d1 = f_d                      (h1, h2; eqs 13-14)
                   grasp_rows(limits)                     (h3-h8; eqs 21-28)
                   |tau'_i + J_i^T f_di| <= effort limit  (optional)

    (J_i orthogonal turns eq. 38 into a projection, strictly convex in f for
    every f_d, so the paper's "special case" f_dx f_dy = 0 needs nothing
    special; docs/theory.md §8.) One MathematicalProgram is built at
    construction; each solve only updates the cost's linear term, the
    equality's right-hand side and the effort rows' bounds.

    Solvers: "clarabel" and "osqp" solve the MathematicalProgram; the
    result's KKT certificate (Drake duals) is checked and, if it misses the
    tolerance, the KKT equations are solved on the detected active set and
    checked again. "active_set" solves the KKT equations directly
    (fast_qp.ActiveSetQP: warm started from the previous step's active set,
    in the order of Goldfarb and Idnani's dual method, which the paper
    cites, in pure Python floats: a few microseconds), returns only
    solutions whose own certificate meets the tolerance, and hands every
    step it cannot certify (infeasible data included) to the
    MathematicalProgram and Clarabel.

    When the constraints cannot all hold, a relaxed program (a slack on
    every inequality row, penalised by weight * |slack|^2) gives the
    least-violating distribution, flagged infeasible.
    """

    def __init__(self, limits: GraspLimits, *, solver: str = "clarabel",
                 kkt_tolerance: float = 1e-8, infeasible_weight: float = 1e6):
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}: must be one of {SOLVERS}")
        self.limits = limits
        self.solver_name = solver
        self.tol = float(kkt_tolerance)
        A, lb, ub, names = grasp_rows(limits)
        if limits.effort_limits is not None:
            lim = np.asarray(limits.effort_limits, float)
            A = np.vstack([A, JT])
            lb = np.concatenate([lb, -lim])
            ub = np.concatenate([ub, lim])
            names = names + list(EFFORT_ROWS)
        self.A, self._lb0, self._ub0, self.row_names = A, lb, ub, names
        self.n_grasp = len(names) - (4 if limits.effort_limits is not None else 0)
        self.Q = np.eye(4)
        self.Aeq = np.hstack([np.eye(2), np.eye(2)])

        self.prog = MathematicalProgram()
        f = self.prog.NewContinuousVariables(4, "f")
        self._f = f
        self._cost = self.prog.AddQuadraticCost(self.Q, np.zeros(4), f, is_convex=True)
        self._eq = self.prog.AddLinearEqualityConstraint(self.Aeq, np.zeros(2), f)
        self._ineq = self.prog.AddLinearConstraint(A, lb, ub, f)
        if solver == "osqp":
            self._solver = OsqpSolver()
            self._options_retry = None
            self._options = SolverOptions()
            for key, v in (("eps_abs", 1e-12), ("eps_rel", 1e-12),
                           ("max_iter", 200000), ("polishing", 1)):
                self._options.SetOption(OsqpSolver.id(), key, v)
        else:
            self._solver = ClarabelSolver()
            self._options_retry = SolverOptions()
            self._options = SolverOptions()
            for key, v in (("tol_gap_abs", 1e-12), ("tol_gap_rel", 1e-12),
                           ("tol_feas", 1e-12), ("tol_ktratio", 1e-10)):
                self._options.SetOption(ClarabelSolver.id(), key, v)
        self._fast = ActiveSetQP(A, tol=self.tol) if solver == "active_set" else None
        self._J_rows = J_BLOCK.tolist()
        self._lb_list, self._ub_list = lb.tolist(), ub.tolist()
        self._relaxed = None
        self._weight = infeasible_weight

    # -------------------------------------------------------------- data
    def bounds(self, tau_prime, min_normal=None):
        """Row bounds: the effort rows shift with tau'; min_normal (2), when
        given, raises the contact rows' lower bounds h3, h4."""
        lb, ub = self._lb0.copy(), self._ub0.copy()
        if min_normal is not None:
            lb[0] = max(lb[0], min_normal[0])
            lb[1] = max(lb[1], min_normal[1])
        if self.limits.effort_limits is not None:
            lb[self.n_grasp:] -= tau_prime
            ub[self.n_grasp:] -= tau_prime
        return lb, ub

    def problem(self, f_d, tau_prime, min_normal=None):
        """(Q, b, Aeq, beq, A, lb, ub) of this step."""
        b = J_BLOCK @ np.asarray(tau_prime, float)
        lb, ub = self.bounds(tau_prime, min_normal)
        return self.Q, b, self.Aeq, np.asarray(f_d, float), self.A, lb, ub

    # ------------------------------------------------------------ solving
    def solve(self, f_d, tau_prime, cost_tau_prime=None, min_normal=None) -> Distribution:
        """Distributes f_d. tau_prime (4) sets the effort rows; the cost's
        tau' is cost_tau_prime if given (the paper's eq. 46), else tau_prime;
        min_normal (2) raises each fingertip's minimum normal force for this
        step (the squeeze release limit of LoadDistributor)."""
        fd = f_d if type(f_d) is list else [float(v) for v in f_d]
        tp = tau_prime if type(tau_prime) is list else [float(v) for v in tau_prime]
        # A sum of finite floats is finite unless it overflows; only then
        # (or for a NaN / inf) are the entries checked one by one.
        if not math.isfinite(fd[0] + fd[1] + tp[0] + tp[1] + tp[2] + tp[3]) \
                and not all(map(math.isfinite, fd + tp)):
            raise NonFiniteInput(f"LoadDistributor: non-finite input f_d = {fd}, tau' = {tp}")
        if self._fast is not None and cost_tau_prime is None:
            # The hot path, in plain floats: the same b, bounds and result
            # as problem() + solve_problem().
            t0, t1, t2, t3 = tp
            b = [r0 * t0 + r1 * t1 + r2 * t2 + r3 * t3 for r0, r1, r2, r3 in self._J_rows]
            lb, ub = self._lb_list[:], self._ub_list[:]
            if min_normal is not None:
                lb[0], lb[1] = max(lb[0], min_normal[0]), max(lb[1], min_normal[1])
            for r, t in zip(range(self.n_grasp, len(lb)), tp):
                lb[r] -= t
                ub[r] -= t
            found = self._fast.solve(b, fd, lb, ub)
            if found is not None:
                return self._fast_distribution(found, b, fd)
        Q, b, Aeq, beq, A, lb, ub = self.problem(f_d, tau_prime, min_normal)
        if cost_tau_prime is not None:
            b = J_BLOCK @ np.asarray(cost_tau_prime, float)
        return self.solve_problem((Q, b, Aeq, beq, A, lb, ub))

    def solve_problem(self, data) -> Distribution:
        """Solves explicit data (Q, b, Aeq, beq, A, lb, ub) as given by
        problem(), Q and A unchanged (e.g. with one bound moved)."""
        if self._fast is not None:
            Q, b, Aeq, beq, A, lb, ub = data
            found = self._fast.solve(b, beq, lb, ub)
            if found is not None:
                return self._fast_distribution(found, b, beq)
        return self._solve_program(data, method=("osqp" if self.solver_name == "osqp" else "clarabel"))

    def _fast_distribution(self, found, b, f_d) -> Distribution:
        f, y_eq, y, side, _ = found
        # One float array, sliced: f (4), y_eq (2), y (m), f_d (2); f_d may
        # come as numpy (solve_problem), the rest are lists.
        m = len(y)
        v = np.array([*f, *y_eq, *y, *(f_d.tolist() if hasattr(f_d, "tolist") else f_d)], float)
        return Distribution(
            f=v[:4], y_eq=v[4:6], y=v[6:6 + m], side=np.array(side), f_d=v[6 + m:],
            certificate=Certificate(*self._fast.certificate), feasible=True,
            certified=True, refined=False, method="active_set",
            cost=(0.5 * (f[0] * f[0] + f[1] * f[1] + f[2] * f[2] + f[3] * f[3])
                  + b[0] * f[0] + b[1] * f[1] + b[2] * f[2] + b[3] * f[3]),
            row_names=self.row_names)

    def _finish(self, data, f, y_eq, y, method, refined, feasible=True, side=None):
        Q, b, Aeq, beq, A, lb, ub = data
        cert = kkt_certificate(Q, b, Aeq, beq, A, lb, ub, f, y_eq, y)
        if side is None:
            side = detect_active(A, lb, ub, f, y, 1e-9 * (1 + np.max(np.abs(beq))))
        return Distribution(f=f, y_eq=y_eq, y=y, side=side, certificate=cert,
                            feasible=feasible, certified=cert.residual <= self.tol,
                            refined=refined, method=method,
                            cost=float(0.5 * f @ Q @ f + b @ f), row_names=self.row_names,
                            f_d=beq)

    def _solve_program(self, data, method) -> Distribution:
        Q, b, Aeq, beq, A, lb, ub = data
        self._cost.evaluator().UpdateCoefficients(Q, b)
        self._eq.evaluator().UpdateCoefficients(Aeq, beq)
        self._ineq.evaluator().set_bounds(lb, ub)
        result = self._solver.Solve(self.prog, None, self._options)
        status = result.get_solution_result()
        if not result.is_success() and status not in _INFEASIBLE and self._options_retry:
            # Tight tolerances can end in "insufficient progress" on a
            # problem the defaults solve; the polish below restores the
            # accuracy.
            result = self._solver.Solve(self.prog, None, self._options_retry)
            status = result.get_solution_result()
        if status in _INFEASIBLE:
            return self._solve_relaxed(data)
        if not result.is_success():
            raise RuntimeError(f"LoadDistributor: {method} failed ({status}) "
                               f"for f_d = {beq}, b = {b}")
        f = result.GetSolution(self._f)
        y_eq = result.GetDualSolution(self._eq)
        y = result.GetDualSolution(self._ineq)
        out = self._finish(data, f, y_eq, y, method, refined=False)
        # Polish: the KKT equations solved exactly on the detected active
        # set give the vertex the interior point approaches, to rounding.
        # Kept when it certifies at least as well; "refined" records that
        # the interior-point answer alone missed the tolerance.
        sol = solve_on_active_set(*data, out.side)
        if sol is not None:
            polished = self._finish(data, *sol, method, refined=not out.certified, side=out.side)
            if polished.certified and polished.certificate.residual <= out.certificate.residual:
                out = polished
        return out

    def _solve_relaxed(self, data) -> Distribution:
        """The least-violating distribution: slacks s_l, s_u >= 0 with
        lb - s_l <= A f <= ub + s_u, cost E + weight/2 |s|^2."""
        Q, b, Aeq, beq, A, lb, ub = data
        m = len(lb)
        if self._relaxed is None:
            prog = MathematicalProgram()
            f = prog.NewContinuousVariables(4, "f")
            s = prog.NewContinuousVariables(2 * m, "s")
            x = np.concatenate([f, s])
            Qr = np.zeros((4 + 2 * m, 4 + 2 * m))
            Qr[:4, :4] = Q
            Qr[4:, 4:] = self._weight * np.eye(2 * m)
            cost = prog.AddQuadraticCost(Qr, np.zeros(4 + 2 * m), x, is_convex=True)
            eq = prog.AddLinearEqualityConstraint(Aeq, beq, f)
            I = np.eye(m)
            low = prog.AddLinearConstraint(np.hstack([A, I, 0 * I]), lb, np.full(m, np.inf), x)
            up = prog.AddLinearConstraint(np.hstack([A, 0 * I, -I]), np.full(m, -np.inf), ub, x)
            prog.AddBoundingBoxConstraint(0, np.inf, s)
            self._relaxed = (prog, f, cost, eq, low, up, Qr)
        prog, f, cost, eq, low, up, Qr = self._relaxed
        cost.evaluator().UpdateCoefficients(Qr, np.concatenate([b, np.zeros(2 * m)]))
        eq.evaluator().UpdateCoefficients(Aeq, beq)
        low.evaluator().set_bounds(lb, np.full(m, np.inf))
        up.evaluator().set_bounds(np.full(m, -np.inf), ub)
        result = ClarabelSolver().Solve(prog)
        if not result.is_success():
            raise RuntimeError(f"LoadDistributor: relaxed QP failed "
                               f"({result.get_solution_result()}) for f_d = {beq}")
        fv = result.GetSolution(f)
        y = result.GetDualSolution(low) + result.GetDualSolution(up)
        out = self._finish(data, fv, result.GetDualSolution(eq), y, "relaxed",
                           refined=False, feasible=False)
        # The certificate is that of the relaxed problem, which is optimal.
        out.certificate = Certificate(0.0, 0.0, 0.0, 0.0)
        out.certified = False
        return out


def chi_defined(dx: float, dy: float, eps=1e-9):
    """[x, y]: is F = diag(f_d) invertible on that axis, |f_dj| > eps (1 + |f_d|)."""
    limit = eps * (1.0 + max(abs(dx), abs(dy)))
    return [abs(dx) > limit, abs(dy) > limit]


def chi_from_forces(f, f_d, internal_force, eps=1e-9):
    """chi = [l0x, l0y, l1x, l1y] of eqs (15)-(18), f_di = F chi_i + Phi_di
    with Phi_d0 = -Phi_d1 = internal_force. Where F = diag(f_d) is singular
    (|f_dj| <= eps (1 + |f_d|)) chi is not defined: NaN, and the matching
    entry of the returned mask is False. Plain floats in, lists out."""
    f0, f1, f2, f3 = (float(v) for v in f)
    dx, dy = (float(v) for v in f_d)
    px, py = (float(v) for v in internal_force)
    defined = chi_defined(dx, dy, eps)
    nan = math.nan
    chi = [(f0 - px) / dx if defined[0] else nan, (f1 - py) / dy if defined[1] else nan,
           (f2 + px) / dx if defined[0] else nan, (f3 + py) / dy if defined[1] else nan]
    return chi, defined


#: Layout of LoadDistributor's ``certificate`` output: (part, size) in order.
CERTIFICATE = (("kkt", 5), ("status", 6), ("active_set", len(GRASP_ROWS) + len(EFFORT_ROWS)))


def certificate_slices(offset: int = 0) -> typing.Dict[str, slice]:
    """Each part of the ``certificate`` vector, as slices (shifted by offset)."""
    out, start = {}, offset
    for name, size in CERTIFICATE:
        out[name] = slice(start, start + size)
        start += size
    return out


#: Layout of LoadDistributor's ``statistics`` output (run-long counters kept
#: in its Context, so none is lost to a coarse log period).
STATISTICS = ("steps", "infeasible_steps", "uncertified_steps", "refined_steps",
              "kkt_residual_max", "first_infeasible_time", "last_infeasible_time")


class LoadDistributor(LeafSystem):
    """Splits the object force f_d between the arms (sections 3-5).

    Inputs: ``f_d`` (2), ``tau_prime0`` and ``tau_prime1`` (2 each: tau'_i
    of eq 44, from ArmActuation).

    Outputs, all from one certified solve per control step (a cache entry):
      - ``f_d0``, ``f_d1``: each arm's share (eqs 17-18);
      - ``chi``: the load distribution vector of eq (15), NaN on an axis
        where F is singular (see ``chi_defined`` in ``certificate``);
      - ``certificate``: the solve's certificate in one vector (one port,
        so the logger costs one evaluation a step), laid out by
        CERTIFICATE (``split_certificate`` names its parts):
          kkt (5): [residual, stationarity, primal, dual, complementarity],
            relative (see kkt.Certificate);
          status (6): [feasible, certified, refined, case_id,
            chi_defined_x, chi_defined_y]; case_id is the paper's
            active-set case 0..63 over h3..h8;
          active_set (10): one entry per row h3..h8 then the effort rows
            tau01..tau12 (+1 lower bound active, -1 upper, 0 inactive or
            absent);
      - ``statistics``: run-long counters (STATISTICS), advanced every
        control period with the distribution that period applies.

    An infeasible step passes on the least-violating distribution with
    feasible = 0; a step whose certificate misses its tolerance has
    certified = 0. Neither is hidden: ``statistics`` counts them
    (kkt_residual_max is over the feasible steps, NaN before the first).

    Squeeze release limit. With ``release_rate`` r [N/s], the squeeze, the
    smaller normal force sigma = min(f_d0x, -f_d1x), may fall by at most
    r T per control period: h3, h4 read f_d0x >= max(N_min, sigma[k-1] -
    r T) and -f_d1x >= max(N_min, sigma[k-1] - r T), the previous step's
    forces kept as discrete state. Without it the QP's optimum drops the
    squeeze the instant the friction need does (e.g. at a corner of the
    path, where the TIRT's acceleration steps), and the released elastic
    contact rings through zero: the fingertip leaves the box. Rises are
    not limited, and the net push f_dx = f_d0x + f_d1x is free to change
    at once: limiting each normal force instead of the squeeze would
    ratchet both up whenever f_dx alternates (the "sign" mode's
    chatter).
    """

    N_ACTIVE = len(GRASP_ROWS) + len(EFFORT_ROWS)

    def __init__(self, qp: EnergyQP, *, internal_force=(0.0, 0.0), paper_g=None,
                 release_rate=None, period=1e-3, initial_forces=None):
        super().__init__()
        self.qp = qp
        self._phi = [float(v) for v in internal_force]
        self._paper_g = None if paper_g is None else np.concatenate(paper_g)
        self._release = None if release_rate is None else float(release_rate) * float(period)
        self._f_d = self.DeclareVectorInputPort("f_d", 2)
        self._tp0 = self.DeclareVectorInputPort("tau_prime0", 2)
        self._tp1 = self.DeclareVectorInputPort("tau_prime1", 2)
        f0 = np.zeros(4) if initial_forces is None else np.asarray(initial_forces, float)
        self._previous = self.DeclareDiscreteState(f0)
        stats = np.zeros(len(STATISTICS))
        stats[4:] = np.nan
        self._stats = self.DeclareDiscreteState(stats)
        prerequisites = {p.ticket() for p in (self._f_d, self._tp0, self._tp1)}
        if self._release is not None:
            prerequisites.add(self.discrete_state_ticket(self._previous))
        self._solution = self.DeclareCacheEntry(
            "certified distribution",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._solve),
            prerequisites_of_calc=prerequisites)
        deps = {self._solution.ticket()}
        for name, size in (("f_d0", 2), ("f_d1", 2),
                           ("certificate", sum(n for _, n in CERTIFICATE))):
            self.DeclareVectorOutputPort(name, size, self._make_calc(name),
                                         prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("chi", 4, self._calc_chi, prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("statistics", self._stats)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        rows = [GRASP_ROWS.index(n) if n in GRASP_ROWS else 6 + EFFORT_ROWS.index(n)
                for n in qp.row_names]
        self._active_index = rows
        self._case_bits = [1 << GRASP_ROWS.index(n) if n in GRASP_ROWS else 0
                           for n in qp.row_names]

    def _make_calc(self, name):
        def calc(context, output: BasicVector):
            output.SetFromVector(self._solution.Eval(context).outputs[name])
        return calc

    def _calc_chi(self, context, output: BasicVector):
        d = self._solution.Eval(context)
        output.SetFromVector(chi_from_forces(d.outputs["f_d0"] + d.outputs["f_d1"],
                                             d.f_d.tolist(), self._phi)[0])

    #: When a list, each certified solve appends its CPU time [s] (the
    #: benchmark's probe; None costs nothing).
    solve_times = None

    def _solve(self, context, value):
        if self.solve_times is not None:
            start = time.process_time()
            self._solve_untimed(context, value)
            self.solve_times.append(time.process_time() - start)
            return
        self._solve_untimed(context, value)

    def _solve_untimed(self, context, value):
        f_d = self._f_d.Eval(context).tolist()
        tau_prime = self._tp0.Eval(context).tolist() + self._tp1.Eval(context).tolist()
        min_normal = None
        if self._release is not None:
            p0, _, p2, _ = context.get_discrete_state().value(self._previous).tolist()
            squeeze = min(p0, -p2) - self._release
            min_normal = (squeeze, squeeze)
        d = self.qp.solve(f_d, tau_prime, cost_tau_prime=self._paper_g, min_normal=min_normal)
        f = d.f.tolist()
        active = [0.0] * self.N_ACTIVE
        case = 0
        for idx, bit, side in zip(self._active_index, self._case_bits, d.side.tolist()):
            if side:
                active[idx] = float(side)
                case += bit
        defined_x, defined_y = chi_defined(f_d[0], f_d[1])
        c = d.certificate
        d.outputs = {
            "f_d0": f[:2], "f_d1": f[2:],
            "certificate": [c.residual, c.stationarity, c.primal, c.dual, c.complementarity,
                            float(d.feasible), float(d.certified), float(d.refined),
                            float(case), float(defined_x), float(defined_y)] + active}
        value.set_value(d)

    def _update(self, context, state):
        """Every control period: remember the applied forces (for the
        release limit) and count the step."""
        d = self._solution.Eval(context)
        state.get_mutable_value(self._previous)[:] = (d.f)
        n, infeasible, uncertified, refined, rmax, t_first, t_last = \
            context.get_discrete_state().value(self._stats).tolist()
        t = context.get_time()
        if not d.feasible:
            # The relaxed QP's optimality is not the grasp's: the step is
            # counted here, not in the KKT residual.
            infeasible += 1
            t_first = t if math.isnan(t_first) else t_first
            t_last = t
        else:
            uncertified += not d.certified
            r = d.certificate.residual
            rmax = r if math.isnan(rmax) else max(rmax, r)
        state.get_mutable_value(self._stats)[:] = (
            [n + 1, infeasible, uncertified, refined + d.refined, rmax, t_first, t_last])

    def chi_from_logs(self, f_d0, f_d1, f_d) -> np.ndarray:
        """chi (N x 4) of logged samples, by chi_from_forces as the port."""
        f = np.hstack([np.asarray(f_d0), np.asarray(f_d1)])
        return np.array([chi_from_forces(fk, dk, self._phi)[0]
                         for fk, dk in zip(f.tolist(), np.asarray(f_d).tolist())]).reshape(-1, 4)

    @staticmethod
    def split_certificate(values) -> typing.Dict[str, np.ndarray]:
        """{"kkt", "status", "active_set"} of a ``certificate`` value (or of
        logged samples, parts along the last axis)."""
        values = np.asarray(values)
        return {name: values[..., rows] for name, rows in certificate_slices().items()}

    def solution(self, context) -> Distribution:
        return self._solution.Eval(context)

    def first_infeasible_time(self, context) -> float:
        """Time of the first infeasible step (NaN before one)."""
        return float(context.get_discrete_state().value(self._stats)[5])

    def infeasible_steps(self, context) -> int:
        """Infeasible steps counted so far (from the statistics state)."""
        return int(context.get_discrete_state().value(self._stats)[1])
