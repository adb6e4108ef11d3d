"""Where the fingertips sit on a box at a given pose, and the arm
configurations that put them there: the grasp's geometry, shared by the
station (its initial pose) and the design (the path's reach)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.robot.description import ARMS
from dualarm_drake.scenario.validation import ScenarioError


def fingertip_positions(scenario, box_xy, penetration=(0.0, 0.0), theta=0.0):
    """Fingertip centres that touch the faces of the box at box_xy (arm 0
    the left face, arm 1 the right) at the faces' centres, each pressing
    penetration[i] into the box; the box level, or turned by theta."""
    w = scenario.object.size[0]
    r0, r1 = scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius
    x, y = box_xy
    if theta == 0.0:
        return (np.array([x - 0.5 * w - r0 + penetration[0], y]),
                np.array([x + 0.5 * w + r1 - penetration[1], y]))
    n = np.array([np.cos(theta), np.sin(theta)])
    return (np.array([x, y]) - (0.5 * w + r0 - penetration[0]) * n,
            np.array([x, y]) + (0.5 * w + r1 - penetration[1]) * n)


def rolling_radius(scenario, i, tip_to_box_x) -> float:
    """r_i - delta_i / 2: the radius fingertip i rolls on when it turns with
    its link. A compliant sphere rolls about its contact point, which
    Drake's point contact puts halfway through the penetration delta_i
    (measured: 0.52 delta per radian of the sphere's turn on revolute_ramp's
    robust case's 373 N squeeze); delta_i = w/2 + r_i - |tip_to_box_x|, the
    x distance of the box's centre from the fingertip's on a level box."""
    r = float(getattr(scenario, ARMS[i]).fingertip_radius)
    delta = 0.5 * scenario.object.size[0] + r - abs(float(tip_to_box_x))
    return r - 0.5 * delta


def joint_positions_for_object(kinematics, scenario, box_xy, penetration=(0.0, 0.0)):
    """Each arm's joint positions (a tuple, in ARMS order) that grasp the
    level box at box_xy, from each arm's LinearKinematics."""
    tips = fingertip_positions(scenario, box_xy, penetration)
    return tuple(k.joint_positions(tip) for k, tip in zip(kinematics, tips))


#: The spacing of the path's samples for the reach and singularity checks
#: and the design's apparent masses [m of box travel].
PATH_SPACING = 0.005


def path_points(scenario):
    """(t, box_xy, theta) samples of the box's reference poses: the start
    (object.initial_position, level, t = 0) and each segment of the path at
    most PATH_SPACING apart (and 0.01 rad of its turn), its corners
    included; t the time along the path the sample is reached."""
    r = scenario.reference
    w = np.asarray(r.waypoints, float)
    th = np.zeros(len(w)) if r.orientations is None else np.asarray(r.orientations, float)
    out = [(0.0, np.asarray(scenario.object.initial_position, float), 0.0)]
    t = float(r.start_time)
    for k, duration in enumerate(r.segment_durations):
        n = max(1, int(np.ceil(np.linalg.norm(w[k + 1] - w[k]) / PATH_SPACING)),
                int(np.ceil(abs(th[k + 1] - th[k]) / 0.01)))
        for s in np.linspace(0.0, 1.0, n + 1):
            out.append((t + s * duration, w[k] + s * (w[k + 1] - w[k]),
                        float(th[k] + s * (th[k + 1] - th[k]))))
        t += duration
    return out


def path_samples(scenario, kinematics, i):
    """((theta, q), ...): arm i's configurations q grasping the box, turned
    by theta, along path_points (those it can reach; check_path refuses
    the others)."""
    out = []
    for _, box, theta in path_points(scenario):
        try:
            tip = fingertip_positions(scenario, box, theta=theta)[i]
            out.append((theta, np.asarray(_joints(kinematics, tip, theta), float)))
        except ValueError:
            continue
    return tuple(out)


def check_reach(scenario, kinematics, path: str, box_xy, t=None, theta=0.0) -> None:
    """Both arms can grasp the box centred at box_xy within their reach,
    their joint limits and, for an arm whose J depends on q, at a
    manipulability sqrt(det(J J^T)) >= safety.min_manipulability;
    ScenarioError naming ``path`` (the scenario field that puts the box
    there), the arm, the time t along the path if given, and the figure
    otherwise."""
    where = "" if t is None else f" (at t = {t:.3f} s along the path)"
    tips = fingertip_positions(scenario, box_xy, theta=theta)
    for i, (name, kin) in enumerate(zip(ARMS, kinematics)):
        lim = getattr(scenario, name)
        unit = "m" if kin.linear else "rad"
        try:
            q = _joints(kin, tips[i], theta)
        except ValueError as e:
            raise ScenarioError(f"{path} = {_xy(box_xy)}: must be reachable{where}: {name} "
                                f"cannot reach it ({e})") from None
        limits = getattr(kin, "limits", None)
        for j, qj in enumerate(q):
            lo, hi = limits[j] if limits else (lim.joint_lower, lim.joint_upper)
            if not lo <= qj <= hi:
                origin = "its model file" if limits else f"{name}.joint_lower/upper"
                raise ScenarioError(
                    f"{path} = {_xy(box_xy)}: must be reachable{where}: {name} joint {j + 1} "
                    f"would need q = {qj:.3f} {unit}, outside [{lo}, {hi}] ({origin})")
        if not kin.linear:
            w = kin.manipulability(q)
            if w < scenario.safety.min_manipulability:
                raise ScenarioError(
                    f"{path} = {_xy(box_xy)}: must keep the arms away from a singularity{where}: "
                    f"{name}'s manipulability {_figure(kin)} would be {w:.4g} m^2, below "
                    f"safety.min_manipulability = {scenario.safety.min_manipulability:g}")


def check_path(scenario, kinematics) -> None:
    """check_reach at the start, at every waypoint and, for arms whose J
    depends on q, along the path (path_points), so that a crossing of a
    singularity or of the reach between waypoints is caught."""
    check_reach(scenario, kinematics, "object.initial_position",
                list(scenario.object.initial_position))
    if all(k.linear for k in kinematics):
        for k, w in enumerate(scenario.reference.waypoints):
            check_reach(scenario, kinematics, f"reference.waypoints[{k}]", w)
        return
    for t, box, theta in path_points(scenario)[1:]:   # the waypoints among them
        check_reach(scenario, kinematics, "reference.waypoints", box, t, theta)


def _figure(kinematics) -> str:
    """How PlanarChain.manipulability reads for this arm."""
    return "|det [J; 1 1 1]|" if kinematics.num_joints == 3 else "sqrt(det(J J^T))"


def _joints(kinematics, tip, theta):
    """kinematics.joint_positions of tip, on a box turned by theta (a
    3-link chain points its last link into the face)."""
    return (kinematics.joint_positions(tip) if kinematics.linear
            else kinematics.joint_positions(tip, theta))


def _xy(p) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in p) + "]"
