"""KKT certificates and active-set solves for the distributor's QP.

The QP (energy_qp.EnergyQP), in the forces f = [f_d0; f_d1] (4):

    minimise    1/2 f^T Q f + b^T f            Q = blockdiag(J_i J_i^T) (eqs 38, 42; I for J_i orthogonal)
    subject to  Aeq f = beq,                   the paper's Aeq = [I2 I2], beq = f_d (h1, h2;
                                               eqs 13-14), or with the moment balance the
                                               grasp matrix Aeq = G (3 x 4), beq = [f_d; m_d]
                                               (grasp_matrix.py)
                lb <= A f <= ub                (h3-h8, effort rows; eqs 21-28, the grasp
                                               rows in the faces' frames)

Multipliers follow Drake's convention (docs/theory.md §9): a dual is
d(optimal cost)/d(bound), >= 0 where a lower bound is active, <= 0 where an
upper bound is active, and stationarity reads

    Q f + b = Aeq^T y_eq + A^T y.

kkt_certificate is the one certificate of a solution, used by the fast
paths (fast_qp.ActiveSetQP, fast_qp.LineQP) and the MathematicalProgram
path (EnergyQP) alike, and by the C++ warm start (warm_start.py), built
from it on symbolic inputs. It is written out for Q = I (the paper's
arms; the fast paths and the warm start serve only then) and takes any
other Q's rows, over plain Python floats or pydrake symbolic expressions
(controller/generic.py); Aeq is
[I2 I2] unless given (2 or 3 rows of 4); numpy callers convert with
tolist().
"""

from __future__ import annotations

import math
import typing

import numpy as np

from dualarm_drake.controller.generic import (finite_constant, is_symbolic, largest, maximum,
                                           where)

_INF = math.inf


class Certificate(typing.NamedTuple):
    """Residuals of the KKT conditions, each relative to the problem's force
    scale s = 1 + max(|b|, |beq|, |f|) (complementarity to s^2)."""

    stationarity: float
    primal: float
    dual: float
    complementarity: float

    @property
    def residual(self) -> float:
        return largest((self.stationarity, self.primal, self.dual, self.complementarity))


#: The certificate of a step that has none: a relaxed (infeasible) step's
#: forces are not a KKT point of the grasp's QP.
NO_CERTIFICATE = Certificate(math.nan, math.nan, math.nan, math.nan)


def kkt_certificate(b, beq, A, lb, ub, f, y_eq, y, Af=None, Aeq=None, Q=None) -> Certificate:
    """The four KKT residuals of (f, y_eq, y) for the QP of the module
    docstring (Q None: Q = I, written out; else Q's 4 rows):

        stationarity     max |Q f + b - Aeq^T y_eq - A^T y|
        primal           max(|Aeq f - beq|, lb - A f, A f - ub, 0)
        dual             a positive multiplier on a row without a finite
                         lower bound, a negative one without a finite
                         upper bound
        complementarity  max |y_j gap_j|, gap_j = A_j f - lb_j (y_j > 0)
                         or ub_j - A_j f (y_j < 0)

    b (4), f (4), beq and y_eq (one per equality row) and lb, ub, y (m) as
    sequences, A as m rows of 4 floats; Aeq as rows of 4 (the moment
    balance's grasp matrix G, 3 rows), None for the paper's [I2 I2] (2
    rows, eqs 13-14). Af (m), the row values a_j . f, when the caller has
    them (the fast path's last pass over the rows), else computed here.

    Written once for plain floats (the Python solvers) and pydrake symbolic
    expressions (the distributor's C++ warm start, warm_start.py, builds
    its certificate from this function): the helpers of generic.py are
    Python's own max and conditionals on floats. An infinite bound is the
    float inf in both. For floats, a non-finite f or multiplier gives
    NO_CERTIFICATE (NaN), never a residual that looks fine. Symbolic
    expressions carry no such check (sym.max drops a NaN): their caller
    gates on finite data (warm_start.WarmStart's hit).
    """
    f0, f1, f2, f3 = f
    b0, b1, b2, b3 = b
    if Af is None:
        Af = [a0 * f0 + a1 * f1 + a2 * f2 + a3 * f3 for a0, a1, a2, a3 in A]
    sy0 = sy1 = sy2 = sy3 = 0.0     # A^T y
    primal = dual = comp = 0.0
    for a, v, lo, up, yj in zip(A, Af, lb, ub, y):
        lo_finite, up_finite = finite_constant(lo), finite_constant(up)
        if is_symbolic(lo) or lo > -_INF:
            primal = maximum(primal, lo - v)
        if is_symbolic(up) or up < _INF:
            primal = maximum(primal, v - up)
        if type(yj) is float and yj == 0.0:
            continue
        positive, negative = yj > 0.0, yj < 0.0
        comp = maximum(comp, where(positive, abs(yj * (v - lo)) if lo_finite else 0.0,
                                   where(negative, abs(yj * (up - v)) if up_finite else 0.0,
                                         0.0)))
        dual = maximum(dual, where(positive, 0.0 if lo_finite else yj,
                                   where(negative, 0.0 if up_finite else -yj, 0.0)))
        a0, a1, a2, a3 = a
        sy0 += a0 * yj
        sy1 += a1 * yj
        sy2 += a2 * yj
        sy3 += a3 * yj
    if Aeq is None:                 # [I2 I2]: written out
        Aeq = ((1.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0, 1.0))
    g0 = g1 = g2 = g3 = 0.0         # Aeq^T y_eq
    emax = ysum = 0.0
    for (a0, a1, a2, a3), e, ye in zip(Aeq, beq, y_eq):
        primal = maximum(primal, abs(a0 * f0 + a1 * f1 + a2 * f2 + a3 * f3 - e))
        g0 += a0 * ye
        g1 += a1 * ye
        g2 += a2 * ye
        g3 += a3 * ye
        ysum += ye
        emax = maximum(emax, abs(e))
    Qf0, Qf1, Qf2, Qf3 = (f0, f1, f2, f3) if Q is None else (
        q0 * f0 + q1 * f1 + q2 * f2 + q3 * f3 for q0, q1, q2, q3 in Q)
    stat = largest((abs(Qf0 + b0 - g0 - sy0), abs(Qf1 + b1 - g1 - sy1),
                    abs(Qf2 + b2 - g2 - sy2), abs(Qf3 + b3 - g3 - sy3)))
    if not is_symbolic(stat) and not math.isfinite(f0 + f1 + f2 + f3 + ysum + sy0 + sy1
                                                   + sy2 + sy3):
        return NO_CERTIFICATE
    scale = 1.0 + largest((abs(b0), abs(b1), abs(b2), abs(b3), emax,
                           abs(f0), abs(f1), abs(f2), abs(f3)))
    return Certificate(stat / scale, primal / scale, dual / scale, comp / (scale * scale))


def detect_active(A, lb, ub, f, y, tol):
    """Sides of each row judged active at (f, y): +1 lower, -1 upper, 0 none.

    A row is active where its multiplier outweighs its slack (the usual
    reading of an interior-point solution), or its slack is below tol.
    """
    Af = A @ f
    side = np.zeros(len(lb), dtype=int)
    low_gap, up_gap = Af - lb, ub - Af
    side[(y > 0) & ((y > low_gap) | (low_gap < tol))] = 1
    side[(y < 0) & ((-y > up_gap) | (up_gap < tol))] = -1
    side[(side == 0) & (low_gap < tol)] = 1
    side[(side == 0) & (up_gap < tol)] = -1
    return side


def active_set_kkt_matrix(Q, Aeq, A, side, rank_check=True):
    """(K, G rows) of the KKT equations with the rows of ``side`` held at
    their bounds (+1 lower, -1 upper) and the rest ignored:

        K [f; y] = [-b; h],   K = [[Q, -G^T], [G, 0]],   G = [Aeq; A_W],
        h = [beq; bounds_W],

    or None when G has dependent rows (the active rows are linearly
    dependent, or they and the equalities cannot hold together, e.g. the
    paper's Case 4), or more rows than f has entries. rank_check=False
    leaves the dependence to the solve (solve_on_active_set)."""
    rows = np.flatnonzero(side)
    G = np.vstack([Aeq, A[rows]])
    n, m = Q.shape[0], G.shape[0]
    if m > n or (rank_check and np.linalg.matrix_rank(G) < m):
        return None
    K = np.zeros((n + m, n + m))
    K[:n, :n] = Q
    K[:n, n:] = -G.T
    K[n:, :n] = G
    return K, rows


def solve_on_active_set(Q, b, Aeq, beq, A, lb, ub, side, rank_check=True):
    """Solves the KKT equations of active_set_kkt_matrix (the rows of
    ``side`` held at their bounds). Returns (f, y_eq, y) with y zero off
    the working set, or None when the system is singular. rank_check=False
    (the fast paths, whose every answer the certificate checks) skips the
    rank test, an SVD a call: only a singular LU returns None then, and a
    nearly dependent set's solution is the certificate's to refuse."""
    system = active_set_kkt_matrix(Q, Aeq, A, side, rank_check)
    if system is None:
        return None
    K, rows = system
    h = np.concatenate([beq, np.where(side[rows] > 0, lb[rows], ub[rows])])
    n = Q.shape[0]
    try:
        sol = np.linalg.solve(K, np.concatenate([-b, h]))
    except np.linalg.LinAlgError:
        return None
    f, mult = sol[:n], sol[n:]
    y = np.zeros(len(lb))
    y[rows] = mult[len(beq):]
    return f, mult[:len(beq)], y
