"""A conservative bound ut_ub on the perturbation u~ (eq 92), computed from
bounds on the model errors and the disturbance (the paper's first open
difficulty), per task axis [x, y, theta] and for each arm law: the paper's
(each arm its own PD, below) and the augmented object (each arm commanded
the box's a': _xy_candidates), on a box free to turn coupled through the
arms' levers (u_tilde_bounds, _CouplingTerms, _theta_bound;
docs/theory.md §12).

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
from dualarm_drake.controller.laws.reference import PiecewiseLinearPath, tirt_run
from dualarm_drake.scenario.validation import ScenarioError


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
    return np.array(_tirt_profile(*_tirt_key(scenario))[0])


def arm_turn_terms(scenario) -> typing.Tuple[float, float]:
    """(A_arm, Delta): the paper's arm law on a box that turns. Its arms
    track their contact targets with the x, y gains (Kp_a, Kv_a), so with
    a rigid grasp their loops command the angular acceleration

        alpha_arm = thetadd_r + Kv_a (thetad_r - thetad) + Kp_a (theta_r - theta),

    where the object law's theta row, with the orientation gains (Kp_o,
    Kv_o), asks alpha_pd = a'_theta + u_theta. On the sliding surface
    (theta ~ theta_t) their difference Delta = alpha_pd - alpha_arm =
    (Kv_o - Kv_a)(thetad_r - thetad_t) + (Kp_o - Kp_a)(theta_r - theta_t)
    is the TIRT's lag behind the path times the gains' difference. Both
    maxima over the path (eq. 83 run as for max_tirt_acceleration), over
    the x and y gains where they differ."""
    return _tirt_profile(*_tirt_key(scenario))[1:3]


def max_tirt_speed(scenario) -> np.ndarray:
    """max_t |xd_t| per axis [x, y] of eq. (83) run on the path from rest
    (as max_tirt_acceleration)."""
    return np.array(_tirt_profile(*_tirt_key(scenario))[3])


def _tirt_key(scenario):
    r, k, o = scenario.reference, scenario.controller, scenario.controller.orientation
    return (tuple(map(tuple, r.waypoints)), tuple(r.segment_durations), r.start_time,
            None if r.orientations is None else tuple(r.orientations),
            scenario.control_period(), (*k.kp, o.kp), (*k.kv, o.kv),
            (*scenario.object.initial_position, 0.0))


@functools.lru_cache(maxsize=16)
def _tirt_profile(waypoints, durations, start_time, orientations, T, kp, kv, x0):
    """(Cached: ut_ub and the margins all need it.) Run until the TIRT has
    settled after the path's end. Returns (A per axis, A_arm, Delta, the
    largest speed per axis [x, y])."""
    path = PiecewiseLinearPath(waypoints, durations, start_time, orientations)
    horizon = path.end_time + 5.0 * float(np.max(np.asarray(kv) / np.asarray(kp))) + T
    x_t, xd_t, xdd_t, x_r, xd_r = tirt_run(path, kp, kv, T, horizon, x0=x0)
    A = tuple(np.max(np.abs(xdd_t), axis=0))
    lag, rate = x_r[:, 2] - x_t[:, 2], xd_r[:, 2] - xd_t[:, 2]
    a_arm = delta = 0.0
    for kp_a, kv_a in zip(kp[:2], kv[:2]):
        a_arm = max(a_arm, float(np.max(np.abs(kv_a * rate + kp_a * lag))))
        delta = max(delta, float(np.max(np.abs((kv[2] - kv_a) * rate + (kp[2] - kp_a) * lag))))
    return A, a_arm, delta, tuple(np.max(np.abs(xd_t[:, :2]), axis=0))


def true_mass_band(model_mass, eps_a):
    """(lo, hi): the true masses M with |M^ - M| <= eps_a M of a model's M^
    (scalars or arrays): [M^ / (1 + eps_a), M^ / (1 - eps_a)] (eps_a < 1,
    validation)."""
    return model_mass / (1.0 + eps_a), model_mass / (1.0 - eps_a)


def u_tilde_bound(scenario, task_masses=None) -> np.ndarray:
    """ut_ub [x, y] computed from scenario.uncertainty (see the module
    docstring), coupled to the theta axis's (given, or computed) on a box
    free to turn (u_tilde_bounds); task_masses: arm_task_masses(scenario),
    computed when not given."""
    return u_tilde_bounds(scenario, task_masses, compute=(True, True, None))[:2]


def u_tilde_bounds(scenario, task_masses=None, compute=None) -> np.ndarray:
    """ut_ub [x, y, theta]: each axis the scenario leaves null computed from
    scenario.uncertainty, the others as given (``compute``: which axes to
    compute, (x, y, theta); None for theta: when the scenario leaves it
    null). On a box free to turn the axes couple (the arms' unequal masses
    and their levers carry a turn's perturbation into x, y and a
    translation's into theta): the bounds are the least fixed point of
    the three axes' bounds (each axis's, docstrings of _xy_bounds and
    _theta_bound), found by iterating from 0. Refuses (ScenarioError, one
    line) a declared uncertainty whose coupling admits no fixed point:
    no ut_ub bounds it."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    k = scenario.controller
    if compute is None:
        compute = (k.u_tilde_ub is None,) * 2 + (k.orientation.u_tilde_ub is None,)
    elif compute[2] is None:
        compute = (*compute[:2], k.orientation.u_tilde_ub is None)
    given = np.r_[k.u_tilde_ub if k.u_tilde_ub is not None else (np.nan, np.nan),
                  np.nan if k.orientation.u_tilde_ub is None else k.orientation.u_tilde_ub]
    terms = _CouplingTerms(scenario, masses)
    b = np.where(compute, 0.0, given)
    if terms.free and any(compute):
        gain = terms.loop_gain(compute)
        if gain >= 1.0:
            u = scenario.uncertainty
            raise ScenarioError(
                "uncertainty: no ut_ub bounds u~ for the declared errors on a box free to turn "
                f"(arm_mass_error {u.arm_mass_error:g}, contact_offset {u.contact_offset:g}: "
                f"the theta-x, y coupling's loop gain is {gain:.3g}, must be < 1); declare "
                "smaller bounds, give controller.u_tilde_ub and controller.orientation."
                "u_tilde_ub, or set controller.augmented_object: true")
    for _ in range(100000):
        new = b.copy()
        if compute[0] or compute[1]:
            xy = _xy_bounds(scenario, masses, terms, b)
            new[:2] = np.where(compute[:2], xy, b[:2])
        if compute[2]:
            new[2] = _theta_bound(scenario, masses, terms, b)
        if not terms.free or np.all(np.abs(new - b) <= 1e-14 * np.maximum(1.0, np.abs(new))):
            return new
        b = new
    raise ScenarioError("uncertainty: the coupled ut_ub did not converge (loop gain "
                        f"{terms.loop_gain(compute):.3g}); declare smaller bounds")


class _CouplingTerms:
    """What the three axes' bounds share on a box free to turn, over the
    orientations the reference visits: with the contact points r_i =
    -+ (w/2) n + s_i t (n = R(theta) e_x, t = R(theta) e_y, |s_i| <= s =
    uncertainty.contact_offset), arm i's lever l_i = e_z x r_i = -+ (w/2) t
    - s_i n, the direction along which a turn moves its fingertip (rolling
    keeps the contact point fixed on the face, so the fingertip's centre
    moves with l_i too) and whose dot product with a force is its moment
    (r x f = l . f). Per axis j and orientation (the arms' true task-space
    masses M_i in their bands, lo and hi the lightest and heaviest):

        |l_i,j| <= lev_j = (w/2) |t_j| + s |n_j|
        |L_j| = |sum_i M_i,j l_i,j| <= (w/2) |t_j| D_j + s |n_j| (hi_0,j + hi_1,j)
        D_j = max(hi_1,j - lo_0,j, hi_0,j - lo_1,j)

    L_j is what couples the axes: the arms' inertial forces M_i (a_i -
    xdd_i) along j through their levers. It vanishes for two equal arms
    with contacts on the centre line, and for a box locked (free False:
    every coupling 0)."""

    def __init__(self, scenario, masses):
        u, k = scenario.uncertainty, scenario.controller
        self.free = scenario.object.rotation == "free"
        self.augmented = bool(k.augmented_object)
        self.eps_a, self.friction = u.arm_mass_error, u.joint_friction
        self.A = max_tirt_acceleration(scenario)
        self.A_arm, self.delta = arm_turn_terms(scenario)
        self.eta = np.r_[np.asarray(k.eta, float), k.orientation.eta]
        self.g = np.array([0.0, scenario.plant.gravity])
        if not self.free:
            return
        hw, S = 0.5 * scenario.object.size[0], u.contact_offset
        th = _visited_orientations(scenario)
        st, ct = np.abs(np.sin(th)), np.abs(np.cos(th))
        lo, hi = zip(*(true_mass_band(np.diag(m), self.eps_a) for m in masses))
        lo, hi = np.array(lo), np.array(hi)                 # [arm, axis]
        D = np.maximum(hi[1] - lo[0], hi[0] - lo[1])
        self.lev = np.array([hw * st + S * ct, hw * ct + S * st])               # [axis, theta]
        self.L = np.array([hw * st * D[0] + S * ct * hi[:, 0].sum(),
                           hw * ct * D[1] + S * st * hi[:, 1].sum()])
        self.hi = hi
        self.denominators = _denominators(scenario, masses, self)

    def weighted_levers(self):
        """sum_i hi_i,j lev_j [axis, theta]: the heaviest arms' masses on
        their levers (the part eps_a of it is the largest |dM_i l_i|)."""
        return self.hi.sum(axis=0)[:, None] * self.lev

    def xy_extra(self, j, b):
        """Axis j's terms from the turn (0 for a locked box), at the
        bounds b: paper's law |L_j| (2 ut_theta + eta_theta + Delta) +
        eps_a sum_i hi_i,j lev_j A_arm; augmented |L_j| ut_theta + eps_a
        sum_i hi_i,j lev_j (A_theta + eta_theta + ut_theta)."""
        if not self.free:
            return 0.0
        W = self.weighted_levers()[j]
        if self.augmented:
            turn = self.A[2] + self.eta[2] + b[2]
            return float(np.max(self.L[j] * b[2] + self.eps_a * W * turn))
        return float(np.max(self.L[j] * (2.0 * b[2] + self.eta[2] + self.delta)
                            + self.eps_a * W * self.A_arm))

    def theta_extra(self, b):
        """The theta axis's terms from the translation, the arms' weight
        and inertia errors and joint friction through the levers (0 for a
        locked box): eps_a sum_i,j hi_i,j lev_j (a_j + g_j) + sum_j |L_j|
        c_j + 2 (lev_x + lev_y) f_fric, with a_j = A_j and c_j = 2 ut_j +
        eta_j (u + u~) for the paper's law, a_j = A_j + eta_j + ut_j (a')
        and c_j = ut_j (u~) for the augmented object."""
        if not self.free:
            return 0.0
        W = self.weighted_levers()
        if self.augmented:
            acc, push = self.A[:2] + self.eta[:2] + b[:2] + self.g, b[:2]
        else:
            acc, push = self.A[:2] + self.g, 2.0 * b[:2] + self.eta[:2]
        total = (self.eps_a * (W * acc[:, None]).sum(axis=0) + (self.L * push[:, None]).sum(axis=0)
                 + 2.0 * self.lev.sum(axis=0) * self.friction)
        return float(np.max(total))

    def loop_gain(self, compute):
        """The coupled iteration's loop gain, sqrt(sum_j K_j,theta
        K_theta,j) over the computed axes: K_j,theta the growth of axis
        j's bound per unit of ut_theta, K_theta,j of theta's per unit of
        ut_j, each at its largest over the admitted plants (the smallest
        denominators, _Denominators). < 1: the fixed point exists and the
        iteration converges to it."""
        if not self.free or not compute[2]:
            return 0.0
        W = self.weighted_levers()
        den = self.denominators
        if self.augmented:
            k_xy = np.max(self.L + self.eps_a * W, axis=1) / den[:2]
            k_th = np.max(self.L + self.eps_a * W, axis=1) / den[2]
        else:
            k_xy = 2.0 * np.max(self.L, axis=1) / den[:2]
            k_th = 2.0 * np.max(self.L, axis=1) / den[2]
        return float(np.sqrt(sum(k_xy[j] * k_th[j] for j in range(2) if compute[j])))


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
    f_di, from what f_d does not see. From eqs (29)-(32) arm i puts f_arm,i
    = f_di + M_i (a_i - xdd_i) + dM_i (a_i + g) - f_fric,i on the box
    (module docstring, _theta_bound), so along v = direction(theta):

    - the arm's inertia resisting the perturbation, v . M_i (a_i - xdd_i):
      for the augmented object a_i - xdd_i = u~ + l_i u~_theta, covered
      by |v_x| M_i,x ut_ub,x + |v_y| M_i,y ut_ub,y and, on a box free to
      turn, |v . M_i l_i| ut_ub,theta <= ((w/2) |v . M_i t| + s |v . M_i
      n|) ut_ub,theta (s = uncertainty.contact_offset). For the paper's
      arm law a_i - xdd_i = u + u~, which is u~ itself where the sliding
      law does not act (mode "off"; inside the boundary layer u cancels
      most of it; before the layer, with u saturated, |u + u~| can reach
      2 ut_ub + eta, which this does not cover), the same terms;
    - the arm's model error |v . dM_i (a_i + g)|: eps_a (|v_x| M_i,x a_x +
      |v_y| M_i,y (a_y + g)) + eps_a (|v_x| M_i,x lev_x + |v_y| M_i,y
      lev_y) alpha on a free box, with the paper's law's (a, alpha) =
      (A, A_arm) and the augmented object's (A + eta + ut_ub, A_theta +
      eta_theta + ut_ub,theta) (lev: _CouplingTerms);
    - joint friction: (|v_x| + |v_y|) f_fric (one joint per world axis);

    each at the heaviest true arm the model admits (true_mass_band), the
    max over the orientations the reference visits."""
    masses = task_masses
    ub = np.asarray(u_tilde_ub, float)[:2]
    u = scenario.uncertainty
    A = max_tirt_acceleration(scenario)
    g = scenario.plant.gravity
    half_w = 0.5 * scenario.object.size[0]
    S = u.contact_offset
    thetas = _visited_orientations(scenario)
    free = scenario.object.rotation == "free"
    if scenario.controller.augmented_object:
        eta = np.r_[np.asarray(scenario.controller.eta, float), scenario.controller.orientation.eta]
        a = A[:2] + eta[:2] + ub
        alpha = A[2] + eta[2] + u_tilde_ub_theta
    else:
        a, alpha = A[:2], arm_turn_terms(scenario)[0]
    out = []
    for m in masses:
        if m[0, 1] != 0.0 or m[1, 0] != 0.0:
            raise ValueError("face_margin: an arm whose task-space mass couples x and y is "
                             "not covered by this bound (general_bounds.general_face_margin)")
        M = true_mass_band(m, u.arm_mass_error)[1]  # the heaviest admitted arm
        worst = 0.0
        for theta in thetas:
            frames = face_frames(float(theta))
            v, (tx, ty), (nx, ny) = frames[frame], frames[2], frames[0]
            vx, vy = abs(v[0]), abs(v[1])
            inertia = vx * M[0, 0] * ub[0] + vy * M[1, 1] * ub[1]
            if u_tilde_ub_theta:
                inertia += (half_w * abs(v[0] * M[0, 0] * tx + v[1] * M[1, 1] * ty)
                            + S * abs(v[0] * M[0, 0] * nx + v[1] * M[1, 1] * ny)) * u_tilde_ub_theta
            model = u.arm_mass_error * (vx * M[0, 0] * a[0] + vy * M[1, 1] * (a[1] + g))
            if free and u.arm_mass_error:
                st, ct = abs(float(np.sin(theta))), abs(float(np.cos(theta)))
                lev = (half_w * st + S * ct, half_w * ct + S * st)
                model += u.arm_mass_error * (vx * M[0, 0] * lev[0] + vy * M[1, 1] * lev[1]) * alpha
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


def normal_margin(scenario, u_tilde_ub, task_masses=None, u_tilde_ub_theta=None) -> np.ndarray:
    """[nu_0, nu_1]: face_margin along the faces' normal n_0 = (cos theta,
    sin theta), the normal force fingertip i may lose, kept in reserve
    above min_normal_force on its contact row. For a level box: nu_i =
    M_i,x ut_ub,x + eps_a M_i,x A_x + f_fric, M_i,x = m_i2 (the heaviest
    admitted true arm's; the paper's arm law). u_tilde_ub_theta: the theta
    axis's, for a box free to turn (its share along a turned face's
    normal)."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    theta = (u_tilde_ub_theta or 0.0) if scenario.object.rotation == "free" else 0.0
    return face_margin(scenario, 0, masses, u_tilde_ub, theta)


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
    """(J_lo, J_hi): the arms' rotational inertia J = sum_i l_i^T M_i l_i
    over the orientations the reference visits (between its waypoints'
    theta and the start's 0), the admitted true arms (true_mass_band of
    the model's) and, with uncertainty.contact_offset s > 0, the contact
    points' offsets along the faces (l_i = -+ (w/2) t - s_i n, |s_i| <= s:
    l_i^T M l_i = (w/2)^2 t^T M t +- w s_i t^T M n + s_i^2 n^T M n, a
    convex quadratic in s_i, least at its vertex or an end, largest at an
    end)."""
    masses = arm_task_masses(scenario) if task_masses is None else task_masses
    eps_a = scenario.uncertainty.arm_mass_error
    lo, hi = zip(*(true_mass_band(m, eps_a) for m in masses))  # the admitted true arms
    S = scenario.uncertainty.contact_offset
    if S == 0.0:
        c2_lo, c2_hi = _cos2_range(*_orientation_range(scenario))
        return (_arm_rotational_inertia_cos2(scenario, c2_lo, lo),
                _arm_rotational_inertia_cos2(scenario, c2_hi, hi))
    _arm_rotational_inertia_cos2(scenario, 1.0, masses)  # (refuses a coupled M)
    hw = 0.5 * scenario.object.size[0]
    th = _visited_orientations(scenario)
    sn, cs = np.sin(th), np.cos(th)
    J_lo, J_hi = np.zeros_like(th), np.zeros_like(th)
    for m_lo, m_hi in zip(lo, hi):
        for m, out, least in ((m_lo, J_lo, True), (m_hi, J_hi, False)):
            Mx, My = m[0, 0], m[1, 1]
            a = hw ** 2 * (Mx * sn ** 2 + My * cs ** 2)
            b = hw * sn * cs * (My - Mx)
            c = Mx * cs ** 2 + My * sn ** 2
            if least:
                out += np.where(np.abs(b) <= c * S, a - b ** 2 / c, a - 2 * np.abs(b) * S + c * S ** 2)
            else:
                out += a + 2 * np.abs(b) * S + c * S ** 2
    return float(J_lo.min()), float(J_hi.max())


def u_tilde_bound_theta(scenario, task_masses=None) -> float:
    """ut_ub of the theta axis [rad/s^2] computed from scenario.uncertainty
    (_theta_bound), coupled to the x, y bounds (given, or computed where
    the scenario leaves them null; u_tilde_bounds)."""
    null_xy = scenario.controller.u_tilde_ub is None
    return float(u_tilde_bounds(scenario, task_masses, compute=(null_xy, null_xy, True))[2])


def _xy_candidates(scenario, masses, terms):
    """Axis j's (num_j, den_j) at the admitted plants where the max of
    num_j / den_j can lie (the vertices of the pieces on which it is
    linear-fractional in (m0, M_j)), num_j without the coupling's terms.
    Module docstring for the paper's law; for the augmented object (each
    arm commanded a', docs/theory.md §12) u does not enter:

        (m0 + M) u~ = (d - dM)(a' + g) + f_fric - f_ext,    |a'_j| <= A_j + eta_j + ut_j,
        ut_ub,j = max [(|d| + eps_a M_j)(A_j + eta_j + g_j) + F_j + 2 f_fric]
                      / (m0 + M_j - |d| - eps_a M_j)."""
    u = scenario.uncertainty
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    m_model = scenario.model_object_mass()
    M_model = sum(np.diag(m) for m in masses)  # M^_0 + M^_1, [x, y]
    M_lo, M_hi = true_mass_band(M_model, eps_a)
    A, eta, g = terms.A, terms.eta, terms.g
    F = np.asarray(u.disturbance_force, float) + 2.0 * u.joint_friction
    lo, hi = m_model / (1.0 + eps0), m_model / (1.0 - eps0)
    out = ([], [])
    for j in range(2):
        Ms = (M_model[j],) if eps_a == 0.0 else (M_lo[j], M_hi[j])
        if terms.augmented:
            for Mj in Ms:
                for m0 in (lo, hi, m_model):
                    d = m0 - m_model
                    num = (abs(d) + eps_a * Mj) * (A[j] + eta[j] + g[j]) + F[j]
                    out[j].append((num, m0 + Mj - abs(d) - eps_a * Mj))
            continue
        # The ratio is linear-fractional in (m0, M) on the pieces cut by
        # d + M = 0: its max is at the corners of the box of admitted
        # (m0, M) or where that line crosses the box's edges.
        for Mj in Ms:
            for m0 in (lo, hi, min(max(m_model - Mj, lo), hi)):
                d = m0 - m_model
                num = (abs(d) + eps_a * Mj) * (A[j] + g[j]) + abs(d + Mj) * eta[j] + F[j]
                out[j].append((num, m0 + Mj - abs(d + Mj)))
        for m0 in ((lo, hi) if eps_a > 0.0 else ()):
            d = m0 - m_model
            Mj = min(max(-d, M_lo[j]), M_hi[j])
            num = (abs(d) + eps_a * Mj) * (A[j] + g[j]) + abs(d + Mj) * eta[j] + F[j]
            out[j].append((num, m0 + Mj - abs(d + Mj)))
    return out


def _xy_bounds(scenario, masses, terms, b) -> np.ndarray:
    """[ut_x, ut_y] at the other axes' bounds b: the max over the admitted
    plants (_xy_candidates) of (num_j + the turn's terms) / den_j."""
    bound = np.zeros(2)
    for j, candidates in enumerate(_xy_candidates(scenario, masses, terms)):
        extra = terms.xy_extra(j, b)
        for num, den in candidates:
            bound[j] = max(bound[j], (num + extra) / den)
    return bound


def _theta_candidates(scenario, masses, terms):
    """The theta axis's (num, den) at the admitted (I_0, J) where the max
    of num / den can lie (the vertices of the pieces cut by d = 0 and d +
    J = 0), num without the translation's terms (_theta_bound)."""
    u = scenario.uncertainty
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    I_model = model_object_inertia(scenario)
    J_lo, J_hi = arm_rotational_inertia_range(scenario, masses)
    A, eta, T = float(terms.A[2]), float(terms.eta[2]), u.disturbance_torque
    lo, hi = I_model / (1.0 + eps0), I_model / (1.0 - eps0)
    out = []
    if terms.augmented:
        for I0 in (lo, hi, I_model):
            for J in (J_lo, J_hi):
                d = I0 - I_model
                out.append(((abs(d) + eps_a * J) * (A + eta) + T, I0 + J - abs(d) - eps_a * J))
        return out

    def clip(v, a, b):
        return min(max(v, a), b)

    for I0 in (lo, hi, I_model, clip(I_model - J_lo, lo, hi), clip(I_model - J_hi, lo, hi)):
        for J in (J_lo, J_hi, clip(I_model - I0, J_lo, J_hi)):
            d = I0 - I_model
            num = (abs(d) * A + eps_a * J * terms.A_arm + abs(d + J) * eta + T
                   + J * terms.delta)
            out.append((num, I0 + J - abs(d + J)))
    return out


def _theta_bound(scenario, masses, terms, b) -> float:
    """ut_ub of the theta axis [rad/s^2] at the x, y bounds b (eq 92's
    bound for the third task axis), the module's derivation carried over
    to the box's rotation (docs/theory.md §12).

    The object law's third row asks m_d = I^0 a'_theta (I^0 =
    model_object_inertia), the distributor's moment row makes sum_i l_i .
    f_di = m_d (l_i = e_z x r_i, _CouplingTerms), and the true inertia is
    admitted within |I^0 - I_0| <= eps0 I_0. With a rigid grasp each
    fingertip moves with the box's material point at its contact, xdd_i =
    xdd + l_i thetadd, and arm i puts f_arm,i = f_di + M_i (a_i - xdd_i) +
    dM_i (a_i + g) - f_fric,i on the box, a_i its commanded acceleration.
    The moment balance I_0 thetadd = sum_i l_i . f_arm,i + tau_ext, with
    thetadd = a'_theta - u~_theta (eq 82), J = sum_i l_i^T M_i l_i and L =
    sum_i M_i l_i:

    - the paper's arm law: a_i = a_pd + l_i alpha_arm (each arm its own PD
      on its contact target with the x, y gains: arm_turn_terms), so a_i -
      xdd_i = (u + u~)_xy + l_i (u_theta + u~_theta - Delta) and

          (I_0 + J) u~_theta = d alpha_pd - (d + J) u_theta + J Delta
                               - L . (u + u~)_xy - sum_i l_i . dM_i (a_i + g)
                               + sum_i l_i . f_fric,i - tau_ext;

    - the augmented object: a_i = a'_xy + l_i a'_theta (the arms commanded
      the box's a', the orientation's gains and u included), so a_i -
      xdd_i = u~_xy + l_i u~_theta and

          (I_0 + J) u~_theta = d a'_theta - L . u~_xy - sum_i l_i . dM_i (a_i + g)
                               + sum_i l_i . f_fric,i - tau_ext,

    d = I_0 - I^0, |dM_i| <= eps_a M_i, |l_i . dM_i l_i| <= eps_a l_i^T M_i
    l_i. On the sliding surface |alpha_pd| <= A (the theta TIRT's largest
    acceleration), |u_theta| <= ut + eta, |a'_theta| <= A + eta + ut, and
    the fixed point is the max over I_0 and J (J over the visited
    orientations, the contact offsets and the admitted arms:
    arm_rotational_inertia_range) of

        paper:      [|d| A + eps_a J A_arm + |d + J| eta + T + J Delta + X] / (I_0 + J - |d + J|)
        augmented:  [(|d| + eps_a J)(A + eta) + T + X] / (I_0 + J - |d| - eps_a J)

    with X the translation's, the weight errors' and friction's moments
    (_CouplingTerms.theta_extra). Each ratio is linear-fractional in (I_0,
    J) on the pieces cut by d = 0 and d + J = 0: its max is at a vertex
    (_theta_candidates). The denominator is I^0 (paper, where d + J >= 0)
    or about I_0 + J (augmented): the augmented object divides its
    perturbation by the box's and the arms' whole inertia.

    Left out: centripetal terms (thetad^2 l_i; turn_ramp's |thetad| <=
    0.053 rad/s gives 3e-4 m/s^2 at the fingertips), the lever's change
    with penetration, a grasp that is not rigid (the first milliseconds
    after a step of f_d), and the follower's fingertip error beyond the
    leader's estimate (its PD on its own joints)."""
    extra = terms.theta_extra(b)
    return max(0.0, *((num + extra) / den for num, den in _theta_candidates(scenario, masses, terms)))


def _denominators(scenario, masses, terms) -> np.ndarray:
    """The smallest effective denominator of each axis's bound [x, y,
    theta] over the admitted plants (_CouplingTerms.loop_gain)."""
    xy = [min(den for _, den in c) for c in _xy_candidates(scenario, masses, terms)]
    return np.r_[xy, min(den for _, den in _theta_candidates(scenario, masses, terms))]
