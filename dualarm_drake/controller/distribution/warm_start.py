"""The distributor's warm start in C++: every control step, the energy QP
(energy_qp.EnergyQP) solved on the previous step's active set and
certified by Drake systems that run in C++, built from the same formulas
as the Python solver. Only a step this cannot certify goes to the Python
LoadDistributor (the active-set solver, then Drake's MathematicalProgram
with Clarabel).

For rows that do not turn (a locked box, without the moment balance), a
working set W of at most two grasp rows (the plane of feasible forces
holds no more, fast_qp.py) fixes the KKT equations K_W [f; y] = [-b; beq;
h_W] (kkt.active_set_kkt_matrix), so the optimum on W is linear in the
step's data: [f; y_eq; y_W] = K_W^-1 [-b; beq; h_W]. The data are those
of EnergyQP (linear_term, row_bounds) and the squeeze release limit
(grasp_matrix.squeeze), evaluated on symbolic inputs:

    the held active set s (ACTIVE_SET_ROWS) --> its code sum_j s_j 3^j
        (formed by the distributor's hold, load_distributor._held_previous)
    the held forces --> the squeeze floor of h3, h4
    the step's tau', f_d, floor, code and theta
      --> every working set W (its sides on the rows' finite bounds, its
          rows independent) enumerated at build time, and the one whose
          code is the held set's picked by a binary search of if_then_else
          over the codes: [f; y_eq; y] = K_W^-1 [-b; beq; h_W], hit = 1
          where there is one (and theta = 0, the data finite), and W's
          case_id
      --> kkt.kkt_certificate of the picked (f, y_eq, y) in the full
          problem (every row, effort rows included)
      --> LoadDistributor's packed output (26): f, the certificate, status
          [feasible = 1, certified = hit and residual <= tol, refined = 0,
          case_id, chi_defined_x, chi_defined_y, python = 0] and the active
          set (the held one).

A step is certified here when the held active set is one of the working
sets, the box is level, the data are finite and the KKT residual of that
set's solution, against every row, meets the tolerance: then the forces
are the QP's optimum to that tolerance, whatever computed them (a held set
with an extra, weakly active row can certify too). Otherwise (the active
set changes, an effort row enters it, the grasp is infeasible or turned, a
NaN) certified = 0 and load_distributor.LoadDistribution evaluates the
Python leaf instead.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import SymbolicVectorSystem

from dualarm_drake.blocks import selector, symbolic_values
from dualarm_drake.controller.distribution.certificate import (ACTIVE_SET_ROWS, GRASP_ROWS, STATUS,
                                               active_set_index, active_set_vector, case_id)
from dualarm_drake.controller.laws.chi import chi_defined
from dualarm_drake.controller.distribution.energy_qp import EnergyQP
from dualarm_drake.controller.generic import indicator, largest
from dualarm_drake.controller.laws.grasp_matrix import squeeze
from dualarm_drake.controller.distribution.kkt import active_set_kkt_matrix, kkt_certificate


def _expressions(values):
    """values as an array of pydrake symbolic Expressions."""
    return symbolic_values(lambda: values, [])


def active_set_code(active_set):
    """sum_j s_j 3^j of an ``active_set`` part (s_j in {-1, 0, +1},
    ACTIVE_SET_ROWS order): balanced ternary, one integer per active set,
    linear in s. Floats, arrays (rows: the entries) or symbolic."""
    return sum(s * 3.0 ** j for j, s in enumerate(active_set))


def working_sets(qp: EnergyQP):
    """The working sets the warm start solves for: the sides (+1 lower, -1
    upper, 0 free; one per QP row) of every set of at most two grasp rows,
    each on a finite bound, whose KKT matrix is regular (independent rows:
    not h3 with h4, h5 with h8 or h6 with h7, which are parallel in the
    plane of feasible forces). Effort rows are left to the Python solver."""
    m = len(qp.row_names)
    grasp = [j for j, name in enumerate(qp.row_names) if name in GRASP_ROWS]
    lb, ub = qp.bounds(np.zeros(4))
    choices = [(j, s) for j in grasp for s, bound in ((1, lb[j]), (-1, ub[j]))
               if math.isfinite(bound)]
    out = [tuple([0] * m)]
    for size in (1, 2):
        for pick in itertools.combinations(choices, size):
            rows = [j for j, _ in pick]
            if len(set(rows)) < size:
                continue
            side = [0] * m
            for j, s in pick:
                side[j] = s
            if active_set_kkt_matrix(qp.Q, qp.Aeq, qp.A, np.array(side)) is not None:
                out.append(tuple(side))
    return out


class WarmStart(Diagram):
    """The certified warm start of the module docstring, for rows that do
    not turn (no moment balance; the box locked).

    Inputs ``f_d`` (2), ``tau_prime0``, ``tau_prime1`` (2 each),
    ``previous`` (15: the previous step's forces, active set and its code,
    load_distributor.PREVIOUS) and ``grasp`` (5, its theta read: a step of a
    turned box is never certified here). Outputs ``packed`` (26,
    load_distributor.PACKED_OUTPUT) and ``certified`` (1: the status entry
    the LoadDistribution switch reads).

    Three SymbolicVectorSystems in a chain, each passing on what the next
    one reads, so that no Selector stands between them (a
    SymbolicVectorSystem loads every input into its environment at every
    evaluation, a pass-through costs one entry; every system costs Drake's
    per-step bookkeeping of some 10 k instructions, docs/performance.md):

        Selector: [tau', f_d, held forces, code, theta]
          --> pick: [f; y_eq; y; hit; case_id; lb_h3; lb_h4; tau'; f_d] of
              the working set whose code is the held one: the static
              hold's set tested first, then a binary search over the codes,
              whose leaves are that set's K_W^-1 [-b; beq; h_W] (the
              contact rows' bounds with the squeeze floor of the held
              forces) or its case_id (certificate.case_id)
          --> residuals: [kkt_certificate; hit; case_id; f_d]
          --> status: [residual, residuals, status]
        [f, status, held active set] --> Selector --> packed, certified

    Args:
        qp: the distributor's QP (its rows, bounds, cost term, tolerance).
        paper_g: the cost's tau' (4, the paper's eq. 46), or None (the
            input's tau').
        release: r T, the squeeze release per control period [N], or None.
        expected: the sides (one per QP row) of the working set expected
            on most steps (the static hold's), tested first; None: binary
            search only.
    """

    def __init__(self, qp: EnergyQP, *, paper_g=None, release=None, expected=None):
        super().__init__()
        if qp.moment_balance:
            raise ValueError("WarmStart: the moment balance's rows turn with the grasp")
        if not qp.identity_hessian:
            raise ValueError("WarmStart: its solutions and certificate are written for a "
                             "Hessian of I (orthogonal J_i)")
        self.sides = sides = working_sets(qp)
        index = active_set_index(qp.row_names)
        m, n_eq = len(qp.row_names), len(qp.Aeq)
        n_held = len(ACTIVE_SET_ROWS)

        f_d = list(sym.MakeVectorVariable(2, "f_d"))
        tau_prime = list(sym.MakeVectorVariable(4, "tau_prime"))
        forces = list(sym.MakeVectorVariable(4, "previous_forces"))
        code, theta = sym.Variable("code"), sym.Variable("theta")
        b = qp.linear_term(tau_prime if paper_g is None else [float(v) for v in paper_g])

        # The step's bounds: EnergyQP.row_bounds with the squeeze release limit
        # of the held forces on h3, h4.
        lb, ub = qp.row_bounds(tau_prime, None if release is None else
                               (squeeze(forces, 0.0) - release,) * 2)

        # pick: each entry of [f; y_eq; y] a binary search over the codes,
        # then hit, the working set's case_id and the contact rows' bounds.
        z = tau_prime + f_d + forces
        placed = [active_set_vector(index, side) for side in sides]
        codes = [active_set_code(v) for v in placed]
        order = sorted(range(len(sides)), key=codes.__getitem__)
        floor = sym.MakeVectorVariable(2, "floor")   # lb_h3, lb_h4, linear stand-ins
        lb_linear = [floor[0], floor[1]] + lb[2:]
        floor_values = dict(zip(floor, _expressions(lb[:2])))
        solutions = []
        for side in sides:
            K, rows = active_set_kkt_matrix(qp.Q, qp.Aeq, qp.A, np.array(side))
            h = [lb_linear[j] if side[j] > 0 else ub[j] for j in rows]
            variables = np.array(z + list(floor))
            R, r0 = sym.DecomposeAffineExpressions(
                _expressions([-bj for bj in b] + f_d + h), variables)
            Kinv = np.linalg.inv(K)
            with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
                sol = Kinv @ R @ variables + Kinv @ r0
                sol = [v.Substitute(floor_values) for v in sol]
            y = [sym.Expression(0.0)] * m
            for k, j in enumerate(rows):
                y[j] = sol[4 + n_eq + k]
            solutions.append(list(sol[:4 + n_eq]) + y)

        # The expected working set (the static hold's, which holds the box
        # on almost every step of a carry) is tested first, the others by
        # binary search.
        first = sides.index(tuple(expected)) if expected is not None and \
            tuple(expected) in sides else None
        rest = [k for k in order if k != first]

        def bisect(leaf, lo, hi):
            if hi - lo == 1:
                return leaf(rest[lo])
            mid = (lo + hi) // 2
            split = 0.5 * (codes[rest[mid - 1]] + codes[rest[mid]])
            return sym.if_then_else(code < split, bisect(leaf, lo, mid), bisect(leaf, mid, hi))

        def search(leaf):
            tree = bisect(leaf, 0, len(rest))
            if first is None:
                return tree
            return sym.if_then_else(abs(code - codes[first]) < 0.5, leaf(first), tree)

        n_sol = 4 + n_eq + m
        picked = [search(lambda k, i=i: solutions[k][i]) for i in range(n_sol)]
        # hit: the held set is a working set, the box is level (theta = 0
        # exactly: the rows solved for are the level ones, as EnergyQP's)
        # and the step's data are finite (NaN and inf fail |.| < inf; a
        # SymbolicVectorSystem passes a NaN it computes through, and
        # sym.max drops it: the Python leaf refuses such a step).
        usable = sym.logical_and(theta == 0.0, abs(sum(tau_prime) + sum(f_d)) < math.inf)
        picked.append(search(lambda k: sym.if_then_else(
            sym.logical_and(abs(code - codes[k]) < 0.5, usable), 1.0, 0.0)))
        picked.append(search(lambda k: sym.Expression(float(case_id(placed[k])))))
        # lb_h3, lb_h4, then tau' and f_d passed on: the residuals read this
        # output whole, with no Selector between (every system costs Drake's
        # bookkeeping every step; a pass-through costs an entry).
        picked += [lb[0], lb[1]] + tau_prime + f_d
        pick = SymbolicVectorSystem(input=z + [code, theta], output=_expressions(picked))

        # residuals: the KKT certificate of the picked solution in the full
        # problem, then hit, case_id and f_d passed on to the status.
        p = list(sym.MakeVectorVariable(n_sol, "picked"))
        f, y_eq, y = p[:4], p[4:4 + n_eq], p[4 + n_eq:]
        hit, case = sym.Variable("hit"), sym.Variable("case_id")
        cert = kkt_certificate(b, f_d, [tuple(row) for row in qp.A.tolist()], lb_linear, ub,
                               f, y_eq, y)
        residuals = SymbolicVectorSystem(
            input=p + [hit, case] + list(floor) + tau_prime + f_d,
            output=_expressions(list(cert) + [hit, case] + f_d))

        # status: [residual, the four residuals, status (7)].
        r = list(sym.MakeVectorVariable(4, "residuals"))
        residual = largest(r)
        defined_x, defined_y = chi_defined(f_d[0], f_d[1])
        certified = sym.if_then_else(sym.logical_and(hit > 0.5, residual <= qp.tol), 1.0, 0.0)
        status = SymbolicVectorSystem(input=r + [hit, case] + f_d, output=_expressions(
            [residual] + r + [1.0, certified, 0.0, case, indicator(defined_x),
                              indicator(defined_y), 0.0]))

        # Selectors route the inputs and the outputs: inputs f_d (2),
        # tau_prime0, tau_prime1 (2 each), previous (15: forces, active set,
        # code), grasp (5: theta last).
        n_prev = 4 + n_held + 1
        F_D, T0, T1, PREV, GRASP = 0, 1, 2, 3, 4
        external = [("f_d", 2), ("tau_prime0", 2), ("tau_prime1", 2), ("previous", n_prev),
                    ("grasp", 5)]
        tau = [(T0, 0), (T0, 1), (T1, 0), (T1, 1)]
        fd = [(F_D, 0), (F_D, 1)]
        pick_in = selector(external, {"z": tau + fd + [(PREV, i) for i in range(4)]
                                       + [(PREV, n_prev - 1), (GRASP, 4)]})
        n_status = 1 + 4 + len(STATUS)
        out = selector([("picked", len(picked)), ("status", n_status), ("previous", n_prev)], {
            "packed": [(0, i) for i in range(4)] + [(1, i) for i in range(n_status)]
                      + [(2, 4 + i) for i in range(n_held)],
            "certified": [(1, 5 + STATUS.index("certified"))]})

        builder = DiagramBuilder()
        add = builder.AddNamedSystem
        pick_in, pick = add("pick_input", pick_in), add("pick", pick)
        residuals, status = add("residuals", residuals), add("status", status)
        out = add("outputs", out)
        connect = builder.Connect
        for k, (name, _) in enumerate(external):
            builder.ExportInput(pick_in.get_input_port(k), name)
        builder.ConnectInput("previous", out.get_input_port(2))
        connect(pick_in.get_output_port(0), pick.get_input_port())
        connect(pick.get_output_port(), residuals.get_input_port())
        connect(residuals.get_output_port(), status.get_input_port())
        connect(pick.get_output_port(), out.get_input_port(0))
        connect(status.get_output_port(), out.get_input_port(1))
        builder.ExportOutput(out.GetOutputPort("packed"), "packed")
        builder.ExportOutput(out.GetOutputPort("certified"), "certified")
        builder.BuildInto(self)
        self.set_name("warm_start")
