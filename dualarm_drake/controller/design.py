"""The controller design a scenario implies: everything derived from the
scenario once, in one pure function, before anything is wired.

    scenario --design_controller()--> ControllerDesign --build_diagram()--> Diagram
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np

from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits
from dualarm_drake.controller.laws.reference import PiecewiseLinearPath
from dualarm_drake.station.plant import (ARMS, arm_inertia, contact_penetration,
                                       fingertip_positions, fingertip_positions_from_joints)
from dualarm_drake.scenario.config import Scenario, ScenarioError
from dualarm_drake.controller.uncertainty import (model_object_inertia, normal_margin, tangential_margin,
                                       u_tilde_bound)


@dataclasses.dataclass(frozen=True)
class ControllerDesign:
    """The derived parameters of one scenario's controller and start.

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
        f_static: the distribution of the box at rest, [f_d0; f_d1]: the
            initial squeeze, and the distributor's "previous step" at t = 0.
        static_side: the active set of that distribution.
        initial_normal_forces: the fingertips' normal forces at t = 0 [N].
        penetrations: each fingertip's static penetration into the box [m]
            under initial_normal_forces (plant.model.set_initial_state
            places the fingertips with them).
        box0: the box centre at t = 0.
        tips0: the fingertip centres at t = 0.
        grasp_offsets: d_i = box centre - fingertip centre at t = 0.
        fingertip_radii: (r_0, r_1) [m].
        rolls: how far each fingertip centre moves along its face per
            radian the box turns, rolling without slip: (+r_0, -r_1) for a
            free box, (0, 0) locked (arm_actuation.rolling_offset).
        arm_models: the controller's (H_i, g_i) of each arm (eq 29).
        paper_g: the g_i the cost uses instead of tau'_i
            (distributor.paper_tau_prime), or None.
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
    f_static: np.ndarray
    static_side: np.ndarray
    initial_normal_forces: typing.Tuple[float, float]
    penetrations: typing.Tuple[float, float]
    box0: np.ndarray
    tips0: typing.Tuple[np.ndarray, np.ndarray]
    grasp_offsets: typing.Tuple[np.ndarray, np.ndarray]
    fingertip_radii: typing.Tuple[float, float]
    rolls: typing.Tuple[float, float]
    arm_models: typing.Tuple[tuple, tuple]
    paper_g: typing.Optional[typing.List[np.ndarray]]


def u_tilde_ub(scenario: Scenario) -> np.ndarray:
    """ut_ub [x, y, theta] as given, or computed from the uncertainty bounds."""
    given = scenario.controller.u_tilde_ub
    xy = np.asarray(given if given is not None else u_tilde_bound(scenario), float)
    theta = scenario.controller.orientation.u_tilde_ub
    if theta is None:
        from dualarm_drake.controller.uncertainty import u_tilde_bound_theta
        theta = u_tilde_bound_theta(scenario)
    return np.r_[xy, float(theta)]


def axis_gains(scenario: Scenario) -> typing.Dict[str, np.ndarray]:
    """kp, kv, B, C, eta, omega_max per axis [x, y, theta]."""
    k, o = scenario.controller, scenario.controller.orientation
    return {key: np.r_[np.asarray(getattr(k, key), float), float(getattr(o, key))]
            for key in ("kp", "kv", "B", "C", "eta", "omega_max")}


def grasp_limits(scenario: Scenario, u_ub) -> GraspLimits:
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
              else tangential_margin(scenario))
    normal = (d.normal_margin if d.normal_margin is not None
              else normal_margin(scenario, u_ub[:2]))
    return GraspLimits(mu=scenario.controller_mu(),
                       tangential_margin=tuple(float(m) for m in margin),
                       normal_margin=tuple(float(m) for m in normal),
                       friction_safety_factor=d.friction_safety_factor,
                       min_normal_force=d.min_normal_force,
                       friction_constraints=d.friction_constraints,
                       effort_limits=efforts)


def make_energy_qp(scenario: Scenario, limits: typing.Optional[GraspLimits] = None) -> EnergyQP:
    """The scenario's distributor QP (limits: its grasp margins, computed
    when not given)."""
    if limits is None:
        limits = grasp_limits(scenario, u_tilde_ub(scenario))
    return EnergyQP(limits, solver=scenario.distributor.solver,
                    kkt_tolerance=scenario.distributor.kkt_tolerance,
                    moment_balance=scenario.moment_balance())


def static_hold(scenario: Scenario, qp: EnergyQP):
    """The distributor's answer for the box at rest: the initial squeeze."""
    f_d = np.array([0.0, scenario.model_object_mass() * scenario.plant.gravity])
    tau_prime = np.concatenate([arm_inertia(scenario, i, model=True)[1] for i in range(2)])
    return qp.solve(f_d, tau_prime)


def design_controller(scenario: Scenario) -> ControllerDesign:
    """Everything build_diagram needs that follows from the scenario."""
    s = scenario
    u_ub = u_tilde_ub(s)
    limits = grasp_limits(s, u_ub)
    static = static_hold(s, make_energy_qp(s, limits))
    limited = [f"{name}.effort_limit = {getattr(s, name).effort_limit:g}" for name in ARMS
               if getattr(s, name).effort_limit is not None]
    if limited and not static.feasible and static_hold(s, make_energy_qp(
            s, dataclasses.replace(limits, effort_limits=None))).feasible:
        # Effort limits too low to hold the box at rest are a setting, found
        # before the run; a grasp that cannot hold whatever the limits (mu =
        # 0, say) is a run's result, and runs.
        raise ScenarioError(f"{', '.join(limited)}: must let the arms hold the box at rest "
                            "(no split of its weight meets the grasp's rows within them)")
    f = np.asarray(static.f, float)
    normal = (max(f[0], 0.0), max(-f[2], 0.0))
    pen = tuple(contact_penetration(s, normal[i], i) for i in range(2))
    for i, name in enumerate(ARMS):
        radius = getattr(s, name).fingertip_radius
        if not (math.isfinite(pen[i]) and pen[i] < radius):
            raise ScenarioError(
                "object.mass, the arms' link masses, distributor.min_normal_force, normal_margin, "
                "tangential_margin and controller.u_tilde_ub: must let the box be held without "
                f"crushing it (the static hold squeezes {name} with {normal[i]:.4g} N, "
                f"{pen[i]:.3g} m into the box, past its fingertip radius {radius} m; lower them, "
                "or raise contact.stiffness)")
    box0 = np.asarray(s.object.initial_position, float)
    tips0 = list(fingertip_positions(s, box0, pen))
    for i, name in enumerate(ARMS):
        given = getattr(s, name).initial_joint_positions
        if given is not None:
            tips0[i] = fingertip_positions_from_joints(i, given)
    models = tuple(arm_inertia(s, i, model=True) for i in range(2))
    return ControllerDesign(
        control_period=s.control_period(), model_object_mass=s.model_object_mass(),
        model_object_inertia=model_object_inertia(s),
        gravity=s.plant.gravity, rotation_free=s.object.rotation == "free",
        moment_balance=s.moment_balance(), gains=axis_gains(s), path=PiecewiseLinearPath.from_config(s.reference),
        u_tilde_ub=u_ub, limits=limits, f_static=f, static_side=np.asarray(static.side),
        initial_normal_forces=normal, penetrations=pen, box0=box0, tips0=tuple(tips0),
        grasp_offsets=tuple(box0 - tip for tip in tips0), arm_models=models,
        fingertip_radii=(s.arm0.fingertip_radius, s.arm1.fingertip_radius),
        rolls=((s.arm0.fingertip_radius, -s.arm1.fingertip_radius)
               if s.object.rotation == "free" else (0.0, 0.0)),
        paper_g=[g for _, g in models] if s.distributor.paper_tau_prime else None)
