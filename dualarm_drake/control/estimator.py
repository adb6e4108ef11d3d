"""The object's state measured from the leader's joints (paper section 2)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.control.affine import AffineBlock, affine_map


def leader_estimate(arm0_state, *, J0, c0):
    """x0 = J0 q0 + c0, xd0 = J0 qd0 (section 2): floats, arrays or symbolic."""
    J0 = np.asarray(J0, float)
    return np.concatenate([J0 @ arm0_state[:2] + np.asarray(c0, float), J0 @ arm0_state[2:]])


class LeaderObjectEstimator(AffineBlock):
    """x0 = J0 q0 + c0, xd0 = J0 qd0: the object frame sits at the leader's
    (arm 0's) task frame, shifted by the constant grasp offset c0 so that x0
    is the box centre while the fingertip stays in static contact.

    Input ``arm0_state`` = [q01, q02, v01, v02]; output ``x_measured`` =
    [x0, xd0] (4). Slip of the leader's fingertip on the box shows up as an
    error of this estimate against the plant's own box state (logged beside
    it), which is exactly the paper's caveat. An AffineBlock (C++).
    """

    def __init__(self, J0, c0):
        D, y0 = affine_map(lambda x: leader_estimate(x, J0=J0, c0=c0), [4])
        super().__init__("leader_object_estimator", [("arm0_state", 4)], "x_measured", D=D, y0=y0)
