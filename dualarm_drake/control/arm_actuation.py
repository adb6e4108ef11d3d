"""Each arm turns its share of the load into joint forces (section 4)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from dualarm_drake.control.affine import AffineBlock, affine_map


def fingertip_position(q, *, J, base):
    """x_i = J_i q_i + b_i, the fingertip centre of arm i (section 4)."""
    return np.asarray(J, float) @ q + np.asarray(base, float)


def arm_feedforward(reference, arm_state, *, J, base, grasp_offset, H, g, kp, kv):
    """tau'_i = H_i J_i^-1 [xdd_r + Kv (xd_r - xd_i) + Kp (x_r - d_i - x_i)] + g_i
    (eqs 31, 35 with the PD terms inside H_i J_i^-1; docs/theory.md §7),
    x_i = J_i q_i + b_i, xd_i = J_i qd_i. reference = [x_r, xd_r, xdd_r],
    arm_state = [q_i, qd_i]; floats, arrays or symbolic."""
    J = np.asarray(J, float)
    r, q, qd = reference, arm_state[:2], arm_state[2:]
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    x_r = r[0:2] - np.asarray(grasp_offset, float)
    a = r[4:6] + kv * (r[2:4] - J @ qd) + kp * (x_r - fingertip_position(q, J=J, base=base))
    return np.asarray(H, float) @ np.linalg.inv(J) @ a + np.asarray(g, float)


class ArmActuation(Diagram):
    """tau_act,i = tau'_i + J_i^T f_di (eqs 30, 34), with (docs/theory.md §7)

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
    Built from Drake's C++ primitives: tau' is the AffineBlock of
    arm_feedforward, tau_act an Adder of tau' and MatrixGain(J_i^T) f_di.
    """

    def __init__(self, *, J, base, grasp_offset, H, g, kp, kv, name="arm_actuation"):
        super().__init__()
        J = np.asarray(J, float)
        D, y0 = affine_map(lambda r, x: arm_feedforward(
            r, x, J=J, base=base, grasp_offset=grasp_offset, H=H, g=g, kp=kp, kv=kv), [6, 4])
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
        return fingertip_position(q, J=self._J, base=self._base)
