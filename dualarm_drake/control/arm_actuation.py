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
        # Plain floats for the per-step arithmetic.
        self._Jl, self._Jinvl, self._Hl = self._J.tolist(), self._Jinv.tolist(), self._H.tolist()
        self._gains = (self._kp.tolist(), self._kv.tolist())
        self._base_l, self._dl, self._gl = self._base.tolist(), self._d.tolist(), self._g.tolist()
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
        xr0, xr1, vr0, vr1, ar0, ar1 = self._ref.Eval(context).tolist()
        q0, q1, w0, w1 = self._state.Eval(context).tolist()
        (j00, j01), (j10, j11) = self._Jl
        (i00, i01), (i10, i11) = self._Jinvl
        (h00, h01), (h10, h11) = self._Hl
        (kp0, kp1), (kv0, kv1) = self._gains
        (b0, b1), (d0, d1), (g0, g1) = self._base_l, self._dl, self._gl
        x0, x1 = j00 * q0 + j01 * q1 + b0, j10 * q0 + j11 * q1 + b1
        v0, v1 = j00 * w0 + j01 * w1, j10 * w0 + j11 * w1
        a0 = ar0 + kv0 * (vr0 - v0) + kp0 * (xr0 - d0 - x0)
        a1 = ar1 + kv1 * (vr1 - v1) + kp1 * (xr1 - d1 - x1)
        qdd0, qdd1 = i00 * a0 + i01 * a1, i10 * a0 + i11 * a1
        output.SetFromVector([h00 * qdd0 + h01 * qdd1 + g0, h10 * qdd0 + h11 * qdd1 + g1])

    def _calc_tau_act(self, context, output: BasicVector):
        t0, t1 = self._tau_prime.Eval(context).tolist()
        f0, f1 = self._f.Eval(context).tolist()
        (j00, j01), (j10, j11) = self._Jl
        output.SetFromVector([t0 + j00 * f0 + j10 * f1, t1 + j01 * f0 + j11 * f1])
