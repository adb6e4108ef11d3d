"""The object pose sensor: a motion-capture-like measurement of the box's
pose and its rates, as Drake C++ systems (docs/theory.md §15).

The paper's controller reads the arms' joints only and takes the object's
state from the leader's fingertip (section 2). That cannot give the box's
orientation: two fingertip points do not determine theta (docs/theory.md §15),
so a box free to turn needs a sensor of its own.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from dualarm_drake.blocks import add_affine
from dualarm_drake.station.noise import WhiteNoise

def pose_sensor_maps(rotation_free: bool, noise):
    """(D_state, D_noise, noisy_rows): pose = D_state box_state + D_noise w,
    w ~ N(0, I) of len(noisy_rows).

    box_state is the plant's box state, [x, y, theta, xd, yd, thetad] for a
    free box, [x, y, xd, yd] for a locked one; noise = [sigma_pos,
    sigma_angle, sigma_vel, sigma_rate] (sensors.object_pose_noise). For a
    locked box theta and thetad are exactly 0: the rails fix the angle, there
    is nothing to measure and no noise is put on them (a controller that
    reads theta sees a box that does not turn). Rows whose sigma is 0 draw
    no noise."""
    s_pos, s_ang, s_vel, s_rate = (float(v) for v in noise)
    sigma = np.array([s_pos, s_pos, s_ang, s_vel, s_vel, s_rate])
    if rotation_free:
        D_state = np.eye(6)
    else:
        D_state = np.zeros((6, 4))
        for row, col in ((0, 0), (1, 1), (3, 2), (4, 3)):
            D_state[row, col] = 1.0
        sigma[[2, 5]] = 0.0
    noisy = [k for k in range(6) if sigma[k] > 0.0]
    D_noise = np.zeros((6, len(noisy)))
    for j, k in enumerate(noisy):
        D_noise[k, j] = sigma[k]
    return D_state, D_noise, noisy


class PoseSensor:
    """The systems of ObjectPoseSensor added to a builder, without a Diagram
    of their own (as noise.WhiteNoise): ``system`` the affine reading,
    input_port() and get_output_port() its ``box_state`` input and ``pose``
    output, set_random_state() its noise's seed.

    Args:
        builder: the DiagramBuilder to add to.
        rotation_free, noise, period, name: as ObjectPoseSensor's.
    """

    def __init__(self, builder, *, rotation_free: bool, noise, period: float,
                 name: str = "object_pose_sensor"):
        D_state, D_noise, noisy = pose_sensor_maps(rotation_free, noise)
        n = D_state.shape[1]
        self._noise = None
        if noisy:
            self._noise = WhiteNoise(builder, f"{name}_noise", len(noisy), period)
            self._read = add_affine(
                builder, f"{name}_reading", [("box_state", n), ("noise", len(noisy))], "pose",
                D=np.hstack([D_state, D_noise]), y0=np.zeros(6))
            builder.Connect(self._noise.get_output_port(), self._read.GetInputPort("noise"))
        else:
            self._read = add_affine(
                builder, f"{name}_reading", [("box_state", n)], "pose", D=D_state, y0=np.zeros(6))
        self.system = self._read.system
        self.noisy_rows = tuple(noisy)

    def input_port(self):
        return self._read.GetInputPort("box_state")

    def get_output_port(self):
        return self._read.get_output_port()

    def set_random_state(self, root_context, generator):
        """Draws the first sample from ``generator`` (a RandomGenerator); a
        sensor without noise draws nothing."""
        if self._noise is not None:
            self._noise.set_random_state(root_context, generator)


class ObjectPoseSensor(Diagram):
    """The box's pose and rates, pose = [x, y, theta, xd, yd, thetad] (6),
    read from the plant's box state plus white noise of standard deviations
    sensors.object_pose_noise = [position m, angle rad, velocity m/s,
    angular rate rad/s].

    As NoisyJointSensor: noise.WhiteNoise draws N(0, 1) every ``period``
    (the control period), its generator and hold state in the Context,
    seeded by set_random_state(); an affine map
    (blocks.add_affine) adds it. It does not sample the true state itself:
    a controller slower than the plant puts a ZeroOrderHold before it, as
    for the joints. Without noise
    (all four sigmas 0) there is no RandomSource and pose is the state
    itself, exactly. Locked box: theta = thetad = 0 exactly, no noise on
    them (pose_sensor_maps).

    Input ``box_state`` (4 locked, 6 free: the plant's
    get_state_output_port(box)); output ``pose`` (6).
    """

    def __init__(self, *, rotation_free: bool, noise, period: float,
                 name: str = "object_pose_sensor"):
        super().__init__()
        builder = DiagramBuilder()
        self._sensor = PoseSensor(builder, rotation_free=rotation_free, noise=noise,
                                  period=period, name=name)
        builder.ExportInput(self._sensor.input_port(), "box_state")
        builder.ExportOutput(self._sensor.get_output_port(), "pose")
        builder.BuildInto(self)
        self.set_name(name)
        self.noisy_rows = self._sensor.noisy_rows

    def set_random_state(self, root_context, generator):
        """Draws the first sample from ``generator`` (a RandomGenerator); a
        sensor without noise draws nothing."""
        self._sensor.set_random_state(root_context, generator)
