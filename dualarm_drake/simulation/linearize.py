"""The closed loop's one-step map x_{k+1} = Phi(x_k), linearised at a state
of a run: its Jacobian by central differences, and its spectrum.

x is every discrete state of the diagram: each group of each leaf system
with discrete state, concatenated in the diagram's own order (a depth-first
walk of its subsystems, the order of DiagramDiscreteValues). A diagram whose
periodic discrete updates share one period h has Phi(x) =
EvalUniquePeriodicDiscreteUpdate at the context's time, every update of that
instant from the one state (the simulator's own step, diagram.py "The
clock"). A diagram of several periods (a controller slower than its plant)
has Phi over their least common multiple T, run by a Simulator from the
context's time t to t + T (every update of t, t + h, ..., t + T - h).

Drake's System.Linearize refuses a diagram with several discrete groups;
this is the same linearisation, per state group. Its Jacobian
(central_jacobian) is (Phi(x + h_j e_j) - Phi(x - h_j e_j)) / (2 h_j)
column by column, h_j = step max(1, |x_j|): two steps give two Jacobians
whose spectra agreeing is the check that the differences are in the map's
linear range and above its round-off (docs/theory.md, "The closed loop's
spectrum").
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import Diagram, PortDataType


@dataclasses.dataclass(frozen=True)
class StateSlot:
    """One entry of x: the leaf system (its path in the diagram), the
    group, the index in the group, and the system's own name of it
    (MultibodyPlant's state names; the index otherwise)."""

    system: str
    group: int
    index: int
    name: str


def _leaves(system, context, path=""):
    """(path, leaf system, leaf context) of every leaf, depth first."""
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            yield from _leaves(sub, system.GetSubsystemContext(sub, context),
                               f"{path}/{sub.get_name()}" if path else sub.get_name())
    else:
        yield path, system, context


def state_slots(diagram, context) -> typing.List[StateSlot]:
    """Every entry of x, in order (module docstring)."""
    slots = []
    for path, leaf, leaf_context in _leaves(diagram, context):
        names = None
        if hasattr(leaf, "GetStateNames") and leaf_context.num_discrete_state_groups():
            try:
                names = list(leaf.GetStateNames(add_model_instance_prefix=False))
            except RuntimeError:
                names = None
        for g in range(leaf_context.num_discrete_state_groups()):
            n = leaf_context.get_discrete_state(g).size()
            for i in range(n):
                name = names[i] if names is not None and len(names) == n else str(i)
                slots.append(StateSlot(path, g, i, name))
    total = sum(context.get_discrete_state(g).size()
                for g in range(context.num_discrete_state_groups()))
    assert len(slots) == total, (len(slots), total)
    return slots


def discrete_state(context) -> np.ndarray:
    """x: every discrete group of the (root) context, concatenated."""
    return discrete_state_values(context.get_discrete_state())


def set_discrete_state(context, x) -> None:
    """Writes x (discrete_state's layout) into the context's groups."""
    k = 0
    for g in range(context.num_discrete_state_groups()):
        n = context.get_discrete_state(g).size()
        context.SetDiscreteState(g, np.asarray(x[k:k + n], float))
        k += n


class OneStepMap:
    """Phi(x) of ``diagram`` at the time of ``context`` (module docstring).

    The context is cloned: its inputs, parameters and time are those Phi
    holds; only its discrete state changes from call to call.

    Args:
        diagram: a diagram of discrete state only (no continuous state).
        context: its root context at time t.
        period: T, the least common multiple of the diagram's update
            periods, for a diagram whose updates do not share one period
            (Drake's Python API does not list a diagram's periodic events);
            None: the unique period, required then.
    """

    def __init__(self, diagram, context, period: typing.Optional[float] = None):
        if context.num_continuous_states():
            raise ValueError("OneStepMap: the diagram has continuous state; Phi is the map "
                             "of a discrete diagram")
        self.diagram = diagram
        self._context = context.Clone()
        self.time = float(context.get_time())
        unique = diagram.GetUniquePeriodicDiscreteUpdateAttribute()
        if unique is not None and abs(unique.offset_sec()) < 1e-15:
            self.period = float(unique.period_sec())
            self._simulator = None
        elif period is None:
            raise ValueError("OneStepMap: the diagram's updates have several periods: give "
                             "period, their least common multiple")
        else:
            self.period = float(period)
            self._simulator = Simulator(diagram, self._context.Clone())
        #: Whether every update shares one period (Phi is one
        #: EvalUniquePeriodicDiscreteUpdate; hybrid_jacobian needs it).
        self.unique_period = self._simulator is None
        self.x0 = discrete_state(self._context)
        self.slots = state_slots(diagram, self._context)

    def __call__(self, x) -> np.ndarray:
        if self._simulator is None:
            set_discrete_state(self._context, x)
            return discrete_state_values(self.diagram.EvalUniquePeriodicDiscreteUpdate(
                self._context))
        context = self._simulator.get_mutable_context()
        # The whole saved state first (a random source's generator is
        # abstract state: each call must draw the same noise), then x.
        context.SetTimeStateAndParametersFrom(self._context)
        set_discrete_state(context, x)
        self._simulator.Initialize(InitializeParams(suppress_initialization_events=True))
        self._simulator.AdvanceTo(self.time + self.period)
        return discrete_state(context)


def discrete_state_values(values) -> np.ndarray:
    """A DiscreteValues' groups, concatenated (floats, or AutoDiffXd)."""
    return np.concatenate([values.get_vector(g).CopyToVector()
                           for g in range(values.num_groups())] or [np.zeros(0)])


def central_jacobian(phi: OneStepMap, step: float, x=None) -> np.ndarray:
    """dPhi/dx at x (phi.x0 when not given) by central differences, the
    step h_j = step max(1, |x_j|) for state j (module docstring)."""
    return central_differences(phi, phi.x0 if x is None else np.asarray(x, float), step)


def central_differences(fn, x, step: float) -> np.ndarray:
    """d fn / dx at x, column j (fn(x + h_j e_j) - fn(x - h_j e_j)) / (2
    h_j), h_j = step max(1, |x_j|)."""
    x = np.asarray(x, float)
    columns = []
    for j in range(len(x)):
        h = step * max(1.0, abs(x[j]))
        plus, minus = x.copy(), x.copy()
        plus[j] += h
        minus[j] -= h
        columns.append((np.asarray(fn(plus)) - np.asarray(fn(minus))) / (2.0 * h))
    return np.column_stack(columns)


@dataclasses.dataclass
class Spectrum:
    """The eigen-decomposition of a one-step Jacobian.

    Args:
        eigenvalues: lambda_k (complex), sorted by |lambda| descending.
        vectors: the right eigenvectors, column k for lambda_k.
        participation: p[k, j] = |w_kj v_jk| / sum_j (the share of state j
            in mode k; w the left eigenvectors, rows of V^-1), or the mode
            shape's |v_jk|^2 share where V is too ill-conditioned to invert
            (a defective or nearly repeated eigenvalue).
        period: T, the map's time step [s].
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray
    participation: np.ndarray
    period: float

    @property
    def rates(self) -> np.ndarray:
        """log|lambda| / T [1/s] (-inf for lambda = 0)."""
        with np.errstate(divide="ignore"):
            return np.log(np.abs(self.eigenvalues)) / self.period

    @property
    def frequencies(self) -> np.ndarray:
        """|arg lambda| / (2 pi T) [Hz]."""
        return np.abs(np.angle(self.eigenvalues)) / (2.0 * math.pi * self.period)


def unread_states(J, tol: float = 0.0) -> np.ndarray:
    """The states no other state's next value depends on (J's column j
    zero off its diagonal, to tol): counters and statistics. J is block
    triangular in them, so each one's eigenvalue is its own diagonal
    entry whatever its row holds (a counter's jump where a perturbation
    flips what it counts included)."""
    J = np.asarray(J, float)
    off = np.abs(J - np.diag(np.diag(J)))
    return np.flatnonzero(off.max(axis=0) <= tol)


def spectrum(J, period: float, unread=()) -> Spectrum:
    """The eigenvalues, eigenvectors and participation of J (Spectrum).
    The rows of the ``unread`` states (unread_states) are cut down to
    their diagonal first: the eigenvalues are the same (J is block
    triangular in them), and their modes become their own unit vectors
    instead of amplified copies of the others'."""
    J = np.array(J, float)
    for j in unread:
        J[j, :] = np.where(np.arange(len(J)) == j, J[j, j], 0.0)
    lam, V = np.linalg.eig(J)
    order = np.lexsort((np.angle(lam), -np.abs(lam)))
    lam, V = lam[order], V[:, order]
    if np.linalg.cond(V) < 1e10:
        W = np.linalg.inv(V)
        p = np.abs(W * V.T)
    else:
        p = np.abs(V.T) ** 2
    p = p / np.maximum(p.sum(axis=1, keepdims=True), 1e-300)
    return Spectrum(lam, V, p, float(period))


def plant_slots(phi: OneStepMap, plant_path: str) -> np.ndarray:
    """The indices of x that are the plant's state (its discrete group)."""
    return np.array([k for k, s in enumerate(phi.slots) if s.system == plant_path], int)


def hybrid_jacobian(phi: OneStepMap, plant, plant_path: str, plant_ad_diagram,
                    step: float, differences=None) -> np.ndarray:
    """dPhi/dx with the plant's rows by AutoDiffXd, the rest by central
    differences (central_jacobian's step; ``differences``: that Jacobian,
    when already taken).

    The plant's next state P(x_p, w) is a function of its own state x_p
    and of its vector inputs w (the arms' actuation, the disturbance), and
    w = w(x) is the controller's output at x. AutoDiffXd through the
    plant's discrete update (SAP's derivatives through its contact solve)
    gives dP/dx_p and dP/dw exactly at the converged solve, where a
    difference of two solves sees their stopping tolerance; dw/dx comes
    from central differences of the controller's outputs (plain
    arithmetic, the distributor held on its active set). So

        rows of x_p:  dP/dx_p (at x_p's columns) + dP/dw dw/dx.

    ``plant`` is the MultibodyPlant in phi's diagram, ``plant_path`` its
    path (state_slots' system), ``plant_ad_diagram`` a diagram of
    AutoDiffXd holding a plant of the same model named "plant" and its
    SceneGraph (the station's add_plant converted)."""
    J = np.array(central_jacobian(phi, step) if differences is None else differences, float)
    rows = plant_slots(phi, plant_path)
    x = phi.x0
    context = phi._context
    set_discrete_state(context, x)
    plant_context = plant.GetMyContextFromRoot(context)
    ports = [plant.get_input_port(i) for i in range(plant.num_input_ports())]
    vector_ports = [p for p in ports if p.get_data_type() == PortDataType.kVectorValued
                    and p.HasValue(plant_context)]
    w0 = np.concatenate([p.Eval(plant_context) for p in vector_ports])

    def inputs(xv):
        set_discrete_state(context, xv)
        return np.concatenate([p.Eval(plant_context) for p in vector_ports])

    dw = central_differences(inputs, x, step)
    set_discrete_state(context, x)

    ad = plant_ad_diagram
    ad_context = ad.CreateDefaultContext()
    ad_context.SetTime(AutoDiffXd(context.get_time()))
    plant_ad = ad.GetSubsystemByName("plant")
    ad_plant_context = plant_ad.GetMyMutableContextFromRoot(ad_context)
    xp = x[rows]
    seeds = InitializeAutoDiff(np.concatenate([xp, w0]))[:, 0]
    plant_ad.SetPositionsAndVelocities(ad_plant_context, seeds[:len(xp)])
    k = len(xp)
    for p in vector_ports:
        size = p.size()
        plant_ad.get_input_port(p.get_index()).FixValue(ad_plant_context, seeds[k:k + size])
        k += size
    update = ad.EvalUniquePeriodicDiscreteUpdate(ad_context)
    nxt = discrete_state_values(update)
    value = ExtractValue(nxt)[:, 0]
    G = ExtractGradient(nxt)
    if not np.allclose(value, phi(x)[rows], rtol=0, atol=1e-9 * max(1.0, np.abs(value).max())):
        raise ValueError("hybrid_jacobian: the AutoDiffXd plant's step is not the diagram's")
    dP_dxp, dP_dw = G[:, :len(xp)], G[:, len(xp):]
    J[rows, :] = dP_dw @ dw
    J[np.ix_(rows, rows)] += dP_dxp
    return J
