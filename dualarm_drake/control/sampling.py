"""Sample instants of the controllers' clock."""

import math


def sample_time(t: float, period: float) -> float:
    """The latest control instant k * period <= t (robust to rounding: a t
    that is a multiple of period up to 1e-9 periods counts as that instant)."""
    return math.floor(t / period + 1e-9) * period


from pydrake.systems.framework import LeafSystem  # noqa: E402

#: Why the controllers' periodic updates are *unrestricted* updates: the
#: discrete MultibodyPlant (with sampled output ports) advances its state in
#: an unrestricted update, and Drake's simulator runs all unrestricted
#: updates of an instant together, before the discrete ones. Updating the
#: controllers' states in the same pass makes every update at t_k read the
#: same context as the actuation applied at t_k: (plant state x_k,
#: controller states s_k), so the certified distribution is computed once
#: per step and is the one applied.
UPDATE_NOTE = __doc__


class SampleAndHold(LeafSystem):
    """Samples its input every `period` (in the same pass as the plant's
    step, see UPDATE_NOTE) and holds it: the measurement of a controller
    slower than the plant."""

    def __init__(self, size: int, period: float):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", size)
        self._x = self.DeclareDiscreteState(size)
        self.DeclareStateOutputPort("y", self._x)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample_discrete)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._sample)

    def _sample_discrete(self, context, values):
        values.get_mutable_vector(self._x).SetFromVector(self._u.Eval(context))

    def _sample(self, context, state):
        state.get_mutable_discrete_state(self._x).SetFromVector(self._u.Eval(context))
