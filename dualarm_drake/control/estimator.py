"""The object's state as the controller measures it (paper section 2, and
the pose sensor beyond the paper)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.control.affine import formula_block
from dualarm_drake.control.arm_actuation import rotate

SOURCES = ("leader", "pose_sensor")


def object_estimate(arm0_state, pose, *, J0, base0, grasp_offset0, source, turning):
    """x_measured = [x0, y0, theta, xd0, yd0, thetad] (6).

    theta and thetad come from the object pose sensor (pose = [x, y, theta,
    xd, yd, thetad]). x0, xd0 from ``source``:
      - "leader": the paper's estimate from arm 0's joints (section 2), the
        fingertip centre c0 = J0 q0 + b0 carried to the box centre by the
        grasp offset d0 turned with the box, x0 = c0 + R(theta) d0, xd0 =
        J0 qd0 + thetad S R(theta) d0 (turning=False: the box cannot turn,
        x0 = c0 + d0);
      - "pose_sensor": the pose sensor's x, y and rates.
    Floats, arrays or symbolic expressions."""
    if source == "pose_sensor":
        return np.asarray(pose)
    J0 = np.asarray(J0, float)
    Rd, SRd = rotate(pose[2], np.asarray(grasp_offset0, float), turning)
    x = J0 @ arm0_state[:2] + np.asarray(base0, float) + Rd
    xd = J0 @ arm0_state[2:] + (pose[5] * SRd if turning else 0.0)
    return np.concatenate([x, pose[2:3], xd, pose[5:6]])


def LeaderObjectEstimator(J0, base0, grasp_offset0, *, source="leader", turning=False):
    """object_estimate as a C++ block: inputs ``arm0_state`` (4) and
    ``pose`` (6, the object pose sensor), output ``x_measured`` (6). Slip
    of the leader's fingertip on the box shows up as an error of the leader
    estimate against the plant's own box state (logged beside it), which
    is exactly the paper's caveat."""
    if source not in SOURCES:
        raise ValueError(f"source = {source!r}: must be one of {SOURCES}")
    return formula_block(
        "leader_object_estimator", [("arm0_state", 4), ("pose", 6)], "x_measured",
        lambda x, p: object_estimate(x, p, J0=J0, base0=base0, grasp_offset0=grasp_offset0,
                                     source=source, turning=turning))
