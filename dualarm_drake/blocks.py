"""The controller's formula blocks, built from Drake's C++ primitives: the
same named ports as a LeafSystem, no Python callback per step.
formula_block(fn) reads a law written once (generic over floats, arrays and
pydrake symbolic expressions) into an AffineSystem where it is affine, else
into a stateless SymbolicVectorSystem, as a named Diagram (a system of the
closed loop); add_formula and add_affine add the same systems to the
builder of a named Diagram, without a Diagram level of their own (Block)."""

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


class Block:
    """A formula's C++ systems added to a builder, without a Diagram of
    their own: ``system`` (one vector input, one vector output), behind a
    Multiplexer of the named inputs in the order given when there is more
    than one, and a named output. For a block inside a named Diagram (every
    Diagram level costs its trackers and event collections every step);
    AffineBlock and FormulaBlock are the same as named Diagrams.

    Args:
        builder: the DiagramBuilder to add to.
        name: the systems are named f"{name}_{role}" and f"{name}_inputs".
        inputs: [(name, size), ...] in the order of the system's input.
        output: the output port's name.
        system: the system to add.
        role: "map" or "formula".
    """

    def __init__(self, builder, name, inputs, output, system, role):
        self.name, self.output = name, output
        self.system = builder.AddNamedSystem(f"{name}_{role}", system)
        if len(inputs) == 1:
            self._inputs = {inputs[0][0]: self.system.get_input_port()}
        else:
            mux = builder.AddNamedSystem(f"{name}_inputs", Multiplexer([n for _, n in inputs]))
            builder.Connect(mux.get_output_port(), self.system.get_input_port())
            self._inputs = {port: mux.get_input_port(i) for i, (port, _) in enumerate(inputs)}

    def GetInputPort(self, name):
        return self._inputs[name]

    def get_output_port(self):
        return self.system.get_output_port()

    def GetOutputPort(self, name):
        if name != self.output:
            raise KeyError(f"block {self.name} has one output, {self.output!r}, not {name!r}")
        return self.system.get_output_port()


def _symbolic_system(fn, inputs) -> SymbolicVectorSystem:
    """y = fn(u_1, ..., u_k) as a stateless SymbolicVectorSystem."""
    u = sym.MakeVectorVariable(sum(n for _, n in inputs), "u")
    args, start = [], 0
    for _, n in inputs:
        args.append(u[start:start + n])
        start += n
    return SymbolicVectorSystem(input=u, output=symbolic_values(fn, args))


def add_affine(builder, name, inputs, output, D, y0) -> Block:
    """y = D [u_1; ...; u_k] + y0 in ``builder`` (Block)."""
    return Block(builder, name, inputs, output, static_affine(D, y0), "map")


def _affine_map_or_none(fn, inputs):
    """(D, y0) of fn (affine_map) where fn is affine in its inputs, else None."""
    try:
        return affine_map(fn, [n for _, n in inputs])
    except RuntimeError:  # not affine: DecomposeAffineExpressions refuses
        return None


def add_formula(builder, name, inputs, output, fn) -> Block:
    """y = fn(u_1, ..., u_k) in ``builder`` (Block): an AffineSystem where
    fn is affine in its inputs, else a stateless SymbolicVectorSystem."""
    affine = _affine_map_or_none(fn, inputs)
    if affine is None:
        return Block(builder, name, inputs, output, _symbolic_system(fn, inputs), "formula")
    return add_affine(builder, name, inputs, output, *affine)


class _NamedBlock(Diagram):
    """A Block as a named Diagram: the same named ports, one system of
    the diagram it is added to."""

    def __init__(self, name, inputs, output, system, role):
        super().__init__()
        builder = DiagramBuilder()
        block = Block(builder, name, inputs, output, system, role)
        for port, _ in inputs:
            builder.ExportInput(block.GetInputPort(port), port)
        builder.ExportOutput(block.get_output_port(), output)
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
        super().__init__(name, inputs, output, _symbolic_system(fn, inputs), "formula")


def formula_block(name, inputs, output, fn):
    """The C++ block of the formula y = fn(u_1, ..., u_k) (written once,
    generic over floats, arrays and symbolic expressions) as a named
    Diagram: an AffineBlock where fn is affine in its inputs, else a
    FormulaBlock (add_formula is the same inside another Diagram)."""
    affine = _affine_map_or_none(fn, inputs)
    if affine is None:
        return FormulaBlock(name, inputs, output, fn)
    return AffineBlock(name, inputs, output, *affine)
