"""The reference path x_r(t) and the target impedance reference trajectory
(TIRT) x_t of eq. (83), as Drake C++ systems built from the formulas here."""

from __future__ import annotations

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from dualarm_drake.blocks import symbolic_values

#: How long the path's hold segment after the last waypoint lasts [s]; past
#: it the polynomial holds its last value with zero slope anyway.
_HOLD = 1.0


class PiecewiseLinearPath:
    """The object's reference pose x_r(t) = [x, y, theta] through waypoints
    at constant velocity per segment, then hold.

    The paper's ramp is ``PiecewiseLinearPath([[0, 0], [10, 10]], [10])``
    (orientation 0 throughout). The velocity steps at each corner (xdd_r =
    0 everywhere); the TIRT turns those steps into smooth motion. The path
    is one first-order-hold PiecewisePolynomial (``polynomial``, 3 rows),
    with hold segments before the start time and after the last waypoint;
    it is the only evaluation of x_r(t): the C++ TrajectorySource of
    ReferenceTrajectory and ``__call__`` both read it (right-continuous at
    the corners: the velocity at a corner is the next segment's).
    """

    def __init__(self, waypoints, segment_durations, start_time=0.0, orientations=None):
        self.waypoints = np.asarray(waypoints, dtype=float)
        self.durations = np.asarray(segment_durations, dtype=float)
        assert self.waypoints.shape == (len(self.durations) + 1, 2)
        self.orientations = (np.zeros(len(self.waypoints)) if orientations is None
                             else np.asarray(orientations, dtype=float))
        assert self.orientations.shape == (len(self.waypoints),)
        self.start_time = float(start_time)
        self.corner_times = self.start_time + np.concatenate([[0.0], np.cumsum(self.durations)])
        points = np.column_stack([self.waypoints, self.orientations])
        breaks = self.corner_times
        if self.start_time > 0.0:
            points, breaks = np.vstack([points[:1], points]), np.r_[0.0, breaks]
        self._points = np.vstack([points, points[-1:]])
        self._breaks = np.r_[breaks, breaks[-1] + _HOLD]
        self.polynomial = self.ahead(0.0)

    def ahead(self, dt: float) -> PiecewisePolynomial:
        """The polynomial of x_r(t + dt)."""
        return PiecewisePolynomial.FirstOrderHold(self._breaks - dt, self._points.T)

    @classmethod
    def from_config(cls, reference) -> "PiecewiseLinearPath":
        """The path of a scenario's ``reference`` section (ReferenceConfig)."""
        return cls(reference.waypoints, reference.segment_durations, reference.start_time,
                   reference.orientations)

    @property
    def turns(self) -> bool:
        """Does the reference orientation ever leave 0?"""
        return bool(np.any(self.orientations != 0.0))

    @property
    def end_time(self) -> float:
        return float(self.corner_times[-1])

    def __call__(self, t: float):
        """(x_r, xd_r, xdd_r) at time t, each [x, y, theta]."""
        pp = self.polynomial
        return pp.value(t).ravel(), pp.EvalDerivative(t, 1).ravel(), np.zeros(3)

    def along_track_error(self, t, points):
        """Along-track error: the reference's lead over each point (N x 2)
        at times t (N), (x_r(t) - p) . t_hat, t_hat the unit direction of
        the segment the reference is on at t (the first before the start,
        the last after the end): > 0 where the point lags behind the
        reference, < 0 where it runs ahead. Beside distance_to_path, it
        is the rest of the tracking error on a straight segment."""
        t = np.asarray(t, float)
        points = np.atleast_2d(points)
        segments = np.diff(self.waypoints, axis=0)
        lengths = np.linalg.norm(segments, axis=1)
        unit = segments / np.where(lengths > 0.0, lengths, 1.0)[:, None]
        k = np.clip(np.searchsorted(self.corner_times, t, side="right") - 1, 0, len(segments) - 1)
        x_r = np.array([self.polynomial.value(float(v)).ravel()[:2] for v in t]).reshape(-1, 2)
        return np.einsum("ij,ij->i", x_r - points, unit[k])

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
            # (a segment of no length, a hold, is its point)
            s = ((points - a) @ ab) / (ab @ ab) if ab @ ab > 0.0 else np.zeros(len(points))
            s = np.clip(s, -np.inf if k == 0 else 0.0, np.inf if k == n - 1 else 1.0)
            best = np.minimum(best, np.linalg.norm(points - (a + s[:, None] * ab), axis=1))
        return best


def tirt_step(x_t, xd_t, x_r, xd_r, xdd_r, kp, kv, T):
    """One control period of the TIRT, eq. (83),

        xdd_t = xdd_r + Kv (xd_r - xd_t) + Kp (x_r - x_t),

    by semi-implicit Euler: xd_t+ = xd_t + T xdd_t, x_t+ = x_t + T xd_t+.
    Returns (x_t+, xd_t+, xdd_t). Generic: per-axis floats, numpy arrays
    (of floats, or of pydrake symbolic expressions)."""
    xdd_t = xdd_r + kv * (xd_r - xd_t) + kp * (x_r - x_t)
    xd_next = xd_t + T * xdd_t
    return x_t + T * xd_next, xd_next, xdd_t


def tirt_run(path: PiecewiseLinearPath, kp, kv, T, duration, x0=None, xd0=None):
    """Eq. (83) run on ``path`` by tirt_step (the recursion
    ReferenceTrajectory runs in C++) from the pose x0 and rate xd0 (default:
    at rest at the path's start), at every control instant k T <
    duration. Returns (x_t, xd_t, xdd_t, x_r, xd_r), each N x 3 ([x, y,
    theta] per row): the TIRT's state and acceleration at t_k, and the
    path there (xdd_r = 0). kp, kv: per axis (3)."""
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    x = path(0.0)[0] if x0 is None else np.asarray(x0, float)
    xd = np.zeros(3) if xd0 is None else np.asarray(xd0, float)
    n = int(np.ceil(duration / T - 1e-9))
    out = np.empty((5, n, 3))
    pp = path.polynomial
    for k in range(n):
        t = k * T
        x_r, xd_r = pp.value(t).ravel(), pp.EvalDerivative(t, 1).ravel()
        out[0, k], out[1, k], out[3, k], out[4, k] = x, xd, x_r, xd_r
        x, xd, out[2, k] = tirt_step(x, xd, x_r, xd_r, 0.0, kp, kv, T)
    return tuple(out)


class ReferenceTrajectory(Diagram):
    """The object's reference and its target impedance reference trajectory,
    on three task axes [x, y, theta].

    Output ``reference`` = [x_r, xd_r, xdd_r] (9): the path, a C++
    TrajectorySource of PiecewiseLinearPath.polynomial; with a control
    period T longer than the plant step it is held between control
    instants (a ZeroOrderHold fed the path T ahead, so at t_k it holds
    x_r(t_k)).

    Output ``tirt`` = [x_t, xd_t] (6): the TIRT of eq. (83), a discrete
    LinearSystem (period T) whose matrices are read off tirt_step. It starts at the
    measured object state: set_initial_state() writes it into the context
    before the simulator initialises, so an initial error or a velocity
    step of the path is absorbed smoothly (docs/theory.md §3).
    """

    def __init__(self, path: PiecewiseLinearPath, kp, kv, period: float, *, held: bool):
        super().__init__()
        self._path = path
        self._T = float(period)
        builder = DiagramBuilder()
        pp = path.ahead(self._T) if held else path.polynomial
        source = builder.AddNamedSystem("path", TrajectorySource(pp, output_derivative_order=2))
        reference = source.get_output_port()
        self._hold = None
        if held:
            self._hold = builder.AddNamedSystem("path_hold", ZeroOrderHold(self._T, 9))
            builder.Connect(reference, self._hold.get_input_port())
            reference = self._hold.get_output_port()

        # tirt_step is linear in [x_t; xd_t] and the reference: its matrices,
        # read off the formula, make a C++ LinearSystem.
        x = sym.MakeVectorVariable(6, "x_t")
        r = sym.MakeVectorVariable(9, "r")
        with np.errstate(all="ignore"):  # numpy's object loops read stale FP flags
            x_next, xd_next, _ = tirt_step(x[:3], x[3:], r[:3], r[3:6], r[6:],
                                           np.asarray(kp, float), np.asarray(kv, float), self._T)
        M, m0 = sym.DecomposeAffineExpressions(symbolic_values(lambda: np.r_[x_next, xd_next], []),
                                               np.r_[x, r])
        assert not np.any(m0)
        self._tirt = builder.AddNamedSystem("tirt", LinearSystem(
            A=M[:, :6], B=M[:, 6:], C=np.eye(6), D=np.zeros((6, 9)), time_period=self._T))
        builder.Connect(reference, self._tirt.get_input_port())
        builder.ExportOutput(reference, "reference")
        builder.ExportOutput(self._tirt.get_output_port(), "tirt")
        builder.BuildInto(self)
        self.set_name("reference_trajectory")

    @property
    def path(self) -> PiecewiseLinearPath:
        return self._path

    def set_initial_state(self, context, x_measured):
        """The TIRT at the measured object state [x0, xd0] (6), and the
        path's hold (if any) at x_r(0), in the root context (before
        Simulator.Initialize)."""
        self._tirt.GetMyMutableContextFromRoot(context).SetDiscreteState(
            np.asarray(x_measured, float))
        if self._hold is not None:
            x_r, xd_r, xdd_r = self._path(0.0)
            self._hold.GetMyMutableContextFromRoot(context).SetDiscreteState(np.r_[x_r, xd_r, xdd_r])
