"""Each arm turns its share of the load into joint forces (section 4)."""

from __future__ import annotations

import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from dualarm_drake.blocks import add_formula
from dualarm_drake.robot.arm_model import fingertip_position


def cos_sin(theta):
    """(cos theta, sin theta) for a float (math), a symbolic expression
    (pydrake.symbolic) or a numpy array: the one source of R(theta) =
    [[cos, -sin], [sin, cos]] (rotate here, grasp_matrix.face_frames)."""
    if isinstance(theta, (sym.Expression, sym.Variable)):
        return sym.cos(theta), sym.sin(theta)
    if isinstance(theta, float):
        return math.cos(theta), math.sin(theta)
    return np.cos(theta), np.sin(theta)


def rotate(theta, d):
    """R(theta) d and S R(theta) d (S = [[0, -1], [1, 0]], d/dtheta R = S R):
    theta a float, numpy array or symbolic expression (cos_sin); d a pair
    (x, y), each entry a number or an array of samples."""
    c, s = cos_sin(theta)
    Rd = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
    return Rd, np.array([-Rd[1], Rd[0]])


def rolling_offset(theta, offset0, roll):
    """The fingertip centre relative to the box centre, p(theta) =
    R(theta) (o0 + theta roll e_y), o0 = offset0 in the box frame at theta
    = 0, and its derivatives p', p'' in theta. A sphere on prismatic joints
    does not turn, so on a turning face it must roll to keep its contact
    point fixed on the face: its centre moves along the face by roll
    theta, roll = +r_0 for arm 0 and -r_1 for arm 1 (ControllerDesign.
    rolls; monitoring/grasp.slip derives the sign). roll = 0 is a point
    carried rigidly. Returns (p, p', p'')."""
    o = np.array([offset0[0], offset0[1] + theta * roll])
    Ro, SRo = rotate(theta, o)
    Rk, SRk = rotate(theta, np.array([0.0, roll]))
    return Ro, SRo + Rk, -Ro + 2.0 * SRk


def fingertip_target(reference, grasp_offset, roll=0.0, turning=True):
    """Arm i's fingertip reference (position, velocity, acceleration) on a
    box whose reference pose is (x_r, theta_r): x_r + p(theta_r), p the
    rolling_offset of o0 = -d_i (d_i = box centre - fingertip centre at
    the start), differentiated along the reference: xd_r + p' omega_r and
    xdd_r + p'' omega_r^2 + p' alpha_r. turning=False: the reference never
    turns, x_r - d_i. reference = [x_r, xd_r, xdd_r] per axis [x, y,
    theta]."""
    r = reference
    d = np.asarray(grasp_offset, float)
    if not turning:
        return r[0:2] - d, r[3:5], r[6:8]
    p, p1, p2 = rolling_offset(r[2], -d, roll)
    omega, alpha = r[5], r[8]
    return r[0:2] + p, r[3:5] + p1 * omega, r[6:8] + p2 * (omega * omega) + p1 * alpha


def arm_feedforward(reference, arm_state, *, J, base, grasp_offset, H, g, kp, kv, turning,
                    roll=0.0):
    """tau'_i = H_i J_i^-1 [xdd_r,i + Kv (xd_r,i - xd_i) + Kp (x_r,i - x_i)] + g_i
    (eqs 31, 35 with the PD terms inside H_i J_i^-1; docs/theory.md §7),
    x_i = J_i q_i + b_i, xd_i = J_i qd_i, and (x_r,i, xd_r,i, xdd_r,i) the
    fingertip target (fingertip_target; turning=False: the box reference
    never turns). reference (9), arm_state = [q_i, qd_i]; kp, kv of the x,
    y axes; floats, arrays or symbolic."""
    J = np.asarray(J, float)
    q, qd = arm_state[:2], arm_state[2:]
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    x_r, xd_r, xdd_r = fingertip_target(reference, grasp_offset, roll, turning)
    a = xdd_r + kv * (xd_r - J @ qd) + kp * (x_r - fingertip_position(q, J=J, base=base))
    return np.asarray(H, float) @ np.linalg.inv(J) @ a + np.asarray(g, float)


class ArmActuation(Diagram):
    """tau_act,i = tau'_i + J_i^T f_di (eqs 30, 34), with (docs/theory.md §7)

        tau'_i = H_i J_i^-1 [xdd_r + Kv (xd_r,i - xd_i) + Kp (x_r,i - x_i)] + g_i,

    x_i = J_i q_i + b_i the fingertip position (fingertip_position), x_r,i
    = x_r + p(theta_r) the reference carried to arm i's fingertip
    (fingertip_target): p the rolling_offset of o0 = -d_i, the grasp offset
    d_i (box centre minus fingertip centre at the start) turned with the
    box's reference orientation theta_r and rolled by roll theta_r along
    the face (roll = 0: x_r - R(theta_r) d_i; turning=False: x_r - d_i).
    With the PD terms inside H_i J_i^-1 the arm's task-space error
    dynamics are eq. (32)/(36):
    xdd_r,i - xdd_i + Kv (.) + Kp (.) = J_i H_i^-1 J_i^T (f_arm,i - f_di).

    Inputs ``reference`` = [x_r, xd_r, xdd_r] (9: [x, y, theta] each),
    ``arm_state`` = [q_i, qd_i], ``f_d`` = f_di. With ``turning`` the
    fingertip follows its contact point on the turning box
    (fingertip_target), a symbolic formula; else affine (blocks.add_formula). Outputs
    ``tau_prime`` (needs only the reference and the state, so the
    distributor can use it without an algebraic loop) and ``tau_act``.
    H_i and g_i are the controller's model of the arm. Built from Drake's
    C++ primitives: tau' is the block of arm_feedforward, tau_act an Adder
    of tau' and MatrixGain(J_i^T) f_di.
    """

    def __init__(self, *, J, base, grasp_offset, H, g, kp, kv, turning=False, roll=0.0,
                 name="arm_actuation"):
        super().__init__()
        J = np.asarray(J, float)
        builder = DiagramBuilder()
        tau_prime = add_formula(
            builder, f"{name}_tau_prime", [("reference", 9), ("arm_state", 4)], "tau_prime",
            lambda r, x: arm_feedforward(r, x, J=J, base=base, grasp_offset=grasp_offset,
                                         H=H, g=g, kp=kp, kv=kv, turning=turning,
                                         roll=roll))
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
