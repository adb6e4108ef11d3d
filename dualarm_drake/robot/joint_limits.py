"""Each arm's joint limits as the controller, the checks before the run and
the figures read them, from wherever they are given: the scenario
(arm_i.joint_lower/upper, arm_i.effort_limit) for a generated arm, the
model file (its joints' position and velocity limits, its actuators'
effort limits) for an arm of the user's (config.ArmConfig.directives).

The plant enforces the same: a generated arm's travel is written into its
SDF, and a file's limits are the file's (Drake's MultibodyPlant keeps the
joints within their travel and clamps each actuator at its effort limit);
no plant enforces a velocity limit, which the design checks along the path
(design.check_joint_speeds)."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import typing
from pathlib import Path

from dualarm_drake.scenario.validation import package_map


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """One arm's limits, joint by joint (q's order).

    Args:
        names: each joint's name (the file's, or "joint k").
        unit: the joints' unit, "m" (prismatic) or "rad" (revolute).
        position: each joint's (lower, upper) travel.
        velocity: each joint's (lower, upper) rate, or None where none is
            given.
        effort: each joint's largest |tau_act| [N or N m], or None where
            none is given.
        position_source, velocity_source, effort_source: where each comes
            from, for messages ("arm0.joint_lower/upper", "arm.urdf").
        scenario_effort: the effort limit is the scenario's
            arm_i.effort_limit (else the file's, or none).
    """

    names: typing.Tuple[str, ...]
    unit: str
    position: typing.Tuple[typing.Tuple[float, float], ...]
    velocity: typing.Tuple[typing.Optional[typing.Tuple[float, float]], ...]
    effort: typing.Tuple[typing.Optional[float], ...]
    position_source: str
    velocity_source: typing.Optional[str]
    effort_source: typing.Optional[str]
    scenario_effort: bool = False

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def effort_row_bounds(self) -> typing.List[float]:
        """The distributor's |tau_act| bounds of this arm's joints (inf
        where none: a row every solver reads as absent)."""
        return [math.inf if e is None else float(e) for e in self.effort]

    def effort_label(self, arm: str, j: int) -> str:
        """How joint j's effort limit is named in a message:
        "arm0.effort_limit = 5" (the scenario's), or "arm0: effort limit 5
        N m from arm.urdf joint 'shoulder'" (the file's)."""
        if self.scenario_effort:
            return f"{arm}.effort_limit = {self.effort[j]:g}"
        unit = "N" if self.unit == "m" else "N m"
        return (f"{arm}: effort limit {self.effort[j]:g} {unit} from {self.effort_source} "
                f"joint '{self.names[j]}'")


def _finite_pair(lo, hi):
    """(lo, hi), or None where both are unbounded."""
    return None if math.isinf(lo) and math.isinf(hi) else (float(lo), float(hi))


def arm_joint_limits(scenario, name: str, kinematics) -> JointLimits:
    """Arm ``name``'s JointLimits: of its model file for an arm given by
    directives (planar_chain.chain_from_model read them; arm_i.
    effort_limit where the file gives no effort limit, which
    planar_chain.check_file_efforts ensures), else of the scenario."""
    a = getattr(scenario, name)
    n = kinematics.num_joints
    limit = a.effort_limit
    from_file = getattr(kinematics, "joint_names", None) is not None
    if not from_file:
        unit = "m" if kinematics.linear else "rad"
        return JointLimits(names=tuple(f"joint {k + 1}" for k in range(n)), unit=unit,
                           position=((float(a.joint_lower), float(a.joint_upper)),) * n,
                           velocity=(None,) * n,
                           effort=(None if limit is None else float(limit),) * n,
                           position_source=f"{name}.joint_lower/upper", velocity_source=None,
                           effort_source=None if limit is None else f"{name}.effort_limit",
                           scenario_effort=limit is not None)
    velocity = tuple(_finite_pair(*v) for v in kinematics.velocity_limits)
    effort = tuple(None if math.isinf(e) else float(e) for e in kinematics.effort_limits)
    scenario_effort = all(e is None for e in effort) and limit is not None
    if scenario_effort:
        effort = (float(limit),) * n
    file = kinematics.model_file
    return JointLimits(names=tuple(kinematics.joint_names), unit="rad",
                       position=tuple(tuple(p) for p in kinematics.limits), velocity=velocity,
                       effort=effort, position_source=file,
                       velocity_source=file if any(velocity) else None,
                       effort_source=(f"{name}.effort_limit" if scenario_effort
                                      else file if any(e is not None for e in effort) else None),
                       scenario_effort=scenario_effort)


def file_arm_record(scenario, name: str, model, kinematics, limits: JointLimits) -> dict:
    """What a run read from the model file of arm ``name`` (given by
    directives), for its scenario.yaml (config.record_scenario): the file
    (its path and sha256, so that a later reader can tell it has changed),
    the joints in q's order, the chain (planar_chain.chain_from_model: its
    base, direction at q = 0, link lengths, the links' directions at q = 0
    relative to it, the axes' signs along z), each link's mass (the bodies
    joint k moves and joint k + 1 does not: its child body and those welded
    to it, on ``model``'s plant, an ArmModel) and the limits (JointLimits;
    null where none)."""
    a = getattr(scenario, name)
    (url,) = [d.add_model.file for d in a.directives if d.add_model]
    path = package_map().ResolveUrl(url)
    plant = model.plant
    joints = [plant.GetJointByName(j, model.instance) for j in kinematics.joint_names]
    masses = [sum(b.default_mass() for b in plant.GetBodiesWeldedTo(j.child_body()))
              for j in joints]
    return {"file": path, "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
            "joints": list(limits.names),
            "base_position": [float(v) for v in kinematics.base],
            "base_angle": float(kinematics.angle),
            "link_lengths": [float(v) for v in kinematics.lengths],
            "link_offsets": [float(v) for v in kinematics.offsets],
            "joint_signs": [float(v) for v in kinematics.signs],
            "link_masses": [float(m) for m in masses],
            "position_limits": [list(p) for p in limits.position],
            "velocity_limits": [None if v is None else list(v) for v in limits.velocity],
            "effort_limits": [None if e is None else e for e in limits.effort],
            "effort_limits_from": limits.effort_source}
