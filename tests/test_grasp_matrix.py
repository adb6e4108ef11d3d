"""The contact geometry and the grasp matrix (control/grasp_matrix.py)
against hand computation, and the grasp rows in the frames of a turned box
(control/energy_qp.py)."""

import math

import numpy as np
import pytest

from arms import PAPER_ARMS
from dualarm_drake.blocks import AffineBlock, FormulaBlock
from dualarm_drake.controller.distribution.energy_qp import GraspLimits, grasp_row_coefficients, grasp_rows
from dualarm_drake.controller.laws.grasp_matrix import (ContactGeometry, contact_geometry,
                                                contact_points, face_frames, grasp_matrix,
                                                moment_row)

KINEMATICS = tuple(a.linear_kinematics() for a in PAPER_ARMS)

RADII = (0.02, 0.03)


def by_hand(q0, q1, box, theta, radii=RADII):
    """The contact points and lever arms written out: arm 0's fingertip
    centre is (-1 + q02, q01), arm 1's (1 - q12, q11) (plant/model.py); the
    contact point is the centre moved by the fingertip radius along the
    face normal into the box, +(cos, sin) for arm 0, -(cos, sin) for arm 1."""
    c, s = math.cos(theta), math.sin(theta)
    p0 = np.array([-1.0 + q0[1] + radii[0] * c, q0[0] + radii[0] * s])
    p1 = np.array([1.0 - q1[1] - radii[1] * c, q1[0] - radii[1] * s])
    return p0, p1, p0 - box, p1 - box


CASES = [  # (q0, q1, box centre, theta)
    ([0.0, 0.88], [0.0, 0.87], [0.0, 0.0], 0.0),                  # the level grasp at rest
    ([0.31, 0.93], [0.12, 0.85], [0.05, 0.2], 0.3),               # turned, tips off centre
    ([-0.4, 1.02], [-0.7, 0.91], [0.1, -0.55], -1.1),
]


@pytest.mark.parametrize("q0, q1, box, theta", CASES)
def test_contact_points_and_grasp_matrix_by_hand(q0, q1, box, theta):
    q0, q1, box = (np.array(v, float) for v in (q0, q1, box))
    p0, p1, r0, r1 = by_hand(q0, q1, box, theta)
    got0, got1 = contact_points(q0, q1, theta, RADII, KINEMATICS)
    np.testing.assert_allclose(got0, p0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got1, p1, rtol=0, atol=1e-12)
    grasp = contact_geometry(q0, q1, box, theta, RADII, KINEMATICS)
    np.testing.assert_allclose(grasp, [r0[0], r0[1], r1[0], r1[1], theta], rtol=0, atol=1e-12)
    G = grasp_matrix(grasp)
    expected = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [-r0[1], r0[0], -r1[1], r1[0]]], float)
    np.testing.assert_allclose(G, expected, rtol=0, atol=1e-12)
    # G f = [f_0 + f_1; r_0 x f_0 + r_1 x f_1] for any forces.
    rng = np.random.default_rng(0)
    for _ in range(20):
        f = rng.uniform(-30, 30, 4)
        moment = (r0[0] * f[1] - r0[1] * f[0]) + (r1[0] * f[3] - r1[1] * f[2])
        np.testing.assert_allclose(G @ f, [f[0] + f[2], f[1] + f[3], moment],
                                   rtol=0, atol=1e-12)
    # The squeeze along the line between the contact points is G's null
    # space: it changes neither the force nor the moment.
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    np.testing.assert_allclose(G @ np.r_[u, -u], 0.0, rtol=0, atol=1e-15)
    assert np.linalg.matrix_rank(G) == 3
    assert moment_row(grasp) == tuple(G[2])


def test_face_frames():
    for theta in (0.0, 0.4, -2.0):
        n0, n1, t = (np.array(v) for v in face_frames(theta))
        R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        np.testing.assert_allclose(n0, R @ [1, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(n1, -R @ [1, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(t, R @ [0, 1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("turning", [True, False])
def test_contact_geometry_block_is_the_formula(turning):
    """The C++ block (a SymbolicVectorSystem of the formula when the box
    turns, an affine block when it is locked) equals the numpy formula; a
    locked box's face frames do not turn, whatever theta reads."""
    block = ContactGeometry(RADII, KINEMATICS, turning=turning)
    assert isinstance(block, FormulaBlock if turning else AffineBlock)
    context = block.CreateDefaultContext()
    rng = np.random.default_rng(1)
    for q0, q1, box, theta in CASES:
        x0 = np.r_[q0, rng.uniform(-1, 1, 2)]
        x1 = np.r_[q1, rng.uniform(-1, 1, 2)]
        x = np.r_[box, theta, rng.uniform(-1, 1, 3)]
        block.GetInputPort("arm0_state").FixValue(context, x0)
        block.GetInputPort("arm1_state").FixValue(context, x1)
        block.GetInputPort("x_measured").FixValue(context, x)
        out = block.GetOutputPort("grasp").Eval(context)
        used = theta if turning else 0.0
        _, _, r0, r1 = by_hand(q0, q1, np.array(box), used)
        np.testing.assert_allclose(out, [*r0, *r1, used], rtol=0, atol=1e-12)


def test_grasp_rows_at_theta_zero_are_the_papers_bit_for_bit():
    limits = GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0)
    mu = limits.mu_eff
    A = grasp_rows(limits)[0]
    paper = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [mu, 1, 0, 0], [mu, -1, 0, 0],
                      [0, 0, -mu, 1], [0, 0, -mu, -1]], float)
    assert A.tobytes() == paper.tobytes()        # signed zeros included
    np.testing.assert_array_equal(np.array(grasp_row_coefficients(mu, 0.0)), paper)


def test_turned_rows_are_the_level_rows_in_the_box_frame():
    """Row j of the box turned by theta, applied to forces turned with it
    (f_i = R(theta) g_i), equals the level row on g: the contact rows read
    the normal parts n_i . f_i and the friction rows mu n_i . f_i +- t . f_i
    in the face's own frame."""
    rng = np.random.default_rng(2)
    mu = 0.4
    level = np.array(grasp_row_coefficients(mu, 0.0))
    for theta in rng.uniform(-1.5, 1.5, 20):
        R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        turned = np.array(grasp_row_coefficients(mu, float(theta)))
        g = rng.uniform(-20, 20, 4)
        f = np.r_[R @ g[:2], R @ g[2:]]
        np.testing.assert_allclose(turned @ f, level @ g, rtol=0, atol=1e-12)
