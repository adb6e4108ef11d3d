"""A pure-Python, warm-started, certified active-set solver for the load
distributor's QP (ActiveSetQP), and its counterpart for the moment balance,
whose three equalities leave a line of feasible forces (LineQP, at the end).

The problem (the same as kkt.py), in the forces f = [f0x, f0y, f1x, f1y]:

    minimise    1/2 f^T f + b^T f                       (Q = I)
    subject to  f0x + f1x = beq[0],  f0y + f1y = beq[1]  (Aeq = [I2 I2])
                lb_j <= a_j . f <= ub_j,  j = 0..m-1     (lb_j, ub_j may be -+inf)

A (m x 4) is fixed per instance, with its pair inverses precomputed (the
paper's rows, and a locked box's); b, beq, lb, ub change every call. Rows
that change per call (the grasp rows in the frames of a turning box's
faces, energy_qp.grasp_rows) are passed to solve() as ``A``: their plane
rows d_j are then computed per call and the pair inverses lazily, only
for the pairs the working sets try.
Multipliers use Drake's convention (kkt.py): y_j = d(optimal cost)/d(bound),
>= 0 at an active lower bound, <= 0 at an active upper bound, and

    f + b = Aeq^T y_eq + A^T y.

Method. With a working set W of rows held at a bound h_W (side +1: lb,
-1: ub) the KKT solution is f = -b + G^T lam with (G G^T) lam = h + G b,
G = [Aeq; A_W]. The equality block of G G^T is Aeq Aeq^T = 2 I, and
eliminating it by hand leaves the Schur complement 1/2 D_W D_W^T, where
d_j = (a_j0 - a_j2, a_j1 - a_j3) is row j in the plane of x = f_0 (the
equalities give f_1 = beq - x). So the QP is the projection of

    c = (beq + [b2, b3] - [b0, b1]) / 2

onto the polygon {x : lb_j - a_j,1 . beq <= d_j . x <= ub_j - a_j,1 . beq}
(a_j,1 = (a_j2, a_j3)), and a working set holds at most two independent
rows (2 + 2 = 4 rows of G in R^4):

    |W| = 0:  x = c
    |W| = 1:  x = c + r d_j,  r = (t_j - d_j . c) / |d_j|^2,  y_j = 2 r
    |W| = 2:  x = D_W^-1 t_W (the vertex),  y_W = 2 D_W^-T (x - c)

with t_j the shifted bound. D_W^-1 and |d_j|^2 are precomputed from A (2x2
inverses written out; per call for rows passed to solve()); a row with
d_j ~ 0, or a pair with
|det D_W| <= 1e-9 |d_i| |d_k| (parallel rows, e.g. h3 and h4), is singular
and never enters a working set. y_eq is then the least-squares solution of
the two stationarity blocks, y_eq = ((f_0 + b_0) + (f_1 + b_1)
- sum_W y_j (a_j,0 + a_j,1)) / 2.

Loop (primal-dual, in the order of Goldfarb and Idnani's dual method, so
every working set is dual feasible and the cost rises strictly):
  1. start from warm_side (the previous step's active set, which the
     caller keeps: the distributor reads it from its Context; none is a
     cold start), keeping the rows that are independent and whose bound on
     that side is finite; drop the most wrong-signed multiplier until
     every s_j y_j >= 0;
  2. add the most violated row p (with the side it violates);
  3. the new working set is the subset S of W + {p} containing p whose
     solution has right-signed multipliers and meets the rows of W + {p}
     left out of S (the optimum over those rows, on which p must be
     active). Tried in order: with |W| <= 1, W + {p} (the naive add), then
     {p} (the wrong-signed multiplier dropped); with |W| = 2 (no third row
     fits in the plane) p with each row of W, the larger |y| first, then
     {p}. At most three KKT solves; no such S means the rows W + {p} alone
     cannot all hold, and the solver returns None;
  4. repeat from 2 until no row is violated.
Each working set's point is the optimum over its own rows, so adding p
(which that point violates) raises the cost strictly: no set repeats. When
the active set does not change between calls, step 1 is the only KKT solve.

Certificate. Every returned solution carries its KKT certificate,
kkt.kkt_certificate of (f, y_eq, y) in the full four-dimensional problem,
and a solution is returned only when its residual is at most tol.
Correctness never rests on the heuristic or the reduction; a failure
(iteration limit, dependence, infeasibility, a missed tolerance) returns
None so the caller can fall back to Clarabel.

The solver keeps no memory between calls (the warm start is an argument),
so one instance serves any number of contexts and simulations. The hot
path uses only Python floats, tuples and lists (numpy inputs are converted
once with tolist()).
"""

from __future__ import annotations

import math
import typing

import numpy as np

from dualarm_drake.controller.distribution.kkt import (Certificate, kkt_certificate,
                                                        solve_on_active_set)

_INF = math.inf
#: A pair of rows is dependent when |det D_W| <= _PARALLEL |d_i| |d_k|.
_PARALLEL = 1e-9
#: A row is void (constant on the equality set) when |d_j| <= _VOID |a_j|.
_VOID = 1e-9
#: Loop thresholds on violations and wrong-signed multipliers, relative to
#: the problem's scale 1 + max(|b|, |beq|): far above rounding, far below tol.
_LOOP_EPS = 1e-12


class Solution(typing.NamedTuple):
    """A certified solve: plain floats and ints."""

    f: typing.List[float]           # [f0x, f0y, f1x, f1y]
    y_eq: typing.List[float]        # multipliers of Aeq f = beq
    y: typing.List[float]           # multipliers of the m rows (0 off the working set)
    side: typing.List[int]          # +1 lower bound active, -1 upper, 0 free
    certificate: Certificate        # kkt.kkt_certificate, residual <= tol
    iterations: int                 # KKT (working-set) solves it took


def _floats(v):
    """v as a list of Python floats (numpy arrays via tolist())."""
    if type(v) is list or type(v) is tuple:
        return v
    if hasattr(v, "tolist"):
        return v.tolist()
    return [float(x) for x in v]


def _plane_rows(A):
    """(d, inv_nn, dn) of rows A: d_j = (a_j0 - a_j2, a_j1 - a_j3), row j
    in the plane of x = f_0 (d_j . x + a_j,1 . beq = a_j . f); inv_nn_j =
    1 / |d_j|^2, or None where row j is void (|d_j| <= _VOID |a_j|: constant
    on the equality set); dn_j = |d_j|."""
    d = tuple((a[0] - a[2], a[1] - a[3]) for a in A)
    dn = [math.hypot(*dj) for dj in d]
    inv_nn = tuple(None if dn[j] <= _VOID * max(math.hypot(*A[j]), 1e-300)
                   else 1.0 / (dn[j] * dn[j]) for j in range(len(d)))
    return d, inv_nn, dn


def _pair_inverse(d, inv_nn, dn, i, k):
    """D^-1 = ((p00, p01), (p10, p11)) of D = [d_i; d_k] (2x2, written
    out), or None where the pair is dependent (|det D| <= _PARALLEL |d_i|
    |d_k|) or a row is void."""
    if i == k or inv_nn[i] is None or inv_nn[k] is None:
        return None
    (u0, u1), (v0, v1) = d[i], d[k]
    det = u0 * v1 - u1 * v0
    if abs(det) > _PARALLEL * dn[i] * dn[k]:
        return (v1 / det, -u1 / det), (-v0 / det, u0 / det)
    return None


class _LazyPairs(dict):
    """The pair inverses of one call's rows, each computed the first time a
    working set asks for it (pair_inv[i, k], as the precomputed dict)."""

    __slots__ = ("_rows",)

    def __init__(self, d, inv_nn, dn):
        super().__init__()
        self._rows = d, inv_nn, dn

    def __missing__(self, key):
        value = self[key] = _pair_inverse(*self._rows, *key)
        return value


class ActiveSetQP:
    """The distributor's QP for a fixed constraint matrix A (see the module
    docstring).

    Args:
        A: (m x 4) rows a_j, a numpy array or nested sequence.
        tol: a solution is returned only if its KKT residual is <= tol.
        max_iterations: KKT solves allowed per call.

    Attributes:
        A: the rows as tuples of floats.

    The instance holds only the constant rows and their precomputed
    inverses: solve() reads and writes nothing else (rows passed to solve()
    live for that call only).
    """

    def __init__(self, A, tol=1e-8, max_iterations=20):
        rows = A.tolist() if hasattr(A, "tolist") else A
        self.A = tuple(tuple(float(v) for v in row) for row in rows)
        if any(len(a) != 4 for a in self.A):
            raise ValueError("ActiveSetQP: A must have 4 columns")
        self.m = m = len(self.A)
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)
        self._rows = range(m)
        self._d, self._inv_nn, dn = _plane_rows(self.A)
        #: (i, k) -> D^-1 = ((p00, p01), (p10, p11)) for D = [d_i; d_k],
        #: None where the pair is dependent (or a row is void), i != k.
        self._pair_inv = {(i, k): _pair_inverse(self._d, self._inv_nn, dn, i, k)
                          for i in range(m) for k in range(m) if i != k}
        self._plane = self._d, self._inv_nn, self._pair_inv

    # ------------------------------------------------------------------
    @staticmethod
    def _kkt(plane, W, t, c0, c1):
        """The working set's solution (x0, x1, y_W), or None if singular.
        plane: (d, inv_nn, pair_inv) of the rows; W: row indices (<= 2),
        t: their shifted bounds."""
        if not W:
            return c0, c1, ()
        if len(W) == 1:
            inv_nn = plane[1][W[0]]
            if inv_nn is None:
                return None
            d0, d1 = plane[0][W[0]]
            r = (t[0] - d0 * c0 - d1 * c1) * inv_nn
            return c0 + r * d0, c1 + r * d1, (2.0 * r,)
        if len(W) != 2:
            return None
        P = plane[2][W[0], W[1]]
        if P is None:
            return None
        (p00, p01), (p10, p11) = P
        t0, t1 = t
        x0 = p00 * t0 + p01 * t1
        x1 = p10 * t0 + p11 * t1
        g0, g1 = 2.0 * (x0 - c0), 2.0 * (x1 - c1)
        # y = D^-T (2 (x - c)).
        return x0, x1, (p00 * g0 + p10 * g1, p01 * g0 + p11 * g1)

    def solve(self, b, beq, lb, ub, warm_side=None, A=None):
        """Solves the QP for this step's data.

        Args:
            b (4), beq (2), lb (m), ub (m): lists or numpy arrays.
            warm_side: the previous step's active set (m entries in
                {+1, -1, 0}); None is a cold start (no row).
            A: this call's rows (m rows of 4 floats, the same number and
                meaning as the instance's), or None for the instance's
                own (precomputed) rows.

        Returns:
            a Solution, or None when the solver cannot certify a solution
            (infeasible data, dependent rows, iteration limit, residual >
            tol).
        """
        b0, b1, b2, b3 = _floats(b)
        e0, e1 = _floats(beq)
        lb = _floats(lb)
        ub = _floats(ub)
        m = self.m
        if A is None:
            A = self.A
            plane = self._plane
        else:
            A = _floats(A)
            if len(A) != m:
                raise ValueError(f"ActiveSetQP: A has {len(A)} rows, the instance {m}")
            d, nn, dn = _plane_rows(A)
            plane = d, nn, _LazyPairs(d, nn, dn)
        c0 = 0.5 * (e0 + b2 - b0)
        c1 = 0.5 * (e1 + b3 - b1)
        data_max = max(abs(b0), abs(b1), abs(b2), abs(b3), abs(e0), abs(e1))
        eps = _LOOP_EPS * (1.0 + data_max)
        max_it = self.max_iterations
        _, inv_nn, pair_inv = plane

        # 1. The warm working set: independent rows with a finite bound.
        W, S, T = [], [], []          # rows, their sides, their shifted bounds
        for j, s in enumerate(() if warm_side is None else _floats(warm_side)):
            if not s:
                continue
            bound = lb[j] if s > 0 else ub[j]
            if not -_INF < bound < _INF or inv_nn[j] is None:
                continue
            if W and pair_inv[W[0], j] is None:
                continue
            a = A[j]
            W.append(j)
            S.append(1 if s > 0 else -1)
            T.append(bound - a[2] * e0 - a[3] * e1)
            if len(W) == 2:
                break
        iterations = 0
        while True:
            iterations += 1
            x0, x1, yW = self._kkt(plane, W, T, c0, c1)
            worst, drop = -eps, -1
            for i in range(len(W)):
                v = S[i] * yW[i]
                if v < worst:
                    worst, drop = v, i
            if drop < 0:
                break
            del W[drop], S[drop], T[drop]

        # 2-4. Add the most violated row until there is none. The rows of
        # W sit at their bounds to rounding (<< eps), so they never win.
        rows = self._rows
        while True:
            f0, f1, f2, f3 = x0, x1, e0 - x0, e1 - x1
            Af = []                   # a_j . f, for the certificate
            p, ps, worst = -1, 0, 0.0
            for j, (a0, a1, a2, a3), l, u in zip(rows, A, lb, ub):
                v = a0 * f0 + a1 * f1 + a2 * f2 + a3 * f3
                Af.append(v)
                if l - v > worst:
                    p, ps, worst = j, 1, l - v
                if v - u > worst:
                    p, ps, worst = j, -1, v - u
            if worst <= eps:
                break
            if p in W or iterations >= max_it:
                return None
            a = A[p]
            tp = (lb[p] if ps > 0 else ub[p]) - a[2] * e0 - a[3] * e1
            found, iterations = self._add(plane, p, ps, tp, W, S, T, yW, c0, c1, eps,
                                          iterations)
            if found is None:
                return None
            x0, x1, yW, W, S, T = found

        # The solution, the least-squares y_eq of the two stationarity
        # blocks, y_eq = ((f_0 + b_0) + (f_1 + b_1) - sum_W y_j (a_j,0 +
        # a_j,1)) / 2, and the certificate.
        f = [f0, f1, f2, f3]
        y = [0.0] * m
        side = [0] * m
        sy0 = sy1 = sy2 = sy3 = 0.0     # A^T y
        for i, j in enumerate(W):
            yj = yW[i]
            y[j] = yj
            side[j] = S[i]
            a0, a1, a2, a3 = A[j]
            sy0 += a0 * yj
            sy1 += a1 * yj
            sy2 += a2 * yj
            sy3 += a3 * yj
        y_eq = [0.5 * (f0 + b0 + f2 + b2 - sy0 - sy2), 0.5 * (f1 + b1 + f3 + b3 - sy1 - sy3)]
        certificate = kkt_certificate((b0, b1, b2, b3), (e0, e1), A, lb, ub, f, y_eq, y, Af)
        if not certificate.residual <= self.tol:
            return None
        return Solution(f, y_eq, y, side, certificate, iterations)

    def _add(self, plane, p, ps, tp, W, S, T, yW, c0, c1, eps, iterations):
        """Step 3: the working set after adding row p (side ps, shifted
        bound tp) to the dual-feasible W, as ((x0, x1, y_W, W, S, T),
        iterations), or (None, iterations) when no subset of W + {p}
        containing p is optimal for those rows (they cannot all hold, or
        the numbers are degenerate)."""
        # Candidates (indices into W to keep): all of W when |W| < 2 (the
        # naive add, then {p} alone: the drop of a wrong-signed multiplier);
        # with |W| = 2, which cannot take a third row in the plane, each
        # single row, the larger multiplier (the likelier to stay) first,
        # then {p} alone.
        if len(W) == 2:
            big = 0 if abs(yW[0]) >= abs(yW[1]) else 1
            candidates = ((big,), (1 - big,), ())
        elif W:
            candidates = ((0,), ())
        else:
            candidates = ((),)
        d = plane[0]
        for keep in candidates:
            W2 = [W[i] for i in keep] + [p]
            S2 = [S[i] for i in keep] + [ps]
            T2 = [T[i] for i in keep] + [tp]
            sol = self._kkt(plane, W2, T2, c0, c1)
            if sol is None:          # p parallel to the kept row
                continue
            if iterations >= self.max_iterations:
                return None, iterations
            iterations += 1
            x0, x1, y2 = sol
            if any(s * yv < -eps for s, yv in zip(S2, y2)):
                continue
            # The rows of W left out must still hold.
            for i in range(len(W)):
                if i not in keep:
                    d0, d1 = d[W[i]]
                    if S[i] * (d0 * x0 + d1 * x1 - T[i]) < -eps:
                        break
            else:
                return (x0, x1, y2, W2, S2, T2), iterations
        return None, iterations


def _solve_gram(g, h0, h1, h2):
    """mu with (G G^T) mu = h for G = [[I2, I2], g] (g = (ga, gb, gc, gd),
    the moment row), by the Schur complement of the force block 2 I:
    sigma = |g| ^2 - |(ga + gc, gb + gd)|^2 / 2 = |(ga - gc, gb - gd)|^2 / 2
    (> 0 exactly when G has rank 3)."""
    ga, gb, gc, gd = g
    s, t = ga + gc, gb + gd
    u0, u1 = ga - gc, gb - gd
    sigma = 0.5 * (u0 * u0 + u1 * u1)
    mu2 = (h2 - 0.5 * (s * h0 + t * h1)) / sigma
    return 0.5 * (h0 - s * mu2), 0.5 * (h1 - t * mu2), mu2


class LineQP:
    """The distributor's QP with the moment balance: three equalities G f =
    w_d (grasp_matrix.py: G = [[I2, I2], g], g the moment row, w_d = [f_d;
    m_d]) in the four forces, so the feasible set is a line.

        minimise    1/2 f^T f + b^T f
        subject to  G f = beq = [f_dx, f_dy, m_d]
                    lb_j <= a_j . f <= ub_j,  j = 0..m-1

    Method. With g = (g_0, g_1) split by arm, G has rank 3 exactly when
    u = g_0 - g_1 != 0 (the contact points differ: u = (r_1y - r_0y,
    r_0x - r_1x)). Its null space is spanned by the unit squeeze
    z = [w; -w] / sqrt 2, w = (-u_1, u_0) / |u| = (r_1 - r_0) / |r_1 - r_0|
    (arm 0 pushing towards arm 1's contact, arm 1 back). The minimiser
    over the line is f* = -b + G^T mu, (G G^T) mu = beq + G b (the
    projection of -b; _solve_gram), and since f* + b is orthogonal to z,
    the cost along f = f* + lam z is const + lam^2 / 2. Each row bounds
    lam: a_j . f* + lam alpha_j in [lb_j, ub_j], alpha_j = a_j . z; a row
    with alpha_j ~ 0 (|alpha_j| <= 1e-9 |a_j|) is constant on the line and
    must hold at f*. So

        lam* = clip(0, lam_lo, lam_hi),

    and lam_lo > lam_hi (beyond rounding), or a constant row violated, is
    an infeasible step: None (the caller relaxes with Clarabel). The
    binding row p (the one that set lam_lo or lam_hi, when lam* != 0) is
    the working set, its multiplier from stationarity along z, (f + b) . z
    = lam* = y_p alpha_p; y_eq is the least-squares solution of G^T y_eq =
    f + b - a_p y_p (exact: that vector has no z part), y_eq = (G G^T)^-1
    G (f + b - a_p y_p). Multipliers in Drake's convention (kkt.py): y_eq
    [2] = d(optimal cost) / d m_d.

    The conventions are ActiveSetQP's: every returned solution carries its
    KKT certificate (kkt.kkt_certificate with Aeq = G) and is returned only
    when its residual is at most tol; no memory between calls. The 1-D
    problem needs no warm start: solve() takes warm_side for the common
    signature and ignores it.
    """

    def __init__(self, m, tol=1e-8):
        self.m = int(m)
        self.tol = float(tol)

    def solve(self, b, beq, lb, ub, A, moment, warm_side=None):
        """Solves this step's QP.

        Args:
            b (4), beq (3: f_dx, f_dy, m_d), lb (m), ub (m): floats.
            A: the m rows of 4 (the grasp rows in the faces' frames, then
                the effort rows).
            moment: G's moment row (grasp_matrix.moment_row).
            warm_side: ignored (see the class docstring).

        Returns:
            a Solution (iterations = 1), or None when infeasible, G is rank
            deficient, or the certificate misses tol.
        """
        b0, b1, b2, b3 = _floats(b)
        e0, e1, e2 = _floats(beq)
        lb = _floats(lb)
        ub = _floats(ub)
        A = _floats(A)
        g = ga, gb, gc, gd = _floats(moment)
        u0, u1 = ga - gc, gb - gd
        un = math.hypot(u0, u1)
        if not un > _PARALLEL * math.hypot(ga, gb, gc, gd):
            return None                       # the contact points coincide
        m0, m1, m2 = _solve_gram(g, e0 + b0 + b2, e1 + b1 + b3,
                                 e2 + ga * b0 + gb * b1 + gc * b2 + gd * b3)
        p0 = m0 + ga * m2 - b0
        p1 = m1 + gb * m2 - b1
        p2 = m0 + gc * m2 - b2
        p3 = m1 + gd * m2 - b3
        k = 1.0 / (math.sqrt(2.0) * un)
        zx, zy = -u1 * k, u0 * k              # z = [zx, zy, -zx, -zy]
        eps = _LOOP_EPS * (1.0 + max(abs(b0), abs(b1), abs(b2), abs(b3),
                                     abs(e0), abs(e1), abs(e2)))
        lo, lo_row, lo_side = -_INF, -1, 0
        hi, hi_row, hi_side = _INF, -1, 0
        for j, (a0, a1, a2, a3), l, u in zip(range(len(A)), A, lb, ub):
            v = a0 * p0 + a1 * p1 + a2 * p2 + a3 * p3
            alpha = (a0 - a2) * zx + (a1 - a3) * zy
            if abs(alpha) <= _VOID * math.hypot(a0, a1, a2, a3):
                if l - v > eps or v - u > eps:
                    return None               # constant on the line, violated
                continue
            if l > -_INF:
                bound = (l - v) / alpha
                if alpha > 0.0:
                    if bound > lo:
                        lo, lo_row, lo_side = bound, j, 1
                elif bound < hi:
                    hi, hi_row, hi_side = bound, j, 1
            if u < _INF:
                bound = (u - v) / alpha
                if alpha > 0.0:
                    if bound < hi:
                        hi, hi_row, hi_side = bound, j, -1
                elif bound > lo:
                    lo, lo_row, lo_side = bound, j, -1
        if lo > hi + eps:
            return None                       # the rows cannot all hold
        lam, p, ps = 0.0, -1, 0
        if lo > 0.0:
            lam, p, ps = lo, lo_row, lo_side
        elif hi < 0.0:
            lam, p, ps = hi, hi_row, hi_side
        f = [p0 + lam * zx, p1 + lam * zy, p2 - lam * zx, p3 - lam * zy]
        y = [0.0] * len(A)
        side = [0] * len(A)
        v0, v1, v2, v3 = f[0] + b0, f[1] + b1, f[2] + b2, f[3] + b3
        if p >= 0:
            a0, a1, a2, a3 = A[p]
            yp = lam / ((a0 - a2) * zx + (a1 - a3) * zy)
            y[p], side[p] = yp, ps
            v0, v1, v2, v3 = v0 - a0 * yp, v1 - a1 * yp, v2 - a2 * yp, v3 - a3 * yp
        y_eq = list(_solve_gram(g, v0 + v2, v1 + v3, ga * v0 + gb * v1 + gc * v2 + gd * v3))
        Aeq = ((1.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0, 1.0), tuple(g))
        certificate = kkt_certificate((b0, b1, b2, b3), (e0, e1, e2), A, lb, ub, f, y_eq, y,
                                      Aeq=Aeq)
        if not certificate.residual <= self.tol:
            return None
        return Solution(f, y_eq, y, side, certificate, 1)


class DenseActiveSetQP:
    """The distributor's QP with any Hessian Q (blockdiag(J_i J_i^T) of arms
    whose Jacobians depend on q, revolute arms) and any equality (the force
    rows, or the moment balance's G): a primal active-set method on numpy's
    dense KKT solves, warm started from the previous step's active set.

        minimise    1/2 f^T Q f + b^T f
        subject to  Aeq f = beq,   lb <= A f <= ub

    Loop: hold the working set's rows at their bounds and solve the KKT
    equations ([[Q, -G^T], [G, 0]], G = [Aeq; A_W]: kkt.solve_on_active_set,
    without its rank test); drop the row whose multiplier has the most wrong sign (s_j y_j
    < 0) if any, else add the most violated row, until neither remains.
    In steady motion the previous step's set is the answer, and one KKT
    solve (a 6 x 6 system) and the certificate are the whole step. The
    returned solution carries kkt.kkt_certificate with this Q and is
    returned only when its residual is at most tol; a singular working
    set, a cycle or the iteration limit return None, and the caller falls
    back to Clarabel: correctness never rests on the loop.
    """

    def __init__(self, tol=1e-8, max_iterations=30):
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)

    def solve(self, Q, b, Aeq, beq, A, lb, ub, warm_side=None) -> typing.Optional[Solution]:
        """The certified Solution of the numpy data, or None."""
        m = len(lb)
        side = np.zeros(m, dtype=int)
        if warm_side is not None:
            for j, s in enumerate(warm_side):
                s = int(round(s))
                if (s > 0 and np.isfinite(lb[j])) or (s < 0 and np.isfinite(ub[j])):
                    side[j] = s
        scale = 1.0 + max(float(np.max(np.abs(b))), float(np.max(np.abs(beq))))
        eps = _LOOP_EPS * scale
        seen = set()
        for iteration in range(1, self.max_iterations + 1):
            key = tuple(side.tolist())
            if key in seen:
                return None
            seen.add(key)
            sol = solve_on_active_set(Q, b, Aeq, beq, A, lb, ub, side, rank_check=False)
            if sol is None:
                return None
            f, y_eq, y = sol
            wrong = side * y
            j = int(np.argmin(wrong)) if m else 0
            if m and wrong[j] < -eps:
                side[j] = 0
                continue
            Af = A @ f
            low, up = lb - Af, Af - ub
            low[side != 0], up[side != 0] = -np.inf, -np.inf
            p_low, p_up = int(np.argmax(low)), int(np.argmax(up))
            if max(low[p_low], up[p_up]) > eps:
                if low[p_low] >= up[p_up]:
                    side[p_low] = 1
                else:
                    side[p_up] = -1
                continue
            cert = kkt_certificate(b.tolist(), beq.tolist(), A.tolist(), lb.tolist(), ub.tolist(),
                                   f.tolist(), y_eq.tolist(), y.tolist(), Aeq=Aeq.tolist(),
                                   Q=Q.tolist())
            if not cert.residual <= self.tol:
                return None
            return Solution(f.tolist(), y_eq.tolist(), y.tolist(), side.tolist(), cert, iteration)
        return None


class MetricActiveSetQP:
    """ActiveSetQP's reduction for a block-diagonal Hessian Q =
    blockdiag(Q_0, Q_1) (2 x 2 blocks, J_i(q) J_i(q)^T of revolute arms)
    and the paper's equality f_0 + f_1 = beq, in pure Python floats.

    Eliminating f_1 = beq - x (x = f_0) leaves a QP in the plane,

        minimise 1/2 x^T H x + c . x,   H = Q_0 + Q_1,
                 c = b_0 - b_1 - Q_1 beq,
        subject to t_lo,j <= d_j . x <= t_up,j,
                 d_j = a_j,0 - a_j,1, t_j = bound_j - a_j,1 . beq,

    the projection of -H^-1 c onto a polygon in H's metric. A working set
    holds at most two independent rows:

        |W| = 0:  x = -H^-1 c
        |W| = 1:  x = -H^-1 (c - lam d),  lam = (t + d H^-1 c) / (d H^-1 d)
        |W| = 2:  x = D^-1 t (the vertex),  lam = D^-T (H x + c)

    lam the rows' multipliers (Drake's signs, kkt.py) and y_eq = Q_0 x + b_0
    - sum_W lam_j a_j,0. Loop: from the warm set, drop the most wrong-signed
    multiplier, else add the most violated row; every returned solution
    carries kkt.kkt_certificate with Q and is returned only when it meets
    tol. Otherwise None (the caller falls back): correctness never rests on
    the loop.
    """

    def __init__(self, tol=1e-8, max_iterations=20):
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)

    def solve(self, b, beq, lb, ub, A, Q, warm_side=None) -> typing.Optional[Solution]:
        """The certified Solution of plain-float data (step_data's b, beq,
        lb, ub, rows A and Hessian rows Q), or None."""
        (q00, q01, _, _), (_, q11, _, _), (_, _, p00, p01), (_, _, _, p11) = Q
        h00, h01, h11 = q00 + p00, q01 + p01, q11 + p11
        det = h00 * h11 - h01 * h01
        if not det > 0.0:
            return None
        i00, i01, i11 = h11 / det, -h01 / det, h00 / det           # H^-1
        e0, e1 = beq[0], beq[1]
        c0 = b[0] - b[2] - (p00 * e0 + p01 * e1)
        c1 = b[1] - b[3] - (p01 * e0 + p11 * e1)
        m = len(lb)
        D, lo, up = [], [], []
        for (a0, a1, a2, a3), l, u in zip(A, lb, ub):
            D.append((a0 - a2, a1 - a3))
            shift = a2 * e0 + a3 * e1
            lo.append(l - shift)
            up.append(u - shift)
        side = [0] * m
        if warm_side is not None:
            for j, s in enumerate(warm_side):
                s = int(round(s))
                if (s > 0 and lo[j] > -_INF) or (s < 0 and up[j] < _INF):
                    side[j] = s
        scale = 1.0 + max(max(map(abs, b)), abs(e0), abs(e1))
        eps = _LOOP_EPS * scale
        seen = set()
        for iteration in range(1, self.max_iterations + 1):
            W = [j for j in range(m) if side[j]]
            key = tuple(side)
            if key in seen or len(W) > 2:
                return None
            seen.add(key)
            lam = [0.0] * m
            if not W:
                x0, x1 = -(i00 * c0 + i01 * c1), -(i01 * c0 + i11 * c1)
            elif len(W) == 1:
                j = W[0]
                d0, d1 = D[j]
                t = lo[j] if side[j] > 0 else up[j]
                hd0, hd1 = i00 * d0 + i01 * d1, i01 * d0 + i11 * d1   # H^-1 d
                dhd = d0 * hd0 + d1 * hd1
                if not dhd > 1e-18 * (1.0 + d0 * d0 + d1 * d1):
                    return None
                hc0, hc1 = i00 * c0 + i01 * c1, i01 * c0 + i11 * c1
                lam[j] = (t + d0 * hc0 + d1 * hc1) / dhd
                x0, x1 = -hc0 + lam[j] * hd0, -hc1 + lam[j] * hd1
            else:
                j, k = W
                (a0, a1), (b0, b1) = D[j], D[k]
                dd = a0 * b1 - a1 * b0
                if abs(dd) <= _PARALLEL * math.hypot(a0, a1) * math.hypot(b0, b1):
                    return None
                tj = lo[j] if side[j] > 0 else up[j]
                tk = lo[k] if side[k] > 0 else up[k]
                x0, x1 = (b1 * tj - a1 * tk) / dd, (-b0 * tj + a0 * tk) / dd
                g0, g1 = h00 * x0 + h01 * x1 + c0, h01 * x0 + h11 * x1 + c1
                # D^T lam = g:  lam_j a + lam_k b = g
                lam[j], lam[k] = (g0 * b1 - g1 * b0) / dd, (a0 * g1 - a1 * g0) / dd
            worst, drop = -eps, None
            for j in W:
                if side[j] * lam[j] < worst:
                    worst, drop = side[j] * lam[j], j
            if drop is not None:
                side[drop] = 0
                continue
            viol, add, add_side = eps, None, 0
            for j in range(m):
                if side[j]:
                    continue
                v = D[j][0] * x0 + D[j][1] * x1
                if lo[j] - v > viol:
                    viol, add, add_side = lo[j] - v, j, 1
                if v - up[j] > viol:
                    viol, add, add_side = v - up[j], j, -1
            if add is not None:
                side[add] = add_side
                continue
            f = [x0, x1, e0 - x0, e1 - x1]
            s0 = s1 = 0.0
            for j in W:
                s0 += lam[j] * A[j][0]
                s1 += lam[j] * A[j][1]
            y_eq = [q00 * x0 + q01 * x1 + b[0] - s0, q01 * x0 + q11 * x1 + b[1] - s1]
            cert = kkt_certificate(b, beq, A, lb, ub, f, y_eq, lam, Q=Q)
            if not cert.residual <= self.tol:
                return None
            return Solution(f, y_eq, lam, side, cert, iteration)
        return None
