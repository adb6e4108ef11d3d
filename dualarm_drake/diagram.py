"""The closed loop of the paper's Fig. 3 as one Drake Diagram.

    ReferenceTrajectory --reference--> ObjectForceLaw --f_d--> LoadDistributor
          |  tirt                          ^   ^ u                |  f_d0, f_d1
          v                                |   |                  v
    BoundaryLayerSlidingController --------+---+        ArmActuation x2 --> plant
          ^ x_measured                                        ^ arm states
    LeaderObjectEstimator <-- arm 0's joints <-- MultibodyPlant (arms + box)

Every signal is logged by one VectorLogSink behind a Multiplexer
(``DiagramHandles.logger``, rows by ``log_layout``). What the logs derive
(chi, s, slip) is computed from logged signals by the same formulas as the
systems' ports, so logging evaluates no Python port that the control loop
does not need. The arms' generalized contact forces give the measured
fingertip forces (fingertip_contact_forces, C++ primitives); the plant's
state feeds a SlipMonitor.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from dualarm_drake.control.arm_actuation import ArmActuation
from dualarm_drake.control.estimator import LeaderObjectEstimator
from dualarm_drake.control.certificate import certificate_slices
from dualarm_drake.control.energy_qp import EnergyQP, GraspLimits
from dualarm_drake.control.load_distributor import LoadDistribution
from dualarm_drake.control.object_law import ObjectForceLaw
from dualarm_drake.control.reference import PiecewiseLinearPath, ReferenceTrajectory
from dualarm_drake.control.sampling import SampleAndHold
from dualarm_drake.control.sliding import BoundaryLayerSlidingController
from dualarm_drake.monitoring.grasp import SlipMonitor, fingertip_contact_forces
from dualarm_drake.plant.disturbance import BoxDisturbance, NoisyJointSensor
from dualarm_drake.plant.model import (ARM_BASE_X, ARMS, J, PlantHandles,
                                       add_plant, arm_inertia,
                                       contact_penetration, fingertip_positions,
                                       fingertip_positions_from_joints,
                                       set_initial_state)
from dualarm_drake.scenario import Scenario
from dualarm_drake.uncertainty import normal_margin, tangential_margin, u_tilde_bound


@dataclasses.dataclass
class DiagramHandles:
    """The built diagram and the parts a simulation needs to reach."""

    diagram: object
    plant_handles: PlantHandles
    systems: typing.Dict[str, object]
    logger: object                      # the VectorLogSink of every signal
    log_layout: typing.Dict[str, slice]  # each signal's rows in its log
    path: PiecewiseLinearPath
    initial_normal_forces: typing.Tuple[float, float]
    grasp_offsets: typing.Tuple[np.ndarray, np.ndarray]
    u_tilde_ub: np.ndarray

    @property
    def plant(self):
        return self.plant_handles.plant


def u_tilde_ub(scenario: Scenario) -> np.ndarray:
    """ut_ub as given, or computed from the uncertainty bounds."""
    given = scenario.controller.u_tilde_ub
    return np.asarray(given if given is not None else u_tilde_bound(scenario), float)


def grasp_limits(scenario: Scenario, u_ub=None) -> GraspLimits:
    """The distributor's grasp margin; u_ub is ut_ub if already known."""
    d = scenario.distributor
    efforts = None
    if scenario.arm0.effort_limit is not None or scenario.arm1.effort_limit is not None:
        big = 1e12
        e0 = scenario.arm0.effort_limit or big
        e1 = scenario.arm1.effort_limit or big
        efforts = [e0, e0, e1, e1]
    margin = (d.tangential_margin if d.tangential_margin is not None
              else tangential_margin(scenario))
    normal = (d.normal_margin if d.normal_margin is not None
              else normal_margin(scenario, u_tilde_ub(scenario) if u_ub is None else u_ub))
    return GraspLimits(mu=scenario.controller_mu(),
                       tangential_margin=tuple(float(m) for m in margin),
                       normal_margin=tuple(float(m) for m in normal),
                       friction_safety_factor=d.friction_safety_factor,
                       min_normal_force=d.min_normal_force,
                       friction_constraints=d.friction_constraints,
                       effort_limits=efforts)


def make_energy_qp(scenario: Scenario, u_ub=None) -> EnergyQP:
    return EnergyQP(grasp_limits(scenario, u_ub), solver=scenario.distributor.solver,
                    kkt_tolerance=scenario.distributor.kkt_tolerance)


def static_hold_inputs(scenario: Scenario):
    """(f_d, tau') of the box at rest."""
    g = scenario.plant.gravity
    f_d = np.array([0.0, scenario.model_object_mass() * g])
    tau_prime = np.concatenate([arm_inertia(scenario, i, model=True)[1] for i in range(2)])
    return f_d, tau_prime


def static_hold_forces(scenario: Scenario, qp: EnergyQP):
    """The distributor's answer for the box at rest: the initial squeeze."""
    return qp.solve(*static_hold_inputs(scenario)).f


def build_diagram(scenario: Scenario) -> DiagramHandles:
    """Builds plant, controllers, monitors and loggers for ``scenario``."""
    s, k = scenario, scenario.controller
    T = s.control_period()
    builder = DiagramBuilder()
    ph = add_plant(builder, s)
    plant = ph.plant

    u_ub = u_tilde_ub(s)
    qp = make_energy_qp(s, u_ub)
    f_static = static_hold_forces(s, qp)
    normal = (max(f_static[0], 0.0), max(-f_static[2], 0.0))
    pen = [contact_penetration(s, normal[i], i) for i in range(2)]
    box0 = np.asarray(s.object.initial_position, float)
    tips0 = list(fingertip_positions(s, box0, pen))
    for i, name in enumerate(ARMS):
        given = getattr(s, name).initial_joint_positions
        if given is not None:
            tips0[i] = fingertip_positions_from_joints(i, given)
    offsets = tuple(box0 - tip for tip in tips0)

    # Joint measurements: the plant's state is already held between its
    # steps; a slower controller samples it (SampleAndHold), a noisy
    # sensor adds its draws.
    def measured(port, size, stream):
        if abs(T - s.plant.time_step) > 1e-12:
            hold = builder.AddNamedSystem(f"arm{stream}_sample_and_hold", SampleAndHold(size, T))
            holds.append(hold)
            builder.Connect(port, hold.get_input_port())
            port = hold.get_output_port()
        if s.sensors.position_noise > 0 or s.sensors.velocity_noise > 0:
            sensor = builder.AddNamedSystem(f"arm{stream}_joint_sensor", NoisyJointSensor(
                size=size, period=T, position_noise=s.sensors.position_noise,
                velocity_noise=s.sensors.velocity_noise, seed=s.seed, stream=stream))
            builder.Connect(port, sensor.get_input_port())
            port = sensor.get_output_port()
        return port

    holds = []
    arm_states = [measured(plant.get_state_output_port(m), 4, i) for i, m in enumerate(ph.arms)]

    path = PiecewiseLinearPath.from_config(s.reference)
    sys = {f"arm{i}_sample_and_hold": hold for i, hold in enumerate(holds)}
    sys["estimator"] = builder.AddSystem(
        LeaderObjectEstimator(J[0], np.array([ARM_BASE_X[0], 0.0]) + offsets[0]))
    sys["reference"] = builder.AddNamedSystem(
        "reference_trajectory", ReferenceTrajectory(path, k.kp, k.kv, T))
    sys["sliding"] = builder.AddNamedSystem(
        "boundary_layer_sliding_controller", BoundaryLayerSlidingController(
            kp=k.kp, kv=k.kv, B=k.B, C=k.C, eta=k.eta, u_tilde_ub=u_ub,
            omega_max=k.omega_max, mode=k.mode, period=T))
    sys["object_law"] = builder.AddSystem(ObjectForceLaw(
        object_mass=s.model_object_mass(), kp=k.kp, kv=k.kv, gravity=s.plant.gravity))
    paper_g = ([arm_inertia(s, i, model=True)[1] for i in range(2)]
               if s.distributor.paper_tau_prime else None)
    sys["distributor"] = builder.AddNamedSystem(
        "load_distributor", LoadDistribution(
            qp, internal_force=s.distributor.internal_force, paper_g=paper_g,
            release_rate=s.distributor.squeeze_release_rate, period=T,
            initial_inputs=static_hold_inputs(s)))
    for i, name in enumerate(ARMS):
        H, g = arm_inertia(s, i, model=True)
        sys[f"{name}_actuation"] = builder.AddSystem(ArmActuation(
            J=J[i], base=[ARM_BASE_X[i], 0.0], grasp_offset=offsets[i],
            H=H, g=g, kp=k.kp, kv=k.kv, name=f"{name}_actuation"))
    box_body = plant.GetBodyByName("box", ph.box).index()
    tip_bodies = [plant.GetBodyByName(f"{a}_link2", m).index() for a, m in zip(ARMS, ph.arms)]
    sys["contact"] = builder.AddSystem(fingertip_contact_forces(J))
    box_y = plant.GetJointByName("box_y", ph.box).position_start()
    tip_y = [plant.GetJointByName(f"{a}_joint1", m).position_start() for a, m in zip(ARMS, ph.arms)]
    sys["slip"] = builder.AddNamedSystem(
        "slip_monitor", SlipMonitor(plant, box_y_index=box_y, tip_y_indices=tip_y,
                                    initial_offsets=[tips0[i][1] - box0[1] for i in range(2)]))

    if s.disturbance.kind != "none":
        sys["disturbance"] = builder.AddNamedSystem(
            "box_disturbance", BoxDisturbance(s.disturbance, box_body))
        builder.Connect(sys["disturbance"].GetOutputPort("spatial_forces"),
                        plant.get_applied_spatial_force_input_port())

    c = builder.Connect
    est, ref, sl, law, dist = (sys[n] for n in ("estimator", "reference", "sliding", "object_law", "distributor"))
    c(arm_states[0], est.GetInputPort("arm0_state"))
    c(est.GetOutputPort("x_measured"), ref.GetInputPort("x_measured"))
    c(ref.GetOutputPort("tirt"), sl.GetInputPort("tirt"))
    c(est.GetOutputPort("x_measured"), sl.GetInputPort("x_measured"))
    c(ref.GetOutputPort("reference"), law.GetInputPort("reference"))
    c(est.GetOutputPort("x_measured"), law.GetInputPort("x_measured"))
    c(sl.GetOutputPort("u"), law.GetInputPort("u"))
    c(law.GetOutputPort("f_d"), dist.GetInputPort("f_d"))
    for i, (name, m) in enumerate(zip(ARMS, ph.arms)):
        act = sys[f"{name}_actuation"]
        c(ref.GetOutputPort("reference"), act.GetInputPort("reference"))
        c(arm_states[i], act.GetInputPort("arm_state"))
        c(act.GetOutputPort("tau_prime"), dist.GetInputPort(f"tau_prime{i}"))
        c(dist.GetOutputPort(f"f_d{i}"), act.GetInputPort("f_d"))
        c(act.GetOutputPort("tau_act"), plant.get_actuation_input_port(m))
    for i, m in enumerate(ph.arms):
        c(plant.get_generalized_contact_forces_output_port(m),
          sys["contact"].GetInputPort(f"arm{i}_contact_forces"))
    c(plant.get_state_output_port(), sys["slip"].GetInputPort("plant_state"))

    period = s.log_period()
    signals = {
        "reference": ref.GetOutputPort("reference"),
        "tirt": ref.GetOutputPort("tirt"),
        "x_measured": est.GetOutputPort("x_measured"),
        "box_state": plant.get_state_output_port(ph.box),
        "arm0_state": plant.get_state_output_port(ph.arms[0]),
        "arm1_state": plant.get_state_output_port(ph.arms[1]),
        "u": sl.GetOutputPort("u"),
        "integral": sl.GetOutputPort("integral"),
        "f_d": law.GetOutputPort("f_d"),
        "tau_prime0": sys["arm0_actuation"].GetOutputPort("tau_prime"),
        "tau_prime1": sys["arm1_actuation"].GetOutputPort("tau_prime"),
        "tau_act0": sys["arm0_actuation"].GetOutputPort("tau_act"),
        "tau_act1": sys["arm1_actuation"].GetOutputPort("tau_act"),
        "f_contact": sys["contact"].GetOutputPort("f_contact"),
        "statistics": dist.GetOutputPort("statistics"),
    }
    if "disturbance" in sys:
        signals["disturbance"] = sys["disturbance"].GetOutputPort("force")
    for name in ("f_d0", "f_d1", "certificate"):
        signals[name] = dist.GetOutputPort(name)
    # One VectorLogSink behind a Multiplexer: a single publish event per
    # logged sample, whatever the number of signals.
    mux = builder.AddNamedSystem("log_multiplexer", Multiplexer([p.size() for p in signals.values()]))
    for i, port in enumerate(signals.values()):
        builder.Connect(port, mux.get_input_port(i))
    logger = LogVectorOutput(mux.get_output_port(), builder, period)
    logger.set_name("logger")
    layout, start = {}, 0
    for name, port in signals.items():
        layout[name] = slice(start, start + port.size())
        start += port.size()
    layout.update(certificate_slices(layout.pop("certificate").start))

    diagram = builder.Build()
    diagram.set_name("dual_arm_cooperative_manipulator")
    return DiagramHandles(diagram=diagram, plant_handles=ph, systems=sys, logger=logger,
                          log_layout=layout,
                          path=path, initial_normal_forces=normal, grasp_offsets=offsets,
                          u_tilde_ub=u_ub)


def set_initial_conditions(handles: DiagramHandles, root_context, scenario: Scenario):
    """The plant at rest in static contact, and the measurement holds
    loaded with that state (before Simulator.Initialize)."""
    plant_context = handles.plant.GetMyMutableContextFromRoot(root_context)
    set_initial_state(handles.plant_handles, plant_context, scenario, handles.initial_normal_forces)
    for key, system in handles.systems.items():
        if key.endswith("sample_and_hold"):
            system.sample_now(system.GetMyMutableContextFromRoot(root_context))
