"""The station: the simulated robot, its sensors and what disturbs it, as one
Diagram with named ports (after RussTedrake/manipulation's
MakeHardwareStation: a controller plugs into these ports, and would plug
into a real robot's driver exporting the same ones).

    arm0.actuation --+                       +--> arm0.state_measured  (held, noisy)
    arm1.actuation --+--> MultibodyPlant ----+--> arm1.state_measured
                         (arms + box,        +--> box.pose_measured    (pose sensor)
    BoxDisturbance -----> SAP contact)       +--> truth: arm{i}.state, box.state,
                                                  contact_results,
                                                  arm{i}.generalized_contact_forces,
                                                  box.disturbance_force / _torque

The measured ports are what a robot gives its controller: each arm's joint
state and the box's pose and rates, sampled at the control period (a
ZeroOrderHold where the controller is slower than the plant: at t_k the
state of t_(k-1)) and with the scenario's sensor noise. The truth ports
are the simulator's, for monitors and logs only.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from dualarm_drake.robot.description import ACTUATION_PORTS, ARMS, MEASURED_PORTS
from dualarm_drake.scenario.validation import ScenarioError
from dualarm_drake.station.disturbance import BoxDisturbance, NoisyJointSensor
from dualarm_drake.station.plant import (PlantHandles, add_plant, check_initial_joint_positions,
                                         set_initial_state, static_penetrations)
from dualarm_drake.station.pose_sensor import PoseSensor


def box_disturbance(plant_handles: PlantHandles, config) -> BoxDisturbance:
    """The scenario's disturbance as a system for this plant."""
    return BoxDisturbance(config, plant_handles.plant.num_velocities(),
                          plant_handles.box_velocity_indices)


class Station(Diagram):
    """make_station's Diagram (module docstring).

    Attributes:
        plant_handles: the plant's handles (station/plant.py).
        systems: its named subsystems ("arm0_hold", "arm0_sensor",
            "box_hold", "pose_sensor" (the pose sensor's reading),
            "disturbance"), those it has.
    """

    def __init__(self, scenario):
        super().__init__()
        s = scenario
        T = s.control_period()
        builder = DiagramBuilder()
        try:
            ph = add_plant(builder, s)
        except RuntimeError as e:  # Drake's own checks: a mass or inertia it refuses, say
            first = str(e).strip().splitlines()[0] if str(e).strip() else repr(e)
            raise ScenarioError(f"the scenario's plant cannot be built (object, arm0, arm1): "
                                f"{first}") from None
        check_initial_joint_positions(ph, s)
        plant = ph.plant
        sys = {}

        def held(port, name):
            """The plant's port as a controller of period T reads it:
            through a ZeroOrderHold of T (sys[name]) where T is longer than
            the plant's step."""
            if abs(T - s.plant.time_step) <= 1e-12:
                return port
            hold = sys[name] = builder.AddNamedSystem(name, ZeroOrderHold(T, port.size()))
            builder.Connect(port, hold.get_input_port())
            return hold.get_output_port()

        noisy = s.sensors.position_noise > 0 or s.sensors.velocity_noise > 0
        for i, (name, m) in enumerate(zip(ARMS, ph.arms)):
            port = held(plant.get_state_output_port(m), f"{name}_hold")
            if noisy:
                sensor = sys[f"{name}_sensor"] = builder.AddSystem(NoisyJointSensor(
                    size=plant.num_multibody_states(m), period=T,
                    position_noise=s.sensors.position_noise,
                    velocity_noise=s.sensors.velocity_noise, name=f"{name}_joint_sensor"))
                builder.Connect(port, sensor.GetInputPort("true_state"))
                port = sensor.GetOutputPort("measured_state")
            builder.ExportOutput(port, MEASURED_PORTS[i])
            builder.ExportInput(plant.get_actuation_input_port(m), ACTUATION_PORTS[i])

        box_state = held(plant.get_state_output_port(ph.box), "box_hold")
        # (the pose sensor's systems without a Diagram level of their own:
        # each level costs its trackers and event collections every step)
        pose = self._pose_sensor = PoseSensor(
            builder, rotation_free=ph.rotation_free, noise=s.sensors.object_pose_noise, period=T)
        sys["pose_sensor"] = pose.system
        builder.Connect(box_state, pose.input_port())
        builder.ExportOutput(pose.get_output_port(), MEASURED_PORTS[-1])

        if s.disturbance.kind != "none":
            push = sys["disturbance"] = builder.AddSystem(box_disturbance(ph, s.disturbance))
            builder.Connect(push.GetOutputPort("generalized_forces"),
                            plant.get_applied_generalized_force_input_port())
            builder.ExportOutput(push.GetOutputPort("force"), "box.disturbance_force")
            builder.ExportOutput(push.GetOutputPort("torque"), "box.disturbance_torque")

        for name, m in zip(ARMS, ph.arms):
            builder.ExportOutput(plant.get_state_output_port(m), f"{name}.state")
            builder.ExportOutput(plant.get_generalized_contact_forces_output_port(m),
                                 f"{name}.generalized_contact_forces")
        builder.ExportOutput(plant.get_state_output_port(ph.box), "box.state")
        builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
        builder.BuildInto(self)
        self.set_name("station")
        self.plant_handles, self.systems, self._scenario = ph, sys, s
        self._penetrations = {}

    @property
    def plant(self):
        return self.plant_handles.plant

    def set_initial_state(self, root_context, normal_forces) -> None:
        """The robot at rest in static contact, each fingertip pressing
        normal_forces[i] into the box (static_penetrations: refused in one
        line where it would crush the box), and each hold holding what it
        reads at t = 0. ``root_context``: a context of this Diagram or of
        one holding it."""
        key = tuple(float(f) for f in normal_forces)
        if key not in self._penetrations:
            self._penetrations[key] = static_penetrations(self._scenario, key)
        plant = self.plant
        set_initial_state(self.plant_handles, plant.GetMyMutableContextFromRoot(root_context),
                          self._scenario, self._penetrations[key])
        for name, system in self.systems.items():
            if name.endswith("_hold"):
                context = system.GetMyMutableContextFromRoot(root_context)
                context.SetDiscreteState(system.get_input_port().Eval(context))

    def initial_pose(self, normal_forces):
        """(box centre, fingertip centres, joint positions) of the robot at
        rest pressing normal_forces (set_initial_state): the simulator's
        truth at t = 0, for the monitors (the slip gauge's zero)."""
        context = self.CreateDefaultContext()
        self.set_initial_state(context, normal_forces)
        box = np.array(self.GetOutputPort("box.state").Eval(context)[:2], float)
        tips, joints = [], []
        for name, kin in zip(ARMS, self.plant_handles.kinematics):
            x = self.GetOutputPort(f"{name}.state").Eval(context)
            joints.append(np.asarray(x[:kin.num_joints], float))
            tips.append(kin.fingertip(joints[-1]))
        return box, tuple(tips), tuple(joints)

    def set_random_state(self, root_context, generator) -> None:
        """Seeds the sensors' noise from ``generator`` (a RandomGenerator),
        the arms' joint sensors first, then the pose sensor: the same seed,
        the same readings, bit for bit."""
        for name in ARMS:
            if f"{name}_sensor" in self.systems:
                self.systems[f"{name}_sensor"].set_random_state(root_context, generator)
        self._pose_sensor.set_random_state(root_context, generator)


def make_station(scenario) -> Station:
    """The station of ``scenario`` (a validated Scenario): module docstring."""
    return Station(scenario)
