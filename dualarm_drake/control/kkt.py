"""KKT certificates and active-set solves for the distributor's QP.

The QP, in the forces f = [f_d0; f_d1] (4):

    minimise    1/2 f^T Q f + b^T f
    subject to  Aeq f = beq,        lb <= A f <= ub.

Multipliers follow Drake's convention (docs/theory.md §9): a dual is
d(optimal cost)/d(bound), >= 0 where a lower bound is active, <= 0 where an
upper bound is active, and stationarity reads

    Q f + b = Aeq^T y_eq + A^T y.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Certificate:
    """Residuals of the KKT conditions, each relative to the problem's force
    scale (1 + the largest |b|, |beq|, |f|) or its square."""

    stationarity: float
    primal: float
    dual: float
    complementarity: float

    @property
    def residual(self) -> float:
        return max(self.stationarity, self.primal, self.dual, self.complementarity)

    def as_array(self):
        return np.array([self.residual, self.stationarity, self.primal,
                         self.dual, self.complementarity])


def kkt_certificate(Q, b, Aeq, beq, A, lb, ub, f, y_eq, y) -> Certificate:
    """The four KKT residuals of (f, y_eq, y)."""
    scale = 1.0 + max(np.max(np.abs(b)), np.max(np.abs(beq)), np.max(np.abs(f)))
    Af = A @ f
    stat = Q @ f + b - Aeq.T @ y_eq - A.T @ y
    lower_gap = Af - lb          # >= 0 when feasible (inf where unbounded)
    upper_gap = ub - Af
    primal = max(np.max(np.abs(Aeq @ f - beq)),
                 np.max(np.maximum(-lower_gap, 0.0), initial=0.0),
                 np.max(np.maximum(-upper_gap, 0.0), initial=0.0))
    # A positive multiplier needs a finite lower bound, a negative one a
    # finite upper bound.
    dual = np.max(np.where(np.isfinite(lb), 0.0, np.maximum(y, 0.0))
                  + np.where(np.isfinite(ub), 0.0, np.maximum(-y, 0.0)), initial=0.0)
    with np.errstate(invalid="ignore"):
        comp = np.where(y > 0, y * np.where(np.isfinite(lower_gap), lower_gap, 0.0),
                        -y * np.where(np.isfinite(upper_gap), upper_gap, 0.0))
    return Certificate(float(np.max(np.abs(stat))) / scale, float(primal) / scale,
                       float(dual) / scale, float(np.max(np.abs(comp), initial=0.0)) / scale ** 2)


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


def solve_on_active_set(Q, b, Aeq, beq, A, lb, ub, side):
    """Solves the KKT equations with the rows of ``side`` held at their
    bounds and the rest ignored:

        [Q  -G^T] [f]   [-b]
        [G   0  ] [y] = [ h]   G = [Aeq; A_W], h = [beq; bounds_W].

    Returns (f, y_eq, y) with y zero off the working set, or None when the
    system is singular (the active rows are linearly dependent, or they and
    the equalities cannot hold together, e.g. the paper's Case 4).
    """
    rows = np.flatnonzero(side)
    G = np.vstack([Aeq, A[rows]])
    h = np.concatenate([beq, np.where(side[rows] > 0, lb[rows], ub[rows])])
    n, m = Q.shape[0], G.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = Q
    K[:n, n:] = -G.T
    K[n:, :n] = G
    rhs = np.concatenate([-b, h])
    if m > n or np.linalg.matrix_rank(G) < m:
        return None
    sol = np.linalg.solve(K, rhs)
    f, mult = sol[:n], sol[n:]
    y = np.zeros(len(lb))
    y[rows] = mult[len(beq):]
    return f, mult[:len(beq)], y
