"""The station and the controller apart: each built and driven alone through
its named ports, and joined by name in the closed loop."""

import ast
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from dualarm_drake.controller.controller import make_controller
from dualarm_drake.controller.design import design_controller
from dualarm_drake.scenario.config import load_scenario, replace, shipped_scenarios
from dualarm_drake.simulation.diagram import (build_diagram, design_for, measure_initial_state,
                                              set_initial_conditions)
from dualarm_drake.simulation.simulate import simulate
from dualarm_drake.robot.description import ACTUATION_PORTS, MEASURED_PORTS
from dualarm_drake.station.station import make_station


def _port_names(system, kind):
    n = getattr(system, f"num_{kind}_ports")()
    return [getattr(system, f"get_{kind}_port")(i).get_name() for i in range(n)]


def test_the_closed_loop_is_the_two_halves_joined_by_name():
    handles = build_diagram(load_scenario("paper_ramp"))
    diagram, station, controller = handles.diagram, handles.station, handles.controller
    assert diagram.GetSubsystemByName("station") is station
    assert diagram.GetSubsystemByName("controller") is controller
    assert _port_names(controller, "input") == list(MEASURED_PORTS) == [
        "arm0.state_measured", "arm1.state_measured", "box.pose_measured"]
    assert set(ACTUATION_PORTS) <= set(_port_names(controller, "output"))
    assert set(MEASURED_PORTS) <= set(_port_names(station, "output"))
    assert _port_names(station, "input") == ["arm0.actuation", "arm1.actuation"]
    # Each controller input is fed by the station's port of the same name,
    # and each station input by the controller's.
    for (dest, index), (src, port) in diagram.connection_map().items():
        if dest is controller:
            assert src is station
            assert (controller.get_input_port(index).get_name()
                    == station.get_output_port(port).get_name())
        if dest is station:
            assert src is controller
            assert (station.get_input_port(index).get_name()
                    == controller.get_output_port(port).get_name())


@pytest.mark.parametrize("name", ["paper_ramp", "free_ramp"])
def test_the_controller_alone_equals_the_closed_loop(name):
    """Built with no station, its measured ports fixed to what the closed
    loop's station gives at t = 0: one step's actuation equals the closed
    loop's, to 1e-12."""
    s = load_scenario(name)
    handles = build_diagram(s)
    root = handles.diagram.CreateDefaultContext()
    set_initial_conditions(handles, root, s)
    station_context = handles.station.GetMyContextFromRoot(root)
    measured = {p: np.array(handles.station.GetOutputPort(p).Eval(station_context))
                for p in MEASURED_PORTS}
    closed = [np.array(handles.controller.GetOutputPort(p).Eval(
        handles.controller.GetMyContextFromRoot(root))) for p in ACTUATION_PORTS]

    # The controller alone: its design from the same measurement, no station.
    design = design_controller(s, measure_initial_state(s, make_station(s)))
    alone = make_controller(s, design)
    context = alone.CreateDefaultContext()
    for port, value in measured.items():
        alone.GetInputPort(port).FixValue(context, value)
    alone.set_initial_state(context)
    for port, expected in zip(ACTUATION_PORTS, closed):
        got = alone.GetOutputPort(port).Eval(context)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        assert np.linalg.norm(expected) > 1.0  # the squeeze and the weight: tens of N


@pytest.mark.parametrize("name", ["paper_ramp", "free_ramp"])
def test_the_controller_alone_steps_as_the_closed_loop(name):
    """One control step: the controller alone, its inputs fixed to the
    station's measured ports at t = 0, advanced by one period, then fixed
    to the closed loop's measured ports at t = T, gives the closed loop's
    actuation at t = T, to 1e-12 (its TIRT, sliding integral and
    distributor memory advanced as in the loop)."""
    s = load_scenario(name)
    T = s.control_period()
    handles = build_diagram(s)
    loop = Simulator(handles.diagram)
    set_initial_conditions(handles, loop.get_mutable_context(), s)
    root = loop.get_mutable_context()
    station_context = handles.station.GetMyContextFromRoot(root)

    def measured():
        return {p: np.array(handles.station.GetOutputPort(p).Eval(station_context))
                for p in MEASURED_PORTS}
    at_0 = measured()
    loop.AdvanceTo(T)
    at_T = measured()
    expected = [np.array(handles.controller.GetOutputPort(p).Eval(
        handles.controller.GetMyContextFromRoot(root))) for p in ACTUATION_PORTS]

    alone = make_controller(s, handles.design)
    sim = Simulator(alone)
    context = sim.get_mutable_context()
    for port, value in at_0.items():
        alone.GetInputPort(port).FixValue(context, value)
    alone.set_initial_state(context)
    sim.AdvanceTo(T)
    for port, value in at_T.items():
        alone.GetInputPort(port).FixValue(context, value)
    for port, want in zip(ACTUATION_PORTS, expected):
        np.testing.assert_allclose(alone.GetOutputPort(port).Eval(context), want,
                                   rtol=1e-12, atol=1e-12)
    assert not np.allclose(at_T["arm0.state_measured"], at_0["arm0.state_measured"], 0, 0)


def test_the_controller_runs_in_a_process_without_the_station():
    """Built from a measurement made by hand, in a fresh interpreter: no
    module of the station, the simulation or the monitors is imported, and
    the controller computes a finite actuation that holds the box up."""
    code = textwrap.dedent("""
        import sys
        import numpy as np
        from dualarm_drake.controller.controller import make_controller
        from dualarm_drake.controller.design import InitialMeasurement, design_controller
        from dualarm_drake.scenario.config import load_scenario
        s = load_scenario("paper_ramp")
        # fingertips on the faces of the box at (0, 0): x = -/+(0.1 + 0.02)
        arms = (np.array([0.0, 0.88, 0.0, 0.0]), np.array([0.0, 0.88, 0.0, 0.0]))
        m = InitialMeasurement(arm_states=arms, box_pose=np.zeros(6))
        controller = make_controller(s, design_controller(s, m))
        context = controller.CreateDefaultContext()
        controller.GetInputPort("arm0.state_measured").FixValue(context, arms[0])
        controller.GetInputPort("arm1.state_measured").FixValue(context, arms[1])
        controller.GetInputPort("box.pose_measured").FixValue(context, np.zeros(6))
        controller.set_initial_state(context)
        tau = [controller.GetOutputPort(f"arm{i}.actuation").Eval(context) for i in (0, 1)]
        loaded = sorted(k for k in sys.modules if k.startswith(
            ("dualarm_drake.station", "dualarm_drake.simulation", "dualarm_drake.monitoring")))
        print(repr((loaded, [[float(v) for v in t] for t in tau])))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    loaded, tau = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert loaded == []
    assert np.all(np.isfinite(tau))
    # each arm's joint 1 (vertical) lifts its link masses and half the box
    assert tau[0][0] > 29.43 and tau[1][0] > 29.43


def test_the_controller_builds_without_a_station_from_a_measurement():
    """The design reads a measurement, not the station: a box measured 5 mm
    to the right moves both grasp offsets by 5 mm."""
    s = load_scenario("paper_ramp")
    m = measure_initial_state(s, make_station(s))
    shifted = type(m)(arm_states=m.arm_states, box_pose=m.box_pose + [0.005, 0, 0, 0, 0, 0])
    d0, d1 = design_controller(s, m), design_controller(s, shifted)
    for a, b in zip(d0.grasp_offsets, d1.grasp_offsets):
        np.testing.assert_allclose(b - a, [0.005, 0.0], rtol=0, atol=1e-15)
    controller = make_controller(s, d1)
    assert controller.num_input_ports() == 3


def test_the_station_alone_drops_the_box_without_the_squeeze():
    """Zero actuation on the station alone: nothing but the controller's
    squeeze holds the box, so it falls out of the grasp (and the arms'
    first links with it)."""
    s = load_scenario("paper_ramp")
    station = make_station(s)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    design = design_for(s)
    station.set_initial_state(context, design.initial_normal_forces)
    station.set_random_state(context, RandomGenerator(s.seed))
    for port in ACTUATION_PORTS:
        station.GetInputPort(port).FixValue(context, np.zeros(2))
    y0 = station.GetOutputPort("box.state").Eval(context)[1]
    simulator.AdvanceTo(0.5)
    box = station.GetOutputPort("box.state").Eval(context)
    # free fall for 0.5 s: 1.2 m; the box is gone well past its half height
    assert y0 - box[1] > 1.0, box
    assert box[3] < -4.0  # falling at ~ g t
    # what a monitor reads: no fingertip touches the box any more
    results = station.GetOutputPort("contact_results").Eval(context)
    assert results.num_point_pair_contacts() == 0


@pytest.mark.parametrize("name", ["free_ramp", "revolute_ramp"])
def test_the_measured_ports_are_what_the_controller_reads(name):
    """The design's measurement is the station's measured ports at t = 0:
    the box pose sensor's pose and each arm's held joint state, bit for
    bit the closed loop's measured ports after set_initial_conditions (the
    same station, seed and squeeze), which are the plant's own state: each
    arm at rest, its fingertip on its face of the box, level with the
    box's centre, pressed in by the initial squeeze's penetration f_n / k
    (point contact at rest: 0.28 mm of 27.8 N at k = 1e5 N/m on free_ramp,
    measured to rounding)."""
    s = load_scenario(name)
    m = measure_initial_state(s, make_station(s))
    np.testing.assert_array_equal(m.box_pose, np.r_[s.object.initial_position, 0.0, 0, 0, 0])
    handles = build_diagram(s)
    root = handles.diagram.CreateDefaultContext()
    set_initial_conditions(handles, root, s)
    station_context = handles.station.GetMyContextFromRoot(root)
    loop = [np.array(handles.station.GetOutputPort(p).Eval(station_context))
            for p in MEASURED_PORTS]
    np.testing.assert_array_equal(m.box_pose, loop[2])
    plant, ph = handles.plant, handles.plant_handles
    plant_context = plant.GetMyContextFromRoot(root)
    box = plant.GetPositions(plant_context, ph.box)
    reach = 0.5 * s.object.size[0]
    for i, (arm, f_n) in enumerate(zip(ph.arms, handles.design.initial_normal_forces)):
        q, v = plant.GetPositions(plant_context, arm), plant.GetVelocities(plant_context, arm)
        assert len(m.arm_states[i]) == 4 and not np.any(v)
        np.testing.assert_array_equal(m.arm_states[i], loop[i])
        np.testing.assert_array_equal(m.arm_states[i], np.r_[q, v])
        tip = ph.arm_models[i].fingertip_frame.CalcPoseInWorld(plant_context).translation()
        r = getattr(s, f"arm{i}").fingertip_radius
        assert f_n > 20.0
        assert abs(tip[0] - box[0]) - (reach + r) == pytest.approx(-f_n / s.contact.stiffness,
                                                                  abs=1e-12)
        assert tip[1] == pytest.approx(box[1], abs=1e-12)


@pytest.mark.parametrize("contact_model", ["point", "hydroelastic"])
@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_runs_under_each_contact_model(name, contact_model):
    """0.5 s of each shipped scenario under each contact model: completed,
    the grasp held."""
    s = replace(load_scenario(name), **{"contact.model": contact_model, "duration": 0.5})
    run = simulate(scenario=s, figures=False)
    assert run.status == "completed", run.summary["reason"]
    assert run.summary["grasp_held"]
    assert run.summary["slip_max"] < 1e-3
