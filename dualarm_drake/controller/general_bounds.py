"""The bound ut_ub (eq 92) and the grasp margins for arms whose J_i, H_i and
g_i depend on q (revolute arms), over the configurations the path takes
them through; the augmented object's law (controller.augmented_object).

Derivation (docs/theory.md §12). Arm i's model is s_i times the truth (every
mass and inertia; |s_i - 1| <= eps_a = uncertainty.arm_mass_error). Its
law (arm_actuation.general_arm_feedforward) commands the box's a' at its
fingertip, tau_i = s_i [H J^-1 (a' - Jd qd) + C qd + g] + J_c^T f_di, and
the truth H qdd + C qd + g = tau - J_c^T f_arm,i with qdd = J^-1 (xdd -
Jd qd) (a rigid grasp of a box that cannot turn) gives

    f_arm,i = f_di + (s_i - 1) Phi_i(a') - M_c,i (xdd - a'),
    Phi_i(a) = M_c,i a + phi_i,   M_c,i = J_c^-T H J^-1,
    phi_i = J_c^-T (C qd + g - H J^-1 Jd qd),

all at the true masses. The box's m0 (xdd + g) = sum_i f_arm,i + f_ext with
f_d0 + f_d1 = m^0 (a' + g) and xdd = a' - u~ (eq 82):

    (m0 I + M_c) u~ = d (a' + g) - sum_i (s_i - 1) Phi_i(a') - f_ext,   M_c = sum_i M_c,i

so per axis, with P = (m0 I + M_c)^-1 and |a'_l| <= A_l + eta_l + ut_l on the
sliding surface (A the TIRT's largest acceleration):

    |u~_j| <= sum_k |P_jk| [|d| (|a'_k| + g_k) + eps_a sum_i (sum_l |M_c,i,kl| |a'_l| + |phi_i,k|) + F_k]

linear in ut: ut_ub is its least fixed point, taken at the worst of the
path's configurations (grasp_pose.path_samples), the joint rates of the
fingertip velocities at the corners of the TIRT's largest speeds, the box
masses and arm scales at the ends and the middle of their bands. For the
paper's arms (J constant, J_c = J, phi_i = M_i (0, g)) this is the
x, y bound of uncertainty._xy_candidates, axis by axis.
"""

from __future__ import annotations

import itertools
import typing

import numpy as np

from dualarm_drake.controller.uncertainty import (arm_turn_terms, max_tirt_acceleration,
                                                   max_tirt_speed)
from dualarm_drake.controller.laws.grasp_matrix import face_frames
from dualarm_drake.scenario.validation import ScenarioError


class ArmTerms(typing.NamedTuple):
    """One arm at one configuration and joint rate, at its model's masses
    (divide by s for a truth of scale s): M_c = (J H^-1 J_c^T)^-1 and phi =
    M_c (J H^-1 (C qd + g) - Jd qd) (module docstring: J_c^-T H J^-1 and
    J_c^-T (C qd + g - H J^-1 Jd qd) for 2 joints; for 3 the same with the
    dynamically consistent inverse, whose posture torques move no
    fingertip), and M_c J H^-1 (J_c^-T for 2 joints), a joint torque's
    force at the contact."""

    M_c: np.ndarray
    phi: np.ndarray
    JcinvT: np.ndarray


def arm_terms(arm, q, qd, theta=0.0) -> ArmTerms:
    """ArmTerms of an ArmDesign ``arm`` (its controller-plant model) at q,
    qd, on the faces of a box turned by theta."""
    kin, model = arm.kinematics, arm.model
    J = np.asarray(kin.jacobian(q), float)
    Jc = np.asarray(kin.contact_jacobian(q, float(theta)), float)
    H = model.mass_matrix(q)
    HinvJ = np.linalg.solve(H, J.T).T                  # J H^-1
    M_c = np.linalg.inv(HinvJ @ Jc.T)                  # (J H^-1 J_c^T)^-1
    phi = M_c @ (HinvJ @ (model.bias(q, qd) + model.gravity(q)) - kin.jdot_qdot(q, qd))
    # a joint torque's force at the contact, M_c J H^-1 (J_c^-T for 2
    # joints): how the dynamics map joint friction onto the box
    return ArmTerms(M_c, phi, M_c @ HinvJ)


def _samples(scenario, arms):
    """Per path sample: (theta, each arm's ArmTerms) at the joint rates of
    the fingertip velocities (+-V_x, +-V_y), V the TIRT's largest speeds,
    on the faces of the box turned by the path's theta there."""
    V = max_tirt_speed(scenario)
    corners = [np.array([sx * V[0], sy * V[1]]) for sx in (-1, 1) for sy in (-1, 1)]
    out = []
    for theta, qs in zip(arms[0].path_thetas, zip(*(a.path_configurations for a in arms))):
        for v in corners:
            # (the least-norm joint rates of a redundant arm: pinv)
            out.append((theta, tuple(arm_terms(a, q, np.linalg.pinv(
                np.asarray(a.kinematics.jacobian(q), float)) @ v, theta)
                for a, q in zip(arms, qs))))
    return out


def general_u_tilde_bound(scenario, arms) -> np.ndarray:
    """ut_ub [x, y] (module docstring) for arms whose J depends on q, with
    the augmented object's law. Refuses (ScenarioError, one line) a
    declared uncertainty whose fixed point does not exist."""
    if not scenario.controller.augmented_object:
        raise ScenarioError("controller.augmented_object = False: must be true for a computed "
                            "ut_ub with revolute arms (the bound is derived for arms commanded "
                            "the box's acceleration), or give controller.u_tilde_ub")
    u = scenario.uncertainty
    eps0, eps_a = u.object_mass_error, u.arm_mass_error
    m_model = scenario.model_object_mass()
    A = max_tirt_acceleration(scenario)[:2]
    eta = np.asarray(scenario.controller.eta, float)
    g = np.array([0.0, scenario.plant.gravity])
    F = np.asarray(u.disturbance_force, float)
    fric = u.joint_friction
    masses = (m_model / (1 + eps0), m_model, m_model / (1 - eps0))
    scales = (1 - eps_a, 1.0, 1 + eps_a)
    base, gain = np.zeros(2), np.zeros((2, 2))
    rows = []
    for _, terms in _samples(scenario, arms):
        for m0, *s in itertools.product(masses, *[scales] * len(arms)):
            d = m0 - m_model
            # the truth: the model's masses over s_i
            M_c = sum(t.M_c / si for t, si in zip(terms, s))
            P = np.abs(np.linalg.inv(m0 * np.eye(2) + M_c))
            Mabs = sum(np.abs(t.M_c) / si for t, si in zip(terms, s))
            phi = sum(np.abs(t.phi) / si for t, si in zip(terms, s))
            fr = sum(np.abs(t.JcinvT).sum(axis=1) for t in terms) * fric
            c = P @ (abs(d) * (A + eta + g) + eps_a * (Mabs @ (A + eta) + phi) + F + fr)
            K = P @ (abs(d) * np.eye(2) + eps_a * Mabs)
            rows.append((c, K))
            base, gain = np.maximum(base, c), np.maximum(gain, K)
    if max(abs(np.linalg.eigvals(gain))) >= 1.0:
        raise ScenarioError("uncertainty: no ut_ub bounds u~ for the declared errors on these "
                            "arms (the fixed point's gain reaches "
                            f"{max(abs(np.linalg.eigvals(gain))):.3g} >= 1); declare smaller "
                            "bounds or give controller.u_tilde_ub")
    b = np.zeros(2)
    for _ in range(10000):
        new = np.max([c + K @ b for c, K in rows], axis=0)
        if np.all(np.abs(new - b) <= 1e-14 * np.maximum(1.0, new)):
            return new
        b = new
    return b


def general_face_margin(scenario, arms, frame, u_tilde_ub, u_tilde_ub_theta=0.0) -> np.ndarray:
    """[m_0, m_1] of face direction ``frame`` (uncertainty.face_margin's)
    for arms whose J depends on q, with the augmented object's law: arm i
    puts f_arm,i - f_di = -M_c,i (xdd - a') + (s_i - 1) Phi_i(a') (module
    docstring), a' - xdd = u~, so along v:

        margin_i = max [sum_l |(v^T M_c,i)_l| ut_l + eps_a (sum_l |(v^T M_c,i)_l| |a'_l|
                        + |v . phi_i|) + f_fric sum_l |(v^T J_c^-T)_l|]

    at the heaviest admitted arm (s_i = 1 - eps_a), over the path's
    configurations and joint rates, in the frames of the faces turned by
    the path's theta there; on a box free to turn also the arm's inertia
    resisting the turn and its model error there, (w/2) |v . M_c,i t|
    (ut_theta + eps_a alpha), alpha the turn's acceleration (A_theta +
    eta_theta + ut_theta for the augmented object, A_arm for the paper's
    law; contacts at the faces' centres). With the paper's arm law the same is taken (its a_pd
    - xdd = u + u~ is u~ itself in mode off)."""
    u = scenario.uncertainty
    eps_a, fric = u.arm_mass_error, u.joint_friction
    ub = np.asarray(u_tilde_ub, float)[:2]
    A = max_tirt_acceleration(scenario)[:2]
    eta = np.asarray(scenario.controller.eta, float)
    a = A + eta + ub if scenario.controller.augmented_object else A
    # the turn's model error through the lever (a box free to turn)
    from_turn = (max_tirt_acceleration(scenario)[2] + scenario.controller.orientation.eta
                 + u_tilde_ub_theta if scenario.controller.augmented_object
                 else arm_turn_terms(scenario)[0]) if u_tilde_ub_theta else 0.0
    heaviest = 1.0 / (1.0 - eps_a)
    half_w = 0.5 * scenario.object.size[0]
    out = np.zeros(len(arms))
    for theta, terms in _samples(scenario, arms):
        frames = face_frames(float(theta))
        v, tangent = np.asarray(frames[frame], float), np.asarray(frames[2], float)
        for i, t in enumerate(terms):
            vM = np.abs(v @ t.M_c) * heaviest
            margin = (vM @ ub + eps_a * (vM @ a + abs(v @ t.phi) * heaviest)
                      + fric * np.abs(v @ t.JcinvT).sum()
                      + half_w * abs(v @ t.M_c @ tangent) * heaviest
                      * (u_tilde_ub_theta + eps_a * from_turn))
            out[i] = max(out[i], margin)
    return out
