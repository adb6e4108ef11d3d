"""The object-level control law, eqs (1)-(3)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.control.affine import AffineBlock, affine_map


def object_force(reference, x_measured, u, *, object_mass, kp, kv, gravity):
    """The force the box needs from both arms together:

        f_d = M0 a' + M0 g,                                         (2)
        a'  = xdd_r + Kv (xd_r - xd0) + Kp (x_r - x0) - u,           (3)

    with M0 = m0 I (m0 the controller's model of the box mass) and
    g = [0, g]. (The paper prints Kp (xd_r - xd0); the position error is
    meant: docs/theory.md §10.) reference = [x_r, xd_r, xdd_r],
    x_measured = [x0, xd0]; floats, arrays or symbolic expressions."""
    r, x = reference, x_measured
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    a = r[4:6] + kv * (r[2:4] - x[2:4]) + kp * (r[0:2] - x[0:2]) - u
    return float(object_mass) * (a + np.array([0.0, float(gravity)]))


class ObjectForceLaw(AffineBlock):
    """object_force (eqs 2-3) as an AffineBlock (C++): inputs
    ``reference`` = [x_r, xd_r, xdd_r], ``x_measured`` = [x0, xd0], ``u``;
    output ``f_d`` (2)."""

    def __init__(self, *, object_mass: float, kp, kv, gravity: float):
        inputs = [("reference", 6), ("x_measured", 4), ("u", 2)]
        D, y0 = affine_map(lambda r, x, u: object_force(
            r, x, u, object_mass=object_mass, kp=kp, kv=kv, gravity=gravity), [6, 4, 2])
        super().__init__("object_force_law", inputs, "f_d", D=D, y0=y0)
