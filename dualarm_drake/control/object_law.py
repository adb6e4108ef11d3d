"""The object-level control law, eqs (1)-(3)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.control.affine import AffineBlock


class ObjectForceLaw(AffineBlock):
    """The force the box needs from both arms together:

        f_d = M0 a' + M0 g,                                         (2)
        a'  = xdd_r + Kv (xd_r - xd0) + Kp (x_r - x0) - u,           (3)

    with M0 = m0 I (m0 the controller's model of the box mass) and
    g = [0, g]. (The paper prints Kp (xd_r - xd0); the position error is
    meant.)

    Inputs ``reference`` = [x_r, xd_r, xdd_r], ``x_measured`` = [x0, xd0],
    ``u``; output ``f_d`` (2). An AffineBlock (C++): f_d = D [reference;
    x_measured; u] + m0 g with the columns of D read off eq (3).
    """

    def __init__(self, *, object_mass: float, kp, kv, gravity: float):
        m0 = float(object_mass)
        Kp, Kv, I = np.diag(kp), np.diag(kv), np.eye(2)
        #             x_r    xd_r   xdd_r  x0      xd0     u
        D = m0 * np.hstack([Kp, Kv, I, -Kp, -Kv, -I])
        super().__init__("object_force_law",
                         [("reference", 6), ("x_measured", 4), ("u", 2)], "f_d",
                         D=D, y0=[0.0, m0 * gravity])
