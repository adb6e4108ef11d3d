"""The controller's model of each arm (section 4), read once off the
controller plant (robot/controller_plant.py): what the design, the bounds
and the laws use of it."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from dualarm_drake.robot.arm_model import LinearKinematics
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.robot.description import ARMS
from dualarm_drake.scenario.config import Scenario
from dualarm_drake.scenario.validation import ScenarioError


@dataclasses.dataclass(frozen=True)
class ArmDesign:
    """One arm as the controller models it (section 4), from the controller
    plant: the paper's prismatic arm, whose kinematics are linear.

    Args:
        kinematics: p(q) = J q + b (LinearKinematics).
        H: the mass matrix H_i (eq 29), constant for this arm.
        g: the gravity forces g_i (eq 29), constant for this arm.
        task_mass: M_i = (J H^-1 J^T)^-1, the fingertip's apparent mass.
    """

    kinematics: LinearKinematics
    H: np.ndarray
    g: np.ndarray
    task_mass: np.ndarray

    @property
    def J(self) -> np.ndarray:
        return self.kinematics.J

    @property
    def base(self) -> np.ndarray:
        return self.kinematics.b


def arm_designs(scenario: Scenario) -> typing.Tuple[ArmDesign, ...]:
    """Each arm's ArmDesign on a controller plant of the scenario. The laws
    as built here need an arm whose fingertip moves linearly in its joints
    (the paper's arms); another is refused in one line."""
    out = []
    for name, arm in zip(ARMS, controller_arm_models(scenario)):
        try:
            kin = arm.linear_kinematics()
        except ValueError as e:
            raise ScenarioError(f"{name}: must be an arm of prismatic joints ({e})") from None
        zero, *others = arm.probe_configurations()
        H, g = arm.mass_matrix(zero), arm.gravity(zero)
        for other in others:
            if not (np.allclose(arm.mass_matrix(other), H, rtol=1e-12, atol=1e-12)
                    and np.allclose(arm.gravity(other), g, rtol=1e-12, atol=1e-12)):
                raise ScenarioError(f"{name}: must be an arm whose H and g do not depend on q "
                                    "(the laws as built here hold them constant)")
        if not np.array_equal(np.abs(kin.J) @ np.abs(kin.J).T, np.eye(2)) or \
                not np.all(np.isin(kin.J, (-1.0, 0.0, 1.0))):
            # the bounds of controller/uncertainty.py map each joint onto one
            # task axis (joint friction, weight along y)
            raise ScenarioError(f"{name}: must be an arm whose joints each move the fingertip "
                                "along one world axis (J a signed permutation), as the paper's")
        out.append(ArmDesign(kinematics=kin, H=H, g=g, task_mass=kin.task_mass(H)))
    return tuple(out)
