"""The closed loop: the station and the controller, joined by port name, with
the monitors and one logger (the composition root).

    scenario --make_station()--> Station --measure_initial_state()--> InitialMeasurement
             --design_controller()--> ControllerDesign --make_controller()--> Controller
             --build_diagram()--> station.arm{i}.state_measured, box.pose_measured --> controller
                                  controller.arm{i}.actuation --> station
                                  station's truth + controller's signals --> monitors, logger

The controller reads only the station's measured ports; the station's
truth ports (the plant's states, contact forces, the disturbance) feed the
monitors (monitoring/grasp.py) and the log only.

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
t_k-1), in the station.

Every signal is logged by one VectorLogSink behind a Multiplexer
(``DiagramHandles.logger``, rows by ``log_layout``). simulate() runs the
distributor's selector's choice without it, checked after each chunk
(run_loop.py).
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from dualarm_drake.controller.arm_design import arm_designs
from dualarm_drake.controller.controller import Controller, make_controller
from dualarm_drake.controller.design import (ControllerDesign, InitialMeasurement,
                                             design_controller, normal_forces, static_hold)
from dualarm_drake.controller.distribution.certificate import certificate_slices
from dualarm_drake.monitoring.grasp import SlipGauge, fingertip_contact_forces
from dualarm_drake.robot.description import ACTUATION_PORTS, ARMS, MEASURED_PORTS
from dualarm_drake.scenario.config import Scenario
from dualarm_drake.station.plant import PlantHandles, static_penetrations
from dualarm_drake.station.station import Station, make_station


@dataclasses.dataclass
class DiagramHandles:
    """The built diagram and the parts a simulation needs to reach.

    Args:
        diagram: the closed loop, with subsystems ``station`` and
            ``controller``.
        station, controller: the two halves.
        design: the controller's design.
        systems: every named system of both halves and the monitors
            (the controller's, the station's, "contact").
        logger: the VectorLogSink of every signal.
        log_layout: each signal's rows in its log.
        slip: the slip gauge of the station's plant.
    """

    diagram: object
    station: Station
    controller: Controller
    design: ControllerDesign
    systems: typing.Dict[str, object]
    logger: object
    log_layout: typing.Dict[str, slice]
    slip: SlipGauge

    @property
    def plant_handles(self) -> PlantHandles:
        return self.station.plant_handles

    @property
    def plant(self):
        return self.station.plant

    @property
    def path(self):
        return self.design.path


def initial_squeeze(scenario: Scenario, arms=None):
    """The normal forces the station starts pressing: the controller's
    static hold (controller/design.static_hold; arms: the arms' designs,
    made when not given), refused in one line where it would crush the box
    (station/plant.static_penetrations; for point contact before any plant
    is built)."""
    squeeze = normal_forces(static_hold(scenario, arms=arms))
    if scenario.contact.model == "point":
        static_penetrations(scenario, squeeze)
    return squeeze


def measure_initial_state(scenario: Scenario, station: Station,
                          squeeze=None) -> InitialMeasurement:
    """What the robot measures at t = 0 (the station's measured ports), with
    the station at rest pressing the initial squeeze (``squeeze``,
    initial_squeeze when not given) and its sensors seeded from
    scenario.seed: the design's inputs, read from a context of the station
    alone."""
    context = station.CreateDefaultContext()
    station.set_initial_state(context, initial_squeeze(scenario) if squeeze is None else squeeze)
    station.set_random_state(context, RandomGenerator(scenario.seed))
    read = [np.array(station.GetOutputPort(p).Eval(context), float) for p in MEASURED_PORTS]
    return InitialMeasurement(arm_states=tuple(read[:-1]), box_pose=read[-1])


def design_for(scenario: Scenario, station: typing.Optional[Station] = None) -> ControllerDesign:
    """The controller's design of ``scenario`` from the measured state at
    t = 0 of its station (made here when not given)."""
    return _designed(scenario, station)[0]


def _designed(scenario: Scenario, station: typing.Optional[Station] = None):
    """(design, station): the arms' designs and the static hold's squeeze
    first, once (a squeeze that would crush the box refused before any
    plant is built), then the station (made here when not given), its
    measured state at t = 0 and the design from it."""
    arms = arm_designs(scenario)
    squeeze = initial_squeeze(scenario, arms)
    station = make_station(scenario) if station is None else station
    initial = measure_initial_state(scenario, station, squeeze)
    return design_controller(scenario, initial, arms=arms), station


def build_diagram(scenario: Scenario, design: typing.Optional[ControllerDesign] = None, *,
                  edit=None) -> DiagramHandles:
    """Wires the station and the controller of ``scenario``, the monitors
    and the logger. ``design``: the controller's, or (None) designed here
    from the station's measured state at t = 0. ``edit`` (builder,
    systems, exports) is make_controller's (bench.py's ablations); it is
    also called on the closed loop's builder with the monitors' systems
    and no exports (None)."""
    s = scenario
    if design is None:
        d, station = _designed(s)
    else:
        d, station = design, make_station(s)
    controller = make_controller(s, d, edit=edit)
    # The slip gauge's zero: the station's true pose at t = 0 (the design's
    # tips0 and box0 are measured, noise and all), read before the station
    # joins the closed loop.
    box0, tips0, q0 = station.initial_pose(d.initial_normal_forces)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station)
    builder.AddNamedSystem("controller", controller)
    for port in MEASURED_PORTS:
        if edit is None or controller.HasInputPort(port):  # (an edit may remove a reader)
            builder.Connect(station.GetOutputPort(port), controller.GetInputPort(port))
    for port in ACTUATION_PORTS:
        builder.Connect(controller.GetOutputPort(port), station.GetInputPort(port))

    ph = station.plant_handles
    monitors = {}
    if all(k.linear for k in ph.kinematics):
        monitors["contact"] = builder.AddSystem(fingertip_contact_forces(ph.kinematics))
        for i, name in enumerate(ARMS):
            builder.Connect(station.GetOutputPort(f"{name}.generalized_contact_forces"),
                            monitors["contact"].GetInputPort(f"arm{i}_contact_forces"))
    # (arms whose J depends on q: their generalized contact forces are
    # logged and turned into fingertip forces after the run, from the logged
    # states, metrics.collect_logs: a formula of the truth for the logs,
    # which the loop need not evaluate every step)

    def ctrl(port):
        return controller.GetOutputPort(port)

    signals = {
        "reference": ctrl("reference"),
        "tirt": ctrl("tirt"),
        "x_measured": ctrl("x_measured"),
        "box_state": station.GetOutputPort("box.state"),
        "arm0_state": station.GetOutputPort("arm0.state"),
        "arm1_state": station.GetOutputPort("arm1.state"),
        "u": ctrl("u"),
        "s": ctrl("s"),
        "integral": ctrl("integral"),
        "f_d": ctrl("f_d"),
        "m_d": ctrl("m_d"),
        "tau_prime0": ctrl("tau_prime0"),
        "tau_prime1": ctrl("tau_prime1"),
        "tau_act0": ctrl("arm0.actuation"),
        "tau_act1": ctrl("arm1.actuation"),
        **({"f_contact": monitors["contact"].GetOutputPort("f_contact")} if monitors else {
            f"{name}_contact_forces": station.GetOutputPort(f"{name}.generalized_contact_forces")
            for name in ARMS}),
        "f_d0": ctrl("f_d0"),
        "f_d1": ctrl("f_d1"),
        "certificate": ctrl("certificate"),
    }
    for name in ("jacobian0", "jacobian1"):   # arms whose J depends on q
        if controller.HasOutputPort(name):
            signals[name] = ctrl(name)
    if station.HasOutputPort("box.disturbance_force"):
        signals["disturbance"] = station.GetOutputPort("box.disturbance_force")
        signals["disturbance_torque"] = station.GetOutputPort("box.disturbance_torque")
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
        edit(builder, monitors, None)
    diagram = builder.Build()
    diagram.set_name("dual_arm_cooperative_manipulator")
    systems = {**station.systems, **controller.systems, **monitors}
    gauge = SlipGauge.for_plant(ph, s, tips0, box0, q0)
    return DiagramHandles(diagram=diagram, station=station, controller=controller, design=d,
                          systems=systems, logger=logger, log_layout=layout, slip=gauge)


def set_initial_conditions(handles: DiagramHandles, root_context, scenario: Scenario,
                           x_measured=None):
    """The whole initial state of a run, in ``root_context`` (before
    Simulator.Initialize): the station at rest in static contact pressing
    the design's initial squeeze, its holds at the initial state, its
    sensors' first noise draws from scenario.seed, and the controller's
    TIRT at the measured object state (or at ``x_measured`` when given)."""
    handles.station.set_initial_state(root_context, handles.design.initial_normal_forces)
    handles.station.set_random_state(root_context, RandomGenerator(scenario.seed))
    handles.controller.set_initial_state(root_context, x_measured)
