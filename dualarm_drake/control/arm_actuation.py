"""Each arm turns its share of the load into joint forces (section 4)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class ArmActuation(LeafSystem):
    """tau_act,i = tau'_i + J_i^T f_di (eqs 30, 34), with (PAPER_NOTES,
    "Arm actuation")

        tau'_i = H_i J_i^-1 [xdd_r + Kv (xd_r,i - xd_i) + Kp (x_r,i - x_i)] + g_i,

    x_i = J_i q_i + b_i the fingertip position, x_r,i = x_r - d_i the
    reference shifted to arm i's task frame by the grasp offset d_i (box
    centre minus fingertip centre at the start). With the PD terms inside
    H_i J_i^-1 the arm's task-space error dynamics are eq. (32)/(36):
    xdd_r,i - xdd_i + Kv (.) + Kp (.) = J_i H_i^-1 J_i^T (f_arm,i - f_di).

    Inputs ``reference`` = [x_r, xd_r, xdd_r], ``arm_state`` = [q_i, qd_i],
    ``f_d`` = f_di. Outputs ``tau_prime`` (needs only the reference and the
    state, so the distributor can use it without an algebraic loop) and
    ``tau_act``. H_i and g_i are the controller's model of the arm.
    """

    def __init__(self, *, J, base, grasp_offset, H, g, kp, kv):
        super().__init__()
        self._J = np.asarray(J, float)
        self._Jinv = np.linalg.inv(self._J)
        self._base = np.asarray(base, float)
        self._d = np.asarray(grasp_offset, float)
        self._H = np.asarray(H, float)
        self._g = np.asarray(g, float)
        self._kp, self._kv = np.asarray(kp, float), np.asarray(kv, float)
        self._ref = self.DeclareVectorInputPort("reference", 6)
        self._state = self.DeclareVectorInputPort("arm_state", 4)
        self._f = self.DeclareVectorInputPort("f_d", 2)
        self._tau_prime = self.DeclareVectorOutputPort(
            "tau_prime", 2, self._calc_tau_prime,
            prerequisites_of_calc={self._ref.ticket(), self._state.ticket()})
        self.DeclareVectorOutputPort(
            "tau_act", 2, self._calc_tau_act,
            prerequisites_of_calc={self._tau_prime.cache_entry().ticket(), self._f.ticket()})

    def task_position(self, q):
        return self._J @ q + self._base

    def _calc_tau_prime(self, context, output: BasicVector):
        ref, state = self._ref.Eval(context), self._state.Eval(context)
        x_r, xd_r, xdd_r, q, v = ref[0:2], ref[2:4], ref[4:6], state[0:2], state[2:4]
        x, xd = self._J @ q + self._base, self._J @ v
        a = xdd_r + self._kv * (xd_r - xd) + self._kp * (x_r - self._d - x)
        output.SetFromVector(self._H @ (self._Jinv @ a) + self._g)

    def _calc_tau_act(self, context, output: BasicVector):
        tau_prime = self._tau_prime.Eval(context)
        output.SetFromVector(tau_prime + self._J.T @ self._f.Eval(context))
