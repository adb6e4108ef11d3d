"""One arm in the paper's general form (section 4), read off a MultibodyPlant:

    H_i(q) qdd + C_i(q, qd) qd + g_i(q) = tau_act,i - J_i(q)^T f_arm,i

with x_i = p_i(q) the fingertip centre in the world's x-y plane, xd_i =
J_i(q) qd and xdd_i = J_i qdd + Jd_i qd. ArmModel evaluates each of these
on any plant that holds the arm: the controller plant (the arms alone, the
controller's model masses; controller_plant.py) for the laws and the
design, the station's plant (the true ones) for its initial pose and its
monitors. Nothing here knows how many joints the arm has or of which kind.

The paper's two prismatic arms are the special case whose J_i is constant
(linear_kinematics): x_i = J_i q_i + b_i, Jd_i = 0, H_i and g_i constant.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dualarm_drake.controller.generic import chop
from dualarm_drake.robot.description import arm_instance_name, fingertip_frame_name


class ArmModel:
    """Arm ``name``'s kinematics and dynamics on ``plant`` (finalized).

    It keeps a scratch Context of the plant of its own, to evaluate at a
    given (q, qd): design-time and test-time queries, never a run's state.

    Args:
        plant: a finalized MultibodyPlant holding the arm's model instance
            (f"dual_arm::{name}").
        name: the arm's name in the grasp ("arm0", "arm1").
        scenario: the scenario whose arm it is, for an arm of the user's
            own model (its instance and fingertip frame are the
            directives'); None: the generated model's (dual_arm::arm0,
            arm0_fingertip).
    """

    def __init__(self, plant, name: str, scenario=None):
        self.plant, self.name = plant, name
        self.instance_name = arm_instance_name(name, scenario)
        self.instance = plant.GetModelInstanceByName(self.instance_name)
        self.fingertip_frame = plant.GetFrameByName(fingertip_frame_name(name, scenario),
                                                    self.instance)
        self.num_joints = plant.num_positions(self.instance)
        if plant.num_velocities(self.instance) != self.num_joints:
            raise ValueError(f"{name}: an arm's joints must have one velocity per position")
        self._context = plant.CreateDefaultContext()
        # The arm's columns among the plant's generalized velocities (its
        # joints' own order in the instance's state).
        self._v = plant.GetVelocitiesFromArray(
            self.instance, np.arange(plant.num_velocities(), dtype=float)).astype(int)
        self._world = plant.world_frame()

    def _set(self, q, qd=None):
        self.plant.SetPositions(self._context, self.instance, np.asarray(q, float))
        self.plant.SetVelocities(self._context, self.instance,
                                 np.zeros(self.num_joints) if qd is None else np.asarray(qd, float))

    def fingertip(self, q) -> np.ndarray:
        """p_i(q), the fingertip centre [x, y] in the world."""
        self._set(q)
        p = self.plant.CalcPointsPositions(self._context, self.fingertip_frame, np.zeros(3),
                                           self._world)
        return p[:2, 0].copy()

    def fingertip_z(self, q) -> float:
        """The fingertip centre's height out of the motion's plane [m]."""
        self._set(q)
        return float(self.plant.CalcPointsPositions(
            self._context, self.fingertip_frame, np.zeros(3), self._world)[2, 0])

    def jacobian(self, q) -> np.ndarray:
        """J_i(q) (2 x n): xd_i = J_i qd, the fingertip centre's velocity in
        the world's x-y plane."""
        self._set(q)
        Jv = self.plant.CalcJacobianTranslationalVelocity(
            self._context, JacobianWrtVariable.kV, self.fingertip_frame, np.zeros(3),
            self._world, self._world)
        return Jv[:2, self._v].copy()

    def jdot_qdot(self, q, qd) -> np.ndarray:
        """Jd_i(q, qd) qd (2): the fingertip's acceleration at qdd = 0."""
        self._set(q, qd)
        a = self.plant.CalcBiasTranslationalAcceleration(
            self._context, JacobianWrtVariable.kV, self.fingertip_frame, np.zeros(3),
            self._world, self._world)
        return a[:2, 0].copy()

    def mass_matrix(self, q) -> np.ndarray:
        """H_i(q) (n x n), the arm's block of the plant's mass matrix."""
        self._set(q)
        M = self.plant.CalcMassMatrix(self._context)
        return M[np.ix_(self._v, self._v)].copy()

    def bias(self, q, qd) -> np.ndarray:
        """C_i(q, qd) qd (n), the Coriolis and centripetal forces."""
        self._set(q, qd)
        return self.plant.CalcBiasTerm(self._context)[self._v].copy()

    def gravity(self, q) -> np.ndarray:
        """g_i(q) (n), the joint forces that hold the arm against gravity
        (the paper's sign: H qdd + g = tau; Drake's generalized gravity
        force is -g)."""
        self._set(q)
        return -self.plant.CalcGravityGeneralizedForces(self._context)[self._v]

    def symbolic_dynamics(self, q, qd):
        """(H(q), C(q, qd) qd, g(q)) as pydrake symbolic expressions of the
        expressions q, qd: the same plant converted to symbolic scalars
        (MultibodyPlant.ToSymbolic), so that a law built from them runs as
        a C++ SymbolicVectorSystem and evaluates the plant's own dynamics;
        constants below 1e-12 (the conversion's round-off) chopped.""" 
        if getattr(self, "_symbolic", None) is None:
            plant = self.plant.ToSymbolic()
            self._symbolic = (plant, plant.CreateDefaultContext(),
                              plant.GetModelInstanceByName(self.instance_name))
        plant, context, instance = self._symbolic
        plant.SetPositions(context, instance, np.asarray(q))
        plant.SetVelocities(context, instance, np.asarray(qd))
        v = self._v
        H = plant.CalcMassMatrix(context)[np.ix_(v, v)]
        Cqd, g = plant.CalcBiasTerm(context)[v], -plant.CalcGravityGeneralizedForces(context)[v]
        # (without the conversion's round-off terms: generic.chop)
        return tuple(np.vectorize(chop, otypes=[object])(x) for x in (H, Cqd, g))

    def probe_configurations(self):
        """The configurations at which a quantity is checked for being
        constant in q: q = 0 first, then two others."""
        n = self.num_joints
        return (np.zeros(n), np.linspace(0.3, 0.7, n), -np.linspace(1.1, 0.2, n))

    def linear_kinematics(self) -> "LinearKinematics":
        """(J_i, b_i) of an arm whose fingertip moves linearly in its joints
        (the paper's prismatic arms): p_i(q) = J_i q + b_i, J_i constant,
        b_i = p_i(0). Raises ValueError for an arm whose J_i depends on q
        (checked at probe_configurations)."""
        zero, *others = self.probe_configurations()
        J0 = self.jacobian(zero)
        for q in others:
            if not np.allclose(self.jacobian(q), J0, rtol=0.0, atol=1e-12):
                raise ValueError(f"{self.name}: its fingertip does not move linearly in its "
                                 "joints (J depends on q)")
        return LinearKinematics(J=J0, b=self.fingertip(zero))


def fingertip_position(q, *, J, base):
    """x_i = J_i q_i + b_i, the fingertip centre of an arm with a constant
    Jacobian (section 4); q of n, or n x N samples (a 2 x N result).
    Floats, arrays or symbolic expressions."""
    base = np.asarray(base, float)
    return np.asarray(J, float) @ q + (base[:, None] if np.ndim(q) == 2 else base)


@dataclasses.dataclass(frozen=True)
class LinearKinematics:
    """p(q) = J q + b, the kinematics of an arm with a constant Jacobian.

    Args:
        J: the Jacobian (2 x n).
        b: the fingertip centre at q = 0 [m].
    """

    J: np.ndarray
    b: np.ndarray

    linear = True

    @property
    def num_joints(self) -> int:
        return self.J.shape[1]

    def fingertip(self, q):
        """fingertip_position(q, J=J, base=b)."""
        return fingertip_position(q, J=self.J, base=self.b)

    def jacobian(self, q) -> np.ndarray:
        """J, the same at every q."""
        return self.J

    def contact_jacobian(self, q, theta=0.0) -> np.ndarray:
        """J: a fingertip that never turns moves its contact point with
        its centre."""
        return self.J

    def velocity(self, q, qd):
        """xd = J qd."""
        return self.J @ qd


    def joint_positions(self, tip) -> np.ndarray:
        """q with J q + b = tip (J square and invertible)."""
        return np.linalg.inv(self.J) @ (np.asarray(tip, float) - self.b)

    def task_mass(self, H) -> np.ndarray:
        """M = (J H^-1 J^T)^-1, the fingertip's apparent mass along [x, y]
        (J^-T H J^-1 for a square J)."""
        Jinv = np.linalg.inv(self.J)
        return Jinv.T @ np.asarray(H, float) @ Jinv
