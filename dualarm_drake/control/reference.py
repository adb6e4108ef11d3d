"""The reference path x_r(t) and the target impedance reference trajectory
(TIRT) x_t of eq. (83)."""

from __future__ import annotations

import bisect

import numpy as np
from pydrake.systems.framework import LeafSystem

from dualarm_drake.control.sampling import sample_time


class PiecewiseLinearPath:
    """x_r(t) through waypoints at constant velocity per segment, then hold.

    The paper's ramp is ``PiecewiseLinearPath([[0, 0], [10, 10]], [10])``.
    The velocity steps at each corner (xdd_r = 0 everywhere); the TIRT turns
    those steps into smooth motion.
    """

    def __init__(self, waypoints, segment_durations, start_time=0.0):
        self.waypoints = np.asarray(waypoints, dtype=float)
        self.durations = np.asarray(segment_durations, dtype=float)
        assert self.waypoints.shape == (len(self.durations) + 1, 2)
        self.corner_times = start_time + np.concatenate([[0.0], np.cumsum(self.durations)])
        self.velocities = np.diff(self.waypoints, axis=0) / self.durations[:, None]

        # Plain-float copies for sample(), called every control period.
        self._corners = self.corner_times.tolist()
        self._points = self.waypoints.tolist()
        self._vel = self.velocities.tolist()

    @classmethod
    def from_config(cls, reference) -> "PiecewiseLinearPath":
        """The path of a scenario's ``reference`` section (ReferenceConfig)."""
        return cls(reference.waypoints, reference.segment_durations, reference.start_time)

    @property
    def end_time(self) -> float:
        return float(self.corner_times[-1])

    def sample(self, t: float) -> list:
        """[x_r, xd_r, xdd_r] (6 floats) at time t: the same numbers as
        __call__, without numpy."""
        k = bisect.bisect_right(self._corners, t) - 1
        if k < 0:
            return [*self._points[0], 0.0, 0.0, 0.0, 0.0]
        if k >= len(self._vel):
            return [*self._points[-1], 0.0, 0.0, 0.0, 0.0]
        (p0, p1), (v0, v1), dt = self._points[k], self._vel[k], t - self._corners[k]
        return [p0 + v0 * dt, p1 + v1 * dt, v0, v1, 0.0, 0.0]

    def __call__(self, t: float):
        """(x_r, xd_r, xdd_r) at time t."""
        k = int(np.searchsorted(self.corner_times, t, side="right")) - 1
        zero = np.zeros(2)
        if k < 0:
            return self.waypoints[0].copy(), zero, zero
        if k >= len(self.durations):
            return self.waypoints[-1].copy(), zero, zero.copy()
        v = self.velocities[k]
        return self.waypoints[k] + v * (t - self.corner_times[k]), v.copy(), zero

    def distance_to_path(self, points):
        """Cross-track error: distance of each point (N x 2) from the
        polyline, its first and last segments extended into lines, so that
        lagging behind the start or overshooting the end (along-track
        errors) do not count."""
        points = np.atleast_2d(points)
        best = np.full(len(points), np.inf)
        n = len(self.waypoints) - 1
        for k, (a, b) in enumerate(zip(self.waypoints[:-1], self.waypoints[1:])):
            ab = b - a
            s = ((points - a) @ ab) / (ab @ ab)
            s = np.clip(s, -np.inf if k == 0 else 0.0, np.inf if k == n - 1 else 1.0)
            best = np.minimum(best, np.linalg.norm(points - (a + s[:, None] * ab), axis=1))
        return best


class ReferenceTrajectory(LeafSystem):
    """The object's reference and its target impedance reference trajectory.

    Output ``reference`` = [x_r, xd_r, xdd_r] (6), the path sampled at the
    control instants t_k = k T (a discrete state holding x_r(t_k)).

    Output ``tirt`` = [x_t, xd_t] (4), the TIRT of eq. (83),

        xdd_t = xdd_r + Kv (xd_r - xd_t) + Kp (x_r - x_t),

    a discrete state advanced each control period by semi-implicit Euler and
    started, by an initialization event, at the measured object state read
    from input ``x_measured`` = [x0, xd0] (4), so an initial error or a
    velocity step of the path is absorbed smoothly (PAPER_NOTES, "Robust
    controller").
    """

    def __init__(self, path: PiecewiseLinearPath, kp, kv, period: float):
        super().__init__()
        self._path = path
        self._kp = np.asarray(kp, float)
        self._kv = np.asarray(kv, float)
        self._T = float(period)
        self._gains = (self._kp.tolist(), self._kv.tolist())
        self._x_measured = self.DeclareVectorInputPort("x_measured", 4)
        # The sampled reference is state (not a function of the context's
        # time), so its consumers' caches survive the simulator's SetTime.
        self._ref_state = self.DeclareDiscreteState(path.sample(0.0))
        self._tirt_state = self.DeclareDiscreteState(4)
        self.DeclareStateOutputPort("reference", self._ref_state)
        self.DeclareStateOutputPort("tirt", self._tirt_state)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._T, 0.0, self._advance)

    @property
    def path(self) -> PiecewiseLinearPath:
        return self._path

    def _sample(self, t):
        return self._path.sample(sample_time(t, self._T))

    def _initialize(self, context, state):
        state.get_mutable_value(self._ref_state)[:] = (self._sample(context.get_time()))
        state.get_mutable_value(self._tirt_state)[:] = (
            self._x_measured.Eval(context))

    def _advance(self, context, state):
        """x[k] -> x[k+1]: the path at t_k+1 and one step of eq. (83)."""
        t = context.get_time()
        # The reference state holds _sample(t_k) (set at t_k-1 or at
        # initialization); recomputing it is exact and cheaper than reading it.
        xr0, xr1, vr0, vr1, ar0, ar1 = self._sample(t)
        xt0, xt1, vt0, vt1 = context.get_discrete_state().value(self._tirt_state).tolist()
        (kp0, kp1), (kv0, kv1) = self._gains
        T = self._T
        v0 = vt0 + T * (ar0 + kv0 * (vr0 - vt0) + kp0 * (xr0 - xt0))
        v1 = vt1 + T * (ar1 + kv1 * (vr1 - vt1) + kp1 * (xr1 - xt1))
        state.get_mutable_value(self._tirt_state)[:] = (
            [xt0 + T * v0, xt1 + T * v1, v0, v1])
        state.get_mutable_value(self._ref_state)[:] = (self._sample(t + T))
