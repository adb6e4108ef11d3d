"""The plant alone, driven open loop by a run's logged joint forces.

Two uses: a check that the logs hold exactly the actuation that was applied
(the replay retraces the closed loop's motion bit for bit), and the
benchmark's second baseline: the physics of the closed loop's own motion,
with the control stack replaced by a C++ TrajectorySource.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from dualarm_drake.station.plant import add_plant, set_initial_state, static_penetrations
from dualarm_drake.station.station import box_disturbance


def replay_actuation(run, clock=time.process_time):
    """Steps the run's plant from its initial state with the logged tau_act
    held over each plant step (a zero-order hold), and the scenario's
    disturbance, if any. Needs a log sample every plant step
    (logging.period = plant.time_step).

    Returns (us_per_step, state): clock time of Simulator.AdvanceTo per
    plant step, and the plant's state [q; v] at each logged sample time
    (rows), recorded by a VectorLogSink as the closed loop records it.
    """
    s, L = run.scenario, run.logs
    h_step = s.plant.time_step
    t, tau = L["t"], L["tau"]
    if len(t) < 2 or abs((t[1] - t[0]) - h_step) > 1e-12:
        raise ValueError(f"replay needs logging.period = plant.time_step = {h_step}")
    builder = DiagramBuilder()
    h = add_plant(builder, s)
    hold = PiecewisePolynomial.ZeroOrderHold(np.append(t, t[-1] + h_step),
                                             np.vstack([tau, tau[-1]]).T)
    source = builder.AddSystem(TrajectorySource(hold))
    split = builder.AddSystem(Demultiplexer([h.plant.num_actuated_dofs(m) for m in h.arms]))
    builder.Connect(source.get_output_port(), split.get_input_port())
    for i, m in enumerate(h.arms):
        builder.Connect(split.get_output_port(i), h.plant.get_actuation_input_port(m))
    if s.disturbance.kind != "none":
        push = builder.AddSystem(box_disturbance(h, s.disturbance))
        builder.Connect(push.GetOutputPort("generalized_forces"),
                        h.plant.get_applied_generalized_force_input_port())
    logger = LogVectorOutput(h.plant.get_state_output_port(), builder, h_step)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    design = run.handles.design
    set_initial_state(h, h.plant.GetMyMutableContextFromRoot(root), s,
                      static_penetrations(s, design.initial_normal_forces))
    simulator.Initialize()
    c0 = clock()
    simulator.AdvanceTo(t[-1])
    elapsed = clock() - c0
    return 1e6 * elapsed / max(1, round(t[-1] / h_step)), logger.FindLog(root).data().T.copy()
