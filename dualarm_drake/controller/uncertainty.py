"""A conservative bound ut_ub on the perturbation u~ (eq 92), computed from
bounds on the model errors and the disturbance (the paper's first open
difficulty).

Derivation. Write m0 for the true box mass, m^0 for the controller's model
(|m^0 - m0| <= eps0 m0), f_ext for the external force on the box
(|f_ext,j| <= F_j). Arm i applies (eqs 29-31, docs/theory.md §7)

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
only m^0 / (m0 + M) of u reaches xdd. (Taking f_arm0 + f_arm1 = f_d up
to the arms' model error and dividing by m0 alone would miss that term
and the arms' inertia: on robust_ramp, from 20 ms after the start and
after the corner, such a model is off the logged u~ by up to 5.3 m/s^2,
this one by 0.1 m/s^2, and its ut_ub = [9.58, 13.79] could be exceeded by
the true plant, where this one gives [10.64, 17.70].)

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
admits) and, with eps_a > 0, M_j over the true arms the model admits: the
controller knows its own M^_j (the controller plant, arm_task_masses), and
|M^_j - M_j| <= eps_a M_j puts M_j in [M^_j/(1+eps_a), M^_j/(1-eps_a)]
(true_mass_band; at eps_a = 0, M_j = M^_j). The denominator is m^0 where d >= -M_j and 2 (m0 + M_j) - m^0 > 0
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
import typing

import numpy as np

from dualarm_drake.controller.arm_design import arm_designs
from dualarm_drake.controller.laws.grasp_matrix import face_frames
from dualarm_drake.controller.laws.reference import PiecewiseLinearPath, tirt_accelerations


def arm_task_masses(scenario) -> typing.Tuple[np.ndarray, ...]:
    """M_i = (J_i H_i^-1 J_i^T)^-1 (2 x 2) of each arm, the fingertip's
    apparent mass along [x, y], read off the controller plant (the model's
    masses, arm_i.model_mass_scale; robot/arm_model.py). For the paper's
    prismatic arms J_i H_i J_i^T = diag(m_i2, m_i1 + m_i2), the same at
    every configuration. These are the model's M^_i: the true M_i is
    admitted within |M^_i - M_i| <= eps_a M_i (eps_a =
    uncertainty.arm_mass_error), i.e. M_i in [M^_i / (1 + eps_a), M^_i /
    (1 - eps_a)] (true_mass_band), and each bound below takes its worst
    case over that band."""
    return tuple(a.task_mass for a in arm_designs(scenario))


def max_tirt_acceleration(scenario) -> np.ndarray:
    """max_t |xdd_t| per axis [x, y, theta] of eq. (83) run on the
    reference path from rest at object.initial_position (orientation 0),
    where the TIRT starts (reference.tirt_step, the formula
    ReferenceTrajectory is built from)."""
    r, k, o = scenario.reference, scenario.controller, scenario.controller.orientation
    key = (tuple(map(tuple, r.waypoints)), tuple(r.segment_durations), r.start_time,
           None if r.orientations is None else tuple(r.orientations),
           scenario.control_period(), (*k.kp, o.kp), (*k.kv, o.kv),
           (*scenario.object.initial_position, 0.0))
    return np.array(_max_tirt_acceleration(*key))


@functools.lru_cache(maxsize=16)
def _max_tirt_acceleration(waypoints, durations, start_time, orientations, T, kp, kv, x0):
    """(Cached: ut_ub and the tangential reserve both need it.) Run until
    the TIRT has settled after the path's end."""
    path = PiecewiseLinearPath(waypoints, durations, start_time, orientations)
    horizon = path.end_time + 5.0 * float(np.max(np.asarray(kv) / np.asarray(kp))) + T
    return tuple(np.max(np.abs(tirt_accelerations(path, kp, kv, T, horizon, x0=x0)), axis=0))


def true_mass_band(model_mass, eps_a):
    """(lo, hi): the true masses M with |M^ - M| <= eps_a M of a model's M^
    (scalars or arrays): [M^ / (1 + eps_a), M^ / (1 - eps_a)] (eps_a < 1,
    validation)."""
    return model_mass / (1.0 + eps_a), model_mass / (1.0 - eps_a)


def u_tilde_bound(scenario, task_masses=None) -> np.ndarray:
    """ut_ub per axis from scenario.uncertainty (see the module docstring);
    task_masses: arm_task_masses(scenario), computed when not given."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    u = scenario.uncertainty
    g = np.array([0.0, scenario.plant.gravity])
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    m_model = scenario.model_object_mass()
    M_model = sum(np.diag(m) for m in masses)  # M^_0 + M^_1, [x, y]
    M_lo, M_hi = true_mass_band(M_model, eps_a)
    A = max_tirt_acceleration(scenario)
    eta = np.asarray(scenario.controller.eta, float)
    F = np.asarray(u.disturbance_force, float) + 2.0 * u.joint_friction
    lo, hi = m_model / (1.0 + eps0), m_model / (1.0 - eps0)
    bound = np.zeros(2)
    for j in range(2):
        # The ratio is linear-fractional in (m0, M) on the pieces cut by
        # d + M = 0: its max is at the corners of the box of admitted
        # (m0, M) or where that line crosses the box's edges.
        Ms = (M_model[j],) if eps_a == 0.0 else (M_lo[j], M_hi[j])
        for Mj in Ms:
            for m0 in (lo, hi, min(max(m_model - Mj, lo), hi)):
                d = m0 - m_model
                num = (abs(d) + eps_a * Mj) * (A[j] + g[j]) + abs(d + Mj) * eta[j] + F[j]
                bound[j] = max(bound[j], num / (m0 + Mj - abs(d + Mj)))
        for m0 in ((lo, hi) if eps_a > 0.0 else ()):
            d = m0 - m_model
            Mj = min(max(-d, M_lo[j]), M_hi[j])
            num = (abs(d) + eps_a * Mj) * (A[j] + g[j]) + abs(d + Mj) * eta[j] + F[j]
            bound[j] = max(bound[j], num / (m0 + Mj - abs(d + Mj)))
    return bound


def _orientation_range(scenario):
    """(lo, hi): the orientations the reference visits, between the
    start's 0 and its waypoints' theta."""
    th = [0.0] + [float(v) for v in (scenario.reference.orientations or [])]
    return min(th), max(th)


def _visited_orientations(scenario) -> np.ndarray:
    """_orientation_range as a grid fine enough for the margins' max (each
    term is |sin| or |cos| of theta: its max over an interval is at an end
    or a stationary point, which the 2001-point grid finds to 1e-6
    relative), or [0] for a box that does not turn."""
    lo, hi = _orientation_range(scenario)
    return np.linspace(lo, hi, 2001) if hi > lo else np.array([lo])


def face_margin(scenario, frame, task_masses, u_tilde_ub, u_tilde_ub_theta=0.0):
    """[m_0, m_1]: the force along a face direction (``frame``: 0 the
    normal n_0 = (cos, sin), 2 the tangent t = (-sin, cos), the entries
    of grasp_matrix.face_frames) that fingertip i may have to carry beyond
    f_di, from what f_d does not see. From eqs (29)-(32) arm i puts f_arm,i = f_di + M_i (a_pd -
    xdd) + dM_i (a_pd + g) - f_fric,i on the box (module docstring), so
    along v = direction(theta):

    - the arm's inertia resisting the perturbation: v . M_i (a_pd - xdd),
      a_pd - xdd = u + u~ (eqs 3, 82 with a rigid grasp), which is u~
      itself where the sliding law does not act (mode "off"; inside the
      boundary layer u cancels most of it; before the layer, with u
      saturated, |u + u~| can reach 2 ut_ub + eta, which this does not
      cover): at most |v_x| M_i,x ut_ub,x + |v_y| M_i,y ut_ub,y for the
      paper's diagonal M_i, and on a box free to turn its share of the
      angular perturbation along the tangent, (w/2) v . M_i t ut_ub,theta;
    - the arm's model error: |v . dM_i (a_pd + g)| <= eps_a (|v_x| M_i,x
      A_x + |v_y| M_i,y (A_y + g));
    - joint friction: (|v_x| + |v_y|) f_fric (one joint per world axis);

    each at the heaviest true arm the model admits (true_mass_band), the
    max over the orientations the reference visits."""
    masses = task_masses
    ub = np.asarray(u_tilde_ub, float)[:2]
    u = scenario.uncertainty
    A = max_tirt_acceleration(scenario)
    g = scenario.plant.gravity
    half_w = 0.5 * scenario.object.size[0]
    thetas = _visited_orientations(scenario)
    out = []
    for m in masses:
        if m[0, 1] != 0.0 or m[1, 0] != 0.0:
            raise ValueError("face_margin: an arm whose task-space mass couples x and y is "
                             "not covered by this bound")
        M = true_mass_band(m, u.arm_mass_error)[1]  # the heaviest admitted arm
        worst = 0.0
        for theta in thetas:
            frames = face_frames(float(theta))
            v, (tx, ty) = frames[frame], frames[2]
            vx, vy = abs(v[0]), abs(v[1])
            inertia = vx * M[0, 0] * ub[0] + vy * M[1, 1] * ub[1]
            if u_tilde_ub_theta:
                inertia += half_w * abs(v[0] * M[0, 0] * tx + v[1] * M[1, 1] * ty) * u_tilde_ub_theta
            model = u.arm_mass_error * (vx * M[0, 0] * A[0] + vy * M[1, 1] * (A[1] + g))
            worst = max(worst, inertia + model + (vx + vy) * u.joint_friction)
        out.append(float(worst))
    return np.array(out)


def tangential_margin(scenario, task_masses=None, u_tilde_ub=None,
                      u_tilde_ub_theta=None) -> np.ndarray:
    """[delta_0, delta_1]: face_margin along the faces' tangent t =
    (-sin theta, cos theta), the tangential force each fingertip keeps in
    reserve in its friction rows (mu' f_n - |f_t| >= delta_i). For a level
    box that does not turn: delta_i = M_i,y ut_ub,y + eps_a M_i,y (A_y +
    g) + f_fric. u_tilde_ub [x, y]: the controller's (computed from the
    bounds when not given); u_tilde_ub_theta: the theta axis's, for a box
    free to turn (0 for a locked one)."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    ub = u_tilde_bound(scenario, masses) if u_tilde_ub is None else u_tilde_ub
    if u_tilde_ub_theta is None:
        u_tilde_ub_theta = 0.0
    return face_margin(scenario, 2, masses, ub,
                       u_tilde_ub_theta if scenario.object.rotation == "free" else 0.0)


def normal_margin(scenario, u_tilde_ub, task_masses=None) -> np.ndarray:
    """[nu_0, nu_1]: face_margin along the faces' normal n_0 = (cos theta,
    sin theta), the normal force fingertip i may lose, kept in reserve
    above min_normal_force on its contact row. For a level box: nu_i =
    M_i,x ut_ub,x + eps_a M_i,x A_x + f_fric, M_i,x = m_i2 (the heaviest
    admitted true arm's)."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    return face_margin(scenario, 0, masses, u_tilde_ub)


# ------------------------------------------------------------ the theta axis


def model_object_inertia(scenario) -> float:
    """I^0, the controller's box inertia about z [kg m^2]: Scenario.
    object_inertia() scaled like the mass, I^0 = I_0 m^0 / m0 (the model's
    box is the true one with the model's mass)."""
    return scenario.object_inertia() * scenario.model_object_mass() / scenario.object.mass


def arm_rotational_inertia(scenario, theta, task_masses=None) -> float:
    """J(theta) = sum_i (e_z x r_i)^T M_i (e_z x r_i) [kg m^2]: the arms'
    task-space masses M_i = diag(m_i2, m_i1 + m_i2) (J_i H_i J_i^T) seen
    through the lever arms r_i = -+ (w/2) R(theta) e_x of contact points at
    the faces' centres, e_z x r_i = -+ (w/2) t: with a rigid grasp the
    fingertips move with the box's material points at the contacts, so an
    angular acceleration of the box accelerates each arm along the face by
    (w/2) thetadd, and the arm's PD loop resists it with its whole mass
    along t: J = (w/2)^2 sum_i (m_i2 + m_i1 cos^2 theta)."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    return _arm_rotational_inertia_cos2(scenario, np.cos(theta) ** 2, masses)


def _arm_rotational_inertia_cos2(scenario, c2, task_masses) -> float:
    """arm_rotational_inertia at cos^2 theta = c2: t^T M_i t with t =
    (-sin, cos), M_i's diagonal (its off-diagonal is 0 for the paper's
    arms, and would need the sign of sin cos)."""
    w = scenario.object.size[0]
    for m in task_masses:
        if m[0, 1] != 0.0 or m[1, 0] != 0.0:
            raise ValueError("arm_rotational_inertia: an arm whose task-space mass couples "
                             "x and y is not covered by this bound")
    return float((0.5 * w) ** 2 * sum(m[0, 0] + (m[1, 1] - m[0, 0]) * c2 for m in task_masses))


def _cos2_range(lo, hi):
    """(min, max) of cos^2 over [lo, hi]."""
    pts = [lo, hi] + [k * np.pi / 2 for k in range(int(np.ceil(2 * lo / np.pi)),
                                                   int(np.floor(2 * hi / np.pi)) + 1)]
    c2 = np.cos(np.asarray(pts)) ** 2
    return float(c2.min()), float(c2.max())


def arm_rotational_inertia_range(scenario, task_masses=None):
    """(J_lo, J_hi): arm_rotational_inertia over the orientations the
    reference visits (between its waypoints' theta and the start's 0) and
    the admitted true arms (true_mass_band of the model's)."""
    c2_lo, c2_hi = _cos2_range(*_orientation_range(scenario))
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    eps_a = scenario.uncertainty.arm_mass_error
    lo, hi = zip(*(true_mass_band(m, eps_a) for m in masses))  # the admitted true arms
    return (_arm_rotational_inertia_cos2(scenario, c2_lo, lo),
            _arm_rotational_inertia_cos2(scenario, c2_hi, hi))


def u_tilde_bound_theta(scenario, task_masses=None) -> float:
    """ut_ub of the theta axis [rad/s^2] (eq 92's bound for the third task
    axis), the module's derivation carried over to the box's rotation.

    The object law's third row asks m_d = I^0 a'_theta (a'_theta eq 3's
    theta row, with u_theta), I^0 = model_object_inertia(scenario) =
    Scenario.object_inertia() m^0 / m0; the distributor's moment row makes
    sum_i r_i x f_di = m_d. The true inertia I_0 is admitted within the
    object mass error, |I^0 - I_0| <= eps0 I_0 (eps0 applied to the
    inertia). With a rigid grasp each fingertip moves with the box's
    material point at its contact, so the part of arm i's force (module
    docstring, f_arm,i = f_di + M_i (a_i - xdd_i) + dM_i (a_i + g) - ...)
    that an angular acceleration excites has the moment J_i (alpha_pd -
    thetadd) + dJ_i alpha_pd about the centre (arm_rotational_inertia: J_i
    = (e_z x r_i)^T M_i (e_z x r_i), |dJ_i| <= eps_a J_i), alpha_pd =
    a'_theta + u_theta the rotational part of the arms' commanded
    accelerations (their loops do not contain u). With tau_ext the
    torque on the box (|tau_ext| <= uncertainty.disturbance_torque = T):

        (I_0 + J) thetadd = I^0 a'_theta + (J + dJ) alpha_pd + tau_ext,

    and with thetadd = a'_theta - u~_theta (eq 82), d = I_0 - I^0,

        u~_theta = [(d - dJ) alpha_pd - (d + J) u_theta - tau_ext] / (I_0 + J),

    the x, y law without gravity. On the sliding surface |alpha_pd| <= A,
    the largest |thetadd_t| (max_tirt_acceleration's theta axis: eq. 83
    with controller.orientation's kp, kv run on the orientation path from
    rest at theta = 0, where the box starts), and |u_theta| <=
    ut_ub + eta (controller.orientation.eta), so the fixed point is

        ut_ub = max over I_0, J of [(|d| + eps_a J) A + |d + J| eta + T]
                                    / (I_0 + J - |d + J|),

    I_0 in [I^0/(1+eps0), I^0/(1-eps0)], J in arm_rotational_inertia_range
    (the orientations the reference visits). The ratio is linear-fractional
    in (I_0, J) on each piece cut by d = 0 and d + J = 0, so the max is at
    a vertex of those pieces: the corners of the box and the lines' ends,
    which are all evaluated. The denominator is I^0 where d + J >= 0 and
    2 (I_0 + J) - I^0 > 0 below (eps0 < 1): always finite.

    Covered: the box's inertia error (via eps0), the arms' inertia through
    the lever arms and its model error eps_a, the torque bound, the theta
    TIRT's acceleration, eta. Neglected (they are not in the bound):
    - the moments of the arms' translational force errors through the
      lever arms: the arms' weight and inertia model errors along the face
      (dM_i (a_pd + g)), their joint friction f_fric,i and, for arms of
      different masses, their PD loops' M_i (a_pd - xdd) resisting the
      box's translation; for two equal arms with equal relative errors
      these cancel (r_1 = -r_0), otherwise each adds up to (w/2)
      |eps_a M_i,t (A_y + g) + f_fric| to the moment;
    - contact points off the centre's height (normal forces' lever arms),
      the lever arm's change with penetration and with rolling (r theta);
    - centripetal terms (thetad^2 r_i) and a grasp that is not rigid
      (contact compliance: the first milliseconds after a step);
    - it assumes the arms' loops track their contact targets on the
      rotated face with the theta axis's acceleration alpha_pd (a'_theta +
      u_theta on the sliding surface, as a_pd for x, y).
    """
    u = scenario.uncertainty
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    I_model = model_object_inertia(scenario)
    J_lo, J_hi = arm_rotational_inertia_range(scenario, task_masses)
    A = float(max_tirt_acceleration(scenario)[2])
    eta = scenario.controller.orientation.eta
    T = u.disturbance_torque
    lo, hi = I_model / (1.0 + eps0), I_model / (1.0 - eps0)

    def clip(v, a, b):
        return min(max(v, a), b)

    bound = 0.0
    for I0 in (lo, hi, I_model, clip(I_model - J_lo, lo, hi), clip(I_model - J_hi, lo, hi)):
        for J in (J_lo, J_hi, clip(I_model - I0, J_lo, J_hi)):
            d = I0 - I_model
            num = (abs(d) + eps_a * J) * A + abs(d + J) * eta + T
            bound = max(bound, num / (I0 + J - abs(d + J)))
    return bound
