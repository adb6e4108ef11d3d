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
                                                  tangential_margin, u_tilde_bound,
                                                  u_tilde_bound_theta)
from dualarm_drake.robot.arm_model import ArmModel, LinearKinematics
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.robot.description import ARMS
from dualarm_drake.robot.grasp_pose import check_reach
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
class ArmDesign:
    """One arm as the controller models it (section 4), from the controller
    plant: the paper's prismatic arm, whose kinematics are linear.

    Args:
        model: the ArmModel on the controller plant.
        kinematics: p(q) = J q + b (LinearKinematics).
        H: the mass matrix H_i (eq 29), constant for this arm.
        g: the gravity forces g_i (eq 29), constant for this arm.
        task_mass: M_i = (J H^-1 J^T)^-1, the fingertip's apparent mass.
    """

    model: ArmModel
    kinematics: LinearKinematics
    H: np.ndarray
    g: np.ndarray
    task_mass: np.ndarray

    @property
    def J(self) -> np.ndarray:
        return self.kinematics.J

    @property
    def base(self) -> np.ndarray:
        return self.kinematics.b


def arm_designs(scenario: Scenario) -> typing.Tuple[ArmDesign, ...]:
    """Each arm's ArmDesign on a controller plant of the scenario. The laws
    as built here need an arm whose fingertip moves linearly in its joints
    (the paper's arms); another is refused in one line."""
    out = []
    for name, arm in zip(ARMS, controller_arm_models(scenario)):
        try:
            kin = arm.linear_kinematics()
        except ValueError as e:
            raise ScenarioError(f"{name}: must be an arm of prismatic joints ({e})") from None
        q = np.zeros(arm.num_joints)
        H, g = arm.mass_matrix(q), arm.gravity(q)
        for other in (np.linspace(0.3, 0.7, arm.num_joints), -np.linspace(1.1, 0.2, arm.num_joints)):
            if not (np.allclose(arm.mass_matrix(other), H, rtol=1e-12, atol=1e-12)
                    and np.allclose(arm.gravity(other), g, rtol=1e-12, atol=1e-12)):
                raise ScenarioError(f"{name}: must be an arm whose H and g do not depend on q "
                                    "(the laws as built here hold them constant)")
        if not np.array_equal(np.abs(kin.J) @ np.abs(kin.J).T, np.eye(2)) or \
                not np.all(np.isin(kin.J, (-1.0, 0.0, 1.0))):
            # the bounds of controller/uncertainty.py map each joint onto one
            # task axis (joint friction, weight along y)
            raise ScenarioError(f"{name}: must be an arm whose joints each move the fingertip "
                                "along one world axis (J a signed permutation), as the paper's")
        out.append(ArmDesign(model=arm, kinematics=kin, H=H, g=g, task_mass=kin.task_mass(H)))
    return tuple(out)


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
        box0: the box centre at t = 0, as measured.
        tips0: the fingertip centres at t = 0, from the measured joints
            (the arms' kinematics).
        grasp_offsets: d_i = box centre - fingertip centre at t = 0.
        fingertip_radii: (r_0, r_1) [m].
        rolls: how far each fingertip centre moves along its face per
            radian the box turns, rolling without slip: (+r_0, -r_1) for a
            free box, (0, 0) locked (arm_actuation.rolling_offset).
        paper_g: the g_i the cost uses instead of tau'_i
            (distributor.paper_tau_prime), or None.
        measurement_delay: how late the measured ports are [s]: the
            control period where it is longer than the plant step (the
            station holds its readings, at t_k those of t_(k-1)), else 0;
            the controller predicts its measurements by it
            (controller.measurement_predictor).
        held_between_instants: the station reads the controller's outputs
            between its instants (a plant step shorter than the control
            period): the reference is then held over each period too
            (ReferenceTrajectory), so that every output is constant
            between instants.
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
    box0: np.ndarray
    tips0: typing.Tuple[np.ndarray, np.ndarray]
    grasp_offsets: typing.Tuple[np.ndarray, np.ndarray]
    fingertip_radii: typing.Tuple[float, float]
    rolls: typing.Tuple[float, float]
    paper_g: typing.Optional[typing.List[np.ndarray]]
    measurement_delay: float = 0.0
    held_between_instants: bool = False

    @property
    def arm_models(self):
        """((H_i, g_i), ...) of each arm (eq 29)."""
        return tuple((a.H, a.g) for a in self.arms)

    @property
    def kinematics(self):
        """Each arm's LinearKinematics."""
        return tuple(a.kinematics for a in self.arms)


def u_tilde_ub(scenario: Scenario, task_masses=None) -> np.ndarray:
    """ut_ub [x, y, theta] as given, or computed from the uncertainty bounds
    (task_masses: the arms', uncertainty.arm_task_masses when not given)."""
    given = scenario.controller.u_tilde_ub
    xy = np.asarray(given if given is not None else u_tilde_bound(scenario, task_masses), float)
    theta = scenario.controller.orientation.u_tilde_ub
    if theta is None:
        theta = u_tilde_bound_theta(scenario, task_masses)
    return np.r_[xy, float(theta)]


def axis_gains(scenario: Scenario) -> typing.Dict[str, np.ndarray]:
    """kp, kv, B, C, eta, omega_max per axis [x, y, theta]."""
    k, o = scenario.controller, scenario.controller.orientation
    return {key: np.r_[np.asarray(getattr(k, key), float), float(getattr(o, key))]
            for key in ("kp", "kv", "B", "C", "eta", "omega_max")}


def grasp_limits(scenario: Scenario, u_ub, task_masses=None) -> GraspLimits:
    """The distributor's grasp margins, given ut_ub."""
    d = scenario.distributor
    efforts = None
    if scenario.arm0.effort_limit is not None or scenario.arm1.effort_limit is not None:
        # an arm without a limit: its effort rows unbounded (an infinite
        # bound, which every solver reads as no row)
        e0 = math.inf if scenario.arm0.effort_limit is None else scenario.arm0.effort_limit
        e1 = math.inf if scenario.arm1.effort_limit is None else scenario.arm1.effort_limit
        efforts = [e0, e0, e1, e1]
    margin = (d.tangential_margin if d.tangential_margin is not None
              else tangential_margin(scenario, task_masses, u_ub[:2], u_ub[2]))
    normal = (d.normal_margin if d.normal_margin is not None
              else normal_margin(scenario, u_ub[:2], task_masses))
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
        masses = tuple(a.task_mass for a in arms)
        limits = grasp_limits(scenario, u_tilde_ub(scenario, masses), masses)
    return EnergyQP(limits, tuple(a.J for a in arms), solver=scenario.distributor.solver,
                    kkt_tolerance=scenario.distributor.kkt_tolerance,
                    moment_balance=scenario.moment_balance())


def static_hold(scenario: Scenario, qp: typing.Optional[EnergyQP] = None,
                arms: typing.Optional[typing.Sequence[ArmDesign]] = None) -> Distribution:
    """The distributor's answer for the box at rest: the initial squeeze
    (f_d = m^0 g up, each arm's tau'_i = g_i of its model)."""
    arms = arm_designs(scenario) if arms is None else arms
    qp = make_energy_qp(scenario, arms=arms) if qp is None else qp
    f_d = np.array([0.0, scenario.model_object_mass() * scenario.plant.gravity])
    return qp.solve(f_d, np.concatenate([a.g for a in arms]))


def normal_forces(distribution: Distribution) -> typing.Tuple[float, float]:
    """Each fingertip's normal force n_i . f_di of a level box's
    distribution (f_d0x and -f_d1x), 0 where it pulls."""
    f = np.asarray(distribution.f, float)
    return (max(f[0], 0.0), max(-f[2], 0.0))


def design_controller(scenario: Scenario, initial: InitialMeasurement) -> ControllerDesign:
    """Everything make_controller needs, from the scenario, the controller
    plant and the measured state at t = 0 (``initial``): the grasp offsets
    d_i from the measured fingertips (the arms' kinematics at the measured
    joints) and the measured box pose. Refuses, in one line
    (ScenarioError), a path outside the arms' reach and effort limits too
    low to hold the box at rest."""
    s = scenario
    arms = arm_designs(s)
    kin = tuple(a.kinematics for a in arms)
    check_reach(s, kin, "object.initial_position", list(initial.box_pose[:2]))
    for i, w in enumerate(s.reference.waypoints):
        check_reach(s, kin, f"reference.waypoints[{i}]", w)
    masses = tuple(a.task_mass for a in arms)
    u_ub = u_tilde_ub(s, masses)
    limits = grasp_limits(s, u_ub, masses)
    static = static_hold(s, make_energy_qp(s, limits, arms), arms)
    limited = [f"{name}.effort_limit = {getattr(s, name).effort_limit:g}" for name in ARMS
               if getattr(s, name).effort_limit is not None]
    if limited and not static.feasible and static_hold(s, make_energy_qp(
            s, dataclasses.replace(limits, effort_limits=None), arms), arms).feasible:
        # Effort limits too low to hold the box at rest are a setting, found
        # before the run; a grasp that cannot hold whatever the limits (mu =
        # 0, say) is a run's result, and runs.
        raise ScenarioError(f"{', '.join(limited)}: must let the arms hold the box at rest "
                            "(no split of its weight meets the grasp's rows within them)")
    # A controller slower than the plant: the station holds its readings
    # and samples the actuation between the controller's instants.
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
        initial_normal_forces=normal_forces(static), box0=box0, tips0=tips0,
        grasp_offsets=tuple(box0 - tip for tip in tips0),
        fingertip_radii=(s.arm0.fingertip_radius, s.arm1.fingertip_radius),
        rolls=((s.arm0.fingertip_radius, -s.arm1.fingertip_radius)
               if s.object.rotation == "free" else (0.0, 0.0)),
        paper_g=[a.g for a in arms] if s.distributor.paper_tau_prime else None,
        measurement_delay=s.control_period() if slower else 0.0,
        held_between_instants=slower)
