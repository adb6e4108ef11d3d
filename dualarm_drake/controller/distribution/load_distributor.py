"""The load distributor as Drake systems: the energy QP of section 5
(energy_qp.EnergyQP) solved and certified every control step.

    f_d, tau'_0, tau'_1, grasp, previous ---> WarmStart (C++) --+--> certified --> WarmOrSolve
    f_d, m_d, tau'_0, tau'_1, grasp                              |                    | port
          --> Multiplexer --packed--> LoadDistributor (Python) --+--> PortSwitch <----+
                  ^                                                      |
                  |                                                      v
            previous_step <-- forces, active set --- Selector <-- the step applied
            (held one period, its code formed)          |    --> f_d0, f_d1, certificate
                                                        +--> run_statistics --> statistics

Every step the C++ warm start (warm_start.py) solves the QP on the
previous step's active set and certifies it; the PortSwitch evaluates the
Python LoadDistributor (the certified active-set solver, then Drake's
MathematicalProgram with Clarabel) only where it could not, and the
WarmOrSolve selector (one small Python callback a step) tells it which.
A run loop can pin the switch to the warm start (pin_warm_start) and
check its misses afterwards instead (run_loop.py).
Everything that persists from step to step (the previous step's forces
for the squeeze release limit, its active set for the warm start, the run
statistics) is state in the Context, kept and advanced by Drake's C++
primitives, so a cloned context or a second simulation shares nothing.
Without the warm start (rows that turn: a free box; the moment balance;
a MathematicalProgram solver; compiled_warm_start false) the Python leaf
solves every step.
"""

from __future__ import annotations

import itertools
import math
import operator
import typing

import numpy as np
from pydrake.symbolic import (MakeVectorVariable, Variable, if_then_else, logical_and,
                              logical_or)
from pydrake.symbolic import max as symbolic_max
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (BasicVector, Diagram, DiagramBuilder, InputPortIndex,
                                       LeafSystem)
from pydrake.systems.primitives import (ConstantVectorSource, LinearSystem,
                                        Multiplexer, PortSwitch,
                                        SymbolicVectorSystem)

from dualarm_drake.blocks import affine_map, selector
from dualarm_drake.controller.distribution.certificate import (ACTIVE_SET_ROWS, CERTIFICATE_SIZE, STATUS,
                                               active_set_index, active_set_vector, case_id,
                                               certificate_slices, split_certificate)
from dualarm_drake.controller.laws.chi import chi_defined
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, NonFiniteInput
from dualarm_drake.controller.generic import where
from dualarm_drake.controller.laws.grasp_matrix import squeeze
from dualarm_drake.controller.distribution.warm_start import WarmStart, active_set_code

__all__ = ["LoadDistribution", "LoadDistributor", "NonFiniteInput", "STATISTICS",
           "PACKED_INPUT", "PACKED_OUTPUT", "split_packed"]

#: Layout of the leaf's packed output: (part, size) in order. The
#: certificate's own layout is certificate.CERTIFICATE.
PACKED_OUTPUT = (("f_d0", 2), ("f_d1", 2), ("certificate", CERTIFICATE_SIZE))
#: Where the certificate's parts sit in the packed output.
_CERT = certificate_slices(4)
#: What the distributor reads back of its previous step: the forces (the
#: squeeze release limit), the active set (the warm start) and its code
#: (warm_start.active_set_code, formed by the hold). The kkt part is left
#: out: it is NaN on relaxed steps.
PREVIOUS = (("forces", 4), ("active_set", len(ACTIVE_SET_ROWS)), ("code", 1))
_PREVIOUS_SIZE = sum(n for _, n in PREVIOUS)
#: Layout of the leaf's packed input: the diagram's inputs, then the held
#: previous step.
PACKED_INPUT = (("f_d", 2), ("m_d", 1), ("tau_prime0", 2), ("tau_prime1", 2), ("grasp", 5),
                ("previous", _PREVIOUS_SIZE))
#: The part a distributor of arms whose Jacobians depend on q adds before
#: ``previous``: J_0 (2 x n_0) and J_1 (2 x n_1), row by row
#: (EnergyQP.varying_jacobians).
JACOBIANS = "jacobians"


def packed_input(qp: EnergyQP):
    """The packed input's layout of a distributor of ``qp``: PACKED_INPUT,
    with the arms' Jacobians (JACOBIANS) before ``previous`` where they
    depend on q."""
    if not qp.varying_jacobians:
        return PACKED_INPUT
    n0, n1 = qp.joints
    return (PACKED_INPUT[:2] + (("tau_prime0", n0), ("tau_prime1", n1)) + PACKED_INPUT[4:-1]
            + ((JACOBIANS, 2 * (n0 + n1)),) + PACKED_INPUT[-1:])


def _starts(layout):
    """Where each part of a packed layout starts."""
    return dict(zip((name for name, _ in layout),
                    itertools.accumulate((n for _, n in layout), initial=0)))


#: Where each part of the packed input starts.
_IN = _starts(PACKED_INPUT)
#: Layout of the ``statistics`` output (run-long counters kept in the
#: Context, so none is lost to a coarse log period).
STATISTICS = ("steps", "infeasible_steps", "uncertified_steps", "refined_steps",
              "kkt_residual_max", "first_infeasible_time", "last_infeasible_time",
              "python_steps", "warm_start_misses")


def split_packed(values) -> typing.Dict[str, np.ndarray]:
    """{"f", "f_d0", "f_d1", "kkt", "status", "active_set"} of a packed
    output (parts along the last axis)."""
    values = np.asarray(values)
    out = {"f": values[..., :4], "f_d0": values[..., :2], "f_d1": values[..., 2:4]}
    out.update(split_certificate(values[..., 4:]))
    return out


class LoadDistributor(LeafSystem):
    """Splits the object force f_d between the arms (sections 3-5), one
    certified solve per call, no state and no events.

    Input ``packed`` (PACKED_INPUT, 27): [f_d (2), m_d (1) (the object
    law's wrench w_d = [f_d; m_d]), tau'_0 (2), tau'_1 (2) (eq 44, from
    ArmActuation), grasp (5) (grasp_matrix.ContactGeometry: [r_0x, r_0y,
    r_1x, r_1y, theta]), previous (15): the previous step's forces (4),
    active set (10) and its code (1, warm_start.active_set_code)]. The
    grasp rows turn with theta; with the QP's moment balance
    (EnergyQP.moment_balance) the equality is G f = [f_d; m_d], without it
    m_d is not read (the paper's f_d0 + f_d1 = f_d).

    Output ``packed`` (PACKED_OUTPUT, 26): [f_d0 (2), f_d1 (2) (eqs
    17-18), certificate (22, certificate.py)]; the certificate's status
    reads [feasible, certified, refined, case_id, chi_defined_x,
    chi_defined_y, python = 1]. An infeasible step passes on the least-violating
    distribution with feasible = 0 and certified = 0 and a NaN kkt part
    (those forces are not certified); a step whose certificate misses its
    tolerance has certified = 0. A NaN or infinite f_d or tau' raises
    NonFiniteInput.

    Squeeze release limit. With ``release_rate`` r [N/s], the squeeze, the
    smaller normal force sigma = min(n_0 . f_d0, n_1 . f_d1) (min(f_d0x,
    -f_d1x) for a level box), may fall by at most r T per control period:
    h3, h4 read n_i . f_di >= max(N_min + n_i-margin, sigma[k-1] - r T),
    sigma[k-1] from the previous step's forces in this step's face frames
    (n_i of the measured theta; in the world's x the squeeze of a turned
    box would read its tangential load as normal and ratchet up). Without it the QP's optimum drops the squeeze
    the instant the friction need does (e.g. at a corner of the path,
    where the TIRT's acceleration steps), and the released elastic contact
    rings through zero: the fingertip leaves the box. Rises are not
    limited, and the net push f_dx = f_d0x + f_d1x is free to change at
    once: limiting each normal force instead of the squeeze would ratchet
    both up whenever f_dx alternates (the "sign" mode's chatter).

    ``paper_g`` ([g_0, g_1]): the cost uses tau'_i = g_i (the paper's eq.
    46) instead of the input's tau'_i; the effort rows still use the input.
    """

    def __init__(self, qp: EnergyQP, *, paper_g=None, release_rate=None, period=1e-3):
        super().__init__()
        self.qp = qp
        self._paper_g = None if paper_g is None else [float(v) for v in np.concatenate(paper_g)]
        self._release = None if release_rate is None else float(release_rate) * float(period)
        self._index = active_set_index(qp.row_names)
        self.layout = packed_input(qp)
        _IN = _starts(self.layout)
        previous = _IN["previous"]
        #: Where the previous step's forces [f_d0; f_d1] start (f_d0x, f_d1x
        #: give the squeeze), and its active set's entries of the QP's rows,
        #: in the packed input.
        self._f0x = previous
        self._warm = operator.itemgetter(*(previous + 4 + i for i in self._index))
        self._tau_prime = slice(_IN["tau_prime0"], _IN["tau_prime0"] + sum(qp.joints))
        self._grasp = slice(_IN["grasp"], _IN["grasp"] + 5)
        self._theta = _IN["grasp"] + 4
        self._m_d = _IN["m_d"]
        self._jacobians = (slice(_IN[JACOBIANS], _IN[JACOBIANS] + 2 * sum(qp.joints))
                           if qp.varying_jacobians else None)
        #: Solve every step on the previous step's active set (the input's
        #: ``previous``) instead of finding it: LoadDistribution.
        #: hold_active_set, for a diagram built to be linearised.
        self.hold_previous_active_set = False
        self._input = self.DeclareVectorInputPort("packed", sum(n for _, n in self.layout))
        self.DeclareVectorOutputPort("packed", sum(n for _, n in PACKED_OUTPUT), self._calc)

    def distribute(self, v) -> typing.List[float]:
        """The packed output (26 floats) of a packed input v (27 floats):
        the output callback's whole computation, plain floats."""
        min_normal = None
        if self._release is not None:
            floor = squeeze(v[self._f0x:self._f0x + 4], v[self._theta]) - self._release
            min_normal = (floor, floor)
        step = self.qp.step_data(v[0:2], v[self._tau_prime], self._paper_g, min_normal,
                                 v[self._grasp], v[self._m_d],
                                 None if self._jacobians is None else v[self._jacobians])
        if self.hold_previous_active_set:
            f, side, c, feasible, certified, refined = self.qp.solve_step_on(step, self._warm(v))
        else:
            f, side, c, feasible, certified, refined = self.qp.solve_step(step, self._warm(v))
        active = active_set_vector(self._index, side)
        defined_x, defined_y = chi_defined(v[0], v[1])
        stationarity, primal, dual, complementarity = c
        return f + [c.residual, stationarity, primal, dual, complementarity,
                    float(feasible), float(certified), float(refined), float(case_id(active)),
                    float(defined_x), float(defined_y), 1.0] + active

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self.distribute(self._input.Eval(context).tolist()))


def _warm_start_chosen(certified: float) -> bool:
    """WarmOrSolve's rule, which the run loop's check reads too: the warm
    start's distribution is the step's where its ``certified`` flag is set."""
    return certified > 0.5


class WarmOrSolve(LeafSystem):
    """The PortSwitch selector of LoadDistribution: the C++ warm start's
    distribution where it certified the step, else the Python leaf's (which
    the switch then evaluates; it is not evaluated otherwise). Input
    ``certified`` (1), abstract output ``port`` (InputPortIndex)."""

    def __init__(self, warm_start: int, solve: int):
        super().__init__()
        self._warm, self._solve = InputPortIndex(warm_start), InputPortIndex(solve)
        self._certified = self.DeclareVectorInputPort("certified", 1)
        self.DeclareAbstractOutputPort("port", lambda: AbstractValue.Make(self._warm), self._calc,
                                       prerequisites_of_calc={self._certified.ticket()})

    def _calc(self, context, output):
        chosen = _warm_start_chosen(self._certified.Eval(context)[0])
        output.set_value(self._warm if chosen else self._solve)


def _held_previous(period: float, initial) -> LinearSystem:
    """x[k+1] = [u[k]; code(u[k])], y = x: a zero-order hold of the
    previous step's forces and active set u (14) that also forms the
    active set's code (warm_start.active_set_code, linear), its default
    state ``initial`` (14, the code appended)."""
    n = len(initial)
    code, offset = affine_map(lambda u: [active_set_code(u[4:])], [n])
    assert not offset.any()
    B = np.vstack([np.eye(n), code])
    hold = LinearSystem(np.zeros((n + 1, n + 1)), B, np.eye(n + 1), np.zeros((n + 1, n)), period)
    hold.configure_default_state(np.r_[initial, code @ np.asarray(initial, float)])
    return hold


def _run_statistics(period: float) -> SymbolicVectorSystem:
    """The run statistics (STATISTICS) as a discrete SymbolicVectorSystem,
    advanced every control period with the step that period applies.

    Input [feasible, certified, refined, python, kkt residual, NaN] of the
    step; state x = [steps, infeasible, uncertified, refined, r_max,
    t_first, t_last, python, misses], zero by default:

        steps+       = steps + 1
        infeasible+  = infeasible + (feasible ? 0 : 1)
        uncertified+ = uncertified + (feasible ? 1 - certified : 0)
        refined+     = refined + refined_k
        r_max+       = feasible ? max(r_max, r_k) : r_max
        t_first+     = !feasible and infeasible = 0 ? t : t_first
        t_last+      = !feasible ? t : t_last
        python+      = python + python_k  (steps the Python leaf solved)
        misses+      = misses + (!python_k and certified_k ? 0 : 1)

    ``misses`` counts the steps the C++ warm start did not certify: those
    the Python leaf solved, and, with the warm start pinned
    (LoadDistribution.pin_warm_start), those it applied uncertified (the
    signal the speculative run loop rolls back on, run_loop.py). Without a
    warm start it counts every step.

    A relaxed step's residual is NaN (certificate.py): it is selected out
    by ``feasible``, never fed to the max. The output is the state, with
    NaN for "no such step yet": r_max before the first feasible step,
    the times before the first infeasible one (the NaN comes from the
    input, as a symbolic NaN constant cannot be evaluated).
    """
    t = Variable("t")
    x = MakeVectorVariable(len(STATISTICS), "statistics")
    u = MakeVectorVariable(6, "step")
    steps, infeasible, uncertified, refined, r_max, t_first, t_last, python, misses = x
    feasible_k, certified_k, refined_k, python_k, residual_k, nan = u
    feasible = feasible_k > 0.5
    warm_certified = logical_and(python_k < 0.5, certified_k > 0.5)  # NaN: not certified
    dynamics = [steps + 1.0,
                infeasible + if_then_else(feasible, 0.0, 1.0),
                uncertified + if_then_else(feasible, 1.0 - certified_k, 0.0),
                refined + refined_k,
                if_then_else(feasible, symbolic_max(r_max, residual_k), r_max),
                if_then_else(logical_or(feasible, infeasible > 0.5), t_first, t),
                if_then_else(feasible, t_last, t),
                python + python_k,
                misses + if_then_else(warm_certified, 0.0, 1.0)]
    return SymbolicVectorSystem(time=t, state=x, input=u, dynamics=dynamics,
                                output=statistics_output(x, nan), time_period=period)


def statistics_output(x, nan):
    """The ``statistics`` output (STATISTICS) of the run statistics'
    state x: the state, with ``nan`` for r_max before the first feasible
    step and for the infeasible times before the first infeasible one.
    Floats (LoadDistribution.statistics) or symbolic (the system's output)."""
    steps, infeasible, uncertified, refined, r_max, t_first, t_last, python, misses = x
    return [steps, infeasible, uncertified, refined,
            where(steps - infeasible > 0.5, r_max, nan),
            where(infeasible > 0.5, t_first, nan),
            where(infeasible > 0.5, t_last, nan), python, misses]


class LoadDistribution(Diagram):
    """The load distributor with its state (module docstring): the C++
    warm start (warm_start.WarmStart) and, where it cannot certify a step,
    the Python LoadDistributor, chosen by a PortSwitch; their memory and
    statistics in C++ primitives.

    ``compiled_warm_start`` (default true) builds the warm start where it
    applies: the active-set solver, rows that do not turn (``rows_turn``
    false: a locked box) and no moment balance; elsewhere the Python leaf
    solves every step. The warm start tests ``initial_side`` (the static
    hold's working set) first.

    Inputs ``f_d`` (2), ``m_d`` (1), ``tau_prime0``, ``tau_prime1`` (2
    each), ``grasp`` (5, grasp_matrix.ContactGeometry). Outputs
    ``f_d0``, ``f_d1`` (2 each), ``certificate`` (22, certificate.py) and
    ``statistics`` (STATISTICS: run-long counters, kkt_residual_max over
    the feasible steps; NaN where no such step yet).

    At control instant t_k the distributor reads f_d and tau' at t_k and
    its own output of t_{k-1} (held by ``previous_step``, period = the
    control period); ``previous_step`` and ``run_statistics`` advance at
    t_k with the distribution that period applies. The held value before
    the first step is ``initial_forces`` (4) and ``initial_side`` (their
    active set, one entry per QP row: the static hold's solve,
    design.ControllerDesign.f_static and static_side), zero forces and an
    empty active set when not given.

    ``internal_force`` (Phi_d0 = -Phi_d1, eq 8) only changes how the
    optimum is written as chi (chi.chi_from_forces of the logs), not the
    forces.
    """

    def __init__(self, qp: EnergyQP, *, internal_force=(0.0, 0.0), paper_g=None,
                 release_rate=None, period=1e-3, initial_forces=None, initial_side=None,
                 rows_turn=False, compiled_warm_start=True):
        super().__init__()
        self.qp = qp
        #: The control period [s]: each distribution is held that long.
        self.period = float(period)
        self.internal_force = tuple(float(v) for v in internal_force)
        leaf = LoadDistributor(qp, paper_g=paper_g, release_rate=release_rate, period=period)
        self.leaf = leaf
        #: The C++ warm start (warm_start.WarmStart), where the rows do not
        #: turn and the solver is the active-set one; None: every step is
        #: the Python leaf's.
        self.warm_start = None
        if (compiled_warm_start and qp.solver_name == "active_set" and qp.identity_hessian
                and not qp.varying_jacobians and not qp.moment_balance
                and not rows_turn):
            self.warm_start = WarmStart(qp, paper_g=leaf._paper_g, release=leaf._release,
                                        expected=initial_side)
        forces = [0.0] * 4 if initial_forces is None else [float(v) for v in initial_forces]
        side = [0] * len(qp.row_names) if initial_side is None else list(initial_side)
        #: The previous step's forces (4) and active set (10) held before
        #: the first step (the hold appends their code).
        self.initial_previous = previous = forces + active_set_vector(leaf._index, side)

        b = DiagramBuilder()
        b.AddNamedSystem("energy_qp", leaf)
        layout = leaf.layout
        mux = b.AddNamedSystem("pack_inputs", Multiplexer([n for _, n in layout]))
        nan = b.AddNamedSystem("not_yet", ConstantVectorSource([math.nan]))
        status = _CERT["status"].start
        outputs, start = {}, 0
        for name, size in PACKED_OUTPUT:   # f_d0, f_d1, certificate
            outputs[name] = [(0, start + i) for i in range(size)]
            start += size
        outputs["previous"] = [(0, i) for i in list(range(4)) + list(range(
            _CERT["active_set"].start, _CERT["active_set"].stop))]
        outputs["step"] = [(0, status + STATUS.index(name))
                           for name in ("feasible", "certified", "refined", "python")]
        outputs["step"] += [(0, _CERT["kkt"].start), (1, 0)]
        select = b.AddNamedSystem("select", selector(
            [("packed", sum(n for _, n in PACKED_OUTPUT)), ("not_yet", 1)], outputs))
        hold = b.AddNamedSystem("previous_step", _held_previous(period, previous))
        stats = b.AddNamedSystem("run_statistics", _run_statistics(period))
        self._stats = stats

        for i, (name, _) in enumerate(layout[:-1]):
            b.ExportInput(mux.get_input_port(i), name)
        b.Connect(hold.get_output_port(), mux.get_input_port(len(layout) - 1))
        b.Connect(mux.get_output_port(), leaf.get_input_port())
        applied = leaf.get_output_port()
        if self.warm_start is not None:
            warm = b.AddNamedSystem("warm_start", self.warm_start)
            switch = b.AddNamedSystem("switch", PortSwitch(sum(n for _, n in PACKED_OUTPUT)))
            self._switch = switch
            self._warm_index = switch.DeclareInputPort("warm_start").get_index()
            choice = b.AddNamedSystem("choice", WarmOrSolve(
                self._warm_index, switch.DeclareInputPort("solve").get_index()))
            for name in ("f_d", "tau_prime0", "tau_prime1", "grasp"):
                b.ConnectInput(name, warm.GetInputPort(name))
            b.Connect(hold.get_output_port(), warm.GetInputPort("previous"))
            b.Connect(warm.GetOutputPort("packed"), switch.GetInputPort("warm_start"))
            b.Connect(leaf.get_output_port(), switch.GetInputPort("solve"))
            b.Connect(warm.GetOutputPort("certified"), choice.get_input_port())
            b.Connect(choice.get_output_port(), switch.get_port_selector_input_port())
            applied = switch.get_output_port()
        self._applied = applied
        b.Connect(applied, select.get_input_port(0))
        b.Connect(nan.get_output_port(), select.get_input_port(1))
        b.Connect(select.GetOutputPort("previous"), hold.get_input_port())
        b.Connect(select.GetOutputPort("step"), stats.get_input_port())
        for name, _ in PACKED_OUTPUT:
            b.ExportOutput(select.GetOutputPort(name), name)
        b.ExportOutput(stats.get_output_port(), "statistics")
        b.BuildInto(self)

    split_certificate = staticmethod(split_certificate)

    @property
    def applied(self):
        """The packed output port (PACKED_OUTPUT) of the step applied: the
        warm start's or the Python leaf's, as the switch chose."""
        return self._applied

    def solution(self, root_context) -> typing.Dict[str, np.ndarray]:
        """This step's packed output, split (split_packed), at a root context."""
        system = self._applied.get_system()
        return split_packed(self._applied.Eval(system.GetMyContextFromRoot(root_context)))

    def pin_warm_start(self, root_context):
        """Fixes the switch to the warm start in ``root_context``: its
        distribution is applied every step, certified or not, and
        WarmOrSolve (the step's Python callback) is not evaluated. For a
        run loop that reads warm_start_misses after each chunk of steps and
        runs a chunk with a miss again in an unpinned context
        (run_loop.SpeculativeRun); a pinned context cannot be unpinned."""
        if self.warm_start is None:
            raise ValueError("pin_warm_start: this distributor has no C++ warm start")
        context = self._switch.GetMyMutableContextFromRoot(root_context)
        self._switch.get_port_selector_input_port().FixValue(
            context, AbstractValue.Make(self._warm_index))

    def hold_active_set(self, root_context):
        """Makes the distribution of every step the solution on the
        previous step's active set (its held state), whatever it would
        choose: the warm start pinned in ``root_context`` where there is
        one, else the Python leaf told so (for every context of this
        diagram: build a diagram for it). The closed loop is then smooth in
        its state on that piece (EnergyQP.solve_step_on), the map
        simulation/linearize.py differentiates (experiments/stability.py)."""
        if self.warm_start is not None:
            self.pin_warm_start(root_context)
        else:
            self.leaf.hold_previous_active_set = True

    def warm_start_misses(self, root_context) -> int:
        """Steps so far the warm start did not certify (the statistics' state)."""
        return int(self._statistic(root_context, "warm_start_misses"))

    def warm_start_certified(self, root_context) -> bool:
        """Whether the warm start certifies the distribution of this
        context's time (False without a warm start)."""
        if self.warm_start is None:
            return False
        port = self.warm_start.GetOutputPort("certified")
        return _warm_start_chosen(port.Eval(self.warm_start.GetMyContextFromRoot(root_context))[0])

    def _statistic(self, root_context, name: str) -> float:
        """One entry of the statistics' state (STATISTICS)."""
        state = self._stats.GetMyContextFromRoot(root_context).get_discrete_state_vector()
        return state.GetAtIndex(STATISTICS.index(name))

    def statistics(self, root_context) -> np.ndarray:
        """The ``statistics`` output (STATISTICS) at a root context, read
        from the statistics' state alone (statistics_output): unlike the
        port, it does not evaluate this step's distribution, so it can be
        read after a step that failed."""
        state = self._stats.GetMyContextFromRoot(root_context).get_discrete_state_vector()
        return np.array(statistics_output(state.CopyToVector().tolist(), math.nan), float)

    def infeasible_steps(self, root_context) -> int:
        """Infeasible steps counted so far (the statistics' state)."""
        return int(self._statistic(root_context, "infeasible_steps"))

    def first_infeasible_time(self, root_context) -> float:
        """Time of the first infeasible step (NaN before one), from the
        statistics."""
        return float(self.statistics(root_context)[STATISTICS.index("first_infeasible_time")])
