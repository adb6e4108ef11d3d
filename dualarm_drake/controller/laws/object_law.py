"""The object-level control law, eqs (1)-(3), with the moment beyond the paper."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from dualarm_drake.blocks import add_formula


def object_wrench(reference, x_measured, u, *, object_mass, object_inertia, kp, kv, gravity):
    """The wrench the box needs from both arms together, w_d = [f_d; m_d]:

        f_d = M0 a' + M0 g,                                         (2)
        a'  = xdd_r + Kv (xd_r - xd0) + Kp (x_r - x0) - u,           (3)
        m_d = I0 a'_theta  (eq 3's theta row; no gravity moment about the centre)

    with M0 = m0 I (m0 the controller's model of the box mass), g = [0, g]
    and I0 its model of the box's inertia about z. (The paper prints
    Kp (xd_r - xd0); the position error is meant: docs/theory.md §10.)
    reference = [x_r, xd_r, xdd_r], x_measured = [x0, xd0] and u per axis
    [x, y, theta]; floats, arrays or symbolic expressions."""
    r, x = reference, x_measured
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    a = r[6:9] + kv * (r[3:6] - x[3:6]) + kp * (r[0:3] - x[0:3]) - u
    mass = np.array([object_mass, object_mass, object_inertia], float)
    return mass * (a + np.array([0.0, float(gravity), 0.0]))


class ObjectForceLaw(Diagram):
    """object_wrench (eqs 2-3) as C++ systems (blocks.add_formula): inputs
    ``reference`` (9), ``x_measured`` (6), ``u`` (3); outputs ``w_d``
    (3), and its parts ``f_d`` (2) and ``m_d`` (1)."""

    def __init__(self, *, object_mass: float, object_inertia: float, kp, kv, gravity: float):
        super().__init__()
        builder = DiagramBuilder()
        inputs = [("reference", 9), ("x_measured", 6), ("u", 3)]
        law = add_formula(builder, "object_wrench", inputs, "w_d", lambda r, x, u: (
            object_wrench(r, x, u, object_mass=object_mass, object_inertia=object_inertia,
                          kp=kp, kv=kv, gravity=gravity)))
        split = builder.AddNamedSystem("wrench_parts", Demultiplexer([2, 1]))
        builder.Connect(law.get_output_port(), split.get_input_port())
        for name, _ in inputs:
            builder.ExportInput(law.GetInputPort(name), name)
        builder.ExportOutput(law.get_output_port(), "w_d")
        builder.ExportOutput(split.get_output_port(0), "f_d")
        builder.ExportOutput(split.get_output_port(1), "m_d")
        builder.BuildInto(self)
        self.set_name("object_force_law")
