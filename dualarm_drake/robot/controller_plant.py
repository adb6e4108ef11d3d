"""The controller's own model of the arms: a MultibodyPlant of the arms alone,
parsed from the same model file as the station's, with the controller's
model errors (arm_i.model_mass_scale) written in (after Drake's
examples/planar_gripper, which keeps a control plant of the gripper
alone). The controller never sees the station's plant."""

from __future__ import annotations

import typing

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from dualarm_drake.robot.arm_model import ArmModel
from dualarm_drake.robot.description import (ARMS, add_directive_arms, from_directives,
                                             render_model_sdf)
from dualarm_drake.scenario.validation import ScenarioError


def make_controller_plant(scenario):
    """A finalized continuous MultibodyPlant of the scenario's arms, each
    link's mass times its arm's model_mass_scale, gravity along -y."""
    plant = MultibodyPlant(0.0)
    try:
        if not all(from_directives(scenario, a) for a in ARMS):
            Parser(plant).AddModelsFromString(render_model_sdf(scenario, arms_only=True), "sdf")
    except RuntimeError as e:  # Drake's own checks: a mass or inertia it refuses, say
        first = str(e).strip().splitlines()[0] if str(e).strip() else repr(e)
        raise ScenarioError(f"the controller's plant of the arms cannot be built (arm0, arm1, "
                            f"their model_mass_scale): {first}") from None
    add_directive_arms(plant, scenario)
    plant.mutable_gravity_field().set_gravity_vector([0.0, -scenario.plant.gravity, 0.0])
    plant.Finalize()
    return plant


def controller_arm_models(scenario) -> typing.Tuple[ArmModel, ...]:
    """Each arm's ArmModel on a controller plant of the scenario."""
    plant = make_controller_plant(scenario)
    return tuple(ArmModel(plant, name, scenario) for name in ARMS)
