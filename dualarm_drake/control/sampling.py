"""The controllers' clock.

Why the controllers' periodic updates are *discrete* updates, and the
plant's output ports are not sampled (MultibodyPlantConfig
use_sampled_output_ports = false): the discrete MultibodyPlant then
advances its state in a discrete update too, and Drake's simulator computes
all discrete updates of an instant from one context. Every update at t_k
reads the same (plant state x_k, controller states s_k) as the actuation
applied at t_k: the certified distribution is computed once per step and is
the one applied, and no update sees a plant state the actuation did not.
The plant's contact outputs are those of the step about to be taken, from
the same contact solve as that step (cached), so the logged contact force
at t_k is the one the actuation logged at t_k produces.

(With sampled output ports the plant steps in an unrestricted update, and
every unrestricted update makes the simulator gather every system's
witness functions again, a cost per step and per Python system.)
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
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)

    def sample_now(self, context):
        context.SetDiscreteState(self._x, self._u.Eval(context))

    def _sample(self, context, state):
        state.get_mutable_value(self._x)[:] = (self._u.Eval(context))
