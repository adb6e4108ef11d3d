"""A conservative bound ut_ub on the perturbation u~ (eq 92), computed from
bounds on the model errors and the disturbance (the paper's first open
difficulty).

Derivation. Write m0 for the true box mass, m^0 for the controller's model
(|m^0 - m0| <= eps0 m0), f_ext for the external force on the box
(|f_ext,j| <= F_j). Arm i applies (eqs 29-31, PAPER_NOTES "Arm actuation")

    tau_act,i = H^_i J_i^-1 a_i + g^_i + J_i^T f_di,
    a_i       = xdd_r + Kv (xd_r,i - xd_i) + Kp (x_r,i - x_i),

its own PD acceleration command, which does not contain u. In task space
(J_i orthogonal; M_i = J_i H_i J_i^T = diag(m_i2, m_i1 + m_i2) the arm's
task-space mass, dM_i = M^_i - M_i its model's error) and with the grasp
rigid (the fingertips move with the box, xdd_i = xdd, and a_i equals the
box's a_pd = xdd_r + Kv (xd_r - xd) + Kp (x_r - x) = a' + u, eq 3), arm i
puts on the box

    f_arm,i = f_di + M_i (a_pd - xdd) + dM_i (a_pd + g) - f_fric,i:

it delivers f_di only when it accelerates as its own loop asks. Eq (1),
with f_d0 + f_d1 = f_d = m^0 (a' + g) (eq 2), M = M_0 + M_1, dM = dM_0 +
dM_1 and f_fric the joints' unmodelled friction along the axis, gives

    (m0 + M) xdd = m^0 a' + (M + dM) a_pd + (m^0 - m0 + dM) g + f_ext - f_fric.

Eq (82) defines u~ by xdd = a' - u~ (u enters a' with a minus sign), so

    u~ = [(m0 - m^0 - dM)(a_pd + g) - (m0 - m^0 + M) u + f_fric - f_ext] / (m0 + M).

The u term is the arms' PD loops (eqs 31, 35) resisting, with their whole
task-space mass, the change of the box's acceleration that u asks for:
only m^0 / (m0 + M) of u reaches xdd. (This derivation's first version
took f_arm0 + f_arm1 = f_d up to the arms' model error and divided by m0
alone; it missed that term and the arms' inertia. On robust_ramp, from
20 ms after the start and the corner on, its model is off the logged u~
by up to 5.3 m/s^2, this one by 0.1 m/s^2; its ut_ub = [9.58, 13.79]
could be exceeded by the true plant, this one is [10.64, 17.70].)

Once the error is on the sliding surface (e, ed ~ 0), a_pd = xdd_t +
Kv ed + Kp e ~ xdd_t, so |a_pd,j| <= A_j, the largest TIRT acceleration
|xdd_t,j| on the path (computed by running eq 83 on the path), and
|u_j| <= ut_ub,j + eta_j (u = (Kp - C) e + (Kv - B) ed - rho, eq 93).
With d = m0 - m^0, |dM_j| <= eps_a M_j (|H^_i - H_i| <= eps_a H_i,
|g^_i - g_i| <= eps_a g_i) and at most f_fric of unmodelled friction per
joint (two joints per axis):

    |u~_j| <= [(|d| + eps_a M_j)(A_j + g_j) + |d + M_j| (ut_ub,j + eta_j)
               + F_j + 2 f_fric] / (m0 + M_j).

ut_ub,j is the least value that bounds this for every admitted box mass
(a fixed point: u~ depends on ut_ub through u),

    ut_ub,j = max over m0 of [(|d| + eps_a M_j)(A_j + g_j) + |d + M_j| eta_j
                              + F_j + 2 f_fric] / (m0 + M_j - |d + M_j|),

m0 in [m^0/(1+eps0), m^0/(1-eps0)] (the masses |m^0 - m0| <= eps0 m0
admits). The denominator is m^0 where d >= -M_j and 2 (m0 + M_j) - m^0 > 0
below (eps0 < 1), so the bound is always finite; the ratio is monotone in
m0 between the breakpoints d = 0 and d = -M_j, so the max is at an end of
the interval or at m0 = m^0 - M_j. The bound is attained by the worst
admitted plant (every error at its bound, a_pd = +-A, u = -+(ut_ub + eta)
with matching signs) and is conservative otherwise: it adds worst cases
axis by axis and takes u and a_pd at their bounds together. It assumes a
rigid grasp: within a few milliseconds of a step of f_d (the start, a
corner of the path, the edge of a step disturbance) the compliant contact
has not yet built the new force and u~ can exceed it (robust_ramp's corner
at t = 10 s: |u~_x| = 11.9 m/s^2 for one 1 ms step; metrics.
CONTACT_SETTLE_TIME).
"""

from __future__ import annotations

import functools

import numpy as np


def max_tirt_acceleration(scenario) -> np.ndarray:
    """max_t |xdd_t| per axis of eq. (83) run on the reference path from
    rest at object.initial_position, where the TIRT starts (reference.
    tirt_step, the formula ReferenceTrajectory is built from)."""
    r, k = scenario.reference, scenario.controller
    key = (tuple(map(tuple, r.waypoints)), tuple(r.segment_durations), r.start_time,
           scenario.control_period(), tuple(k.kp), tuple(k.kv),
           tuple(scenario.object.initial_position))
    return np.array(_max_tirt_acceleration(*key))


@functools.lru_cache(maxsize=16)
def _max_tirt_acceleration(waypoints, durations, start_time, T, kp, kv, x0):
    """(Cached: ut_ub and the tangential reserve both need it.) Run until
    the TIRT has settled after the path's end."""
    from dualarm_drake.control.reference import PiecewiseLinearPath, tirt_accelerations
    path = PiecewiseLinearPath(waypoints, durations, start_time)
    horizon = path.end_time + 5.0 * float(np.max(np.asarray(kv) / np.asarray(kp))) + T
    return tuple(np.max(np.abs(tirt_accelerations(path, kp, kv, T, horizon, x0=x0)), axis=0))


def u_tilde_bound(scenario) -> np.ndarray:
    """ut_ub per axis from scenario.uncertainty (see the module docstring)."""
    u = scenario.uncertainty
    g = np.array([0.0, scenario.plant.gravity])
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    m_model = scenario.model_object_mass()
    M = sum(np.array([a.link2_mass, a.link1_mass + a.link2_mass])
            for a in (scenario.arm0, scenario.arm1))
    A = max_tirt_acceleration(scenario)
    eta = np.asarray(scenario.controller.eta, float)
    F = np.asarray(u.disturbance_force, float) + 2.0 * u.joint_friction
    lo, hi = m_model / (1.0 + eps0), m_model / (1.0 - eps0)
    bound = np.zeros(2)
    for j in range(2):
        for m0 in (lo, hi, min(max(m_model - M[j], lo), hi)):
            d = m0 - m_model
            num = (abs(d) + eps_a * M[j]) * (A[j] + g[j]) + abs(d + M[j]) * eta[j] + F[j]
            bound[j] = max(bound[j], num / (m0 + M[j] - abs(d + M[j])))
    return bound


def tangential_margin(scenario) -> np.ndarray:
    """[delta_0, delta_1]: the tangential force each fingertip may have to
    carry beyond f_diy because of arm i's own errors, which f_d does not
    see. From eqs (29)-(31) with the model H^_i, g^_i (|H^_i - H_i| <=
    eps_a H_i): along y, the arm's actuator misjudges its own weight and
    inertia by at most eps_a (m_i1 + m_i2)(g + A_y), and joint 1's
    unmodelled friction adds at most its bound:

        delta_i = eps_a (m_i1 + m_i2) (g + A_y) + f_fric.
    """
    u = scenario.uncertainty
    A_y = max_tirt_acceleration(scenario)[1]
    g = scenario.plant.gravity
    return np.array([u.arm_mass_error * (a.link1_mass + a.link2_mass) * (g + A_y) + u.joint_friction
                     for a in (scenario.arm0, scenario.arm1)])


def normal_margin(scenario, u_tilde_ub) -> np.ndarray:
    """[n_0, n_1]: the normal force fingertip i can lose to a perturbation
    of the object's acceleration. From eqs (29)-(32), arm i's contact
    force is f_arm,i = f_di + J_i H_i J_i^T (a_i - xdd), the arm's
    commanded acceleration a_i against the box's actual one; along x the
    arm's task-space mass is m_i2 and |a_i - xdd| is the perturbation u~
    the sliding controller is there to reject, |u~_x| <= ut_ub,x (eq 92).
    Without that rejection (mode "off", or before s reaches the layer) the
    fingertip pressing the least can lose

        n_i = m_i2 ut_ub,x,

    which the contact rows keep in reserve above min_normal_force.
    """
    ub_x = float(np.asarray(u_tilde_ub, float)[0])
    return np.array([a.link2_mass * a.model_mass_scale * ub_x for a in (scenario.arm0, scenario.arm1)])
