"""The controller's formula blocks, built from Drake's C++ primitives inside
a named Diagram: the same named ports as a LeafSystem, no Python callback
per step. formula_block(fn) reads a law written once (generic over floats,
arrays and pydrake symbolic expressions) into an AffineSystem where it is
affine, else into a stateless SymbolicVectorSystem."""

from __future__ import annotations

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (AffineSystem, Multiplexer, Selector, SelectorParams,
                                        SymbolicVectorSystem)


def static_affine(D, y0) -> AffineSystem:
    """y = D u + y0, a stateless AffineSystem."""
    D = np.asarray(D, float)
    m, n = D.shape
    return AffineSystem(A=np.zeros((0, 0)), B=np.zeros((0, n)), f0=np.zeros(0),
                        C=np.zeros((m, 0)), D=D, y0=np.asarray(y0, float))


def selector(inputs, outputs) -> Selector:
    """A C++ Selector: ``inputs`` [(name, size)], ``outputs`` {name:
    [(input index, offset), ...]} (each output entry picked from an input)."""
    params = SelectorParams()
    params.inputs = [SelectorParams.InputPortParams(name=n, size=size) for n, size in inputs]
    params.outputs = [SelectorParams.OutputPortParams(name=name, selections=[
        SelectorParams.OutputSelection(input_port_index=i, input_offset=k) for i, k in picks])
        for name, picks in outputs.items()]
    return Selector(params)


def symbolic_values(fn, args):
    """fn(*args) as a flat array of pydrake symbolic Expressions (the C++
    systems' outputs and dynamics are built from these)."""
    with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
        y = np.asarray(fn(*args), dtype=object).ravel()
    return np.array([v if isinstance(v, sym.Expression) else sym.Expression(v) for v in y])


def affine_map(fn, sizes):
    """(D, y0) with fn(u_1, ..., u_k) = D [u_1; ...; u_k] + y0, read off
    fn evaluated on pydrake symbolic variables (fn must be affine in its
    arguments, which are numpy vectors of the given sizes)."""
    args = [sym.MakeVectorVariable(n, f"u{i}") for i, n in enumerate(sizes)]
    return sym.DecomposeAffineExpressions(symbolic_values(fn, args), np.concatenate(args))


class _NamedBlock(Diagram):
    """``system`` (one vector input, one vector output) with named inputs,
    packed by a Multiplexer in the order given, and a named output."""

    def __init__(self, name, inputs, output, system, role):
        super().__init__()
        builder = DiagramBuilder()
        inner = builder.AddNamedSystem(f"{name}_{role}", system)
        if len(inputs) == 1:
            builder.ExportInput(inner.get_input_port(), inputs[0][0])
        else:
            mux = builder.AddNamedSystem(f"{name}_inputs", Multiplexer([n for _, n in inputs]))
            builder.Connect(mux.get_output_port(), inner.get_input_port())
            for i, (port, _) in enumerate(inputs):
                builder.ExportInput(mux.get_input_port(i), port)
        builder.ExportOutput(inner.get_output_port(), output)
        builder.BuildInto(self)
        self.set_name(name)


class AffineBlock(_NamedBlock):
    """y = D [u_1; ...; u_k] + y0 with named inputs and one named output.

    Args:
        inputs: [(name, size), ...] in the order of D's columns.
        output: the output port's name.
        D, y0: the map.
    """

    def __init__(self, name, inputs, output, D, y0):
        super().__init__(name, inputs, output, static_affine(D, y0), "map")
        self.D, self.y0 = np.asarray(D, float), np.asarray(y0, float)


class FormulaBlock(_NamedBlock):
    """y = fn(u_1, ..., u_k) for a formula that is not affine (e.g. a
    rotation by a measured angle): a stateless SymbolicVectorSystem (C++)
    with the same named ports as AffineBlock."""

    def __init__(self, name, inputs, output, fn):
        u = sym.MakeVectorVariable(sum(n for _, n in inputs), "u")
        args, start = [], 0
        for _, n in inputs:
            args.append(u[start:start + n])
            start += n
        super().__init__(name, inputs, output,
                         SymbolicVectorSystem(input=u, output=symbolic_values(fn, args)), "formula")


def formula_block(name, inputs, output, fn):
    """The C++ block of the formula y = fn(u_1, ..., u_k) (written once,
    generic over floats, arrays and symbolic expressions): an AffineBlock
    where fn is affine in its inputs, else a FormulaBlock."""
    try:
        D, y0 = affine_map(fn, [n for _, n in inputs])
    except RuntimeError:  # not affine: DecomposeAffineExpressions refuses
        return FormulaBlock(name, inputs, output, fn)
    return AffineBlock(name, inputs, output, D, y0)
