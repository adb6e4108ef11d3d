"""White sensor noise as Drake C++ systems: a RandomSource, and the hold
that makes a step's logged sample read the noise that step applies."""

from __future__ import annotations

from pydrake.common import RandomDistribution
from pydrake.systems.primitives import RandomSource, ZeroOrderHold


class WhiteNoise:
    """w ~ N(0, I) of ``size``, a new draw every ``period``, added to a
    builder as two C++ systems:

        RandomSource f"{name}" --> ZeroOrderHold f"{name}_hold" --> output

    The RandomSource draws in an unrestricted update at each t_k, which
    Drake runs before the discrete updates of t_k; a log sample of t_k is
    published before both (at the end of the step that reaches t_k). Read
    straight from the source, the sample would show the forces computed
    from the previous draw, which no step applies. Behind the hold, the
    discrete updates of t_k and the sample of t_k both read the draw of
    t_(k-1): what the log shows is what the loop applied. The hold starts
    at the first draw (set_random_state), so the readings are noisy from
    t = 0. The generator and the hold are state of the Context.
    """

    def __init__(self, builder, name: str, size: int, period: float):
        self._source = builder.AddNamedSystem(
            name, RandomSource(RandomDistribution.kGaussian, size, period))
        self._hold = builder.AddNamedSystem(f"{name}_hold", ZeroOrderHold(period, size))
        builder.Connect(self._source.get_output_port(), self._hold.get_input_port())

    def get_output_port(self):
        return self._hold.get_output_port()

    def set_random_state(self, root_context, generator):
        """Seeds the source from ``generator`` (a RandomGenerator) and
        holds its first draw."""
        source = self._source.GetMyMutableContextFromRoot(root_context)
        self._source.SetRandomContext(source, generator)
        self._hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState(
            self._source.get_output_port().Eval(source))
