"""A conservative bound ut_ub on the perturbation u~ (eq 92), computed from
bounds on the model errors and the disturbance (the paper's first open
difficulty).

Derivation. Write m0 for the true box mass, m^0 for the controller's model
(|m^0 - m0| <= eps0 m0), f_ext for the external force on the box
(|f_ext,j| <= F_j) and assume the arms deliver f_arm0 + f_arm1 = f_d up to
the arms' own model error (below). Eq (1) with f_d = m^0 (a' + g) (eq 2):

    m0 xdd = m^0 (a' + g) - m0 g + f_ext + df_arm
    xdd    = a' + (m^0 - m0)/m0 (a' + g) + (f_ext + df_arm)/m0.

Eq (82) defines u~ by xdd = a' - u~ (u enters a' with a minus sign), so

    |u~_j| <= eps0 (|a'_j| + g_j) + (F_j + |df_arm,j|)/m0.

a' = xdd_t + B ed + C e + rho (sections 2 and 6 combined) and, once the
error is on the sliding surface, |a'_j| <= A_j + ut_ub,j + eta_j with A_j
the largest TIRT acceleration |xdd_t,j| on the path (computed by running
eq 83 on the path). Arm i's model error (|H^_i - H_i| <= eps_a H_i,
|g^_i - g_i| <= eps_a g_i) adds, through eqs (29)-(31),

    |df_arm,j| <= sum_i eps_a M_ij (A_j + ut_ub,j + eta_j + g_j [j = y]),

M_i = J_i H_i J_i^T = diag(m_i2, m_i1 + m_i2) the arm's task-space mass;
unmodelled joint friction adds at most its bound per joint, summed over
the two arms. Collecting the ut_ub terms (a fixed point, finite for
eps0 + sum_i eps_a M_ij / m0 < 1):

    ut_ub,j = [k_j (A_j + eta_j) + eps0 g_j + G_j + (F_j + 2 f_fric) / m0_min]
              / (1 - k_j),
    k_j     = eps0 + eps_a sum_i M_ij / m0_min,   G_j = eps_a sum_i M_ij g_j / m0_min,

with m0_min = m^0 / (1 + eps0) the smallest box mass the bound admits.
The bound is conservative: it adds worst cases axis by axis and ignores
that the arms' PD terms (eqs 31, 35) also resist the disturbance.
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
    m0_min = scenario.model_object_mass() / (1.0 + eps0)
    M = sum(np.array([a.link2_mass, a.link1_mass + a.link2_mass])
            for a in (scenario.arm0, scenario.arm1))
    k = eps0 + eps_a * M / m0_min
    if np.any(k >= 1.0):
        raise ValueError(
            f"uncertainty.object_mass_error = {eps0}, uncertainty.arm_mass_error = "
            f"{eps_a}: the bound needs eps0 + eps_a (arm mass)/(box mass) < 1 per axis "
            f"(got {k.max():.3f}); the sliding controller cannot dominate such errors")
    A = max_tirt_acceleration(scenario)
    eta = np.asarray(scenario.controller.eta, float)
    F = np.asarray(u.disturbance_force, float) + 2.0 * u.joint_friction
    return (k * (A + eta) + eps0 * g + eps_a * M * g / m0_min + F / m0_min) / (1.0 - k)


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
