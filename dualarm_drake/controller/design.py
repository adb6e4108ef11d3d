"""The controller design a scenario implies: everything derived once, in
pure functions, before anything is wired, from what a robot would know:
the scenario, the controller plant (the arms' own model,
robot/controller_plant.py) and the station's measured state at t = 0.

    scenario --static_hold()--> the initial squeeze (the station starts pressing it)
    scenario + InitialMeasurement --design_controller()--> ControllerDesign
                                  --make_controller()--> the controller Diagram
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np

from dualarm_drake.controller.distribution.energy_qp import Distribution, EnergyQP, GraspLimits
from dualarm_drake.controller.laws.reference import PiecewiseLinearPath
from dualarm_drake.controller.uncertainty import (model_object_inertia, normal_margin,
                                                  tangential_margin, u_tilde_bounds)
from dualarm_drake.controller.arm_design import ArmDesign, arm_designs
from dualarm_drake.controller.general_bounds import general_face_margin, general_u_tilde_bound
from dualarm_drake.robot.description import ARMS
from dualarm_drake.robot.grasp_pose import check_path, check_reach, path_points, rolling_radius
from dualarm_drake.robot.joint_limits import JointLimits, arm_joint_limits
from dualarm_drake.robot.planar_chain import _wrap
from dualarm_drake.scenario.config import Scenario
from dualarm_drake.scenario.validation import ScenarioError


@dataclasses.dataclass(frozen=True)
class InitialMeasurement:
    """What the robot measures at t = 0, before the run: the station's
    measured ports (station/station.py), read once.

    Args:
        arm_states: each arm's [q; qd] (arm{i}.state_measured).
        box_pose: [x, y, theta, xd, yd, thetad] (box.pose_measured).
    """

    arm_states: typing.Tuple[np.ndarray, ...]
    box_pose: np.ndarray


@dataclasses.dataclass(frozen=True)
class ControllerDesign:
    """The derived parameters of one scenario's controller.

    Args:
        control_period: T, the controllers' period [s].
        model_object_mass: m^0, the box mass the controller believes in.
        model_object_inertia: I^0, the box's inertia about z the controller
            believes in: Scenario.object_inertia() scaled by m^0 / m0
            (uncertainty.model_object_inertia).
        gravity: g [m/s^2].
        rotation_free: the box can turn (object.rotation = free).
        moment_balance: the distributor balances the moment too.
        gains: the per-axis gains [x, y, theta] of the TIRT, the object law
            and the sliding controller: kp, kv, B, C, eta, omega_max.
        path: the reference path x_r(t).
        u_tilde_ub: ut_ub per axis [x, y, theta] (eq 92), as given or
            computed from the uncertainty bounds (uncertainty.py).
        limits: the distributor's grasp margins (GraspLimits).
        arms: each arm's ArmDesign, from the controller plant.
        f_static: the distribution of the box at rest, [f_d0; f_d1]: the
            initial squeeze, and the distributor's "previous step" at t = 0.
        static_side: the active set of that distribution.
        initial_normal_forces: the fingertips' normal forces at t = 0 [N],
            the squeeze the station starts pressing.
        grasp_offsets: d_i = box centre - fingertip centre at t = 0, the
            measured box pose's and the arms' kinematics at the measured
            joints.
        fingertip_radii: (r_0, r_1) [m].
        rolls: how far each fingertip centre moves along its face per
            radian the box turns, rolling without slip: (+r_0, -r_1) for a
            free box, (0, 0) locked (arm_actuation.rolling_offset).
        paper_g: the g_i the cost uses instead of tau'_i
            (distributor.paper_tau_prime), or None.
        measurement_delay: how far the measured ports lag the path and
            the TIRT the controller compares them with [s]: the control
            period where it is longer than the plant step (the station
            holds its readings: over (t_k, t_(k+1)] the state of t_k), else
            0; the controller predicts its measurements by it
            (controller.measurement_predictor).
        tip_rolls: for arms whose fingertip turns with its link (revolute
            arms), how far its centre moves along the face per radian it
            turns, rolling without slip: -(+r_0), -(-r_1) as rolls, (0, 0)
            for the paper's (their fingertips never turn).
        tip_angles0: those fingertips' directions at t = 0 (the measured
            joints).
        postures: each 3-joint arm's (psi_0, Kp_n, Kv_n), the posture held
            in J's null space: the last link at psi_0 from the normal of
            the face (turned by theta_r) into the box (postures); None for
            the others.
        augmented: how the arms are commanded (augmented_arms): None for
            the paper's arm law (eq 31), else the augmented object's
            ("locked", or the orientation law's (kp_o, kv_o) for a box free
            to turn).
        joint_limits: each arm's JointLimits (the scenario's, or its model
            file's), which the distributor's effort rows and the checks
            before the run read.
    """

    control_period: float
    model_object_mass: float
    model_object_inertia: float
    gravity: float
    rotation_free: bool
    moment_balance: bool
    gains: typing.Dict[str, np.ndarray]
    path: PiecewiseLinearPath
    u_tilde_ub: np.ndarray
    limits: GraspLimits
    arms: typing.Tuple[ArmDesign, ...]
    f_static: np.ndarray
    static_side: np.ndarray
    initial_normal_forces: typing.Tuple[float, float]
    grasp_offsets: typing.Tuple[np.ndarray, np.ndarray]
    fingertip_radii: typing.Tuple[float, float]
    rolls: typing.Tuple[float, float]
    paper_g: typing.Optional[typing.List[np.ndarray]]
    measurement_delay: float = 0.0
    augmented: typing.Any = None
    tip_rolls: typing.Tuple[float, float] = (0.0, 0.0)
    tip_angles0: typing.Tuple[float, float] = (0.0, 0.0)
    postures: typing.Tuple[typing.Any, typing.Any] = (None, None)
    joint_limits: typing.Tuple[JointLimits, ...] = ()

    @property
    def held_between_instants(self) -> bool:
        """The station reads the controller's outputs between its instants
        (a plant step shorter than the control period, the case of a
        measurement_delay): the reference is then held over each period
        too (ReferenceTrajectory), so that every output is constant
        between instants."""
        return self.measurement_delay > 0.0

    @property
    def kinematics(self):
        """Each arm's LinearKinematics."""
        return tuple(a.kinematics for a in self.arms)


def u_tilde_ub(scenario: Scenario, arms=None) -> np.ndarray:
    """ut_ub [x, y, theta] as given, or computed from the uncertainty bounds
    where the scenario leaves it null (arms: the arms' ArmDesigns,
    arm_designs when not given): uncertainty.u_tilde_bounds for the
    paper's arms, general_bounds.general_u_tilde_bound (x, y) for arms
    whose J depends on q."""
    arms = arm_designs(scenario) if arms is None else arms
    if all(a.linear for a in arms):
        return u_tilde_bounds(scenario, tuple(a.task_mass for a in arms))
    k = scenario.controller
    xy = (general_u_tilde_bound(scenario, arms) if k.u_tilde_ub is None
          else np.asarray(k.u_tilde_ub, float))
    # (a box that cannot turn: its theta bound is not read)
    return np.r_[xy, 0.0 if k.orientation.u_tilde_ub is None else k.orientation.u_tilde_ub]


def axis_gains(scenario: Scenario) -> typing.Dict[str, np.ndarray]:
    """kp, kv, B, C, eta, omega_max per axis [x, y, theta]."""
    k, o = scenario.controller, scenario.controller.orientation
    return {key: np.r_[np.asarray(getattr(k, key), float), float(getattr(o, key))]
            for key in ("kp", "kv", "B", "C", "eta", "omega_max")}


def grasp_limits(scenario: Scenario, u_ub, arms=None) -> GraspLimits:
    """The distributor's grasp margins, given ut_ub (arms: the arms'
    ArmDesigns; arm_designs when not given): uncertainty.tangential_margin
    and normal_margin for the paper's arms, general_bounds.
    general_face_margin over the path's configurations for arms whose J
    depends on q."""
    arms = arm_designs(scenario) if arms is None else arms
    d = scenario.distributor
    efforts = None
    joint_limits = [arm_joint_limits(scenario, name, a.kinematics) for name, a in zip(ARMS, arms)]
    if any(e is not None for lim in joint_limits for e in lim.effort):
        # a joint without a limit: its effort row unbounded (an infinite
        # bound, which every solver reads as no row)
        efforts = [b for lim in joint_limits for b in lim.effort_row_bounds()]
    masses = tuple(a.task_mass for a in arms)
    linear = all(a.linear for a in arms)
    theta_ub = float(u_ub[2]) if scenario.object.rotation == "free" else 0.0
    margin = (d.tangential_margin if d.tangential_margin is not None
              else tangential_margin(scenario, masses, u_ub[:2], u_ub[2]) if linear
              else general_face_margin(scenario, arms, 2, u_ub, theta_ub))
    normal = (d.normal_margin if d.normal_margin is not None
              else normal_margin(scenario, u_ub[:2], masses, u_ub[2]) if linear
              else general_face_margin(scenario, arms, 0, u_ub, theta_ub))
    return GraspLimits(mu=scenario.controller_mu(),
                       tangential_margin=tuple(float(m) for m in margin),
                       normal_margin=tuple(float(m) for m in normal),
                       friction_safety_factor=d.friction_safety_factor,
                       min_normal_force=d.min_normal_force,
                       friction_constraints=d.friction_constraints,
                       effort_limits=efforts)


def make_energy_qp(scenario: Scenario, limits: typing.Optional[GraspLimits] = None,
                   arms: typing.Optional[typing.Sequence[ArmDesign]] = None) -> EnergyQP:
    """The scenario's distributor QP (limits: its grasp margins, computed
    when not given; arms: the arms' designs, whose J_i set the energy's
    Hessian blockdiag(J_i J_i^T) and the effort rows)."""
    arms = arm_designs(scenario) if arms is None else arms
    if limits is None:
        limits = grasp_limits(scenario, u_tilde_ub(scenario, arms), arms)
    return EnergyQP(limits, tuple(a.J for a in arms), solver=scenario.distributor.solver,
                    kkt_tolerance=scenario.distributor.kkt_tolerance,
                    moment_balance=scenario.moment_balance(),
                    varying_jacobians=not all(a.linear for a in arms))


def static_hold(scenario: Scenario, qp: typing.Optional[EnergyQP] = None,
                arms: typing.Optional[typing.Sequence[ArmDesign]] = None) -> Distribution:
    """The distributor's answer for the box at rest: the initial squeeze
    (f_d = m^0 g up, each arm's tau'_i = g_i of its model)."""
    arms = arm_designs(scenario) if arms is None else arms
    qp = make_energy_qp(scenario, arms=arms) if qp is None else qp
    f_d = np.array([0.0, scenario.model_object_mass() * scenario.plant.gravity])
    return _solve_hold(qp, f_d, np.concatenate([a.g for a in arms]))


def _solve_hold(qp: EnergyQP, f_d, g, **kwargs) -> Distribution:
    """qp.solve of a hold at rest, the solver's own failure (numbers it
    cannot take, 1e308 N) refused in one line."""
    try:
        return qp.solve(f_d, g, **kwargs)
    except RuntimeError as e:
        raise ScenarioError(
            "object.mass, contact.mu, distributor.min_normal_force, normal_margin, "
            "tangential_margin and controller.u_tilde_ub: must give the static hold a split the "
            f"load distributor's QP can solve ({str(e).splitlines()[0]})") from None


def normal_forces(distribution: Distribution) -> typing.Tuple[float, float]:
    """Each fingertip's normal force n_i . f_di of a level box's
    distribution (f_d0x and -f_d1x), 0 where it pulls."""
    f = np.asarray(distribution.f, float)
    return (max(f[0], 0.0), max(-f[2], 0.0))


def design_controller(scenario: Scenario, initial: InitialMeasurement,
                      arms: typing.Optional[typing.Sequence[ArmDesign]] = None) -> ControllerDesign:
    """Everything make_controller needs, from the scenario, the controller
    plant (``arms``: the arms' designs off it, made when not given) and the
    measured state at t = 0 (``initial``): the grasp offsets d_i from the
    measured fingertips (the arms' kinematics at the measured joints) and
    the measured box pose. Refuses, in one line (ScenarioError), a path
    outside the arms' reach and effort limits too low to hold the box at
    rest."""
    s = scenario
    arms = tuple(arm_designs(s, q0=[x[:len(x) // 2] for x in initial.arm_states])
                 if arms is None else arms)
    kin = tuple(a.kinematics for a in arms)
    check_reach(s, kin, "object.initial_position", list(initial.box_pose[:2]))
    check_path(s, kin)
    u_ub = u_tilde_ub(s, arms)
    limits = grasp_limits(s, u_ub, arms)
    joint_limits = tuple(arm_joint_limits(s, name, k) for name, k in zip(ARMS, kin))
    static = static_hold(s, make_energy_qp(s, limits, arms), arms)
    limited = limits.effort_limits is not None
    if not static.feasible:
        # A grasp that cannot hold the box at rest is a setting, found
        # before the run: effort limits too low, or too little friction.
        if limited and static_hold(s, make_energy_qp(
                s, dataclasses.replace(limits, effort_limits=None), arms), arms).feasible:
            g = np.concatenate([a.g for a in arms])
            raise ScenarioError(effort_refusal(joint_limits, "at rest", *effort_need(
                s, limits, arms, g, [a.J for a in arms])))
        key = "contact.controller_mu" if s.contact.controller_mu is not None else "contact.mu"
        raise ScenarioError(
            f"{key} = {s.controller_mu()!r}: must let friction hold the box at rest (no split of "
            f"its weight {s.model_object_mass() * s.plant.gravity:g} N meets the friction cones "
            f"mu / {s.distributor.friction_safety_factor:g} and the grasp's margins at any "
            "squeeze)")
    if limited and not all(a.linear for a in arms):
        check_efforts_along_path(s, limits, arms, joint_limits)
    check_joint_speeds(s, arms, joint_limits)
    # A controller slower than the plant: the station holds its readings
    # and reads the actuation between the controller's instants.
    slower = abs(s.control_period() - s.plant.time_step) > 1e-12
    box0 = np.asarray(initial.box_pose[:2], float)
    tips0 = tuple(k.fingertip(np.asarray(x[:len(x) // 2], float))
                  for k, x in zip(kin, initial.arm_states))
    return ControllerDesign(
        control_period=s.control_period(), model_object_mass=s.model_object_mass(),
        model_object_inertia=model_object_inertia(s),
        gravity=s.plant.gravity, rotation_free=s.object.rotation == "free",
        moment_balance=s.moment_balance(), gains=axis_gains(s),
        path=PiecewiseLinearPath.from_config(s.reference), u_tilde_ub=u_ub, limits=limits,
        arms=arms, f_static=np.asarray(static.f, float), static_side=np.asarray(static.side),
        initial_normal_forces=normal_forces(static),
        grasp_offsets=tuple(box0 - tip for tip in tips0),
        fingertip_radii=(s.arm0.fingertip_radius, s.arm1.fingertip_radius),
        rolls=((s.arm0.fingertip_radius, -s.arm1.fingertip_radius)
               if s.object.rotation == "free" else (0.0, 0.0)),
        paper_g=[a.g for a in arms] if s.distributor.paper_tau_prime else None,
        measurement_delay=s.control_period() if slower else 0.0,
        augmented=augmented_arms(s),
        tip_rolls=tip_rolls(s, kin, tuple(box0 - tip for tip in tips0)),
        tip_angles0=tuple(0.0 if k.linear else float(k.tip_angle(x[:k.num_joints]))
                          for k, x in zip(kin, initial.arm_states)),
        postures=tuple(postures(s, kin, initial.arm_states)), joint_limits=joint_limits)


def effort_need(scenario: Scenario, limits, arms, g, jacobians, grasp=None):
    """(j, k e_j): what the hold of the box's weight m^0 g needs of effort
    limits e too low for it, the arms' joint forces tau_act = g_i + J_c,i^T
    f_di: k > 1 the least common factor of every limit at which a split
    meeting the grasp's rows exists (bisected, to 1e-6, between 1 and the
    factor the split without effort rows takes), j the joint (of the four
    effort rows) whose |tau_act| reaches k e_j there. ``jacobians``: each
    arm's J_c (2 x 2); ``grasp``: energy_qp's, for a pose along the
    path."""
    bounds = np.asarray(limits.effort_limits, float)
    f_d = np.array([0.0, scenario.model_object_mass() * scenario.plant.gravity])
    flat = None if grasp is None else np.concatenate([np.ravel(J) for J in jacobians])

    def hold(k):
        scaled = None if k is None else [float(b) * k for b in bounds]
        qp = make_energy_qp(scenario, dataclasses.replace(limits, effort_limits=scaled), arms)
        return _solve_hold(qp, f_d, g, jacobians=flat, grasp=grasp)

    def ratios(distribution):
        f = np.asarray(distribution.f, float)
        tau = np.asarray(g, float) + np.concatenate([np.asarray(J, float).T @ f[2 * i:2 * i + 2]
                                                     for i, J in enumerate(jacobians)])
        return np.abs(tau) / bounds

    lo, hi = 1.0, max(1.0, float(np.max(ratios(hold(None)))))
    while hi - lo > 1e-6 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if hold(mid).feasible else (mid, hi)
    j = int(np.argmax(ratios(hold(hi))))
    return j, hi * float(bounds[j])


def effort_refusal(joint_limits, where: str, j, need, at=None) -> str:
    """The one line that refuses effort limits too low for a hold
    (effort_need's j, need): the scenario's arm_i.effort_limit in the
    form the other fields are refused in, or the model file's limit, by
    its joint."""
    name, lim = ARMS[j // 2], joint_limits[j // 2]
    unit = "N" if lim.unit == "m" else "N m"
    when = "" if at is None else f"at t = {at:.3f} s "
    if lim.scenario_effort:
        given = [other.effort_label(ARMS[i], 0) for i, other in enumerate(joint_limits)
                 if other.scenario_effort]
        return (f"{', '.join(given)}: must let the arms hold the box {where} ({when}no split of "
                f"its weight meets the grasp's rows within them: {name} joint {j % 2 + 1} needs "
                f"{need:.3g} {unit})")
    return (f"{lim.effort_label(name, j % 2)}: too low to hold the box {where} ({when}no "
            f"split of its weight meets the grasp's rows within the limits: the joint needs "
            f"{need:.3g} {unit})")


def check_joint_speeds(scenario: Scenario, arms, joint_limits) -> None:
    """Arms whose model file gives their joints velocity limits (no plant
    enforces them): the joint rates the reference path asks, the
    configurations along it (ArmDesign.path_configurations at
    path_points, PATH_SPACING apart) differenced in time, within them;
    else ScenarioError naming the segment, the joint and the file (one
    line). (The start's step to the first waypoint is the TIRT's, not the
    path's, and is left out.)"""
    points = path_points(scenario)
    r = scenario.reference
    for name, arm, lim in zip(ARMS, arms, joint_limits):
        qs = arm.path_configurations
        if arm.linear or not any(lim.velocity) or len(qs) != len(points):
            continue
        t_end = np.cumsum(r.segment_durations) + r.start_time
        for k in range(2, len(points)):
            dt = points[k][0] - points[k - 1][0]
            if dt <= 0.0:
                continue
            for j, v in enumerate(lim.velocity):
                rate = _wrap(float(qs[k][j] - qs[k - 1][j])) / dt
                if v is not None and not v[0] <= rate <= v[1]:
                    seg = int(np.searchsorted(t_end, points[k][0] - 1e-12))
                    raise ScenarioError(
                        f"reference.segment_durations[{seg}] = {r.segment_durations[seg]!r}: "
                        f"must let {name}'s joints follow the path within their velocity "
                        f"limits (at t = {points[k][0]:.3f} s joint '{lim.names[j]}' would "
                        f"turn at {rate:.3g} rad/s, beyond [{v[0]:g}, {v[1]:g}] rad/s from "
                        f"{lim.velocity_source})")


def check_efforts_along_path(scenario: Scenario, limits, arms, joint_limits) -> None:
    """Arms whose J and g depend on q: the box held at rest at each of the
    path's sampled poses (ArmDesign.path_configurations), its weight split
    within the effort limits, where a split exists without them; else
    ScenarioError naming the limits, the time along the path and what the
    hold needs there (effort_refusal, one line)."""
    qp = make_energy_qp(scenario, limits, arms)
    free = make_energy_qp(scenario, dataclasses.replace(limits, effort_limits=None), arms)
    f_d = np.array([0.0, scenario.model_object_mass() * scenario.plant.gravity])
    half = 0.5 * scenario.object.size[0]
    # (check_path has refused a path that leaves an arm's reach: every
    # sample is a configuration)
    for (t, _, theta), qs in zip(path_points(scenario),
                                 zip(*(a.path_configurations for a in arms))):
        J = np.concatenate([np.ravel(a.kinematics.contact_jacobian(q, theta))
                            for a, q in zip(arms, qs)])
        g = np.concatenate([a.model.gravity(q) for a, q in zip(arms, qs)])
        n = (half * math.cos(theta), half * math.sin(theta))
        grasp = (-n[0], -n[1], n[0], n[1], theta)   # contacts at the faces' centres
        if not qp.solve(f_d, g, jacobians=J, grasp=grasp).feasible and free.solve(
                f_d, g, jacobians=J, grasp=grasp).feasible:
            jacobians = [a.kinematics.contact_jacobian(q, theta) for a, q in zip(arms, qs)]
            raise ScenarioError(effort_refusal(joint_limits, "along the path", *effort_need(
                scenario, limits, arms, g, jacobians, grasp), at=t))


def postures(scenario: Scenario, kinematics, arm_states):
    """ControllerDesign.postures: each 3-joint arm's (psi_0, Kp_n, Kv_n),
    psi_0 its last link's direction relative to its face's normal into the
    box (0 for arm 0, pi for arm 1 on a level box)."""
    for i, (name, k) in enumerate(zip(ARMS, kinematics)):
        a = getattr(scenario, name)
        if k.linear or k.num_joints != 3:
            yield None
            continue
        yield (0.0 if i == 0 else math.pi, float(a.posture_kp), float(a.posture_kv))


def tip_rolls(scenario: Scenario, kinematics, grasp_offsets) -> typing.Tuple[float, float]:
    """ControllerDesign.tip_rolls: for a fingertip that turns with its link,
    +rho_0 (arm 0) and -rho_1 (arm 1), rho_i its rolling radius
    (grasp_pose.rolling_radius) read off the measured grasp offsets d_i; 0
    for the paper's arms."""
    return tuple(0.0 if k.linear else (1.0 if i == 0 else -1.0) * rolling_radius(scenario, i, d[0])
                 for i, (k, d) in enumerate(zip(kinematics, grasp_offsets)))


def augmented_arms(scenario: Scenario):
    """How the arms are commanded (ArmActuation's ``augmented``): None for
    the paper's arm law, "locked" for the augmented object on a box that
    cannot turn, the orientation law's (kp_o, kv_o) on one free to turn."""
    if not scenario.controller.augmented_object:
        return None
    if scenario.object.rotation != "free":
        return "locked"
    o = scenario.controller.orientation
    return (float(o.kp), float(o.kv))
