"""The contact geometry of the grasp and the grasp matrix (beyond the paper:
the box free to turn; docs/theory.md §15).

The paper assumes that the object does not turn (section 2), so its
equality is the force balance f_d0 + f_d1 = f_d (eqs 13-14). With the box
at pose (x_b, theta) and the fingertips touching its faces:

    face frames    n_0 = R(theta) e_x    (arm 0's normal, into the box: the
                                          direction arm 0 pushes)
                   n_1 = -R(theta) e_x   (arm 1's)
                   t   = R(theta) e_y    (the faces' common tangent)
    contact points p_i = c_i + r_i n_i, c_i = J_i q_i + b_i the fingertip
                   centre (section 4), r_i the fingertip's radius
    lever arms     l_i = p_i - x_b
    grasp matrix   G = [[I_2, I_2], [-l_0y, l_0x, -l_1y, l_1x]]   (3 x 4)

so that G f = [f_d0 + f_d1; sum_i l_i x f_i] = w_d = [f_d; m_d], with
a x b = a_x b_y - a_y b_x. G's null space is the squeeze along the line
through p_0 and p_1, z = [u; -u], u = (p_1 - p_0) / |p_1 - p_0|: it
changes neither the force nor the moment.

Every formula here is written once and is generic over floats, numpy
arrays and pydrake symbolic expressions; ContactGeometry is the C++ block
(blocks.formula_block) that feeds the load distributor its ``grasp``
input [l_0x, l_0y, l_1x, l_1y, theta] (named r0x .. r1y in GRASP, as in
docs/theory.md §6; r_i is always fingertip i's radius).
"""

from __future__ import annotations

import numpy as np
import pydrake.symbolic as sym

from dualarm_drake.blocks import add_formula, formula_block
from dualarm_drake.controller.generic import minimum
from dualarm_drake.controller.laws.arm_actuation import cos_sin

#: Layout of the ``grasp`` signal.
GRASP = ("r0x", "r0y", "r1x", "r1y", "theta")


def face_frames(theta):
    """(n_0, n_1, t) of the box turned by theta, each a pair (x, y):
    n_0 = R(theta) e_x = (cos, sin), n_1 = -n_0, t = R(theta) e_y =
    (-sin, cos) (arm_actuation.cos_sin: floats, numpy arrays or symbolic).
    At theta = 0: n_0 = (1, 0), n_1 = (-1, -0), t = (-0, 1)."""
    c, s = cos_sin(theta)
    return (c, s), (-c, -s), (-s, c)


def squeeze(f, theta):
    """sigma = min(n_0 . f_d0, n_1 . f_d1), the smaller normal force of the
    forces f = [f_d0; f_d1] in the frames of the faces turned by theta
    (min(f_d0x, -f_d1x) for a level box, theta = 0 exactly). Floats or
    symbolic (the C++ warm start)."""
    f0x, f0y, f1x, f1y = f
    if type(theta) is float and theta == 0.0:
        return minimum(f0x, -f1x)
    (n0x, n0y), (n1x, n1y), _ = face_frames(theta)
    return minimum(n0x * f0x + n0y * f0y, n1x * f1x + n1y * f1y)


def face_components(f, theta, i):
    """(f_n, f_t): the force f (2, or N x 2 samples, world) that arm i puts
    on the box in the frame of the face it touches, f_n = n_i . f (into the
    box) and f_t = t . f; the friction cone of eqs 23-24 reads |f_t| <= mu
    f_n. theta: a float or N samples. At theta = 0: f_n = +f_x (arm 0),
    -f_x (arm 1), f_t = f_y."""
    n, t = face_frames(theta)[i], face_frames(theta)[2]
    f = np.asarray(f, float)
    return n[0] * f[..., 0] + n[1] * f[..., 1], t[0] * f[..., 0] + t[1] * f[..., 1]


def contact_points(q0, q1, theta, radii, kinematics):
    """(p_0, p_1), the contact points p_i = c_i + r_i n_i of the fingertip
    centres c_i = J_i q_i + b_i (section 4; kinematics: each arm's
    LinearKinematics) on the faces of the box turned by theta; q_i the
    joint positions, radii = (r_0, r_1). Each p_i is a numpy array of 2."""
    n = face_frames(theta)[:2]
    out = []
    for i, q in enumerate((q0, q1)):
        c = kinematics[i].fingertip(q)
        out.append(c + float(radii[i]) * np.array(n[i]))
    return tuple(out)


def contact_geometry(q0, q1, box_position, theta, radii, kinematics):
    """The ``grasp`` signal [l_0x, l_0y, l_1x, l_1y, theta] (GRASP): the
    lever arms l_i = p_i - x_b of the contact points (contact_points) about
    the box centre x_b = box_position, and theta."""
    p0, p1 = contact_points(q0, q1, theta, radii, kinematics)
    x_b = box_position
    return np.array([p0[0] - x_b[0], p0[1] - x_b[1], p1[0] - x_b[0], p1[1] - x_b[1], theta])


def moment_row(grasp):
    """G's moment row [-l_0y, l_0x, -l_1y, l_1x] of a ``grasp`` signal (the
    first four entries are read): sum_i l_i x f_i = row . f. A tuple."""
    r0x, r0y, r1x, r1y = grasp[0], grasp[1], grasp[2], grasp[3]
    return (-r0y, r0x, -r1y, r1x)


def grasp_matrix(grasp) -> np.ndarray:
    """G (3 x 4) of a ``grasp`` signal: [[I_2, I_2], moment_row(grasp)],
    G f = [f_d0 + f_d1; sum_i l_i x f_i]. A float array for floats, an
    object array for symbolic entries."""
    row = moment_row(grasp)
    dtype = object if any(isinstance(v, (sym.Expression, sym.Variable)) for v in row) else float
    return np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], list(row)], dtype=dtype)


def _contact_geometry_block(radii, kinematics, turning):
    """(inputs, fn) of the ContactGeometry formula."""
    radii = (float(radii[0]), float(radii[1]))
    n0, n1 = (k.num_joints for k in kinematics)

    def fn(x0, x1, x):
        theta = x[2] if turning else 0.0
        return contact_geometry(x0[:n0], x1[:n1], x[:2], theta, radii, kinematics)
    return [("arm0_state", 2 * n0), ("arm1_state", 2 * n1), ("x_measured", 6)], fn


def ContactGeometry(radii, kinematics, *, turning=True):
    """contact_geometry as a C++ block (kinematics: each arm's
    LinearKinematics): inputs ``arm0_state`` (4),
    ``arm1_state`` (4) (joint positions and rates; the rates are not used)
    and ``x_measured`` (6, controller/laws/estimator.py: [x, y, theta, xd, yd,
    thetad]); output ``grasp`` (5, GRASP). turning=False (a locked box,
    the paper's model) holds theta = 0: the face frames are the world's,
    and the block is affine. A named Diagram; add_contact_geometry adds
    the same systems to another Diagram's builder."""
    inputs, fn = _contact_geometry_block(radii, kinematics, turning)
    return formula_block("contact_geometry", inputs, "grasp", fn)


def add_contact_geometry(builder, radii, kinematics, *, turning=True):
    """ContactGeometry's systems in ``builder``, without a Diagram level of
    their own (blocks.Block: the same named inputs and output)."""
    inputs, fn = _contact_geometry_block(radii, kinematics, turning)
    return add_formula(builder, "contact_geometry", inputs, "grasp", fn)
