"""Where the fingertips sit on a box at a given pose, and the arm
configurations that put them there: the grasp's geometry, shared by the
station (its initial pose) and the design (the path's reach)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.robot.description import ARMS
from dualarm_drake.scenario.validation import ScenarioError


def fingertip_positions(scenario, box_xy, penetration=(0.0, 0.0)):
    """Fingertip centres that touch the faces of the level box at box_xy
    (arm 0 the left face, arm 1 the right), each pressing penetration[i]
    into the box."""
    w = scenario.object.size[0]
    r0, r1 = scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius
    x, y = box_xy
    return (np.array([x - 0.5 * w - r0 + penetration[0], y]),
            np.array([x + 0.5 * w + r1 - penetration[1], y]))


def joint_positions_for_object(kinematics, scenario, box_xy, penetration=(0.0, 0.0)):
    """Each arm's joint positions (a tuple, in ARMS order) that grasp the
    level box at box_xy, from each arm's LinearKinematics."""
    tips = fingertip_positions(scenario, box_xy, penetration)
    return tuple(k.joint_positions(tip) for k, tip in zip(kinematics, tips))


def check_reach(scenario, kinematics, path: str, box_xy) -> None:
    """Both arms can grasp the box centred at box_xy within their joint
    limits; ScenarioError naming ``path`` (the scenario field that puts the
    box there) otherwise."""
    for name, q in zip(ARMS, joint_positions_for_object(kinematics, scenario, box_xy)):
        lim = getattr(scenario, name)
        for j, qj in enumerate(q):
            if not lim.joint_lower <= qj <= lim.joint_upper:
                raise ScenarioError(
                    f"{path} = {list(box_xy)!r}: must be reachable: {name} joint {j + 1} would "
                    f"need q = {qj:.3f} m, outside [{lim.joint_lower}, {lim.joint_upper}] "
                    f"({name}.joint_lower/upper)")
