"""The object's state measured from the leader's joints (paper section 2)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class LeaderObjectEstimator(LeafSystem):
    """x0 = J0 q0 + c0, xd0 = J0 qd0: the object frame sits at the leader's
    (arm 0's) task frame, shifted by the constant grasp offset c0 so that x0
    is the box centre while the fingertip stays in static contact.

    Input ``arm0_state`` = [q01, q02, v01, v02]; output ``x_measured`` =
    [x0, xd0] (4). Slip of the leader's fingertip on the box shows up as an
    error of this estimate against the plant's own box state (logged beside
    it), which is exactly the paper's caveat.
    """

    def __init__(self, J0, c0):
        super().__init__()
        self._J0 = np.asarray(J0, float)
        self._c0 = np.asarray(c0, float)
        self._Jl, self._cl = self._J0.tolist(), self._c0.tolist()
        self._arm0 = self.DeclareVectorInputPort("arm0_state", 4)
        self.DeclareVectorOutputPort(
            "x_measured", 4, self._calc,
            prerequisites_of_calc={self._arm0.ticket()})

    def _calc(self, context, output: BasicVector):
        q0, q1, v0, v1 = self._arm0.Eval(context).tolist()
        (j00, j01), (j10, j11) = self._Jl
        c0, c1 = self._cl
        output.SetFromVector([j00 * q0 + j01 * q1 + c0, j10 * q0 + j11 * q1 + c1,
                              j00 * v0 + j01 * v1, j10 * v0 + j11 * v1])
