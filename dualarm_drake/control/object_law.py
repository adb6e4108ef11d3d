"""The object-level control law, eqs (1)-(3)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class ObjectForceLaw(LeafSystem):
    """The force the box needs from both arms together:

        f_d = M0 a' + M0 g,                                         (2)
        a'  = xdd_r + Kv (xd_r - xd0) + Kp (x_r - x0) - u,           (3)

    with M0 = m0 I (m0 the controller's model of the box mass) and
    g = [0, g]. (The paper prints Kp (xd_r - xd0); the position error is
    meant.)

    Inputs ``reference`` = [x_r, xd_r, xdd_r], ``x_measured`` = [x0, xd0],
    ``u``; output ``f_d`` (2).
    """

    def __init__(self, *, object_mass: float, kp, kv, gravity: float):
        super().__init__()
        self._m0 = float(object_mass)
        self._kp, self._kv = np.asarray(kp, float), np.asarray(kv, float)
        self._g = np.array([0.0, gravity])
        self._kpl, self._kvl = self._kp.tolist(), self._kv.tolist()
        self._ref = self.DeclareVectorInputPort("reference", 6)
        self._x = self.DeclareVectorInputPort("x_measured", 4)
        self._u = self.DeclareVectorInputPort("u", 2)
        self.DeclareVectorOutputPort(
            "f_d", 2, self._calc,
            prerequisites_of_calc={self._ref.ticket(), self._x.ticket(), self._u.ticket()})

    def _calc(self, context, output: BasicVector):
        xr0, xr1, vr0, vr1, ar0, ar1 = self._ref.Eval(context).tolist()
        x0, x1, v0, v1 = self._x.Eval(context).tolist()
        u0, u1 = self._u.Eval(context).tolist()
        (kp0, kp1), (kv0, kv1) = self._kpl, self._kvl
        m, g = self._m0, self._g[1]
        output.SetFromVector([m * ((ar0 + kv0 * (vr0 - v0) + kp0 * (xr0 - x0) - u0) + 0.0),
                              m * ((ar1 + kv1 * (vr1 - v1) + kp1 * (xr1 - x1) - u1) + g)])
