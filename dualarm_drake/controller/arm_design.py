"""The controller's model of each arm (section 4), read off the controller
plant (robot/controller_plant.py): what the design, the bounds and the laws
use of it.

The paper's prismatic arms have constant J_i, H_i and g_i, and the laws
hold them as constants (C++ affine blocks). A revolute arm's depend on q:
its laws read them off the controller plant every step (ArmModel, through
laws/arm_actuation.GeneralArmActuation), and the design keeps them at the
configuration the design is made for (the start) and the configurations
along the path (path_configurations), over which the grasp's margins are
taken."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from dualarm_drake.robot.arm_model import ArmModel
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.robot.description import ARMS
from dualarm_drake.robot.grasp_pose import fingertip_positions, path_samples
from dualarm_drake.robot.planar_chain import arm_kinematics
from dualarm_drake.scenario.config import Scenario
from dualarm_drake.scenario.validation import ScenarioError
from dualarm_drake.scenario.validation import ScenarioError


@dataclasses.dataclass(frozen=True)
class ArmDesign:
    """One arm as the controller models it (section 4), from the controller
    plant.

    Args:
        kinematics: the fingertip's kinematics: LinearKinematics (p = J q +
            b, the paper's arm) or PlanarChain (a revolute arm).
        H: the mass matrix H_i (eq 29): constant for the paper's arm, at q0
            for a revolute one.
        g: the gravity forces g_i (eq 29), likewise.
        task_mass: M_i = (J H^-1 J^T)^-1, the fingertip's apparent mass at q0.
        q0: the configuration H, g, task_mass are taken at (the arm's grasp
            of the box at its initial position).
        model: the arm on the controller plant (ArmModel), which a revolute
            arm's law reads every step; None for the paper's arm.
        path_configurations: the configurations the path takes the arm
            through (grasp_pose.path_samples), over which the margins and
            bounds are taken (general_bounds); q0 alone for the paper's
            arm, whose quantities do not depend on q.
        path_thetas: the box's reference orientation at each of them.
    """

    kinematics: typing.Any
    H: np.ndarray
    g: np.ndarray
    task_mass: np.ndarray
    q0: np.ndarray
    model: typing.Optional[ArmModel] = None
    path_configurations: typing.Tuple[np.ndarray, ...] = ()
    path_thetas: typing.Tuple[float, ...] = ()

    @property
    def linear(self) -> bool:
        """The paper's arm: J, H, g constant."""
        return self.kinematics.linear

    @property
    def J(self) -> np.ndarray:
        """J_i at q0 (constant for the paper's arm), of the contact point
        (the Jacobian the arm's share f_di acts through:
        PlanarChain.contact_jacobian)."""
        return np.asarray(self.kinematics.contact_jacobian(self.q0), float)

    @property
    def base(self) -> np.ndarray:
        """b_i of the paper's arm (p = J q + b)."""
        return self.kinematics.b


def _prismatic(name, arm, kin) -> ArmDesign:
    """The paper's arm: J, H, g checked constant."""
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
    M = kin.task_mass(H)
    return ArmDesign(kinematics=kin, H=H, g=g, task_mass=M, q0=zero,
                     path_configurations=(zero,), path_thetas=(0.0,))


def arm_designs(scenario: Scenario, q0=None) -> typing.Tuple[ArmDesign, ...]:
    """Each arm's ArmDesign on a controller plant of the scenario. q0: each
    revolute arm's configuration for H, g and task_mass (the measured start
    in the design; by default its grasp of the box at object.
    initial_position)."""
    out = []
    tips = fingertip_positions(scenario, scenario.object.initial_position)
    for i, (name, arm) in enumerate(zip(ARMS, controller_arm_models(scenario))):
        kin = arm_kinematics(scenario, name, arm)
        if kin.linear:
            out.append(_prismatic(name, arm, kin))
            continue
        try:
            q = np.asarray(kin.joint_positions(tips[i]) if q0 is None else q0[i], float)
        except ValueError as e:   # (check_path names the path's points the same way)
            raise ScenarioError(f"object.initial_position = {list(scenario.object.initial_position)}"
                                f": must be reachable: {name} cannot reach it ({e})") from None
        H = arm.mass_matrix(q)
        samples = path_samples(scenario, kin, i)
        thetas, configurations = tuple(t for t, _ in samples), tuple(q for _, q in samples)
        out.append(ArmDesign(kinematics=kin, H=H, g=arm.gravity(q), task_mass=kin.task_mass(H, q),
                             q0=q, model=arm, path_configurations=configurations,
                             path_thetas=thetas))
    return tuple(out)
