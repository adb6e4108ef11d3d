"""Arithmetic generic over Python floats and pydrake symbolic expressions,
for the formulas that run both in Python and as Drake's C++ systems
(a SymbolicVectorSystem built from the same function).

For floats each helper is the plain Python expression (bit for bit what
the formula computed before it was made generic); for symbolic operands
it is the pydrake.symbolic counterpart, evaluated in C++ at every step.
"""

from __future__ import annotations

import math

import numpy as np
import pydrake.symbolic as sym


_FLOAT = float
_SYMBOLIC = (sym.Expression, sym.Variable)


def is_symbolic(x) -> bool:
    """Whether x is a pydrake symbolic Expression or Variable."""
    return type(x) is not _FLOAT and isinstance(x, _SYMBOLIC)


def maximum(a, b):
    """max(a, b): Python's max for floats (a unless b > a), sym.max else."""
    if (type(a) is _FLOAT and type(b) is _FLOAT) or not (is_symbolic(a) or is_symbolic(b)):
        return b if b > a else a
    return sym.max(a, b)


def minimum(a, b):
    """min(a, b): Python's min for floats (a unless b < a), sym.min else."""
    if (type(a) is _FLOAT and type(b) is _FLOAT) or not (is_symbolic(a) or is_symbolic(b)):
        return b if b < a else a
    return sym.min(a, b)


def largest(values):
    """The largest of a non-empty sequence (maximum folded left)."""
    it = iter(values)
    out = next(it)
    for v in it:
        out = maximum(out, v)
    return out


def where(condition, a, b):
    """a where condition holds, else b: a Python conditional for a bool,
    if_then_else for a symbolic Formula."""
    if type(condition) is bool or not isinstance(condition, sym.Formula):
        return a if condition else b
    return sym.if_then_else(condition, a, b)


def indicator(condition) -> object:
    """1.0 where condition holds, else 0.0 (a float, or a symbolic
    if_then_else)."""
    return where(condition, 1.0, 0.0)


def finite_constant(x) -> bool:
    """Whether x is a finite bound: floats are checked; a symbolic bound is
    an input of a C++ system, finite by construction (infinite bounds are
    passed as the float inf)."""
    if type(x) is _FLOAT:
        return -math.inf < x < math.inf
    return True if is_symbolic(x) else math.isfinite(x)


def cos_sin(theta):
    """(cos theta, sin theta) for a float (math), a symbolic expression
    (pydrake.symbolic) or a numpy array: the one source of R(theta) =
    [[cos, -sin], [sin, cos]] (arm_actuation.rotate, grasp_matrix.
    face_frames) and of a planar chain's link directions (robot/
    planar_chain.py)."""
    if isinstance(theta, _SYMBOLIC):
        return sym.cos(theta), sym.sin(theta)
    if isinstance(theta, float):
        return math.cos(theta), math.sin(theta)
    return np.cos(theta), np.sin(theta)


def chop(expression, tol=1e-12):
    """A symbolic expression with every constant of magnitude below tol
    replaced by 0 (floats are returned as they are). The round-off a
    converted plant carries, such as sin(pi) = 1.2e-16 in a base turned by
    pi, would otherwise keep terms that multiply a symbolic expression's
    size (arm_model.ArmModel.symbolic_dynamics: 14 times for arm 1 of
    revolute_ramp) and the cost of its every evaluation in C++."""
    if not isinstance(expression, sym.Expression):
        return expression
    function, arguments = expression.Unapply()
    chopped = [(0.0 if abs(a) < tol else a) if isinstance(a, float)
               else chop(a, tol) if isinstance(a, sym.Expression) else a for a in arguments]
    return function(*chopped)
