"""What the plant says about the grasp: measured contact forces and slip."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from dualarm_drake.blocks import AffineBlock, formula_block
from dualarm_drake.controller.laws.grasp_matrix import face_frames
from dualarm_drake.robot.grasp_pose import rolling_radius


def fingertip_contact_force(tau_c, q, kinematics, theta=0.0):
    """f_arm,i = -J_c,i(q)^-T tau_c,i (2 joints, written out: -adj(J_c^T)
    tau_c / det J_c), the force fingertip i applies to the box from the
    arm's generalized contact force at q, J_c the Jacobian of the
    fingertip's contact point (PlanarChain.contact_jacobian: the force
    acts there, r_i from the centre of a sphere that turns with its link).
    Floats or symbolic."""
    J = kinematics.contact_jacobian(q, theta)
    if len(J[0]) == 3:
        # a redundant arm: tau_c = J_c^T f has one equation more than f
        # unknowns; f = -(J_c J_c^T)^-1 J_c tau_c, exact where consistent
        G = J @ J.T
        (a, b), (c, d) = G
        y = J @ np.asarray(tau_c)
        return -np.array([d * y[0] - b * y[1], -c * y[0] + a * y[1]]) / (a * d - b * c)
    (a, b), (c, d) = J                                 # J_c = [[a, b], [c, d]]
    det = a * d - b * c
    return -np.array([d * tau_c[0] - c * tau_c[1], -b * tau_c[0] + a * tau_c[1]]) / det


def fingertip_contact_forces(kinematics, free=False):
    """fingertip_contact_forces_linear for the paper's arms (J constant);
    for arms whose J depends on q a C++ formula block of
    fingertip_contact_force with the arms' true states as inputs too
    (``arm0_state``, ``arm1_state``) and, for a box free to turn, its true
    state (``box_state``, theta its third entry): the station's truth."""
    if all(k.linear for k in kinematics):
        return fingertip_contact_forces_linear([k.J for k in kinematics])
    n0, n1 = (k.num_joints for k in kinematics)
    box = [("box_state", 6)] if free else []

    def forces(t0, t1, x0, x1, *b):
        theta = b[0][2] if b else 0.0
        return np.concatenate([fingertip_contact_force(t0, x0[:n0], kinematics[0], theta),
                               fingertip_contact_force(t1, x1[:n1], kinematics[1], theta)])
    return formula_block(
        "fingertip_contact_forces",
        [("arm0_contact_forces", n0), ("arm1_contact_forces", n1), ("arm0_state", 2 * n0),
         ("arm1_state", 2 * n1)] + box, "f_contact", forces)


def fingertip_contact_forces_linear(J) -> AffineBlock:
    """The force each fingertip applies to the box, from the plant's
    generalized contact forces on each arm, in Drake's C++ primitives.

    The model's only collision geometries are the box and the two
    fingertips, so arm i's generalized contact force is J_i^T f_(box on
    tip i) (while the fingertips do not touch each other, i.e. while there
    is a box between them), and the force the fingertip applies to the box
    (eq. 1's f_arm,i, world coordinates) is f_arm,i = -J_i^-T tau_c,i.
    Point-pair and hydroelastic contacts alike; zero for a fingertip that
    has lost contact. (tests/test_plant.py checks it against the plant's
    ContactResults, pair by pair.)

    Inputs ``arm0_contact_forces``, ``arm1_contact_forces`` (2 each: the
    plant's generalized_contact_forces output ports of the arms); output
    ``f_contact`` = [f_arm0x, f_arm0y, f_arm1x, f_arm1y].
    """
    D = np.zeros((4, 4))
    for i, Ji in enumerate(J):
        D[2 * i:2 * i + 2, 2 * i:2 * i + 2] = -np.linalg.inv(np.asarray(Ji, float)).T
    return AffineBlock("fingertip_contact_forces",
                       [("arm0_contact_forces", 2), ("arm1_contact_forces", 2)],
                       "f_contact", D, np.zeros(4))


def face_coordinate(tip, box_xy, theta=None):
    """s_i = t(theta) . (c_i - x_b): the coordinate of fingertip centre
    c_i = [x, y] along its face, from the box's centre x_b = [x, y], in the
    box's frame (tangent t = R(theta) e_y, grasp_matrix.face_frames;
    docs/theory.md §15).
    theta None is a locked box (t = e_y): s_i = y_tip - y_box. Floats, or
    arrays of logged samples."""
    if theta is None:
        return tip[1] - box_xy[1]
    t = face_frames(theta)[2]
    return t[0] * (tip[0] - box_xy[0]) + t[1] * (tip[1] - box_xy[1])


#: Sign of each arm's rolling term, slip_i = ds_i + sign_i r_i dtheta: arm 0
#: on the left face, arm 1 on the right face (see slip()).
ROLLING_SIGN = (-1.0, 1.0)


def slip(tips, box_xy, theta, initial_coordinates, initial_theta=0.0, radii=(0.0, 0.0)):
    """Tangential slip of each fingertip along its box face, in the box's
    frame, from the plant's own state (not the controller's estimate):

        slip_0 = (s_0 - s_0(0)) - r_0 (theta - theta(0))      (left face)
        slip_1 = (s_1 - s_1(0)) + r_1 (theta - theta(0))      (right face)

    with s_i = face_coordinate(c_i, x_b, theta). Returns [slip0, slip1].

    Derivation: slip is the integral of the tangential relative velocity of
    the two material points at the contact p_i. The fingertip is a sphere on
    a prismatic arm: it translates and never turns, so its material point at
    p_i moves at c_i'. The box's material point there moves at
    x_b' + omega e_z x (p_i - x_b). Along t:

        v_slip,i = t . (c_i' - x_b') - omega (R e_x) . (p_i - x_b)

    (t . (e_z x a) = (R e_x) . a for t = R e_y). The face coordinate's rate
    is, with t' = omega e_z x t = -omega R e_x,

        s_i' = t . (c_i' - x_b') - omega (R e_x) . (c_i - x_b),

    so v_slip,i = s_i' - omega (R e_x) . (p_i - c_i). The contact point is
    the sphere's centre minus r_i times the face's outward normal n_i:
    p_0 - c_0 = +r_0 R e_x (left face, n_L = -R e_x), p_1 - c_1 = -r_1 R e_x
    (right face), hence v_slip,0 = s_0' - r_0 omega and v_slip,1 = s_1' +
    r_1 omega, exactly (r_i and the face stay fixed), which integrate to the
    two lines above. The rolling term is what a fingertip carried rigidly
    with the turning box (c_i fixed in the box frame, s_i constant) rubs
    over the face: -+ r_i dtheta, since its surface does not turn with the
    box; a fingertip that rolls without slipping moves along the face by
    +- r_i dtheta instead.

    Locked box (theta None): slip_i = (y_tip,i - y_box) - (y_tip,i -
    y_box)|_(t=0), the paper's model, bit for bit. Floats, or arrays of
    logged samples."""
    out = []
    for i, (tip, s0) in enumerate(zip(tips, initial_coordinates)):
        s = face_coordinate(tip, box_xy, theta) - s0
        if theta is not None:
            s = s + ROLLING_SIGN[i] * radii[i] * (theta - initial_theta)
        out.append(s)
    return out


@dataclasses.dataclass(frozen=True)
class SlipGauge:
    """Where slip() reads the plant's state, and its values at t = 0.

    Args:
        kinematics: each arm's LinearKinematics on the station's plant
            (the fingertip centres from the joints).
        joint_indices: each arm's joint positions in the plant's state
            vector.
        box_indices: the box's x, y (and, free, theta) in the plant's state
            vector.
        initial_offsets: s_i(0), each fingertip's face coordinate at t = 0
            (face_coordinate; the box starts at theta = 0).
        radii: the fingertips' radii r_i (the rolling term); free box only.
        initial_theta: theta at t = 0.
        initial_tip_angles: the directions at t = 0 of fingertips that turn
            with their link (revolute arms: PlanarChain.tip_angle); such a
            fingertip rolls along the face by -+ r_i (phi_i - phi_i(0)),
            which is no slip either.
        rolling_radii: the radius such a fingertip rolls on
            (grasp_pose.rolling_radius), at the penetration of t = 0.

    :meth:`for_plant` fills them from a plant.
    """

    kinematics: tuple
    joint_indices: typing.Tuple[typing.Tuple[int, ...], ...]
    box_indices: typing.Tuple[int, ...]
    initial_offsets: typing.Tuple[float, float]
    radii: typing.Tuple[float, float] = (0.0, 0.0)
    initial_theta: float = 0.0
    initial_tip_angles: typing.Tuple[float, float] = (0.0, 0.0)
    rolling_radii: typing.Tuple[float, float] = (0.0, 0.0)

    @property
    def rotation_free(self) -> bool:
        return len(self.box_indices) == 3

    @classmethod
    def for_plant(cls, plant_handles, scenario, tips0, box0, initial_q=None) -> "SlipGauge":
        """The gauge of a plant (station.plant.PlantHandles) whose fingertip
        centres start at tips0 and the box's centre at box0, theta = 0
        (initial_q: each arm's joints at t = 0, where a fingertip turns
        with its link)."""
        plant, ph = plant_handles.plant, plant_handles
        every = np.arange(plant.num_positions(), dtype=float)
        joints = tuple(tuple(int(k) for k in plant.GetPositionsFromArray(m, every))
                       for m in ph.arms)
        offsets = tuple(float(face_coordinate(np.asarray(tips0[i], float),
                                              np.asarray(box0, float))) for i in range(2))
        angles = tuple(0.0 if k.linear else float(k.tip_angle(np.asarray(q0, float)))
                       for k, q0 in zip(ph.kinematics, initial_q)) if initial_q else (0.0, 0.0)
        rolling = [rolling_radius(scenario, i, float(box0[0]) - float(tips0[i][0]))
                   for i in (0, 1)]
        return cls(kinematics=tuple(ph.kinematics), joint_indices=joints,
                   box_indices=tuple(ph.box_position_indices), initial_offsets=offsets,
                   radii=(float(scenario.arm0.fingertip_radius),
                          float(scenario.arm1.fingertip_radius)),
                   initial_tip_angles=angles, rolling_radii=tuple(rolling))

    def _slip(self, arm_q, box_xy, theta):
        """slip() of each arm's joint positions arm_q[i] (vectors, or
        joints x samples)."""
        tips = [k.fingertip(np.asarray(q, float)) for k, q in zip(self.kinematics, arm_q)]
        if theta is None:
            out = slip(tips, box_xy, None, self.initial_offsets)
        else:
            out = slip(tips, box_xy, theta, self.initial_offsets, self.initial_theta, self.radii)
        for i, (k, q) in enumerate(zip(self.kinematics, arm_q)):
            if not k.linear:   # the fingertip's own rolling (its turn with the link)
                turn = k.tip_angle(np.asarray(q, float)) - self.initial_tip_angles[i]
                out[i] = out[i] - ROLLING_SIGN[i] * self.rolling_radii[i] * turn
        return out

    def from_state(self, x):
        """[slip0, slip1] of the plant's full state vector x."""
        x = np.asarray(x)
        box = [x[k] for k in self.box_indices]
        return self._slip([x[list(j)] for j in self.joint_indices], (box[0], box[1]),
                          box[2] if self.rotation_free else None)

    def from_instance_states(self, box_state, arm0_state, arm1_state):
        """[slip0, slip1] of the box's and the arms' own states ([q; v]
        along axis 0: vectors, or rows x samples as logged). box_state's
        rows are [x, y, xd, yd] for a locked box, [x, y, theta, xd, yd,
        thetad] for a free one; each arm's [q_i; qd_i]."""
        n = 6 if self.rotation_free else 4
        if len(box_state) != n:
            raise ValueError(f"box_state has {len(box_state)} rows: a "
                             f"{'free' if self.rotation_free else 'locked'} box has {n}")
        arms = [np.asarray(a)[:len(j)] for a, j in zip((arm0_state, arm1_state),
                                                         self.joint_indices)]
        theta = box_state[2] if self.rotation_free else None
        return self._slip(arms, (box_state[0], box_state[1]), theta)
