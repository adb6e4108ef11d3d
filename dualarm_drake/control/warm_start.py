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
of EnergyQP (linear_term, _bounds) and the squeeze release limit
(grasp_matrix.squeeze), evaluated on symbolic inputs:

    the held active set s (ACTIVE_SET_ROWS) --> its code sum_j (s_j + 1) 3^j
    the held forces --> the squeeze floor of h3, h4
    the step's tau', f_d, floor and code
      --> every working set W (its sides on the rows' finite bounds, its
          rows independent) enumerated at build time, and the one whose
          code is the held set's picked by a binary search of if_then_else
          over the codes: [f; y_eq; y] = K_W^-1 [-b; beq; h_W], hit = 1
          where there is one, and W's case_id
      --> kkt.kkt_certificate of the picked (f, y_eq, y) in the full
          problem (every row, effort rows included)
      --> LoadDistributor's packed output (26): f, the certificate, status
          [feasible = 1, certified = hit and residual <= tol, refined = 0,
          case_id, chi_defined_x, chi_defined_y, python = 0] and the active
          set (the held one).

A step is certified here exactly when the previous step's active set is
this step's and its KKT residual meets the tolerance: then the forces are
the QP's optimum, whatever computed them. Otherwise (the active set
changes, an effort row enters it, the grasp is infeasible) certified = 0
and load_distributor.LoadDistribution evaluates the Python leaf instead.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (ConstantVectorSource, Demultiplexer, Multiplexer,
                                        Selector, SelectorParams, SymbolicVectorSystem)

from dualarm_drake.control.affine import affine_map, static_affine, symbolic_values
from dualarm_drake.control.certificate import (ACTIVE_SET_ROWS, CERTIFICATE_SIZE, GRASP_ROWS,
                                               STATUS,
                                               active_set_index, active_set_vector, case_id,
                                               certificate_slices)
from dualarm_drake.control.chi import chi_defined
from dualarm_drake.control.energy_qp import EnergyQP
from dualarm_drake.control.generic import indicator, largest
from dualarm_drake.control.grasp_matrix import squeeze
from dualarm_drake.control.kkt import active_set_kkt_matrix, kkt_certificate

#: Where the certified flag sits in the packed output (f (4), then the
#: certificate).
CERTIFIED = certificate_slices(4)["status"].start + STATUS.index("certified")


def _expressions(values):
    """values as an array of pydrake symbolic Expressions."""
    return symbolic_values(lambda: values, [])


def active_set_code(active_set):
    """sum_j (s_j + 1) 3^j of an ``active_set`` part (s_j in {-1, 0, +1},
    ACTIVE_SET_ROWS order): one integer per active set. Floats or
    symbolic."""
    return sum((s + 1.0) * 3.0 ** j for j, s in enumerate(active_set))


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

    Inputs ``f_d`` (2), ``tau_prime`` (4: [tau'_0; tau'_1]) and
    ``previous`` (14: the previous step's forces and active set,
    load_distributor.PREVIOUS). Outputs ``packed`` (26,
    load_distributor.PACKED_OUTPUT) and ``certified`` (1: the status entry
    the LoadDistribution switch reads).

    Each stage is a C++ system whose input is only what its formula reads
    (a SymbolicVectorSystem loads every input into its environment at
    every evaluation):

        previous forces --> floor (symbolic): [lb_h3, lb_h4] (a constant
            without the squeeze release limit)
        held active set --> code (affine)
        [tau', f_d, floor, code] --> pick (symbolic): [f; y_eq; y; hit;
            case_id] of the working set whose code is the held one, each
            entry a binary search over the working sets' codes whose leaves
            are that set's K_W^-1 [-b; beq; h_W] (affine in tau', f_d and
            the floor), or its case_id (certificate.case_id)
        [f, y_eq, y, tau', f_d, floor] --> residuals (symbolic):
            kkt_certificate
        [hit, case_id, residuals, f_d] --> status (symbolic): [residual,
            residuals, status]
        [f, status, held active set] --> Multiplexer --> packed

    Args:
        qp: the distributor's QP (its rows, bounds, cost term, tolerance).
        paper_g: the cost's tau' (4, the paper's eq. 46), or None (the
            input's tau').
        release: r T, the squeeze release per control period [N], or None.
    """

    def __init__(self, qp: EnergyQP, *, paper_g=None, release=None):
        super().__init__()
        if qp.moment_balance:
            raise ValueError("WarmStart: the moment balance's rows turn with the grasp")
        self.sides = sides = working_sets(qp)
        index = active_set_index(qp.row_names)
        m, n_eq = len(qp.row_names), len(qp.Aeq)
        n_held = len(ACTIVE_SET_ROWS)

        f_d = list(sym.MakeVectorVariable(2, "f_d"))
        tau_prime = list(sym.MakeVectorVariable(4, "tau_prime"))
        previous = list(sym.MakeVectorVariable(4 + n_held, "previous"))
        floor = list(sym.MakeVectorVariable(2, "floor"))
        code = sym.Variable("code")
        held = previous[4:]
        b = qp.linear_term(tau_prime if paper_g is None else [float(v) for v in paper_g])

        # floor: the contact rows' lower bounds (EnergyQP._bounds with the
        # squeeze release limit of the held forces); code: the held active
        # set's (affine).
        lb_floor, _ = qp._bounds([0.0] * 4, None if release is None else
                                 (squeeze(previous[:4], 0.0) - release,) * 2)
        if release is None:
            floor_system = ConstantVectorSource(np.array(lb_floor[:2], float))
        else:
            floor_system = SymbolicVectorSystem(input=previous[:4],
                                                output=_expressions(lb_floor[:2]))
        code_system = static_affine(*affine_map(lambda s: [active_set_code(s)], [n_held]))

        # The step's bounds with the floor's contact rows.
        lb, ub = qp._bounds(tau_prime, None)
        lb[0], lb[1] = floor

        # pick: each entry of [f; y_eq; y] a binary search over the codes,
        # then hit and the working set's case_id.
        z = tau_prime + f_d + floor
        placed = [active_set_vector(index, side) for side in sides]
        codes = [active_set_code(v) for v in placed]
        order = sorted(range(len(sides)), key=codes.__getitem__)
        solutions = []
        for side in sides:
            K, rows = active_set_kkt_matrix(qp.Q, qp.Aeq, qp.A, np.array(side))
            h = [lb[j] if side[j] > 0 else ub[j] for j in rows]
            R, r0 = sym.DecomposeAffineExpressions(
                _expressions([-bj for bj in b] + f_d + h), np.array(z))
            Kinv = np.linalg.inv(K)
            with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
                sol = Kinv @ R @ np.array(z) + Kinv @ r0
            y = [sym.Expression(0.0)] * m
            for k, j in enumerate(rows):
                y[j] = sol[4 + n_eq + k]
            solutions.append(list(sol[:4 + n_eq]) + y)

        def search(leaf, lo=0, hi=len(sides)):
            if hi - lo == 1:
                return leaf(order[lo])
            mid = (lo + hi) // 2
            split = 0.5 * (codes[order[mid - 1]] + codes[order[mid]])
            return sym.if_then_else(code < split, search(leaf, lo, mid), search(leaf, mid, hi))

        n_sol = 4 + n_eq + m
        picked = [search(lambda k, i=i: solutions[k][i]) for i in range(n_sol)]
        picked.append(search(lambda k: sym.if_then_else(abs(code - codes[k]) < 0.5, 1.0, 0.0)))
        picked.append(search(lambda k: sym.Expression(float(case_id(placed[k])))))
        pick = SymbolicVectorSystem(input=z + [code], output=_expressions(picked))

        # residuals: the KKT certificate of the picked solution in the full problem.
        p = list(sym.MakeVectorVariable(n_sol, "picked"))
        f, y_eq, y = p[:4], p[4:4 + n_eq], p[4 + n_eq:]
        cert = kkt_certificate(b, f_d, [tuple(row) for row in qp.A.tolist()], lb, ub, f, y_eq, y)
        residuals = SymbolicVectorSystem(input=p + tau_prime + f_d + floor,
                                         output=_expressions(list(cert)))

        # status: [residual, the four residuals, status (7)].
        hit, case = sym.Variable("hit"), sym.Variable("case_id")
        r = list(sym.MakeVectorVariable(4, "residuals"))
        residual = largest(r)
        defined_x, defined_y = chi_defined(f_d[0], f_d[1])
        certified = sym.if_then_else(sym.logical_and(hit > 0.5, residual <= qp.tol), 1.0, 0.0)
        status = SymbolicVectorSystem(input=[hit, case] + r + f_d, output=_expressions(
            [residual] + r + [1.0, certified, 0.0, case, indicator(defined_x),
                              indicator(defined_y), 0.0]))

        builder = DiagramBuilder()
        add = builder.AddNamedSystem
        floor_system, code_system = add("floor", floor_system), add("code", code_system)
        pick, residuals, status = add("pick", pick), add("residuals", residuals), add("status", status)
        previous_split = add("previous_split", Demultiplexer([4, n_held]))
        pick_split = add("pick_split", Demultiplexer([4, n_eq + m, 2]))
        to_pick = add("pick_input", Multiplexer([4, 2, 2, 1]))
        to_residuals = add("residuals_input", Multiplexer([4, n_eq + m, 4, 2, 2]))
        to_status = add("status_input", Multiplexer([2, 4, 2]))
        packed = add("packed", Multiplexer([4, 1 + 4 + len(STATUS), n_held]))
        certified_entry = add("certified_entry", _entry(4 + CERTIFICATE_SIZE, CERTIFIED))
        connect, export = builder.Connect, builder.ConnectInput
        builder.ExportInput(to_pick.get_input_port(1), "f_d")
        builder.ExportInput(to_pick.get_input_port(0), "tau_prime")
        builder.ExportInput(previous_split.get_input_port(), "previous")
        export("f_d", to_residuals.get_input_port(3))
        export("f_d", to_status.get_input_port(2))
        export("tau_prime", to_residuals.get_input_port(2))
        if release is not None:
            connect(previous_split.get_output_port(0), floor_system.get_input_port())
        connect(previous_split.get_output_port(1), code_system.get_input_port())
        connect(floor_system.get_output_port(), to_pick.get_input_port(2))
        connect(code_system.get_output_port(), to_pick.get_input_port(3))
        connect(floor_system.get_output_port(), to_residuals.get_input_port(4))
        connect(to_pick.get_output_port(), pick.get_input_port())
        connect(pick.get_output_port(), pick_split.get_input_port())
        connect(pick_split.get_output_port(0), to_residuals.get_input_port(0))
        connect(pick_split.get_output_port(1), to_residuals.get_input_port(1))
        connect(to_residuals.get_output_port(), residuals.get_input_port())
        connect(pick_split.get_output_port(2), to_status.get_input_port(0))
        connect(residuals.get_output_port(), to_status.get_input_port(1))
        connect(to_status.get_output_port(), status.get_input_port())
        connect(pick_split.get_output_port(0), packed.get_input_port(0))
        connect(status.get_output_port(), packed.get_input_port(1))
        connect(previous_split.get_output_port(1), packed.get_input_port(2))
        connect(packed.get_output_port(), certified_entry.get_input_port())
        builder.ExportOutput(packed.get_output_port(), "packed")
        builder.ExportOutput(certified_entry.get_output_port(), "certified")
        builder.BuildInto(self)
        self.set_name("warm_start")


def _entry(size, i):
    """A C++ Selector: entry i of a vector of ``size``."""
    params = SelectorParams()
    params.inputs = [SelectorParams.InputPortParams(name="packed", size=size)]
    params.outputs = [SelectorParams.OutputPortParams(name="entry", selections=[
        SelectorParams.OutputSelection(input_port_index=0, input_offset=i)])]
    return Selector(params)
