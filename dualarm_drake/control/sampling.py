"""The controllers' clock.

Why the controllers' periodic updates are *unrestricted* updates: the
discrete MultibodyPlant (with sampled output ports) advances its state in
an unrestricted update, and Drake's simulator runs all unrestricted updates
of an instant together, before the discrete ones. Updating the controllers'
states (the TIRT, the sliding integral, the distributor's memory and
counters) in the same pass makes every update at t_k read the same context
as the actuation applied at t_k, (plant state x_k, controller states s_k):
the certified distribution is computed once per step and is the one
applied, and no update sees a plant state the actuation did not.
"""

import math

from pydrake.systems.framework import LeafSystem


def sample_time(t: float, period: float) -> float:
    """The latest control instant k * period <= t (robust to rounding: a t
    that is a multiple of period up to 1e-9 periods counts as that instant)."""
    return math.floor(t / period + 1e-9) * period


class SampleAndHold(LeafSystem):
    """Samples its input every `period` (in the same pass as the plant's
    step, see the module docstring) and holds it: the measurement of a
    controller slower than the plant. Call sample_now() once the plant's
    initial state is set, so that the systems initialised from the
    measurement (the TIRT) read the initial state, not the default."""

    def __init__(self, size: int, period: float):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", size)
        self._x = self.DeclareDiscreteState(size)
        self.DeclareStateOutputPort("y", self._x)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._sample)

    def sample_now(self, context):
        context.SetDiscreteState(self._x, self._u.Eval(context))

    def _sample(self, context, state):
        state.get_mutable_discrete_state(self._x).SetFromVector(self._u.Eval(context))
