"""The paper's arms as the tests read them: each arm's Jacobian off the
controller plant of paper_ramp (robot/arm_model.py), never a constant of
the library's."""

from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.scenario.config import load_scenario

PAPER_ARMS = controller_arm_models(load_scenario("paper_ramp"))
#: (J_0, J_1) of the paper's prismatic arms: [[0, 1], [1, 0]] and [[0, -1], [1, 0]].
PAPER_J = tuple(a.linear_kinematics().J for a in PAPER_ARMS)
#: Their fingertips at q = 0: (-1, 0) and (1, 0).
PAPER_BASE = tuple(a.linear_kinematics().b for a in PAPER_ARMS)
