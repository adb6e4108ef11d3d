"""The robust controller of section 6: sliding mode with a boundary layer,
as a Drake C++ system built from the formulas here."""

from __future__ import annotations

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, SymbolicVectorSystem

from dualarm_drake.blocks import add_affine

from dualarm_drake.scenario.choices import MODES


def _symbolic(x) -> bool:
    return isinstance(x, (sym.Expression, sym.Variable))


def sat(x):
    """min(1, max(-1, x)): a float, a numpy array or a symbolic expression."""
    if _symbolic(x):
        return sym.min(1.0, sym.max(-1.0, x))
    return np.clip(x, -1.0, 1.0)


def sgn(x):
    """The sign function (0 at 0): a float, a numpy array or a symbolic
    expression (nested if_then_else: pydrake.symbolic has no sign)."""
    if _symbolic(x):
        return sym.if_then_else(x > 0.0, 1.0, sym.if_then_else(x < 0.0, -1.0, 0.0))
    return np.sign(x)


def _per_axis(f, x):
    """f applied to each axis of x (an array of floats or expressions)."""
    x = np.asarray(x)
    if x.dtype == object:
        return np.array([f(v) for v in x.ravel()], dtype=object).reshape(x.shape)
    return f(x)


def sliding_variable(e, ed, integral, B, C):
    """s = ed + B e + C int_0^t e dtau, eq. (87): per axis, floats, arrays
    (N x 2 logged samples against per-axis gains) or symbolic."""
    return ed + B * e + C * integral


def boundary_layer(u_tilde_ub, eta, omega_max):
    """phi = (ut_ub + eta) / omega_max, eq. (104)."""
    return (np.asarray(u_tilde_ub, float) + np.asarray(eta, float)) / np.asarray(omega_max, float)


def sliding_law(e, ed, integral, *, kp, kv, B, C, eta, u_tilde_ub, omega_max, mode):
    """u of eqs (87)-(104) per task axis (x, y and theta decoupled, eq. 82):

        s   = ed + B e + C int_0^t e dtau                      (87)
        u   = (Kp - C) e + (Kv - B) ed - rho                    (93)
        rho = (ut_ub + eta) sgn(s)                 mode "sign"  (94)
        rho = (ut_ub + eta) sat(s / phi)           mode "sat"   (97)
        phi = (ut_ub + eta) / omega_max                         (104)

    and u = 0 in mode "off". (Eq 94 as printed gives +(ut_ub + eta) for
    s < 0; the sign function is meant: docs/theory.md §10.)
    Arguments per axis (arrays of n, or N x n samples), floats or pydrake
    symbolic expressions. Returns (u, s)."""
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: must be one of {MODES}")
    kp, kv, B, C = (np.asarray(v, float) for v in (kp, kv, B, C))
    gain = np.asarray(u_tilde_ub, float) + np.asarray(eta, float)
    s = sliding_variable(e, ed, integral, B, C)
    if mode == "off":
        return 0.0 * s, s
    if mode == "sign":
        rho = gain * _per_axis(sgn, s)
    else:
        rho = gain * _per_axis(sat, s / boundary_layer(u_tilde_ub, eta, omega_max))
    return (kp - C) * e + (kv - B) * ed - rho, s


class BoundaryLayerSlidingController(Diagram):
    """The sliding law of eqs (87)-(104) (see sliding_law), in C++:

        tirt, x_measured -> [e; ed] = [x_t - x; xd_t - xd]   (eq 85, add_affine)
                         -> SymbolicVectorSystem (period T): state int e,
                            advanced by forward Euler, int+ = int + T e;
                            output [u; s; int] from sliding_law
                         -> Demultiplexer -> u, s, integral.

    The errors are formed by the affine primitive before the symbolic
    system, so that x_t - x is not expanded into a difference of two ~10 m
    numbers. With u in the object law (eq 3) the sliding variable obeys
    sd = u~ - rho (eq 95): inside the layer a first-order low-pass filter
    of the perturbation with break frequency omega_max (eqs 99-101).

    Inputs ``tirt`` = [x_t, xd_t], ``x_measured`` = [x, xd] (2 n each);
    outputs ``u``, ``s`` and ``integral`` (n each), held between control
    instants. n is the number of task axes, len(kp): 3, [x, y, theta].
    """

    def __init__(self, *, kp, kv, B, C, eta, u_tilde_ub, omega_max, mode: str, period: float):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}: must be one of {MODES}")
        self.mode = mode
        T = float(period)
        n = len(kp)
        I, Z = np.eye(2 * n), np.zeros(2 * n)
        builder = DiagramBuilder()
        errors = add_affine(
            builder, "tracking_errors", [("tirt", 2 * n), ("x_measured", 2 * n)], "errors",
            D=np.hstack([I, -I]), y0=Z)
        e = sym.MakeVectorVariable(2 * n, "e")
        integral = sym.MakeVectorVariable(n, "int_e")
        with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
            u, s = sliding_law(e[:n], e[n:], integral, kp=kp, kv=kv, B=B, C=C, eta=eta,
                               u_tilde_ub=u_tilde_ub, omega_max=omega_max, mode=mode)
            integral_next = integral + T * e[:n]
        law = builder.AddNamedSystem("sliding_law", SymbolicVectorSystem(
            state=integral, input=e, dynamics=integral_next,
            output=np.r_[u, s, integral], time_period=T))
        split = builder.AddNamedSystem("sliding_outputs", Demultiplexer([n, n, n]))
        builder.Connect(errors.get_output_port(), law.get_input_port())
        builder.Connect(law.get_output_port(), split.get_input_port())
        builder.ExportInput(errors.GetInputPort("tirt"), "tirt")
        builder.ExportInput(errors.GetInputPort("x_measured"), "x_measured")
        for i, name in enumerate(("u", "s", "integral")):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.BuildInto(self)
        self.set_name("boundary_layer_sliding_controller")
