"""The load distributor's optimisation: the energy QP of section 5 with the
grasp constraints of section 3, and its solvers.

In the per-arm forces f = [f_d0; f_d1] (eqs 17-18):

    minimise   E = 1/2 sum_i |tau_act,i|^2 = 1/2 sum_i |tau'_i + J_i^T f_di|^2   (eqs 38, 41)
             = 1/2 f^T Q f + b^T f + const,   Q = blockdiag(J_i J_i^T),
                                              b = [J_0 tau'_0; J_1 tau'_1]
    subject to f_d0 + f_d1 = f_d                            (h1, h2; eqs 13-14)
               n_0 . f_d0 >= N_min + nu_0, n_1 . f_d1 >= N_min + nu_1  (h3, h4; eqs 19-22)
               mu n_0 . f_d0 +- t . f_d0 >= delta_0          (h5, h6; eqs 25-26)
               mu n_1 . f_d1 +- t . f_d1 >= delta_1          (h7, h8; eqs 27-28)
               |tau'_i + J_i^T f_di| <= effort limit        (optional)

with tau_act,i = tau'_i + J_i^T f_di (eq 44) and J_i the arms' Jacobians
(EnergyQP's J, read off the controller plant). For the paper's arms J_i is
orthogonal, Q = I, and eq. 38 is a projection, strictly convex in f for
every f_d, so the
paper's "special case" f_dx f_dy = 0 needs nothing special
(docs/theory.md §8). The cost's tau' is the arms' tau'_i, or g_i with the paper's
eq. 46 (``cost_tau_prime``).

Beyond the paper (the box free to turn; grasp_matrix.py). The grasp rows
are written in the frames of the box's faces turned by theta: n_0 =
R(theta) e_x, n_1 = -n_0, t = R(theta) e_y; at theta = 0 they are the
paper's rows exactly (f_d0x >= ..., mu f_d0x +- f_d0y >= ..., -mu f_d1x
+- f_d1y >= ...). With ``moment_balance`` the equality is the grasp
matrix's G f = w_d = [f_d; m_d] (3 rows) instead of h1, h2: the moment of
the contact forces about the box's centre is m_d too.

EnergyQP.step_data builds one step's data (STEP_DATA) in plain floats,
once; the fast paths read it as it is, the MathematicalProgram path converts
it to numpy once.
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np
from pydrake.solvers import (ClarabelSolver, MathematicalProgram, OsqpSolver,
                             SolutionResult, SolverOptions)

from dualarm_drake.controller.distribution.certificate import (EFFORT_ROWS, GRASP_ROWS, active_set_index,
                                               active_set_vector)
from dualarm_drake.controller.distribution.fast_qp import (ActiveSetQP, DenseActiveSetQP, LineQP,
                                                           MetricActiveSetQP)
from dualarm_drake.controller.generic import maximum
from dualarm_drake.controller.laws.grasp_matrix import face_frames, moment_row
from dualarm_drake.controller.distribution.kkt import (NO_CERTIFICATE, Certificate,
                                                       active_set_kkt_matrix, detect_active,
                                                       kkt_certificate, solve_on_active_set)

from dualarm_drake.scenario.choices import SOLVERS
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
        normal_margin: [nu_0, nu_1] [N] added to min_normal_force on each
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


def grasp_row_coefficients(mu, theta, friction_constraints=True):
    """The grasp rows h3..h8 (h3, h4 without the friction rows), each a_j
    as a 4-tuple, a_j . f >= bound, in the frames of the box's faces turned
    by theta (grasp_matrix.face_frames: n_0, n_1 = -n_0, t):

        h3: n_0 . f_d0                 (contact, eq 19/21)
        h4: n_1 . f_d1                 (contact, eq 20/22)
        h5: mu n_0 . f_d0 + t . f_d0   (friction, eq 25)
        h6: mu n_0 . f_d0 - t . f_d0   (eq 26)
        h7: mu n_1 . f_d1 + t . f_d1   (eq 27)
        h8: mu n_1 . f_d1 - t . f_d1   (eq 28)

    At theta = 0 (n_0 = (1, 0), t = (0, 1)) these are the paper's rows,
    entry for entry (cos 0 = 1, sin 0 = 0). Floats or symbolic."""
    (n0x, n0y), (n1x, n1y), (tx, ty) = face_frames(theta)
    rows = ((n0x, n0y, 0.0, 0.0), (0.0, 0.0, n1x, n1y),
            (mu * n0x + tx, mu * n0y + ty, 0.0, 0.0), (mu * n0x - tx, mu * n0y - ty, 0.0, 0.0),
            (0.0, 0.0, mu * n1x + tx, mu * n1y + ty), (0.0, 0.0, mu * n1x - tx, mu * n1y - ty))
    return rows if friction_constraints else rows[:2]


def grasp_rows(limits: GraspLimits, theta: float = 0.0):
    """(A, lb, ub, names) of the grasp rows lb <= A f <= ub, numpy
    (grasp_row_coefficients), with the bounds

    h3: >= N_min + nu_0,  h4: >= N_min + nu_1,  h5, h6: >= delta_0,  h7, h8: >= delta_1

    with mu = limits.mu_eff, nu = limits.normal_margin and delta =
    limits.tangential_margin (N_min = nu = delta = 0 in the paper). At theta
    = 0: A = [[1, 0, 0, 0], [0, 0, -1, 0], [mu, 1, 0, 0], [mu, -1, 0, 0],
    [0, 0, -mu, 1], [0, 0, -mu, -1]] bit for bit (+0.0 clears the signed
    zero -sin 0 would leave)."""
    mu, n = limits.mu_eff, limits.min_normal_force
    d0, d1 = limits.tangential_margin
    A = np.array(grasp_row_coefficients(mu, float(theta)), dtype=float) + 0.0
    nu0, nu1 = limits.normal_margin
    lb = np.array([n + nu0, n + nu1, d0, d0, d1, d1], dtype=float)
    names = list(GRASP_ROWS)
    if not limits.friction_constraints:
        A, lb, names = A[:2], lb[:2], names[:2]
    return A, lb, np.full(len(lb), np.inf), names


def joint_map(J) -> np.ndarray:
    """JT = blockdiag(J_0^T, J_1^T), tau_act = tau' + JT f (eq 44), of the
    arms' Jacobians J = (J_0, J_1); its transpose J_block gives the cost's
    b = [J_0 tau'_0; J_1 tau'_1] = JT^T tau' (eq 38), and J_block JT =
    blockdiag(J_i J_i^T) is the energy's Hessian (Psi_i = f^T J_i J_i^T f,
    eq 42)."""
    rows = [np.asarray(Ji, float).T for Ji in J]
    n = sum(r.shape[0] for r in rows)
    JT = np.zeros((n, 2 * len(rows)))
    start = 0
    for i, r in enumerate(rows):
        JT[start:start + r.shape[0], 2 * i:2 * i + 2] = r
        start += r.shape[0]
    return JT
#: The force rows of the equality, h1, h2 (eqs 13-14): Aeq = [I2 I2].
FORCE_ROWS = ((1.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0, 1.0))
#: The ``grasp`` of a box held level, contacts at its centre's height with
#: unit lever arms, theta = 0 ([r_0x, r_0y, r_1x, r_1y, theta], grasp_matrix.
#: GRASP): what solve() assumes without a grasp. The moment row is then
#: [0, -1, 0, 1] (m_d = f_d1y - f_d0y): the static hold (design.static_hold)
#: of a box at rest, where the true lever arms are -+(w/2 - penetration).
LEVEL_GRASP = (-1.0, 0.0, 1.0, 0.0, 0.0)


#: The layout of one step's QP data, a plain tuple of plain floats
#: (EnergyQP.step_data; a tuple, not a NamedTuple: the control loop builds
#: one per step, and a tuple subclass costs a quarter microsecond more):
#:   b    the cost's linear term (4)
#:   beq  f_d (2), or w_d = [f_d; m_d] (3) with the moment balance
#:   lb, ub  the rows' bounds (m)
#:   A    the rows (m x 4) of a turned box, None: EnergyQP.A (the paper's)
#:   Aeq  G (3 x 4) with the moment balance, None: [I2 I2]
STEP_DATA = ("b", "beq", "lb", "ub", "A", "Aeq")


@dataclasses.dataclass
class Distribution:
    """One solve's result in full (off the control loop's hot path: tests,
    the static hold, benchmarks): the forces, their multipliers and
    certificate."""

    f: np.ndarray          # [f_d0x, f_d0y, f_d1x, f_d1y]
    y_eq: np.ndarray       # multipliers of f_d0 + f_d1 = f_d (h1, h2), and of the
                           # moment row with the moment balance (G f = w_d)
    y: np.ndarray          # multipliers of the inequality rows
    side: np.ndarray       # +1 lower bound active, -1 upper, 0 inactive
    certificate: Certificate  # NO_CERTIFICATE (NaN) on a relaxed step
    feasible: bool         # the grasp constraints can all be met
    certified: bool        # KKT residual <= tolerance
    refined: bool          # the certificate needed the active-set refinement
    method: str            # which solver produced f
    cost: float            # 1/2 f^T Q f + b^T f
    row_names: typing.List[str]
    f_d: np.ndarray        # the distributed force f_d, or wrench w_d = [f_d; m_d]
                           # with the moment balance

    @property
    def active_set(self) -> typing.List[float]:
        """The certificate's ``active_set`` part (certificate.py)."""
        return active_set_vector(active_set_index(self.row_names), self.side.tolist())


class EnergyQP:
    """The distributor's optimisation (module docstring), its data and its
    solvers.

    One MathematicalProgram is built at construction; each solve updates
    the cost's linear term, the equality (its right-hand side; its matrix
    G with the moment balance) and the rows' bounds (and their matrix when
    the box has turned).

    Solvers: "clarabel" and "osqp" solve the MathematicalProgram; the
    result's KKT certificate (Drake duals) is checked and, if it misses the
    tolerance, the KKT equations are solved on the detected active set and
    checked again (the polish). "active_set" solves the KKT equations
    directly and returns only solutions whose own certificate meets the
    tolerance, handing every step it cannot certify (infeasible data
    included) to the MathematicalProgram and Clarabel:
      - the paper's equality (two force rows): fast_qp.ActiveSetQP, warm
        started from the previous step's active set, which the caller
        passes in, in the order of Goldfarb and Idnani's dual method, which
        the paper cites, in pure Python floats (a few microseconds); its
        precomputed rows while theta = 0 exactly (the paper's rows, a
        locked box), the turned rows per call otherwise;
      - the moment balance (three rows, a line of feasible forces):
        fast_qp.LineQP, the 1-D QP along the squeeze.

    When the constraints cannot all hold, a relaxed program (a slack on
    every inequality row, penalised by weight * |slack|^2) gives the
    least-violating distribution, flagged infeasible and not certified
    (its certificate is NO_CERTIFICATE, NaN).

    The instance keeps no per-step memory: one EnergyQP serves any number
    of contexts (the MathematicalProgram's coefficients are set in full
    before each of its solves).
    """

    def __init__(self, limits: GraspLimits, J, *, solver: str = "clarabel",
                 kkt_tolerance: float = 1e-8, infeasible_weight: float = 1e6,
                 moment_balance: bool = False, varying_jacobians: bool = False):
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}: must be one of {SOLVERS}")
        self.limits = limits
        self.solver_name = solver
        self.moment_balance = bool(moment_balance)
        self.tol = float(kkt_tolerance)
        #: The arms' Jacobians (J_0, J_1), their joint map JT (joint_map)
        #: and J_block = JT^T.
        self.J = tuple(np.asarray(Ji, float) for Ji in J)
        JT = joint_map(self.J)
        if JT.shape != (4, 4) and not (varying_jacobians and limits.effort_limits is None):
            raise ValueError("EnergyQP: two arms of two joints each (J_i 2 x 2) are built here "
                             "(arms of 3 joints: varying Jacobians, no effort rows)")
        self.JT, self.J_block = JT, JT.T.copy()
        #: The energy's Hessian blockdiag(J_i J_i^T) (eq 42); I for arms
        #: whose J_i is orthogonal (the paper's), which the fast paths
        #: (fast_qp, warm_start) and kkt_certificate's Q = None are
        #: written for: they serve only then.
        self.Q = self.J_block @ JT
        #: The arms' joint counts, and whether their Jacobians depend on q
        #: (revolute arms): then each step brings its own J_i (step_data's
        #: jacobians), hence its own Hessian, linear term and effort rows,
        #: and J above is only the static hold's.
        self.joints = tuple(Ji.shape[1] for Ji in self.J)
        self.varying_jacobians = bool(varying_jacobians)
        self.identity_hessian = (bool(np.array_equal(self.Q, np.eye(4)))
                                 and not self.varying_jacobians)
        A, lb, ub, names = grasp_rows(limits)
        self._effort_rows = ()
        if limits.effort_limits is not None:
            lim = np.asarray(limits.effort_limits, float)
            A = np.vstack([A, JT])
            lb = np.concatenate([lb, -lim])
            ub = np.concatenate([ub, lim])
            names = names + list(EFFORT_ROWS)
            self._effort_rows = tuple(tuple(row) for row in JT.tolist())
        self.A, self.row_names = A, names
        self.n_grasp = len(names) - (4 if limits.effort_limits is not None else 0)
        self.Aeq = np.array(FORCE_ROWS + ((moment_row(LEVEL_GRASP),) if moment_balance else ()))
        self._A_rows = tuple(tuple(row) for row in A.tolist())
        #: J_0 and J_1's entries, row by row: b = [J_0 tau'_0; J_1 tau'_1].
        self._J = tuple(self.J[0].ravel().tolist() + self.J[1].ravel().tolist())
        self._lb0, self._ub0 = lb.tolist(), ub.tolist()

        self.prog = MathematicalProgram()
        f = self.prog.NewContinuousVariables(4, "f")
        self._f = f
        self._cost = self.prog.AddQuadraticCost(self.Q, np.zeros(4), f, is_convex=True)
        self._eq = self.prog.AddLinearEqualityConstraint(self.Aeq, np.zeros(len(self.Aeq)), f)
        self._ineq = self.prog.AddLinearConstraint(A, lb, ub, f)
        #: Whether the program's inequality matrix is self.A (not turned).
        self._program_rows_level = True
        if solver == "osqp":
            self._solver = OsqpSolver()
            self._options_retry = None
            self._options = SolverOptions()
            # A fixed rho update interval: OSQP's default (0) times its
            # set-up to choose one, which makes runs differ and, on the
            # moment balance's line of feasible forces, can stall at the
            # iteration limit.
            for key, v in (("eps_abs", 1e-12), ("eps_rel", 1e-12),
                           ("max_iter", 200000), ("polishing", 1),
                           ("adaptive_rho_interval", 25)):
                self._options.SetOption(OsqpSolver.id(), key, v)
        else:
            self._solver = ClarabelSolver()
            self._options_retry = SolverOptions()
            self._options = SolverOptions()
            for key, v in (("tol_gap_abs", 1e-12), ("tol_gap_rel", 1e-12),
                           ("tol_feas", 1e-12), ("tol_ktratio", 1e-10)):
                self._options.SetOption(ClarabelSolver.id(), key, v)
        fast = solver == "active_set" and self.identity_hessian
        self._fast = ActiveSetQP(A, tol=self.tol) if fast else None
        self._line = LineQP(len(names), tol=self.tol) if fast and moment_balance else None
        #: Any other Hessian's certified fast paths (revolute arms): the
        #: plane's projection in the Hessian's metric for the force balance,
        #: then the dense active set (any equality).
        self._dense = (DenseActiveSetQP(tol=self.tol)
                       if solver == "active_set" and not self.identity_hessian else None)
        self._metric = (MetricActiveSetQP(tol=self.tol)
                        if self._dense is not None and not moment_balance else None)
        #: kkt_certificate's Q: None (I) where the Hessian is I.
        self._Q_rows = None if self.identity_hessian else self.Q.tolist()
        self._relaxed = None
        self._weight = infeasible_weight

    # -------------------------------------------------------------- data
    def rows(self, theta: float):
        """The inequality rows (m x 4, tuples of floats) of the box turned
        by theta: the grasp rows in its faces' frames
        (grasp_row_coefficients), then the effort rows (which do not
        turn)."""
        return grasp_row_coefficients(self.limits.mu_eff, theta,
                                      self.limits.friction_constraints) + self._effort_rows

    def linear_term(self, tau_prime):
        """b = J_block tau' = [J_0 tau'_0; J_1 tau'_1] (eq 38), a list of 4
        (floats, or symbolic expressions for the C++ warm start)."""
        t0, t1, t2, t3 = tau_prime
        p00, p01, p10, p11, q00, q01, q10, q11 = self._J
        return [p00 * t0 + p01 * t1, p10 * t0 + p11 * t1, q00 * t2 + q01 * t3, q10 * t2 + q11 * t3]

    def row_bounds(self, tau_prime, min_normal=None):
        """(lb, ub) as lists: the grasp rows' constant bounds, h3 and h4
        raised to min_normal (2) when given, the effort rows shifted by
        -tau' (|tau' + J^T f| <= limit). Floats, or symbolic expressions
        (the C++ warm start builds its bounds from this)."""
        lb, ub = self._lb0[:], self._ub0[:]
        if min_normal is not None:
            lb[0], lb[1] = maximum(lb[0], min_normal[0]), maximum(lb[1], min_normal[1])
        for r, t in zip(range(self.n_grasp, len(lb)), tau_prime):
            lb[r] -= t
            ub[r] -= t
        return lb, ub

    def step_data(self, f_d, tau_prime, cost_tau_prime=None, min_normal=None, grasp=None,
                  m_d=0.0, jacobians=None) -> tuple:
        """This step's data (b, beq, lb, ub, A, Aeq) (STEP_DATA) in plain
        floats, the one source every solver reads:

            b = J_block tau'_cost (eq 38), tau'_cost = cost_tau_prime if
                given (the paper's eq. 46), else tau_prime;
            beq = f_d (h1, h2), or with the moment balance w_d = [f_d; m_d];
            lb, ub: row_bounds(tau_prime, min_normal);
            A: the rows of the box turned by theta = grasp[4] (rows()), or
                None (self.A) at theta = 0 exactly without the moment
                balance (the paper's rows, the precomputed fast path);
            Aeq: G = [[I2, I2], moment_row(grasp)] with the moment balance,
                else None ([I2 I2]).

        grasp is the ContactGeometry signal [r_0x, r_0y, r_1x, r_1y, theta]
        (grasp_matrix.py), LEVEL_GRASP when not given; m_d [N m] is read
        only with the moment balance. Raises NonFiniteInput for a NaN or
        infinite f_d, tau_prime, grasp or (with the moment balance) m_d.

        jacobians (J_0 and J_1 row by row) where they depend on q
        (varying_jacobians): the step then has its own Hessian, appended
        as a seventh entry Q (rows of 4), and its own linear term and
        effort rows, and A is always given (varying_step_data).
        """
        if jacobians is None and self.varying_jacobians and self.joints != (2, 2):
            jacobians = self._J   # (the constructor's: the static hold's)
        if jacobians is not None:
            return self.varying_step_data(f_d, tau_prime, cost_tau_prime, min_normal, grasp,
                                          m_d, jacobians)
        fd = f_d if type(f_d) is list else [float(v) for v in f_d]
        tp = tau_prime if type(tau_prime) is list else [float(v) for v in tau_prime]
        # A sum of finite floats is finite unless it overflows; only then
        # (or for a NaN / inf) are the entries checked one by one.
        if not math.isfinite(fd[0] + fd[1] + tp[0] + tp[1] + tp[2] + tp[3]) \
                and not all(map(math.isfinite, fd + tp)):
            raise NonFiniteInput(f"LoadDistributor: non-finite input f_d = {fd}, tau' = {tp}")
        b = self.linear_term(tp if cost_tau_prime is None else cost_tau_prime)
        lb, ub = self.row_bounds(tp, min_normal)
        theta = 0.0 if grasp is None else grasp[4]
        if not self.moment_balance:
            # Only theta is read (the rows); theta = 0 is the paper's path.
            if theta == 0.0:
                return (b, fd, lb, ub, None, None)
            if not math.isfinite(theta):
                raise NonFiniteInput(f"LoadDistributor: non-finite input theta = {theta}")
            return (b, fd, lb, ub, self.rows(float(theta)), None)
        if grasp is None:
            grasp = LEVEL_GRASP
        if not math.isfinite(grasp[0] + grasp[1] + grasp[2] + grasp[3] + theta + m_d):
            raise NonFiniteInput(f"LoadDistributor: non-finite input grasp = {list(grasp)}, "
                                 f"m_d = {m_d}")
        theta, m_d = float(theta), float(m_d)
        rows = self._A_rows if theta == 0.0 else self.rows(theta)
        return (b, fd + [m_d], lb, ub, rows,
                FORCE_ROWS + (tuple(float(v) for v in moment_row(grasp)),))

    def varying_step_data(self, f_d, tau_prime, cost_tau_prime, min_normal, grasp, m_d,
                          jacobians) -> tuple:
        """step_data of arms of two joints whose Jacobians J_i(q) are this
        step's (jacobians: J_0, J_1 row by row): b = [J_0 tau'_0; J_1
        tau'_1], Q = blockdiag(J_i J_i^T), the effort rows blockdiag(J_i^T)
        (the energy of eq 41 and the rows |tau'_i + J_i^T f_di| <= limit at
        this q), written out in floats. Returns (b, beq, lb, ub, A, Aeq,
        Q), A and Q as rows of 4."""
        if self.joints != (2, 2):
            return self._varying_step_data_any(f_d, tau_prime, cost_tau_prime, min_normal,
                                               grasp, m_d, jacobians)
        a, b_, c, d, e, f_, g, h = J = [float(v) for v in jacobians]
        tp = [float(v) for v in tau_prime]
        fd = [float(v) for v in f_d]
        if not all(map(math.isfinite, J + fd + tp)):
            raise NonFiniteInput(f"LoadDistributor: non-finite input J = {J}, f_d = {fd}, "
                                 f"tau' = {tp}")
        t0, t1, t2, t3 = tp if cost_tau_prime is None else [float(v) for v in cost_tau_prime]
        b = [a * t0 + b_ * t1, c * t0 + d * t1, e * t2 + f_ * t3, g * t2 + h * t3]
        q01, q23 = a * c + b_ * d, e * g + f_ * h
        Q = ((a * a + b_ * b_, q01, 0.0, 0.0), (q01, c * c + d * d, 0.0, 0.0),
             (0.0, 0.0, e * e + f_ * f_, q23), (0.0, 0.0, q23, g * g + h * h))
        # tau_act = tau' + J^T f: rows J_i^T (joint_map)
        effort = ((a, c, 0.0, 0.0), (b_, d, 0.0, 0.0), (0.0, 0.0, e, g),
                  (0.0, 0.0, f_, h)) if self._effort_rows else ()
        return self._varying_step(b, fd, tp, min_normal, grasp, m_d, Q, effort)

    def _varying_step_data_any(self, f_d, tau_prime, cost_tau_prime, min_normal, grasp, m_d,
                               jacobians) -> tuple:
        """varying_step_data for arms of any joint counts (3-joint arms, no
        effort rows), in numpy."""
        J = np.asarray([float(v) for v in jacobians])
        n0, n1 = self.joints
        J0, J1 = J[:2 * n0].reshape(2, n0), J[2 * n0:].reshape(2, n1)
        tp = np.asarray([float(v) for v in tau_prime])
        fd = [float(v) for v in f_d]
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(tp)) and all(map(math.isfinite, fd))):
            raise NonFiniteInput(f"LoadDistributor: non-finite input J = {J.tolist()}, f_d = {fd}, "
                                 f"tau' = {tp.tolist()}")
        cost = tp if cost_tau_prime is None else np.asarray(cost_tau_prime, float)
        b = np.r_[J0 @ cost[:n0], J1 @ cost[n0:]].tolist()
        Q = np.zeros((4, 4))
        Q[:2, :2], Q[2:, 2:] = J0 @ J0.T, J1 @ J1.T
        return self._varying_step(b, fd, tp.tolist(), min_normal, grasp, m_d,
                                  tuple(tuple(r) for r in Q.tolist()), ())

    def _varying_step(self, b, fd, tau_prime, min_normal, grasp, m_d, Q, effort) -> tuple:
        """The rest of a varying step's data, whatever the joint counts: the
        rows' bounds, the grasp rows in the faces' frames turned by theta
        (those of a level box precomputed) and the step's effort rows, and
        the equality (with the moment balance, G of ``grasp``)."""
        lb, ub = self.row_bounds(tau_prime, min_normal)
        theta = 0.0 if grasp is None else float(grasp[4])
        if not math.isfinite(theta):
            raise NonFiniteInput(f"LoadDistributor: non-finite input theta = {theta}")
        rows = (self._A_rows[:self.n_grasp] if theta == 0.0 else grasp_row_coefficients(
            self.limits.mu_eff, theta, self.limits.friction_constraints)) + effort
        if not self.moment_balance:
            return (b, fd, lb, ub, rows, None, Q)
        if grasp is None:
            grasp = LEVEL_GRASP
        return (b, fd + [float(m_d)], lb, ub, rows,
                FORCE_ROWS + (tuple(float(v) for v in moment_row(grasp)),), Q)

    def bounds(self, tau_prime, min_normal=None):
        """Row bounds (lb, ub) as numpy arrays (see row_bounds)."""
        lb, ub = self.row_bounds([float(v) for v in tau_prime], min_normal)
        return np.array(lb), np.array(ub)

    def problem(self, f_d, tau_prime, min_normal=None, cost_tau_prime=None, grasp=None, m_d=0.0,
                jacobians=None):
        """(Q, b, Aeq, beq, A, lb, ub) of this step, numpy (step_data); A
        is self.A itself (the same object) when the rows are not turned."""
        return self._numpy(self.step_data(f_d, tau_prime, cost_tau_prime, min_normal, grasp, m_d,
                                          jacobians))

    def _numpy(self, step):
        b, beq, lb, ub = (np.array(v, float) for v in step[:4])
        A = self.A if step[4] is None else np.array(step[4], float)
        Aeq = self.Aeq if step[5] is None else np.array(step[5], float)
        Q = self.Q if len(step) < 7 else np.array(step[6], float)
        return Q, b, Aeq, beq, A, lb, ub

    # ------------------------------------------------------------ solving
    def _fast_solve(self, step, warm_side):
        """The fast path's certified Solution of a step, or None."""
        if self._dense is not None:
            if self._metric is not None and step[5] is None:
                found = self._metric.solve(
                    step[0], step[1], step[2], step[3],
                    self._A_rows if step[4] is None else step[4],
                    step[6] if len(step) == 7 else self._Q_rows, warm_side)
                if found is not None:
                    return found
            return self._dense.solve(*self._numpy(step), warm_side)
        b, beq, lb, ub, A, Aeq = step
        if Aeq is None:
            return self._fast.solve(b, beq, lb, ub, warm_side, A)
        return self._line.solve(b, beq, lb, ub, A, Aeq[2], warm_side)

    def solve_step(self, step, warm_side=None):
        """Solves step_data's tuple, plain floats in and out, as the
        distributor's output callback does every control step:
        (f (4), side (m), certificate, feasible, certified, refined).
        warm_side is the previous step's active set (the fast path's warm
        start)."""
        if self._fast is not None or self._dense is not None:
            found = self._fast_solve(step, warm_side)
            if found is not None:
                return found.f, found.side, found.certificate, True, True, False
        d = self._solve_program(step)
        return d.f.tolist(), d.side.tolist(), d.certificate, d.feasible, d.certified, d.refined

    def solve_step_on(self, step, side):
        """solve_step with the active set held at ``side`` (one entry per
        row, +1 lower, -1 upper, 0 inactive): the KKT equations of that set
        solved (kkt.solve_on_active_set) whatever the signs of their
        multipliers or the other rows' slacks, certified as every step.
        On a fixed active set the solution is linear in the step's data
        (the implicit function theorem): the piece of the distribution a
        linearisation of the closed loop differentiates
        (LoadDistribution.hold_active_set). A set whose rows cannot hold
        together raises ValueError."""
        data = self._numpy(step)
        side = np.array([int(round(s)) for s in side], dtype=int)
        sol = solve_on_active_set(*data, side, rank_check=False)
        if sol is None:
            raise ValueError(f"solve_step_on: the active set {side.tolist()} is singular")
        d = self._finish(data, *sol, "held_active_set", False, side=side)
        return d.f.tolist(), d.side.tolist(), d.certificate, True, d.certified, False

    def active_set_derivative(self, step, side):
        """(df/db, df/dbeq) of solve_step_on's solution: on the active set
        ``side`` the KKT equations K [f; y] = [-b; h] (kkt.
        active_set_kkt_matrix, h = [beq; the active rows' bounds]) are
        linear in the step's data, so f is too (the implicit function
        theorem where K is invertible): df/db = -K^-1[:n, :n], df/dbeq =
        K^-1[:n, n:n + len(beq)]. b is the energy's linear term (tau' and
        J, eq 44), beq the wrench the arms must apply ([f_d] or [f_d;
        m_d])."""
        Q, b, Aeq, beq, A, lb, ub = self._numpy(step)
        side = np.array([int(round(s)) for s in side], dtype=int)
        K, _ = active_set_kkt_matrix(Q, Aeq, A, side, rank_check=False)
        Kinv = np.linalg.inv(K)
        n = Q.shape[0]
        return -Kinv[:n, :n], Kinv[:n, n:n + len(beq)]

    def solve(self, f_d, tau_prime, cost_tau_prime=None, min_normal=None,
              warm_side=None, grasp=None, m_d=0.0, jacobians=None) -> Distribution:
        """Distributes f_d (a Distribution, in full). tau_prime (4) sets the
        effort rows; the cost's tau' is cost_tau_prime if given (the paper's
        eq. 46), else tau_prime; min_normal (2) raises each fingertip's
        minimum normal force for this step (the squeeze release limit of
        load_distributor.LoadDistributor); grasp (5, grasp_matrix.GRASP)
        turns the rows and, with the moment balance, sets G, whose moment
        row balances m_d (step_data)."""
        return self._solve(self.step_data(f_d, tau_prime, cost_tau_prime, min_normal, grasp, m_d,
                                          jacobians), warm_side)

    def solve_problem(self, data, warm_side=None) -> Distribution:
        """Solves explicit numpy data (Q, b, Aeq, beq, A, lb, ub) as given
        by problem() (e.g. with one bound moved); Q is self.Q (or, with
        varying_jacobians, the step's own), Aeq [I2 I2] or, with the moment
        balance, a grasp matrix G."""
        Q, b, Aeq, beq, A, lb, ub = data
        rows = None if A is self.A else tuple(tuple(r) for r in np.asarray(A, float).tolist())
        eq = None if not self.moment_balance else tuple(tuple(r) for r in Aeq.tolist())
        step = (b.tolist(), beq.tolist(), lb.tolist(), ub.tolist(), rows, eq)
        if Q is not self.Q:
            step += (tuple(tuple(r) for r in np.asarray(Q, float).tolist()),)
        return self._solve(step, warm_side)

    def _solve(self, step, warm_side) -> Distribution:
        if self._fast is not None or self._dense is not None:
            found = self._fast_solve(step, warm_side)
            if found is not None:
                f = found.f
                b = step[0]
                if self._dense is not None:
                    Q = self._numpy(step)[0]
                    fv = np.array(f)
                    cost, method = float(0.5 * fv @ Q @ fv + np.dot(b, fv)), "dense_active_set"
                else:
                    cost = (0.5 * (f[0] * f[0] + f[1] * f[1] + f[2] * f[2] + f[3] * f[3])
                            + b[0] * f[0] + b[1] * f[1] + b[2] * f[2] + b[3] * f[3])
                    method = "active_set" if step[5] is None else "line"
                return Distribution(
                    f=np.array(f), y_eq=np.array(found.y_eq), y=np.array(found.y),
                    side=np.array(found.side), certificate=found.certificate, feasible=True,
                    certified=True, refined=False, method=method, cost=cost,
                    row_names=self.row_names, f_d=np.array(step[1]))
        return self._solve_program(step)

    def _finish(self, data, f, y_eq, y, method, refined, side=None) -> Distribution:
        Q, b, Aeq, beq, A, lb, ub = data
        cert = kkt_certificate(b.tolist(), beq.tolist(), A.tolist(), lb.tolist(), ub.tolist(),
                               f.tolist(), y_eq.tolist(), y.tolist(),
                               Aeq=Aeq.tolist() if self.moment_balance else None,
                               Q=self._Q_rows if Q is self.Q else Q.tolist())
        if side is None:
            side = detect_active(A, lb, ub, f, y, 1e-9 * (1 + np.max(np.abs(beq))))
        return Distribution(f=f, y_eq=y_eq, y=y, side=side, certificate=cert,
                            feasible=True, certified=cert.residual <= self.tol,
                            refined=refined, method=method,
                            cost=float(0.5 * f @ Q @ f + b @ f), row_names=self.row_names,
                            f_d=beq)

    def _set_rows(self, constraint, A, lb, ub, level):
        """The program's inequality rows: only the bounds while they stay
        self.A (level), the matrix too when they turn."""
        if level and self._program_rows_level:
            constraint.evaluator().set_bounds(lb, ub)
        else:
            constraint.evaluator().UpdateCoefficients(A, lb, ub)
            self._program_rows_level = level

    def _solve_program(self, step) -> Distribution:
        data = self._numpy(step)
        method = "osqp" if self.solver_name == "osqp" else "clarabel"
        Q, b, Aeq, beq, A, lb, ub = data
        self._cost.evaluator().UpdateCoefficients(Q, b)
        self._eq.evaluator().UpdateCoefficients(Aeq, beq)
        self._set_rows(self._ineq, A, lb, ub, A is self.A)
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
        lb - s_l <= A f <= ub + s_u, cost E + weight/2 |s|^2, the equality
        (f_d, or w_d with the moment balance) kept. Flagged infeasible and
        uncertified, with NO_CERTIFICATE (NaN): the relaxed program's
        optimality is not the grasp's, and these forces meet neither the
        grasp rows nor their KKT conditions."""
        Q, b, Aeq, beq, A, lb, ub = data
        m = len(lb)
        I = np.eye(m)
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
            low = prog.AddLinearConstraint(np.hstack([A, I, 0 * I]), lb, np.full(m, np.inf), x)
            up = prog.AddLinearConstraint(np.hstack([A, 0 * I, -I]), np.full(m, -np.inf), ub, x)
            prog.AddBoundingBoxConstraint(0, np.inf, s)
            self._relaxed = (prog, f, cost, eq, low, up, Qr)
        prog, f, cost, eq, low, up, Qr = self._relaxed
        cost.evaluator().UpdateCoefficients(Qr, np.concatenate([b, np.zeros(2 * m)]))
        eq.evaluator().UpdateCoefficients(Aeq, beq)
        low.evaluator().UpdateCoefficients(np.hstack([A, I, 0 * I]), lb, np.full(m, np.inf))
        up.evaluator().UpdateCoefficients(np.hstack([A, 0 * I, -I]), np.full(m, -np.inf), ub)
        result = ClarabelSolver().Solve(prog)
        if not result.is_success():
            raise RuntimeError(f"LoadDistributor: relaxed QP failed "
                               f"({result.get_solution_result()}) for f_d = {beq}")
        fv = result.GetSolution(f)
        y = result.GetDualSolution(low) + result.GetDualSolution(up)
        side = detect_active(A, lb, ub, fv, y, 1e-9 * (1 + np.max(np.abs(beq))))
        return Distribution(f=fv, y_eq=result.GetDualSolution(eq), y=y, side=side,
                            certificate=NO_CERTIFICATE, feasible=False, certified=False,
                            refined=False, method="relaxed",
                            cost=float(0.5 * fv @ Q @ fv + b @ fv), row_names=self.row_names,
                            f_d=beq)
