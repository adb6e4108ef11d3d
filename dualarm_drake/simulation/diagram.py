"""The closed loop of the paper's Fig. 3 as one Drake Diagram.

    ReferenceTrajectory --reference--> ObjectForceLaw --f_d, m_d--> LoadDistributor <--grasp--+
      |  tirt                              ^   ^ u                    |          ^             |
      v                                    |   |          f_d0, f_d1  |   tau'_i |             |
    BoundaryLayerSlidingController --------|---+                      v          |      ContactGeometry
      ^ x_measured                         |        reference --> ArmActuation x2 <--+         ^
      |                                    |                          | tau_act      |         |
    LeaderObjectEstimator -----------------+------- x_measured -------|--------------|---------+
      ^ pose, arm 0's joints                                          v              |         |
      +-- ObjectPoseSensor <--box state-- MultibodyPlant (arms + box) ---arm states--+---------+

The measured arm states (behind their holds and noisy sensors, if any)
reach the estimator (arm 0's), ContactGeometry (both: the lever arms of
the contact points, ``grasp``) and each ArmActuation, which also reads the
reference; ObjectPoseSensor reads the box's state and gives the
estimator its pose. The LoadDistributor splits [f_d; m_d] into f_d0,
f_d1, with the arms' tau'_i in its cost and effort rows.

Every block runs its steps in C++, built from its formulas: the path is
a TrajectorySource, the TIRT a LinearSystem, the sliding law a
SymbolicVectorSystem, the affine laws are AffineSystems behind
Multiplexers (affine.py), noise comes from RandomSources, the disturbance
from a SymbolicVectorSystem of time, and the load distributor's certified
warm start is C++ systems too (warm_start.py); Python runs only its
selector every step, and the Python solver on the steps the warm start
cannot certify (or every step where the rows turn: a free box). simulate()
runs the selector's choice without it, checked after each chunk
(run_loop.py). Every signal is logged by one
VectorLogSink behind a Multiplexer (``DiagramHandles.logger``, rows by
``log_layout``).

The clock. The plant's output ports are not sampled (MultibodyPlantConfig
use_sampled_output_ports = false), so the discrete plant advances in a
discrete update, and every controller update is a discrete update too:
Drake's simulator computes all discrete updates of an instant t_k from one
context, so each update at t_k reads the same plant state x_k and
controller states as the actuation applied at t_k (the certified
distribution is computed once per step and is the one applied). The
plant's contact outputs are those of the step about to be taken, so the
logged contact force at t_k is the one the actuation logged at t_k
produces. A controller slower than the plant reads its measurements
through a ZeroOrderHold of its period (at t_k, the state sampled at
t_k-1).
"""

from __future__ import annotations

import dataclasses
import typing

from pydrake.common import RandomGenerator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, ZeroOrderHold

from dualarm_drake.controller.laws.arm_actuation import ArmActuation
from dualarm_drake.controller.laws.estimator import LeaderObjectEstimator
from dualarm_drake.controller.laws.grasp_matrix import ContactGeometry
from dualarm_drake.controller.distribution.certificate import certificate_slices
from dualarm_drake.controller.distribution.load_distributor import LoadDistribution
from dualarm_drake.controller.laws.object_law import ObjectForceLaw
from dualarm_drake.controller.laws.reference import ReferenceTrajectory
from dualarm_drake.controller.laws.sliding import BoundaryLayerSlidingController
from dualarm_drake.controller.design import ControllerDesign, design_controller, make_energy_qp
from dualarm_drake.monitoring.grasp import SlipGauge, fingertip_contact_forces
from dualarm_drake.station.disturbance import BoxDisturbance, NoisyJointSensor
from dualarm_drake.station.pose_sensor import ObjectPoseSensor
from dualarm_drake.station.plant import ARM_BASE_X, ARMS, J, PlantHandles, add_plant, set_initial_state
from dualarm_drake.scenario.config import Scenario, ScenarioError


@dataclasses.dataclass
class DiagramHandles:
    """The built diagram and the parts a simulation needs to reach."""

    diagram: object
    plant_handles: PlantHandles
    design: ControllerDesign
    systems: typing.Dict[str, object]
    logger: object                      # the VectorLogSink of every signal
    log_layout: typing.Dict[str, slice]  # each signal's rows in its log
    slip: SlipGauge

    @property
    def plant(self):
        return self.plant_handles.plant

    @property
    def path(self):
        return self.design.path


def box_disturbance(plant_handles: PlantHandles, config) -> BoxDisturbance:
    """The scenario's disturbance as a system for this plant."""
    return BoxDisturbance(config, plant_handles.plant.num_velocities(),
                          plant_handles.box_velocity_indices)


def build_diagram(scenario: Scenario, design: typing.Optional[ControllerDesign] = None, *,
                  edit=None) -> DiagramHandles:
    """Wires plant, controllers and logger for ``scenario`` from its
    ``design`` (design_controller(scenario) when not given). ``edit``
    (builder, systems), when given, changes the wiring last, before the
    build (bench.py's ablations replace one system by a replay)."""
    s, k = scenario, scenario.controller
    d = design_controller(s) if design is None else design
    T = s.control_period()
    builder = DiagramBuilder()
    try:
        ph = add_plant(builder, s)
    except RuntimeError as e:  # Drake's own checks: a mass or inertia it refuses, say
        first = str(e).strip().splitlines()[0] if str(e).strip() else repr(e)
        raise ScenarioError(f"the scenario's plant cannot be built (object, arm0, arm1): "
                            f"{first}") from None
    plant = ph.plant
    sys = {}

    def held(port, name):
        """The plant's port as a controller slower than the plant reads it:
        through a ZeroOrderHold of the control period (sys[name])."""
        if abs(T - s.plant.time_step) <= 1e-12:
            return port
        hold = sys[name] = builder.AddNamedSystem(name, ZeroOrderHold(T, port.size()))
        builder.Connect(port, hold.get_input_port())
        return hold.get_output_port()

    # Joint measurements: held, plus noise when the sensors have any.
    arm_states = []
    for i, m in enumerate(ph.arms):
        port = held(plant.get_state_output_port(m), f"arm{i}_hold")
        if s.sensors.position_noise > 0 or s.sensors.velocity_noise > 0:
            sensor = sys[f"arm{i}_sensor"] = builder.AddSystem(NoisyJointSensor(
                size=4, period=T, position_noise=s.sensors.position_noise,
                velocity_noise=s.sensors.velocity_noise, name=f"arm{i}_joint_sensor"))
            builder.Connect(port, sensor.GetInputPort("true_state"))
            port = sensor.GetOutputPort("measured_state")
        arm_states.append(port)

    # The object pose sensor: [x, y, theta, xd, yd, thetad] of the box,
    # held like the joints.
    box_state = held(plant.get_state_output_port(ph.box), "box_hold")
    pose = sys["pose_sensor"] = builder.AddSystem(ObjectPoseSensor(
        rotation_free=d.rotation_free, noise=s.sensors.object_pose_noise, period=T))
    builder.Connect(box_state, pose.GetInputPort("box_state"))

    G = d.gains
    est = sys["estimator"] = builder.AddSystem(LeaderObjectEstimator(
        J[0], [ARM_BASE_X[0], 0.0], d.grasp_offsets[0], source=s.sensors.object_position,
        turning=d.rotation_free, roll0=d.rolls[0]))
    ref = sys["reference"] = builder.AddSystem(
        ReferenceTrajectory(d.path, G["kp"], G["kv"], T, s.plant.time_step))
    sl = sys["sliding"] = builder.AddSystem(BoundaryLayerSlidingController(
        kp=G["kp"], kv=G["kv"], B=G["B"], C=G["C"], eta=G["eta"], u_tilde_ub=d.u_tilde_ub,
        omega_max=G["omega_max"], mode=k.mode, period=T))
    law = sys["object_law"] = builder.AddSystem(ObjectForceLaw(
        object_mass=d.model_object_mass, object_inertia=d.model_object_inertia,
        kp=G["kp"], kv=G["kv"], gravity=d.gravity))
    dist = sys["distributor"] = builder.AddNamedSystem("load_distributor", LoadDistribution(
        make_energy_qp(s, d.limits), internal_force=s.distributor.internal_force,
        paper_g=d.paper_g, release_rate=s.distributor.squeeze_release_rate, period=T,
        initial_forces=d.f_static, initial_side=d.static_side, rows_turn=d.rotation_free,
        compiled_warm_start=s.distributor.compiled_warm_start))
    geometry = sys["contact_geometry"] = builder.AddSystem(ContactGeometry(
        (s.arm0.fingertip_radius, s.arm1.fingertip_radius), turning=d.rotation_free))
    for i, name in enumerate(ARMS):
        H, g = d.arm_models[i]
        sys[f"{name}_actuation"] = builder.AddSystem(ArmActuation(
            J=J[i], base=[ARM_BASE_X[i], 0.0], grasp_offset=d.grasp_offsets[i],
            H=H, g=g, kp=k.kp, kv=k.kv, turning=d.path.turns, roll=d.rolls[i],
            name=f"{name}_actuation"))
    contact = sys["contact"] = builder.AddSystem(fingertip_contact_forces(J))
    if s.disturbance.kind != "none":
        sys["disturbance"] = builder.AddSystem(box_disturbance(ph, s.disturbance))
        builder.Connect(sys["disturbance"].GetOutputPort("generalized_forces"),
                        plant.get_applied_generalized_force_input_port())

    c = builder.Connect
    c(arm_states[0], est.GetInputPort("arm0_state"))
    c(pose.GetOutputPort("pose"), est.GetInputPort("pose"))
    c(ref.GetOutputPort("tirt"), sl.GetInputPort("tirt"))
    c(est.GetOutputPort("x_measured"), sl.GetInputPort("x_measured"))
    c(ref.GetOutputPort("reference"), law.GetInputPort("reference"))
    c(est.GetOutputPort("x_measured"), law.GetInputPort("x_measured"))
    c(sl.GetOutputPort("u"), law.GetInputPort("u"))
    c(law.GetOutputPort("f_d"), dist.GetInputPort("f_d"))
    c(law.GetOutputPort("m_d"), dist.GetInputPort("m_d"))
    c(arm_states[0], geometry.GetInputPort("arm0_state"))
    c(arm_states[1], geometry.GetInputPort("arm1_state"))
    c(est.GetOutputPort("x_measured"), geometry.GetInputPort("x_measured"))
    c(geometry.GetOutputPort("grasp"), dist.GetInputPort("grasp"))
    for i, (name, m) in enumerate(zip(ARMS, ph.arms)):
        act = sys[f"{name}_actuation"]
        c(ref.GetOutputPort("reference"), act.GetInputPort("reference"))
        c(arm_states[i], act.GetInputPort("arm_state"))
        c(act.GetOutputPort("tau_prime"), dist.GetInputPort(f"tau_prime{i}"))
        c(dist.GetOutputPort(f"f_d{i}"), act.GetInputPort("f_d"))
        c(act.GetOutputPort("tau_act"), plant.get_actuation_input_port(m))
        c(plant.get_generalized_contact_forces_output_port(m),
          contact.GetInputPort(f"arm{i}_contact_forces"))

    signals = {
        "reference": ref.GetOutputPort("reference"),
        "tirt": ref.GetOutputPort("tirt"),
        "x_measured": est.GetOutputPort("x_measured"),
        "box_state": plant.get_state_output_port(ph.box),
        "arm0_state": plant.get_state_output_port(ph.arms[0]),
        "arm1_state": plant.get_state_output_port(ph.arms[1]),
        "u": sl.GetOutputPort("u"),
        "s": sl.GetOutputPort("s"),
        "integral": sl.GetOutputPort("integral"),
        "f_d": law.GetOutputPort("f_d"),
        "m_d": law.GetOutputPort("m_d"),
        "tau_prime0": sys["arm0_actuation"].GetOutputPort("tau_prime"),
        "tau_prime1": sys["arm1_actuation"].GetOutputPort("tau_prime"),
        "tau_act0": sys["arm0_actuation"].GetOutputPort("tau_act"),
        "tau_act1": sys["arm1_actuation"].GetOutputPort("tau_act"),
        "f_contact": contact.GetOutputPort("f_contact"),
        "f_d0": dist.GetOutputPort("f_d0"),
        "f_d1": dist.GetOutputPort("f_d1"),
        "certificate": dist.GetOutputPort("certificate"),
    }
    if "disturbance" in sys:
        signals["disturbance"] = sys["disturbance"].GetOutputPort("force")
        signals["disturbance_torque"] = sys["disturbance"].GetOutputPort("torque")
    # One VectorLogSink behind a Multiplexer: a single publish event per
    # logged sample, whatever the number of signals.
    mux = builder.AddNamedSystem("log_multiplexer", Multiplexer([p.size() for p in signals.values()]))
    layout, start = {}, 0
    for i, (name, port) in enumerate(signals.items()):
        builder.Connect(port, mux.get_input_port(i))
        layout[name] = slice(start, start + port.size())
        start += port.size()
    layout.update(certificate_slices(layout.pop("certificate").start))
    logger = LogVectorOutput(mux.get_output_port(), builder, s.log_period())
    logger.set_name("logger")

    if edit is not None:
        edit(builder, sys)
    diagram = builder.Build()
    diagram.set_name("dual_arm_cooperative_manipulator")
    gauge = SlipGauge.for_plant(ph, s, d.tips0, d.box0)
    return DiagramHandles(diagram=diagram, plant_handles=ph, design=d, systems=sys,
                          logger=logger, log_layout=layout, slip=gauge)


def set_initial_conditions(handles: DiagramHandles, root_context, scenario: Scenario,
                           x_measured=None):
    """The whole initial state of a run, in ``root_context`` (before
    Simulator.Initialize): the plant at rest in static contact, the
    sensors' first noise draws from scenario.seed, the measurement holds
    at the initial state, and the TIRT at the measured object state (or
    at ``x_measured`` when given)."""
    plant_context = handles.plant.GetMyMutableContextFromRoot(root_context)
    set_initial_state(handles.plant_handles, plant_context, scenario,
                      handles.design.initial_normal_forces,
                      penetrations=handles.design.penetrations)
    sys = handles.systems
    for key, system in sys.items():  # each hold holds what it reads at t = 0
        if key.endswith("_hold"):
            context = system.GetMyMutableContextFromRoot(root_context)
            context.SetDiscreteState(system.get_input_port().Eval(context))
    generator = RandomGenerator(scenario.seed)
    for i in range(2):
        if f"arm{i}_sensor" in sys:
            sys[f"arm{i}_sensor"].set_random_state(root_context, generator)
    sys["pose_sensor"].set_random_state(root_context, generator)
    if x_measured is None:
        est = sys["estimator"]
        x_measured = est.GetOutputPort("x_measured").Eval(est.GetMyContextFromRoot(root_context))
    if sys.get("reference") is not None:  # (None: replaced by a replay, bench.py)
        sys["reference"].set_initial_state(root_context, x_measured)
