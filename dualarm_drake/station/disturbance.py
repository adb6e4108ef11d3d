"""What the controller does not know about: an external force and torque on
the box and noise on the joint readings, as Drake C++ systems."""

from __future__ import annotations

import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, MatrixGain, SymbolicVectorSystem

from dualarm_drake.blocks import add_affine, symbolic_values
from dualarm_drake.station.noise import WhiteNoise

from dualarm_drake.scenario.choices import KINDS


def _on(t, t0):
    """1 from time t0 on, else 0 (t a float or a symbolic expression)."""
    if isinstance(t, (sym.Expression, sym.Variable)):
        return sym.if_then_else(t >= t0, 1.0, 0.0)
    return 1.0 if t >= t0 else 0.0


def _sin(x):
    return sym.sin(x) if isinstance(x, (sym.Expression, sym.Variable)) else math.sin(x)


def disturbance_wrench(config, t) -> np.ndarray:
    """The wrench [fx, fy, tau] on the box at time t for a DisturbanceConfig
    (force at the box's centre [N], torque about z [N m]), the amplitude
    [force; torque] times one time profile:

    - constant: the amplitude, always;
    - step:     from start_time on (for duration, if > 0);
    - sinusoid: times sin(2 pi frequency (t - start_time)) from start_time on;
    - impulse:  for duration from start_time (a rectangular pulse).

    t is a float, or a pydrake symbolic variable (BoxDisturbance builds its
    C++ system from this formula). The torque acts on a free box only
    (validation rejects a nonzero torque while object.rotation = locked)."""
    kind = config.kind
    f = np.r_[np.asarray(config.force, float), float(config.torque)]
    t0, width = config.start_time, config.duration
    if kind == "none":
        return np.zeros(3)
    if kind == "constant":
        return f.copy()
    if kind == "step":
        return f * (_on(t, t0) - _on(t, t0 + width)) if width > 0 else f * _on(t, t0)
    if kind == "impulse":
        return f * (_on(t, t0) - _on(t, t0 + width))
    if kind == "sinusoid":
        return f * (_on(t, t0) * _sin(2.0 * math.pi * config.frequency * (t - t0)))
    raise ValueError(f"disturbance.kind = {kind!r}: must be one of {KINDS}")


class BoxDisturbance(Diagram):
    """disturbance_wrench(config, t) on the box, as a SymbolicVectorSystem
    of time (C++). The box's joints are the plant's translations box_x,
    box_y (world axes, through the box's centre) and, for a free box, the
    rotation box_theta about z through the centre, so the wrench is the
    generalized force on those joints: output ``generalized_forces`` (the
    plant's applied_generalized_force input, zero on the arms' joints; a
    locked box has no theta joint and takes the force alone), ``force``
    [fx, fy] and ``torque`` [tau] (for the log).

    Args:
        config: the scenario's DisturbanceConfig.
        num_velocities: the plant's number of generalized velocities.
        box_velocity_indices: the plant's velocity indices of box_x, box_y
            and, for a free box, box_theta (PlantHandles.box_velocity_indices).
    """

    def __init__(self, config, num_velocities: int, box_velocity_indices):
        super().__init__()
        if len(box_velocity_indices) not in (2, 3):
            raise ValueError(f"box_velocity_indices = {box_velocity_indices!r}: must be "
                             "those of box_x, box_y (and box_theta)")
        builder = DiagramBuilder()
        t = sym.Variable("t")
        wrench = builder.AddNamedSystem("disturbance_wrench", SymbolicVectorSystem(
            time=t, output=symbolic_values(lambda time: disturbance_wrench(config, time), [t])))
        S = np.zeros((num_velocities, 3))
        for j, k in enumerate(box_velocity_indices):
            S[k, j] = 1.0
        onto = builder.AddNamedSystem("onto_box_joints", MatrixGain(S))
        split = builder.AddNamedSystem("force_and_torque", Demultiplexer([2, 1]))
        builder.Connect(wrench.get_output_port(), onto.get_input_port())
        builder.Connect(wrench.get_output_port(), split.get_input_port())
        builder.ExportOutput(onto.get_output_port(), "generalized_forces")
        builder.ExportOutput(split.get_output_port(0), "force")
        builder.ExportOutput(split.get_output_port(1), "torque")
        builder.BuildInto(self)
        self.set_name("box_disturbance")


class NoisyJointSensor(Diagram):
    """A joint reading [q, v] + white noise of standard deviations
    (position_noise, velocity_noise): noise.WhiteNoise draws N(0, 1) every
    sample period (its generator and hold are state of the Context), an
    affine map (blocks.add_affine) adds [q, v] + diag(sigma) w. The draws
    are seeded by set_random_state(), so the same scenario and seed give
    the same readings, bit for bit, from any context of the diagram.

    Input ``true_state``; output ``measured_state``.
    """

    def __init__(self, *, size: int, period: float, position_noise: float,
                 velocity_noise: float, name: str = "joint_sensor"):
        super().__init__()
        n = size // 2
        sigma = np.diag([position_noise] * n + [velocity_noise] * n)
        builder = DiagramBuilder()
        self._noise = WhiteNoise(builder, "noise", size, period)
        add = add_affine(
            builder, f"{name}_reading", [("true_state", size), ("noise", size)], "measured_state",
            D=np.hstack([np.eye(size), sigma]), y0=np.zeros(size))
        builder.Connect(self._noise.get_output_port(), add.GetInputPort("noise"))
        builder.ExportInput(add.GetInputPort("true_state"), "true_state")
        builder.ExportOutput(add.get_output_port(), "measured_state")
        builder.BuildInto(self)
        self.set_name(name)

    def set_random_state(self, root_context, generator):
        """Draws the first sample from ``generator`` (a RandomGenerator)."""
        self._noise.set_random_state(root_context, generator)
