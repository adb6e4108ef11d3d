"""Each arm turns its share of the load into joint forces (section 4)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from dualarm_drake.control.affine import AffineBlock


class ArmActuation(Diagram):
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
    Built from Drake's C++ primitives: tau' is an AffineBlock, tau_act an
    Adder of tau' and MatrixGain(J_i^T) f_di.
    """

    def __init__(self, *, J, base, grasp_offset, H, g, kp, kv, name="arm_actuation"):
        super().__init__()
        J = np.asarray(J, float)
        M = np.asarray(H, float) @ np.linalg.inv(J)     # H_i J_i^-1
        Kp, Kv = np.diag(kp), np.diag(kv)
        offset = np.asarray(grasp_offset, float) + np.asarray(base, float)  # d_i + b_i
        #                 x_r     xd_r    xdd_r q_i          qd_i
        D = M @ np.hstack([Kp, Kv, np.eye(2), -Kp @ J, -Kv @ J])
        y0 = -M @ Kp @ offset + np.asarray(g, float)
        builder = DiagramBuilder()
        tau_prime = builder.AddSystem(AffineBlock(
            f"{name}_tau_prime", [("reference", 6), ("arm_state", 4)], "tau_prime", D=D, y0=y0))
        share = builder.AddNamedSystem(f"{name}_JT", MatrixGain(J.T))
        total = builder.AddNamedSystem(f"{name}_sum", Adder(2, 2))
        builder.Connect(tau_prime.get_output_port(), total.get_input_port(0))
        builder.Connect(share.get_output_port(), total.get_input_port(1))
        builder.ExportInput(tau_prime.GetInputPort("reference"), "reference")
        builder.ExportInput(tau_prime.GetInputPort("arm_state"), "arm_state")
        builder.ExportInput(share.get_input_port(), "f_d")
        builder.ExportOutput(tau_prime.get_output_port(), "tau_prime")
        builder.ExportOutput(total.get_output_port(), "tau_act")
        builder.BuildInto(self)
        self.set_name(name)
        self._J, self._base = J, np.asarray(base, float)

    def task_position(self, q):
        return self._J @ q + self._base
