"""Run-long statistics of the distributor, kept in the Context so that none
is lost to a coarse log period."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

#: Layout of the ``statistics`` output.
FIELDS = ("steps", "infeasible_steps", "uncertified_steps", "refined_steps",
          "kkt_residual_max", "first_infeasible_time", "last_infeasible_time")


class DistributorStatistics(LeafSystem):
    """Counts, every control period, the distributor's infeasible,
    uncertified and refined steps and its largest KKT residual.

    Inputs ``status`` and ``kkt`` of the LoadDistributor; output
    ``statistics`` (see FIELDS; kkt_residual_max is NaN until the first
    feasible step, the times until the first infeasible one).
    """

    def __init__(self, period: float):
        super().__init__()
        self._status = self.DeclareVectorInputPort("status", 6)
        self._kkt = self.DeclareVectorInputPort("kkt", 5)
        init = np.zeros(len(FIELDS))
        init[4:] = np.nan
        self._stats = self.DeclareDiscreteState(init)
        self.DeclareStateOutputPort("statistics", self._stats)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _update(self, context, state):
        n, infeasible, uncertified, refined, rmax, t_first, t_last = \
            context.get_discrete_state(self._stats).value()
        feasible, certified, was_refined = self._status.Eval(context)[:3]
        residual = self._kkt.Eval(context)[0]
        t = context.get_time()
        if not feasible:
            # The relaxed QP's optimality is not the grasp's: it is counted
            # here, not in the KKT residual.
            infeasible += 1
            t_first = t if np.isnan(t_first) else t_first
            t_last = t
        else:
            uncertified += not certified
            rmax = residual if np.isnan(rmax) else max(rmax, residual)
        state.get_mutable_discrete_state(self._stats).SetFromVector(
            [n + 1, infeasible, uncertified, refined + was_refined, rmax, t_first, t_last])
