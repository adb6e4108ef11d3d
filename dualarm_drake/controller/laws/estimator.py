"""The object's state as the controller measures it (paper section 2, and
the pose sensor beyond the paper)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.blocks import formula_block
from dualarm_drake.controller.laws.arm_actuation import rolling_offset, tip_rolling

from dualarm_drake.scenario.choices import SOURCES


def object_estimate(arm0_state, pose, *, kinematics0, grasp_offset0, source, turning, roll0=0.0,
                    tip_roll0=0.0, tip_angle0=0.0):
    """x_measured = [x0, y0, theta, xd0, yd0, thetad] (6).

    theta and thetad come from the object pose sensor (pose = [x, y, theta,
    xd, yd, thetad]). x0, xd0 from ``source``:
      - "leader": the paper's estimate from arm 0's joints (section 2), the
        fingertip centre c0 = p_0(q0) (kinematics0: J0 q0 + b0 for the
        paper's arm, a planar chain's p(q) otherwise) carried to the box centre by the
        grasp offset turned with the box and rolled (arm_actuation.
        rolling_offset p of o0 = -d0, roll0): x0 = c0 - p(theta), xd0 =
        J0(q0) qd0 - p'(theta) thetad (turning=False: the box cannot turn,
        x0 = c0 + d0);
      - "pose_sensor": the pose sensor's x, y and rates.
    Floats, arrays or symbolic expressions."""
    if source == "pose_sensor":
        return np.asarray(pose)
    n = kinematics0.num_joints
    c0, cd0 = kinematics0.fingertip(arm0_state[:n]), kinematics0.velocity(arm0_state[:n],
                                                                         arm0_state[n:])
    if not turning:
        x, xd = c0 + np.asarray(grasp_offset0, float), cd0
    else:
        p, p1, _ = rolling_offset(pose[2], -np.asarray(grasp_offset0, float), roll0)
        x, xd = c0 - p, cd0 - p1 * pose[5]
    if not kinematics0.linear:
        # a fingertip that turns with its link rolls along the face, its
        # centre moving relative to the box's (arm_actuation.tip_rolling)
        roll_p, roll_pd = tip_rolling(kinematics0, arm0_state, tip_roll0, tip_angle0,
                                      *((pose[2], pose[5]) if turning else ()))
        x, xd = x + roll_p, xd + roll_pd
    return np.concatenate([x, pose[2:3], xd, pose[5:6]])


def LeaderObjectEstimator(kinematics0, grasp_offset0, *, source="leader", turning=False,
                          roll0=0.0, tip_roll0=0.0, tip_angle0=0.0):
    """object_estimate as a C++ block: inputs ``arm0_state`` (4) and
    ``pose`` (6, the object pose sensor), output ``x_measured`` (6). Slip
    of the leader's fingertip on the box shows up as an error of the leader
    estimate against the plant's own box state (logged beside it), which
    is exactly the paper's caveat."""
    if source not in SOURCES:
        raise ValueError(f"source = {source!r}: must be one of {SOURCES}")
    return formula_block(
        "leader_object_estimator", [("arm0_state", 2 * kinematics0.num_joints), ("pose", 6)],
        "x_measured",
        lambda x, p: object_estimate(x, p, kinematics0=kinematics0, grasp_offset0=grasp_offset0,
                                     source=source, turning=turning, roll0=roll0,
                                     tip_roll0=tip_roll0, tip_angle0=tip_angle0))
