"""The controller of the paper's Fig. 3 as one Diagram that reads only what a
robot measures, through named ports, and writes the arms' joint forces.

    arm0.state_measured --+--> LeaderObjectEstimator --x_measured--+-----------------+
    box.pose_measured ----+                                        |                 |
    ReferenceTrajectory --tirt--> BoundaryLayerSlidingController <-+                 |
      | reference                    | u                                             |
      v                              v                                               v
    ObjectForceLaw <--x_measured-- (eqs 1-3) --f_d, m_d--> LoadDistribution <--grasp-- ContactGeometry
                                                            ^ tau'_i    | f_d0, f_d1      ^
    arm{i}.state_measured --> ArmActuation x2 --------------+           |  arm{i}.state_measured
                                (eqs 30-35)  <-------- f_di ------------+
                                   |
                                   +--> arm{i}.actuation (tau_act,i)

Every block runs its steps in C++, built from its formulas: the path is a
TrajectorySource, the TIRT a LinearSystem, the sliding law a
SymbolicVectorSystem, the affine laws are AffineSystems behind Multiplexers
(blocks.py), and the load distributor's certified warm start is C++
systems too (distribution/warm_start.py); Python runs only its selector
every step, and the Python solver on the steps the warm start cannot
certify (or every step where the rows turn: a free box).

The controller's model of the arms is the controller plant (the arms
alone, their model masses; robot/controller_plant.py), read through the
design's ArmDesigns; it is built with no station in the process. Its
internal signals are exported as outputs for a logger (SIGNALS).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer

from dualarm_drake.blocks import add_affine

from dualarm_drake.controller.design import ControllerDesign, make_energy_qp
from dualarm_drake.controller.distribution.load_distributor import LoadDistribution
from dualarm_drake.controller.laws.arm_actuation import ArmActuation, GeneralArmActuation
from dualarm_drake.controller.laws.estimator import LeaderObjectEstimator
from dualarm_drake.controller.laws.grasp_matrix import add_contact_geometry
from dualarm_drake.controller.laws.object_law import ObjectForceLaw
from dualarm_drake.controller.laws.reference import ReferenceTrajectory
from dualarm_drake.controller.laws.sliding import BoundaryLayerSlidingController
from dualarm_drake.robot.description import ACTUATION_PORTS, ARMS, MEASURED_PORTS
#: Its exported signals for the log, each (port name, system key, the
#: system's output port), besides arm{i}.actuation (= tau_act{i}).
SIGNALS = (
    ("reference", "reference", "reference"),
    ("tirt", "reference", "tirt"),
    ("x_measured", "estimator", "x_measured"),
    ("u", "sliding", "u"),
    ("s", "sliding", "s"),
    ("integral", "sliding", "integral"),
    ("f_d", "object_law", "f_d"),
    ("m_d", "object_law", "m_d"),
    ("tau_prime0", "arm0_actuation", "tau_prime"),
    ("tau_prime1", "arm1_actuation", "tau_prime"),
    ("f_d0", "distributor", "f_d0"),
    ("f_d1", "distributor", "f_d1"),
    ("certificate", "distributor", "certificate"),
)


def measurement_predictor(size: int, delay: float):
    """(D, y0) of the prediction x^ = x + d xd of a measured state [x; xd]
    (size entries: positions, then their rates) d seconds ahead, rates
    kept. The station holds its measurements at the control period T
    where T is longer than the plant step (station/station.py): over
    (t_k, t_(k+1)] the controller reads the state of t_k, while its path
    and TIRT are those of t_(k+1), so d = T. Without the prediction the
    sliding integral drives the held state onto the TIRT, and in steady
    motion at v the box runs v T ahead of it. Exact for a constant
    velocity, off by d^2 a / 2 under an acceleration a (docs/theory.md
    §14)."""
    n = size // 2
    D = np.eye(size)
    D[:n, n:] = delay * np.eye(n)
    return D, np.zeros(size)


class Controller(Diagram):
    """make_controller's Diagram (module docstring).

    Attributes:
        design: the ControllerDesign it was built from.
        systems: its named subsystems ("estimator", "reference", "sliding",
            "object_law", "distributor", "contact_geometry",
            "arm{i}_actuation"); an ``edit`` may have replaced some (None).
    """

    def __init__(self, scenario, design: ControllerDesign, *, edit=None):
        super().__init__()
        s, k, d = scenario, scenario.controller, design
        T, G = d.control_period, d.gains
        kin = d.kinematics
        builder = DiagramBuilder()
        sys = {}
        est = sys["estimator"] = builder.AddSystem(LeaderObjectEstimator(
            kin[0], d.grasp_offsets[0], source=s.sensors.object_position,
            turning=d.rotation_free, roll0=d.rolls[0], tip_roll0=d.tip_rolls[0],
            tip_angle0=d.tip_angles0[0]))
        ref = sys["reference"] = builder.AddSystem(
            ReferenceTrajectory(d.path, G["kp"], G["kv"], T, held=d.held_between_instants))
        sl = sys["sliding"] = builder.AddSystem(BoundaryLayerSlidingController(
            kp=G["kp"], kv=G["kv"], B=G["B"], C=G["C"], eta=G["eta"], u_tilde_ub=d.u_tilde_ub,
            omega_max=G["omega_max"], mode=k.mode, period=T))
        law = sys["object_law"] = builder.AddSystem(ObjectForceLaw(
            object_mass=d.model_object_mass, object_inertia=d.model_object_inertia,
            kp=G["kp"], kv=G["kv"], gravity=d.gravity))
        dist = sys["distributor"] = builder.AddNamedSystem("load_distributor", LoadDistribution(
            make_energy_qp(s, d.limits, d.arms), internal_force=s.distributor.internal_force,
            paper_g=d.paper_g, release_rate=s.distributor.squeeze_release_rate, period=T,
            initial_forces=d.f_static, initial_side=d.static_side, rows_turn=d.rotation_free,
            compiled_warm_start=s.distributor.compiled_warm_start))
        # (added without a Diagram level of its own: each level costs its
        # trackers and event collections every step)
        geometry = add_contact_geometry(builder, d.fingertip_radii, kin, turning=d.rotation_free)
        sys["contact_geometry"] = geometry.system
        for i, name in enumerate(ARMS):
            a = d.arms[i]
            if a.linear:
                sys[f"{name}_actuation"] = builder.AddSystem(ArmActuation(
                    J=a.J, base=a.base, grasp_offset=d.grasp_offsets[i], H=a.H, g=a.g,
                    kp=k.kp, kv=k.kv, turning=d.path.turns, roll=d.rolls[i],
                    augmented=d.augmented, name=f"{name}_actuation"))
            else:
                sys[f"{name}_actuation"] = builder.AddSystem(GeneralArmActuation(
                    kinematics=a.kinematics, model=a.model, grasp_offset=d.grasp_offsets[i],
                    kp=k.kp, kv=k.kv, turning=d.path.turns, roll=d.rolls[i],
                    augmented=d.augmented, tip_roll=d.tip_rolls[i],
                    tip_angle0=d.tip_angles0[i], free=d.rotation_free,
                    posture=d.postures[i], name=f"{name}_actuation"))
        if dist.leaf.qp.varying_jacobians:
            # the energy's Hessian blockdiag(J_i(q) J_i(q)^T), each step's
            jac = builder.AddNamedSystem("jacobians", Multiplexer(
                [2 * a.kinematics.num_joints for a in d.arms]))
            for i, name in enumerate(ARMS):
                builder.Connect(sys[f"{name}_actuation"].GetOutputPort("jacobian"),
                                jac.get_input_port(i))
            builder.Connect(jac.get_output_port(), dist.GetInputPort("jacobians"))

        # The measured ports, each fanned out to its readers (through the
        # one-period predictor where the station holds them: measurement_
        # predictor).
        arm_ports, pose_port = MEASURED_PORTS[:-1], MEASURED_PORTS[-1]
        readers = {port: [geometry.GetInputPort(f"arm{i}_state"),
                          sys[f"{name}_actuation"].GetInputPort("arm_state")]
                   for i, (name, port) in enumerate(zip(ARMS, arm_ports))}
        readers[arm_ports[0]].insert(0, est.GetInputPort("arm0_state"))
        readers[pose_port] = [est.GetInputPort("pose")]
        sizes = {port: 2 * k.num_joints for port, k in zip(arm_ports, kin)}
        sizes[pose_port] = 6
        delay = d.measurement_delay
        for port, (first, *rest) in readers.items():
            if delay > 0.0:
                ahead = sys[f"{port}_predictor"] = add_affine(
                    builder, f"{port}_predictor", [(port, sizes[port])], "predicted",
                    *measurement_predictor(sizes[port], delay))
                builder.ExportInput(ahead.GetInputPort(port), port)
                for destination in (first, *rest):
                    builder.Connect(ahead.get_output_port(), destination)
                continue
            builder.ExportInput(first, port)
            for destination in rest:
                builder.ConnectInput(port, destination)

        c = builder.Connect
        c(ref.GetOutputPort("tirt"), sl.GetInputPort("tirt"))
        c(est.GetOutputPort("x_measured"), sl.GetInputPort("x_measured"))
        c(ref.GetOutputPort("reference"), law.GetInputPort("reference"))
        c(est.GetOutputPort("x_measured"), law.GetInputPort("x_measured"))
        c(sl.GetOutputPort("u"), law.GetInputPort("u"))
        c(law.GetOutputPort("f_d"), dist.GetInputPort("f_d"))
        c(law.GetOutputPort("m_d"), dist.GetInputPort("m_d"))
        c(est.GetOutputPort("x_measured"), geometry.GetInputPort("x_measured"))
        c(geometry.GetOutputPort("grasp"), dist.GetInputPort("grasp"))
        for i, name in enumerate(ARMS):
            act = sys[f"{name}_actuation"]
            c(ref.GetOutputPort("reference"), act.GetInputPort("reference"))
            c(act.GetOutputPort("tau_prime"), dist.GetInputPort(f"tau_prime{i}"))
            c(dist.GetOutputPort(f"f_d{i}"), act.GetInputPort("f_d"))
            if d.augmented is not None:
                c(sl.GetOutputPort("u"), act.GetInputPort("u"))
            if d.augmented not in (None, "locked") or (d.rotation_free and not d.arms[i].linear):
                c(est.GetOutputPort("x_measured"), act.GetInputPort("x_measured"))

        exports = {port: (f"{name}_actuation", "tau_act")
                   for name, port in zip(ARMS, ACTUATION_PORTS)}
        exports.update({port: (key, output) for port, key, output in SIGNALS})
        if dist.leaf.qp.varying_jacobians:   # (for the log: the energy's J_c,i(q))
            exports.update({f"jacobian{i}": (f"{name}_actuation", "jacobian")
                            for i, name in enumerate(ARMS)})
        if edit is not None:
            edit(builder, sys, exports)
        for port, (key, output) in exports.items():
            source = sys[key] if isinstance(key, str) else key
            builder.ExportOutput(source.GetOutputPort(output), port)
        builder.BuildInto(self)
        self.set_name("controller")
        self.design, self.systems = d, sys

    def set_initial_state(self, root_context, x_measured=None) -> None:
        """The TIRT started at the measured object state (eq 83), as the
        estimator reads it in ``root_context`` (its inputs connected or
        fixed), or at ``x_measured`` when given."""
        if x_measured is None:
            est = self.systems["estimator"]
            x_measured = est.GetOutputPort("x_measured").Eval(est.GetMyContextFromRoot(root_context))
        if self.systems.get("reference") is not None:  # (None: replaced by a replay, bench.py)
            self.systems["reference"].set_initial_state(root_context, x_measured)


def make_controller(scenario, design: ControllerDesign, *, edit=None) -> Controller:
    """The controller of ``scenario`` from its ``design`` (module
    docstring). ``edit`` (builder, systems, exports), when given, changes
    the wiring before the outputs are exported and the Diagram is built
    (bench.py's ablations replace one system by a replay: ``exports`` maps
    each exported port to (system key or system, output port name))."""
    return Controller(scenario, design, edit=edit)
