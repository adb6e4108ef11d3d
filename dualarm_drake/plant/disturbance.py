"""What the controller does not know about: an external force on the box and
noise on the joint readings."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem


def disturbance_force(config, t: float) -> np.ndarray:
    """The force [fx, fy] on the box at time t for a DisturbanceConfig:

    - constant: force, always;
    - step:     force from start_time on (for duration, if > 0);
    - sinusoid: force sin(2 pi frequency (t - start_time)) from start_time on;
    - impulse:  force for duration from start_time (a rectangular pulse).
    """
    kind = config.kind
    f = np.asarray(config.force, float)
    t0, width = config.start_time, config.duration
    if kind == "none":
        return np.zeros(2)
    if kind == "constant":
        return f.copy()
    if t < t0:
        return np.zeros(2)
    if kind == "step":
        return f.copy() if width <= 0 or t < t0 + width else np.zeros(2)
    if kind == "impulse":
        return f.copy() if t < t0 + width else np.zeros(2)
    if kind == "sinusoid":
        return f * math.sin(2.0 * math.pi * config.frequency * (t - t0))
    raise ValueError(f"disturbance.kind = {kind!r}")


class BoxDisturbance(LeafSystem):
    """Applies disturbance_force(config, t) at the box's centre of mass
    through the plant's ``applied_spatial_force`` input. Outputs
    ``spatial_forces`` (for the plant) and ``force`` [fx, fy] (for the log).
    """

    def __init__(self, config, box_body_index):
        super().__init__()
        self._config = config
        self._body = box_body_index
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort(
            "force", 2, self._calc_force, prerequisites_of_calc={self.time_ticket()})

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(disturbance_force(self._config, context.get_time()))

    def _calc_spatial(self, context, output):
        fx, fy = disturbance_force(self._config, context.get_time())
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(tau=np.zeros(3), f=np.array([fx, fy, 0.0]))
        output.set_value([applied])


class NoisyJointSensor(LeafSystem):
    """A joint reading [q, v] + white noise of standard deviations
    (position_noise, velocity_noise), a new draw every sample period and
    held in between. The draws come from numpy's PCG64 seeded with
    (seed, stream) and restarted at initialization, so the same scenario
    and seed give the same readings, bit for bit."""

    def __init__(self, *, size: int, period: float, position_noise: float,
                 velocity_noise: float, seed: int, stream: int):
        super().__init__()
        n = size // 2
        self._sigma = np.array([position_noise] * n + [velocity_noise] * n)
        self._seed = (int(seed), int(stream))
        self._rng = np.random.default_rng(self._seed)
        self._u = self.DeclareVectorInputPort("true_state", size)
        self._noise = self.DeclareDiscreteState(size)
        self.DeclareVectorOutputPort(
            "measured_state", size, self._calc,
            prerequisites_of_calc={self._u.ticket(), self.discrete_state_ticket(self._noise)})
        # Unrestricted, so that it is applied before the initialization
        # discrete updates: the TIRT starts from the noisy measurement.
        self.DeclareInitializationUnrestrictedUpdateEvent(self._restart)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._draw)

    def _restart(self, context, state):
        self._rng = np.random.default_rng(self._seed)
        self._draw(context, state.get_mutable_discrete_state())

    def _draw(self, context, state):
        state.get_mutable_value(self._noise)[:] = (
            self._sigma * self._rng.standard_normal(len(self._sigma)))

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self._u.Eval(context) + context.get_discrete_state().value(self._noise))
