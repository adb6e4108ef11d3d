"""The controller's affine blocks are built from Drake's C++ primitives
(Multiplexer, AffineSystem, MatrixGain, Adder) inside a named Diagram: the
same named ports as a LeafSystem, no Python callback per step."""

from __future__ import annotations

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import AffineSystem, Multiplexer


def static_affine(D, y0) -> AffineSystem:
    """y = D u + y0, a stateless AffineSystem."""
    D = np.asarray(D, float)
    m, n = D.shape
    return AffineSystem(A=np.zeros((0, 0)), B=np.zeros((0, n)), f0=np.zeros(0),
                        C=np.zeros((m, 0)), D=D, y0=np.asarray(y0, float))


def affine_map(fn, sizes):
    """(D, y0) with fn(u_1, ..., u_k) = D [u_1; ...; u_k] + y0, read off
    fn evaluated on pydrake symbolic variables (fn must be affine in its
    arguments, which are numpy vectors of the given sizes)."""
    args = [sym.MakeVectorVariable(n, f"u{i}") for i, n in enumerate(sizes)]
    with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
        y = np.asarray(fn(*args), dtype=object).ravel()
    y = np.array([v if isinstance(v, sym.Expression) else sym.Expression(v) for v in y])
    D, y0 = sym.DecomposeAffineExpressions(y, np.concatenate(args))
    return D, y0


class AffineBlock(Diagram):
    """y = D [u_1; ...; u_k] + y0 with named inputs and one named output.

    Args:
        inputs: [(name, size), ...] in the order of D's columns.
        output: the output port's name.
        D, y0: the map.
    """

    def __init__(self, name, inputs, output, D, y0):
        super().__init__()
        builder = DiagramBuilder()
        affine = builder.AddNamedSystem(f"{name}_map", static_affine(D, y0))
        if len(inputs) == 1:
            builder.ExportInput(affine.get_input_port(), inputs[0][0])
        else:
            mux = builder.AddNamedSystem(f"{name}_inputs", Multiplexer([n for _, n in inputs]))
            builder.Connect(mux.get_output_port(), affine.get_input_port())
            for i, (port, _) in enumerate(inputs):
                builder.ExportInput(mux.get_input_port(i), port)
        builder.ExportOutput(affine.get_output_port(), output)
        builder.BuildInto(self)
        self.set_name(name)
        self.D, self.y0 = np.asarray(D, float), np.asarray(y0, float)
