"""Each arm turns its share of the load into joint forces (section 4)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, MatrixGain

from dualarm_drake.blocks import add_formula
from dualarm_drake.controller.generic import cos_sin, is_symbolic
from dualarm_drake.robot.arm_model import fingertip_position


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


def tip_rolling(kinematics, arm_state, tip_roll, tip_angle0, theta=None, thetad=0.0):
    """(r, rd): how far, and how fast, a fingertip that turns with its link
    (a revolute arm, PlanarChain.tip_angle phi) has rolled along the face
    it touches since t = 0: its centre moves by -tip_roll (phi - phi(0)) t
    relative to the contact (docs/theory.md §7); r is tip_roll (phi -
    phi(0)) t, with t = R(theta) e_y the face's tangent (e_y for a box that
    does not turn: theta None) and d/dt t = -thetad n. The leader estimate
    adds it to the fingertip's centre, the arm's target subtracts it.
    Floats or symbolic."""
    n = kinematics.num_joints
    phi = kinematics.tip_angle(arm_state[:n]) - tip_angle0
    rate = kinematics.tip_rate(arm_state[n:])
    if theta is None:
        return np.array([0.0 * phi, tip_roll * phi]), np.array([0.0 * rate, tip_roll * rate])
    c, s = cos_sin(theta)
    t, normal = np.array([-s, c]), np.array([c, s])
    return tip_roll * phi * t, tip_roll * (rate * t - phi * thetad * normal)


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
                    roll=0.0, u=None, x_measured=None, orientation_gains=None):
    """tau'_i = H_i J_i^-1 a_i + g_i (eqs 31, 35 with the PD terms inside
    H_i J_i^-1; docs/theory.md §7), a_i the arm's commanded fingertip
    acceleration:

        a_i = xdd_r,i + Kv (xd_r,i - xd_i) + Kp (x_r,i - x_i)          (the paper's)

    x_i = J_i q_i + b_i, xd_i = J_i qd_i, and (x_r,i, xd_r,i, xdd_r,i) the
    fingertip target (fingertip_target; turning=False: the box reference
    never turns). reference (9), arm_state = [q_i, qd_i]; kp, kv of the x,
    y axes; floats, arrays or symbolic.

    With u (3, the sliding law's [u_x, u_y, u_theta]) the arm is commanded
    the box's a' instead (the augmented object, augmented_acceleration):
    u is subtracted, and on a box free to turn (x_measured, 6, and
    orientation_gains = (kp_o, kv_o) given) the turn is commanded with the
    orientation law's gains."""
    J = np.asarray(J, float)
    q, qd = arm_state[:2], arm_state[2:]
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    x_r, xd_r, xdd_r = fingertip_target(reference, grasp_offset, roll, turning)
    a = xdd_r + kv * (xd_r - J @ qd) + kp * (x_r - fingertip_position(q, J=J, base=base))
    if u is not None:
        a = a + augmented_acceleration(reference, u, x_measured, grasp_offset=grasp_offset,
                                       roll=roll, kp=kp, kv=kv,
                                       orientation_gains=orientation_gains)
    return np.asarray(H, float) @ np.linalg.inv(J) @ a + np.asarray(g, float)


def augmented_acceleration(reference, u, x_measured=None, *, grasp_offset, roll, kp, kv,
                           orientation_gains=None):
    """What the augmented object adds to arm i's paper command a_i
    (arm_feedforward), so that with a rigid grasp the arm is commanded the
    box's own acceleration a' (eq 3) carried to its fingertip, a'_xy + l_i
    a'_theta (docs/theory.md §7):

        -u_xy + l_i [(Kv_o - Kv) (thetad_r - thetad) + (Kp_o - Kp) (theta_r - theta) - u_theta]

    l_i = p_i'(theta) (rolling_offset at the measured theta: the direction
    a turn moves the fingertip), Kp, Kv the arm's x, y gains (per axis,
    element-wise), Kp_o, Kv_o the orientation law's. The paper's a_i
    already holds the turn's PD with the arm's gains, Kp l_i (theta_r -
    theta) to first order: the bracket turns it into the orientation
    law's, and subtracts u_theta. Without x_measured (a locked box): -u_xy
    alone."""
    add = -np.asarray(u[:2])
    if x_measured is None:
        return add
    kp_o, kv_o = orientation_gains
    _, lever, _ = rolling_offset(x_measured[2], -np.asarray(grasp_offset, float), roll)
    turn = ((kv_o - np.asarray(kv, float)) * (reference[5] - x_measured[5])
            + (kp_o - np.asarray(kp, float)) * (reference[2] - x_measured[2]) - u[2])
    return add + lever * turn


def tau_prime_formula(feedforward, n, augmented, **common):
    """(inputs, formula) of an arm's tau' block: ``feedforward``
    (arm_feedforward or general_arm_feedforward) of the reference (9) and
    the arm's state (2 n) and, with ``augmented`` (ArmActuation), of u (3)
    and, on a box free to turn, x_measured (6); ``common`` its other
    arguments."""
    inputs = [("reference", 9), ("arm_state", 2 * n)]
    if augmented is None:
        def formula(r, x):
            return feedforward(r, x, **common)
    elif augmented == "locked":
        inputs.append(("u", 3))

        def formula(r, x, u):
            return feedforward(r, x, u=u, **common)
    else:
        inputs += [("u", 3), ("x_measured", 6)]

        def formula(r, x, u, x_m):
            return feedforward(r, x, u=u, x_measured=x_m, orientation_gains=augmented, **common)
    return inputs, formula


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
    ``arm_state`` = [q_i, qd_i], ``f_d`` = f_di; with ``augmented`` (the
    augmented object: "locked" for a box that cannot turn, else the
    orientation law's (kp_o, kv_o)) also ``u`` (3) and, on a box free to
    turn, ``x_measured`` (6) (arm_feedforward). With ``turning`` the
    fingertip follows its contact point on the turning box
    (fingertip_target), a symbolic formula; else affine (blocks.add_formula). Outputs
    ``tau_prime`` (needs only the reference and the state, so the
    distributor can use it without an algebraic loop) and ``tau_act``.
    H_i and g_i are the controller's model of the arm. Built from Drake's
    C++ primitives: tau' is the block of arm_feedforward, tau_act an Adder
    of tau' and MatrixGain(J_i^T) f_di.
    """

    def __init__(self, *, J, base, grasp_offset, H, g, kp, kv, turning=False, roll=0.0,
                 augmented=None, name="arm_actuation"):
        super().__init__()
        J = np.asarray(J, float)
        builder = DiagramBuilder()
        inputs, formula = tau_prime_formula(
            arm_feedforward, 2, augmented, J=J, base=base, grasp_offset=grasp_offset, H=H, g=g,
            kp=kp, kv=kv, turning=turning, roll=roll)
        tau_prime = add_formula(builder, f"{name}_tau_prime", inputs, "tau_prime", formula)
        share = builder.AddNamedSystem(f"{name}_JT", MatrixGain(J.T))
        total = builder.AddNamedSystem(f"{name}_sum", Adder(2, 2))
        builder.Connect(tau_prime.get_output_port(), total.get_input_port(0))
        builder.Connect(share.get_output_port(), total.get_input_port(1))
        builder.ExportInput(tau_prime.GetInputPort("reference"), "reference")
        builder.ExportInput(tau_prime.GetInputPort("arm_state"), "arm_state")
        builder.ExportInput(share.get_input_port(), "f_d")
        for port, _ in inputs[2:]:
            builder.ExportInput(tau_prime.GetInputPort(port), port)
        builder.ExportOutput(tau_prime.get_output_port(), "tau_prime")
        builder.ExportOutput(total.get_output_port(), "tau_act")
        builder.BuildInto(self)
        self.set_name(name)


def general_arm_feedforward(reference, arm_state, *, kinematics, model, grasp_offset, kp, kv,
                            turning, roll=0.0, u=None, x_measured=None, orientation_gains=None,
                            tip_roll=0.0, tip_angle0=0.0, posture=None):
    """tau'_i of an arm whose J_i, H_i and g_i depend on q (eq 31 in the
    paper's general form, section 4; docs/theory.md §7):

        tau'_i = H_i(q) J_i(q)^-1 (a_i - Jd_i qd_i) + C_i(q, qd) qd_i + g_i(q)

    (J_i square: J^T (J H^-1 J^T)^-1 = H J^-1, written out for 2 joints),
    with a_i the paper's commanded fingertip acceleration
    (arm_feedforward; plus augmented_acceleration with u), x_i = p_i(q),
    xd_i = J_i(q) qd and Jd_i qd_i from ``kinematics`` (PlanarChain), and
    H_i, C_i qd, g_i the controller plant's (``model``, robot/arm_model.
    ArmModel: evaluated for floats, its symbolic conversion for symbolic
    inputs, so that the same formula builds the C++ block). The arm's
    task-space error dynamics are then eq 32, xdd_i = a_i + M_i^-1 (f_di -
    f_arm,i), whatever q. An arm of 3 joints (redundant) takes
    redundant_torques instead of H J^-1 (floats only: a Python leaf)."""
    n = kinematics.num_joints
    q, qd = arm_state[:n], arm_state[n:]
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    J = kinematics.jacobian(q)
    x_r, xd_r, xdd_r = fingertip_target(reference, grasp_offset, roll, turning)
    # The fingertip turns with its link and rolls on the face: its centre's
    # target moves along the face by its rolling, at the measured phi, on
    # the face at the reference's orientation.
    roll_p, roll_pd = tip_rolling(kinematics, arm_state, tip_roll, tip_angle0,
                                  *((reference[2], reference[5]) if turning else ()))
    x_r, xd_r = x_r - roll_p, xd_r - roll_pd
    a = xdd_r + kv * (xd_r - J @ qd) + kp * (x_r - kinematics.fingertip(q))
    if u is not None:
        a = a + augmented_acceleration(reference, u, x_measured, grasp_offset=grasp_offset,
                                       roll=roll, kp=kp, kv=kv,
                                       orientation_gains=orientation_gains)
    if any(is_symbolic(v) for v in np.ravel(arm_state)):
        H, Cqd, g = model.symbolic_dynamics(q, qd)
    else:
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        H, Cqd, g = model.mass_matrix(q), model.bias(q, qd), model.gravity(q)
    accel = a - kinematics.jdot_qdot(q, qd)
    if n == 3:
        psi_0, kp_n, kv_n = posture
        psi = kinematics.tip_angle(q)
        target = reference[2] + psi_0 if turning else psi_0
        rate = reference[5] if turning else 0.0
        # the last link's direction relative to the turned normal, wrapped
        error = math.atan2(math.sin(target - psi), math.cos(target - psi))
        a_psi = kp_n * error + kv_n * (rate - kinematics.tip_rate(qd))
        return redundant_torques(J, H, accel, a_psi) + Cqd + g
    (j00, j01), (j10, j11) = J
    det = j00 * j11 - j01 * j10
    qdd = np.array([j11 * accel[0] - j01 * accel[1], -j10 * accel[0] + j00 * accel[1]]) / det
    return H @ qdd + Cqd + g


def redundant_torques(J, H, accel, a_psi):
    """The task and posture torques of a 3-joint arm (J 2 x 3), floats:

        J^T Lambda accel + N^T J_psi^T Lambda_psi|t (a_psi - J_psi Jbar accel)
        Lambda = (J H^-1 J^T)^-1,   Jbar = H^-1 J^T Lambda,   N^T = I - J^T Jbar^T,
        J_psi = [1 1 1],   Lambda_psi|t = (J_psi H^-1 N^T J_psi^T)^-1

    Jbar is the dynamically consistent inverse of J (Khatib): the
    posture's torques N^T tau_0 give the fingertip no acceleration (J H^-1
    N^T = 0), so the task-space error dynamics stay eq 32's. The posture
    is the last link's direction psi = phi_0 + sum q (the fingertip
    sphere's), which the task-consistent inertia Lambda_psi|t and the
    task's own share J_psi Jbar accel subtracted give psi_dd = a_psi
    exactly, the task undisturbed. Why not a joint posture: the fingertip
    rolls on the face, so turning it with the fingertip's centre held moves
    no contact force the task can see, while the tangential force's moment
    r f_t pushes it; a joint posture at gains (25, 10) let arm 1's last
    joint drift 1.8 rad into its limit on revolute_turn. Lambda_psi|t
    grows without bound where the first two links straighten (the
    manipulability of PlanarChain.manipulability: the path checks keep
    the arms away from it)."""
    J, H = np.asarray(J, float), np.asarray(H, float)
    HinvJT = np.linalg.solve(H, J.T)
    Lam = np.linalg.inv(J @ HinvJT)
    Jbar = HinvJT @ Lam
    Jpsi = np.ones(3)
    NT = np.eye(3) - J.T @ Jbar.T
    lam_psi = 1.0 / (Jpsi @ np.linalg.solve(H, NT @ Jpsi))
    tau0 = Jpsi * (lam_psi * (a_psi - Jpsi @ (Jbar @ accel)))
    return J.T @ (Lam @ accel) + NT @ tau0


class _PythonFormula(LeafSystem):
    """y = fn(u_1, ..., u_k) as a Python LeafSystem (floats), with
    add_formula's named ports: for a formula that is numeric only (a
    redundant arm's law, which inverts J H^-1 J^T). Stateless."""

    def __init__(self, inputs, output, size, fn):
        super().__init__()
        self._ports = [self.DeclareVectorInputPort(name, n) for name, n in inputs]
        self._fn = fn
        self.DeclareVectorOutputPort(output, size, self._calc,
                                     prerequisites_of_calc={p.ticket() for p in self._ports})

    def _calc(self, context, out):
        out.SetFromVector(np.asarray(self._fn(*(p.Eval(context) for p in self._ports)), float))


class GeneralArmActuation(Diagram):
    """ArmActuation's ports for an arm whose J_i, H_i and g_i depend on q
    (a revolute arm), all C++ SymbolicVectorSystems built from their
    formulas: tau'_i of general_arm_feedforward (with the controller
    plant's H, C qd and g converted to symbolic expressions), J_c,i(q)
    (the contact point's Jacobian, PlanarChain.contact_jacobian) and
    tau_act = tau'_i + J_c,i(q)^T f_di (eqs 30, 34). Inputs ``reference`` (9), ``arm_state`` (2 n), ``f_d`` (2) and,
    with ``augmented``, ``u`` (3) (and ``x_measured`` (6) on a box free to
    turn); outputs ``tau_prime``, ``tau_act`` (n) and ``jacobian`` (2 n,
    J_c,i(q) row by row, the distributor's energy)."""

    def __init__(self, *, kinematics, model, grasp_offset, kp, kv, turning=False, roll=0.0,
                 augmented=None, tip_roll=0.0, tip_angle0=0.0, free=False, posture=None,
                 name="arm_actuation"):
        super().__init__()
        n = kinematics.num_joints
        builder = DiagramBuilder()
        inputs, formula = tau_prime_formula(
            general_arm_feedforward, n, augmented, kinematics=kinematics, model=model,
            grasp_offset=grasp_offset, kp=kp, kv=kv, turning=turning, roll=roll,
            tip_roll=tip_roll, tip_angle0=tip_angle0, posture=posture)
        if n == 2:
            tau_prime = add_formula(builder, f"{name}_tau_prime", inputs, "tau_prime", formula)
        else:   # a redundant arm's law: numeric, a Python leaf
            tau_prime = builder.AddNamedSystem(f"{name}_tau_prime",
                                               _PythonFormula(inputs, "tau_prime", n, formula))
        # J_c at the measured theta of a box free to turn (its faces turn)
        pose = [("x_measured", 6)] if free else []

        def J_c(x, *x_m):
            return kinematics.contact_jacobian(x[:n], x_m[0][2] if x_m else 0.0)
        jacobian = add_formula(builder, f"{name}_jacobian", [("arm_state", 2 * n)] + pose,
                               "jacobian", lambda x, *m: J_c(x, *m).ravel())
        total = add_formula(
            builder, f"{name}_tau_act",
            [("tau_prime", n), ("arm_state", 2 * n), ("f_d", 2)] + pose, "tau_act",
            lambda t, x, f, *m: t + J_c(x, *m).T @ f)
        builder.Connect(tau_prime.get_output_port(), total.GetInputPort("tau_prime"))
        builder.ExportInput(tau_prime.GetInputPort("reference"), "reference")
        builder.ExportInput(tau_prime.GetInputPort("arm_state"), "arm_state")
        builder.ConnectInput("arm_state", total.GetInputPort("arm_state"))
        builder.ConnectInput("arm_state", jacobian.GetInputPort("arm_state"))
        builder.ExportInput(total.GetInputPort("f_d"), "f_d")
        for port, _ in inputs[2:]:
            builder.ExportInput(tau_prime.GetInputPort(port), port)
        if free:
            if "x_measured" not in dict(inputs):
                builder.ExportInput(jacobian.GetInputPort("x_measured"), "x_measured")
            else:
                builder.ConnectInput("x_measured", jacobian.GetInputPort("x_measured"))
            builder.ConnectInput("x_measured", total.GetInputPort("x_measured"))
        builder.ExportOutput(tau_prime.get_output_port(), "tau_prime")
        builder.ExportOutput(total.get_output_port(), "tau_act")
        builder.ExportOutput(jacobian.get_output_port(), "jacobian")
        builder.BuildInto(self)
        self.set_name(name)
