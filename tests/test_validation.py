"""Bad input gets a clear error naming the field and the allowed range,
before anything is simulated."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from dualarm_drake.controller.uncertainty import u_tilde_bounds
from dualarm_drake.scenario.config import ScenarioError, load_scenario, replace
from dualarm_drake.simulation.diagram import design_for

#: (--set overrides, the field the message must name, a word of the range)
BAD_SETS = [
    (["object.mass=0"], "object.mass", "> 0"),
    (["object.mass=-1"], "object.mass", "> 0"),
    (["object.size=[0, 0.2]"], "object.size[0]", "> 0"),
    (["object.size=[0.2]"], "object.size", "2 numbers"),
    (["object.depth=0"], "object.depth", "> 0"),
    (["arm0.link1_mass=0"], "arm0.link1_mass", "> 0"),
    (["arm1.link2_mass=-2"], "arm1.link2_mass", "> 0"),
    (["arm0.fingertip_radius=0"], "arm0.fingertip_radius", "> 0"),
    (["arm1.fingertip_radius=0.5"], "arm1.fingertip_radius", "half the box"),
    (["contact.mu=-0.1"], "contact.mu", ">= 0"),
    (["contact.stiffness=0"], "contact.stiffness", "> 0"),
    (["contact.model=rigid"], "contact.model", "'point', 'hydroelastic'"),
    (["controller.B=[0, 20]"], "controller.B[0]", "> 0"),
    (["controller.C=[100, -1]"], "controller.C[1]", "> 0"),
    (["controller.eta=[0, 0.5]"], "controller.eta[0]", "> 0"),
    (["controller.omega_max=[0, 100]"], "controller.omega_max[0]", "> 0"),
    (["controller.omega_max=[1000, 100]"], "controller.omega_max[0]", "0.5 / control_period"),
    (["controller.mode=chatter"], "controller.mode", "'sat', 'sign', 'off'"),
    (["plant.time_step=0"], "plant.time_step", "> 0"),
    (["plant.time_step=-0.001"], "plant.time_step", "> 0"),
    (["controller.control_period=0.0005"], "controller.control_period", ">= plant.time_step"),
    (["controller.control_period=0.0015"], "controller.control_period", "integer multiple"),
    (["duration=0"], "duration", "> 0"),
    (["duration=-1"], "duration", "> 0"),
    (["object.mass=.nan"], "object.mass", "finite"),
    (["controller.kp=[.inf, 25]"], "controller.kp[0]", "finite"),
    (["object.mass=abc"], "object.mass", "float"),
    (["seed=1.5"], "seed", "int"),
    (["seed=-1"], "seed", "[0, 4294967295]"),
    (["seed=4294967296"], "seed", "[0, 4294967295]"),
    (["controller.gain=3"], "controller.gain", "allowed keys"),
    (["objects.mass=3"], "objects", "allowed keys"),
    (["reference.waypoints=[[0, 0], [40, 0]]"], "reference.waypoints[1]", "reachable"),
    (["object.initial_position=[40, 0]"], "object.initial_position", "reachable"),
    (["object.initial_position=[0, -16]"], "object.initial_position", "outside [-15.0, 15.0]"),
    (["reference.segment_durations=[0]"], "reference.segment_durations[0]", "> 0"),
    (["reference.segment_durations=[1, 2]"], "reference.segment_durations", "one per segment"),
    (["arm0.initial_joint_positions=[0, 0.5]"], "arm0.initial_joint_positions", "touches the box"),
    (["arm1.initial_joint_positions=[0.5, 0.88]"], "arm1.initial_joint_positions", "on the box face"),
    (["distributor.friction_safety_factor=0.5"], "distributor.friction_safety_factor", ">= 1"),
    (["distributor.solver=cplex"], "distributor.solver", "'clarabel'"),
    (["distributor.on_infeasible=ignore"], "distributor.on_infeasible", "'continue', 'stop'"),
    (["logging.period=0.0001"], "logging.period", "control period"),
    (["logging.period=0.0015"], "logging.period", "integer multiple of the control period"),
    (["logging.period=0.5", "duration=0.3"], "logging.period", "<= duration"),
    (["duration=0.0005"], "duration", ">= the control period"),
    (["duration=0.3005"], "duration", "integer multiple of the log period"),
    (["distributor.kkt_tolerance=1"], "distributor.kkt_tolerance", "<= 1e-3"),
    (["safety.check_period=0"], "safety.check_period", "> 0"),
    (["safety.check_period=0.0001"], "safety.check_period", "plant.time_step"),
    (["uncertainty.object_mass_error=1.5"], "uncertainty.object_mass_error", "< 1"),
    (["disturbance.kind=impulse"], "disturbance.duration", ">= plant.time_step"),
    (["disturbance.kind=impulse", "disturbance.duration=0.0003"], "disturbance.duration",
     ">= plant.time_step"),
    (["disturbance.kind=sinusoid", "disturbance.frequency=1000"], "disturbance.frequency",
     "<= 0.1 / plant.time_step"),
    (["arm0.joint_upper=-20"], "arm0.joint_upper", "> arm0.joint_lower"),
    (["object.mass"], "object.mass", "KEY=VALUE"),
    # The box free to turn: object.rotation, object.inertia, the orientation path.
    (["object.rotation=spinning"], "object.rotation", "'locked', 'free'"),
    (["object.inertia=0"], "object.inertia", "> 0"),
    (["object.inertia=-0.01"], "object.inertia", "> 0"),
    (["object.rotation=free", "reference.orientations=[0]"], "reference.orientations",
     "list of 2 angles"),
    (["object.rotation=free", "reference.orientations=[0, .nan]"], "reference.orientations[1]",
     "finite"),
    (["reference.orientations=[0, 0.5]"], "reference.orientations", "object.rotation = free"),
    (["controller.orientation.kp=0"], "controller.orientation.kp", "> 0"),
    (["controller.orientation.kv=-1"], "controller.orientation.kv", "> 0"),
    (["controller.orientation.B=0"], "controller.orientation.B", "> 0"),
    (["controller.orientation.C=0"], "controller.orientation.C", "> 0"),
    (["controller.orientation.eta=0"], "controller.orientation.eta", "> 0"),
    (["controller.orientation.omega_max=0"], "controller.orientation.omega_max", "> 0"),
    (["controller.orientation.omega_max=600"], "controller.orientation.omega_max",
     "0.5 / control_period"),
    (["controller.control_period=0.002", "controller.orientation.omega_max=300"],
     "controller.orientation.omega_max", "= 250 rad/s"),
    (["controller.orientation.u_tilde_ub=-1"], "controller.orientation.u_tilde_ub", ">= 0"),
    (["object.rotation=free", "disturbance.torque=.inf"], "disturbance.torque", "finite"),
    (["disturbance.torque=0.05"], "disturbance.torque", "object.rotation = free"),
    (["uncertainty.disturbance_torque=-0.1"], "uncertainty.disturbance_torque", ">= 0"),
    (["sensors.object_pose_noise=[0, 0, 0]"], "sensors.object_pose_noise", "4 numbers"),
    (["sensors.object_pose_noise=[0, -0.001, 0, 0]"], "sensors.object_pose_noise[1]", ">= 0"),
    (["sensors.object_position=vision"], "sensors.object_position", "'leader', 'pose_sensor'"),
    (["distributor.moment_balance=maybe"], "distributor.moment_balance", "bool"),
]


@pytest.mark.parametrize("overrides, field, allowed", BAD_SETS,
                         ids=[" ".join(o) for o, _, _ in BAD_SETS])
def test_bad_override_names_field_and_range(overrides, field, allowed):
    """Each refused in one line naming its field: by the schema (load_scenario),
    or, for the grasp's geometry (the reach of the arms, a given initial pose),
    by the station and the design, before anything runs (design_for)."""
    with pytest.raises(ScenarioError) as err:
        design_for(load_scenario("paper_ramp", overrides))
    message = str(err.value)
    assert field in message and allowed in message, message


def test_unknown_yaml_key_in_a_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("name: x\nobject:\n  mass: 1.0\n  colour: red\n")
    with pytest.raises(ScenarioError, match=r"unknown key 'object.colour'.*mass, size"):
        load_scenario(str(f))


def test_wrong_type_in_a_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("controller:\n  kp: 25\n")
    with pytest.raises(ScenarioError, match=r"controller.kp = 25: must be a list"):
        load_scenario(str(f))


def test_yaml_boolean_word_for_a_string_field(tmp_path):
    """YAML reads a bare off as false: in a file that is an error saying to
    quote it; on --set a string field's VALUE is the word itself."""
    f = tmp_path / "s.yaml"
    f.write_text("controller:\n  mode: off\n")
    with pytest.raises(ScenarioError, match=r"controller.mode = False: must be a string.*quote"):
        load_scenario(str(f))
    f.write_text("controller:\n  mode: 'off'\n")
    assert load_scenario(str(f)).controller.mode == "off"


def test_yaml_syntax_error(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("object: {mass: 1\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(str(f))


def test_missing_file_and_unknown_name():
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("/nonexistent/scenario.yaml")
    with pytest.raises(ScenarioError, match=r"unknown scenario 'paper_rmap'.*paper_ramp"):
        load_scenario("paper_rmap")


def test_duration_argument_is_validated():
    with pytest.raises(ScenarioError, match=r"duration = -2.0: must be > 0"):
        load_scenario("paper_ramp", duration=-2.0)


def test_valid_overrides_apply():
    s = load_scenario("paper_ramp", ["object.mass=3", "controller.mode=off",
                                     "contact.stiffness=2e5", "controller.u_tilde_ub=null",
                                     "controller.C=[25, 25]", "controller.B=[10, 10]"])
    assert s.object.mass == 3.0 and s.controller.mode == "off"
    assert s.contact.stiffness == 2e5 and s.controller.u_tilde_ub is None


@pytest.mark.parametrize("argv, field", [
    (["run", "paper_ramp", "--set", "object.mass=-1"], "object.mass"),
    (["run", "nope"], "unknown scenario"),
    (["run", "paper_ramp", "--duration", "0"], "duration"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, argv, field):
    proc = subprocess.run([sys.executable, "-m", "dualarm_drake", *argv, "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()  # nothing started


def test_initial_position_off_the_first_waypoint_is_accepted():
    """The TIRT absorbs an initial error (eq 83): the box may start off
    reference.waypoints[0], within the arms' reach."""
    s = load_scenario("paper_ramp", ["object.initial_position=[0.3,-0.2]"])
    assert s.object.initial_position == [0.3, -0.2] and s.reference.waypoints[0] == [0.0, 0.0]


def test_computed_u_tilde_bound_runs_for_large_arm_mass_errors(tmp_path):
    """ut_ub computed from the bounds (u_tilde_ub = null) exists for every
    admitted model error (uncertainty.py: the arms' inertia is in the
    balance), so arm_mass_error = 0.2 runs, with the bound in its summary."""
    from dualarm_drake.cli import EXIT_OK, main
    out = tmp_path / "o"
    code = main(["run", "paper_ramp", "--set", "controller.u_tilde_ub=null",
                 "--set", "controller.C=[25, 25]", "--set", "controller.B=[10, 10]",
                 "--set", "uncertainty.arm_mass_error=0.2", "--duration", "0.3",
                 "--no-figures", "--out", str(out)])
    assert code == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    # exact box (d = 0): ut_ub,j = (eps_a M_j (A_j + g_j) + M_j eta_j) / m^0 at the
    # heaviest true arms the model admits, M = [2, 6] / (1 - 0.2) = [2.5, 7.5] kg,
    # A = Kv |v| = 10 m/s^2, eta = 0.5, m^0 = 1 kg
    np.testing.assert_allclose(summary["u_tilde_ub"][:2],
                               [0.2 * 2.5 * 10 + 2.5 * 0.5, 0.2 * 7.5 * 19.81 + 7.5 * 0.5],
                               rtol=1e-12)


def test_design_failure_is_bad_input_before_anything_is_written(tmp_path, capsys):
    """A scenario the controller design cannot serve (a ScenarioError while
    the design is derived: here no ut_ub bounds the declared errors of a
    box free to turn) is a one-line error, exit 2, no output folder: the
    design is computed before the folder is made."""
    from dualarm_drake.cli import EXIT_BAD_INPUT, main

    out = tmp_path / "o"
    code = main(["run", "free_ramp", "--set", "controller.u_tilde_ub=null",
                 "--set", "controller.kp=[100, 100]", "--set", "controller.kv=[20, 20]",
                 "--set", "uncertainty.arm_mass_error=0.1", "--out", str(out)])
    assert code == EXIT_BAD_INPUT == 2
    assert not out.exists()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "uncertainty: no ut_ub" in lines[0], lines


def test_replace_rejects_unknown_paths_and_wrong_types():
    from dualarm_drake.scenario.config import replace
    s = load_scenario("paper_ramp")
    with pytest.raises(ScenarioError, match=r"unknown key 'controller.gain': allowed keys at 'controller' are mode, kp"):
        replace(s, **{"controller.gain": 3})
    with pytest.raises(ScenarioError, match=r"distributor.paper_tau_prime = 'yes': must be true or false"):
        replace(s, **{"distributor.paper_tau_prime": "yes"})
    with pytest.raises(ScenarioError,
                       match=r"distributor.compiled_warm_start = 'on': must be true or false"):
        replace(s, **{"distributor.compiled_warm_start": "on"})
    r = replace(s, **{"contact.mu": 0.2, "controller.kp": [30.0, 30.0]})
    assert r.contact.mu == 0.2 and r.controller.kp == [30.0, 30.0]
    assert s.contact.mu == 0.5 and s.controller.kp == [25.0, 25.0]  # the original is untouched


def test_scenario_yaml_round_trip_keeps_nulls():
    from dualarm_drake.scenario.config import dump_scenario, scenario_from_yaml
    s = load_scenario("paper_ramp", ["controller.u_tilde_ub=null", "controller.C=[25, 25]",
                                     "controller.B=[10, 10]", "arm0.effort_limit=80",
                                     "distributor.squeeze_release_rate=null"])
    again = scenario_from_yaml(dump_scenario(s))
    assert again == s
    assert again.controller.u_tilde_ub is None and again.distributor.squeeze_release_rate is None


def test_free_box_fields():
    """The fields of a box free to turn (object.rotation = free): accepted
    where they can act, their validation through replace() too (no YAML
    typing there)."""
    from dualarm_drake.scenario.config import replace
    s = load_scenario("paper_ramp", [
        "object.rotation=free", "object.inertia=0.02", "reference.orientations=[0, 0.5236]",
        "disturbance.torque=0.05", "uncertainty.disturbance_torque=0.05",
        "sensors.object_pose_noise=[1e-4, 1e-3, 1e-3, 1e-2]", "sensors.object_position=pose_sensor",
        "distributor.moment_balance=false", "controller.orientation.u_tilde_ub=null"])
    assert s.object_inertia() == 0.02 and not s.moment_balance()
    assert s.reference.orientations == [0.0, 0.5236]
    # A locked box takes a zero torque and zero orientations (they do nothing).
    load_scenario("paper_ramp", ["reference.orientations=[0, 0]", "disturbance.torque=0"])
    with pytest.raises(ScenarioError, match=r"distributor.moment_balance = 'yes': must be true, false or null"):
        replace(s, **{"distributor.moment_balance": "yes"})
    with pytest.raises(ScenarioError,
                       match=r"disturbance.torque = 0.05: must be 0 while object.rotation = 'locked'"):
        replace(s, **{"object.rotation": "locked"})
    with pytest.raises(ScenarioError, match=r"reference.orientations = 0.5: must be null or a list of 2"):
        replace(s, **{"reference.orientations": 0.5})


def test_effort_limits_too_low_to_hold_the_box_are_refused_before_the_run(tmp_path):
    """Effort limits no split of the box's weight can meet: one line naming
    the field, exit 2, nothing written (design_controller solves the
    static hold before the output folder is made)."""
    from dualarm_drake.cli import main
    from dualarm_drake.simulation.diagram import design_for
    with pytest.raises(ScenarioError, match=r"arm0.effort_limit = 1: must let the arms hold"):
        design_for(load_scenario("paper_ramp", ["arm0.effort_limit=1"]))
    out = tmp_path / "run"
    assert main(["run", "paper_ramp", "--set", "arm0.effort_limit=1", "--out", str(out)]) == 2
    assert not out.exists()
    # a limit the hold meets runs (its infeasible steps relaxed, not a failure)
    design_for(load_scenario("paper_ramp", ["arm0.effort_limit=45"]))
    # and a grasp that friction cannot hold is refused too, naming mu
    with pytest.raises(ScenarioError, match=r"^contact.controller_mu = 0.0: must let friction"):
        design_for(load_scenario("paper_ramp", ["arm0.effort_limit=1000",
                                                "contact.controller_mu=0"]))


def test_one_arm_effort_limited_the_other_unbounded():
    """arm0.effort_limit alone: arm 1's effort rows are unbounded (an
    infinite bound, not a large number, which stalled Clarabel), and the
    carry runs, its steps beyond arm 0's limit relaxed and counted."""
    from dualarm_drake.controller.design import grasp_limits, u_tilde_ub
    from dualarm_drake.simulation.simulate import simulate
    s = load_scenario("paper_ramp", ["arm0.effort_limit=45", "duration=0.3"])
    assert grasp_limits(s, u_tilde_ub(s)).effort_limits == [45.0, 45.0, math.inf, math.inf]
    S = simulate(scenario=s, figures=False).summary
    assert S["status"] == "completed" and S["grasp_held"]
    assert 50 <= S["infeasible_steps"] <= 200 and S["uncertified_steps"] == 0  # measured 108
    assert S["kkt_residual_max"] < 1e-14                                       # measured 8.5e-16


@pytest.mark.parametrize("text, message", [
    ("object.mass: 3\n", "unknown key 'object.mass' at line 1"),
    ("3: 4\n", "unknown key '3' at line 1"),
    ("object: {mass: 1, mass: 2}\n", "duplicate key 'object.mass' at line 1"),
    ("duration: 1.0\nobject:\n  mass: 1\n  mass: 2\n", "duplicate key 'object.mass' at line 4"),
])
def test_a_scenario_file_with_a_key_that_is_not_one_is_refused(tmp_path, text, message):
    """Keys in a file are names, nested by section, each given once (YAML
    would keep the last of two, silently)."""
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(str(path))


def test_yaml_merge_keys_are_names_too(tmp_path):
    """<<: *anchor merges a mapping under the keys given beside it."""
    path = tmp_path / "merge.yaml"
    path.write_text("arm0: &arm {link1_mass: 2.0, effort_limit: 1000}\n"
                    "arm1: {<<: *arm, effort_limit: 900}\n")
    s = load_scenario(str(path))
    assert s.arm1.link1_mass == 2.0 and s.arm1.effort_limit == 900 and s.arm0.effort_limit == 1000


def test_a_sweep_whose_seeds_pass_2_to_the_32_is_refused_first(tmp_path):
    from dualarm_drake.experiments.sweep import sweep
    with pytest.raises(ScenarioError, match=r"seed = 4294967295: must be <= 4294967294"):
        sweep(load_scenario("robust_ramp", ["seed=4294967295"]), 2, tmp_path / "sweep")
    assert not (tmp_path / "sweep").exists()


def test_bench_checks_every_run_length_it_times_first(tmp_path, capsys):
    """bench times duration, duration / 2 and duration / 4: each must be a
    multiple of the log period, checked before the first timed run."""
    from dualarm_drake.cli import main
    assert main(["bench", "paper_ramp", "--duration", "0.25", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--duration 0.25: bench also times runs of 0.0625 s" in err[0]
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("override", ["controller.u_tilde_ub=[1e300, 1e300]",
                                      "distributor.min_normal_force=1e300",
                                      "distributor.tangential_margin=[1e300, 0]",
                                      "distributor.min_normal_force=5000"])
def test_a_squeeze_that_would_crush_the_box_is_refused_before_the_run(override):
    """Margins or bounds whose static hold presses a fingertip deeper than
    its radius (2000 N at 1e5 N/m and 2 cm): one line naming the fields
    that set the squeeze, before the run (SAP's NaN named none of them)."""
    from dualarm_drake.simulation.diagram import design_for
    with pytest.raises(ScenarioError, match=r"must let the box be held without crushing it"):
        design_for(load_scenario("paper_ramp", [override]))


@pytest.mark.parametrize("overrides, field", [
    (["controller.u_tilde_ub=null"], "controller.kp[0]"),
    (["controller.u_tilde_ub=null", "controller.C=[25, 25]"], "controller.kv[0]"),
    (["object.rotation=free", "controller.orientation.u_tilde_ub=null",
      "controller.orientation.kp=50"], "controller.orientation.kp"),
])
def test_a_computed_bound_needs_the_gains_it_assumes(overrides, field):
    """ut_ub computed from the bounds assumes |u| <= ut_ub + eta, eq 93 with
    Kp = C and Kv = B: other gains are refused in one line naming them."""
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper_ramp", overrides)
    assert str(err.value).startswith(field) and "u_tilde_ub is null" in str(err.value)
    # given, any gains go
    load_scenario("paper_ramp", ["controller.kp=[30, 30]"])


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_an_unreachable_path_is_refused_before_any_run(tmp_path, capsys, command):
    """The grasp's geometry (the path within the arms' reach) is checked by
    the station and the design: every command refuses it in one line, exit
    2, before a run starts or a file is written."""
    from dualarm_drake.cli import main
    out = tmp_path / "o"
    args = [command, "robust_ramp", "--set", "reference.waypoints=[[0, 0], [30, 30]]",
            "--out", str(out)]
    if command == "sweep":
        args += ["--samples", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference.waypoints[1]" in err[0] and "reachable" in err[0], err
    assert not out.exists()


def test_a_coupling_without_a_fixed_point_is_refused_in_one_line():
    """On a box free to turn the arms' unequal masses couple theta with x,
    y; with the paper's arm law and 10 % arm errors the coupled bounds'
    loop gain is 1.48 (measured): no ut_ub bounds u~, refused in one line
    that names the errors and the remedies. 5 % has a fixed point, and
    the augmented object one at 10 %."""
    paper = {"controller.kp": [100.0, 100.0], "controller.kv": [20.0, 20.0],
             "controller.u_tilde_ub": None}
    s = replace(load_scenario("free_ramp"), **paper, **{"uncertainty.arm_mass_error": 0.1})
    with pytest.raises(ScenarioError) as err:
        u_tilde_bounds(s)
    message = str(err.value)
    assert "\n" not in message and message.startswith("uncertainty: no ut_ub")
    assert "loop gain is 1.48" in message and "augmented_object" in message
    assert np.all(np.isfinite(u_tilde_bounds(replace(s, **{"uncertainty.arm_mass_error": 0.05}))))
    assert np.all(np.isfinite(u_tilde_bounds(replace(s, **{"controller.augmented_object": True}))))
    # the augmented object's bound does not contain u: no Kp = C needed
    load_scenario("free_ramp", ["controller.augmented_object=true", "controller.u_tilde_ub=null"])
    with pytest.raises(ScenarioError, match="augmented_object"):
        load_scenario("free_ramp", ["controller.u_tilde_ub=null"])
    with pytest.raises(ScenarioError, match="uncertainty.contact_offset"):
        load_scenario("free_ramp", ["uncertainty.contact_offset=0.1"])
    # mode off has no u to bound: any gains with a computed ut_ub
    load_scenario("paper_ramp", ["controller.mode=off", "controller.u_tilde_ub=null"])


@pytest.mark.parametrize("overrides, message", [
    # a TIRT whose discretised poles leave the unit circle (it overflowed)
    (["controller.kv=[3000,3000]"], "controller.kv[0] = 3000.0: must be <= 500 at the control "
                                    "period 0.001 s"),
    (["controller.kp=[1e6,1e6]", "controller.kv=[200,200]"],
     "controller.kp[0] = 1000000.0: must be <= 250000"),
    (["controller.B=[600,600]"], "controller.B[0] = 600.0: must be <= 500"),
    (["object.rotation=free", "controller.orientation.kv=900"],
     "controller.orientation.kv = 900.0: must be <= 500"),
    # horizons bounded before anything is allocated (a 21.8 TiB array, a
    # 20,000 s Python loop)
    (["reference.segment_durations=[1e9]"], "reference.segment_durations = [1000000000.0]: "
                                            "must be a path that ends"),
    (["controller.kp=[1e-4,1e-4]"], "controller.kp[0] = 0.0001: must be >= 0.02513 with kv = 10 "
                                    "(the TIRT's settling after the path, 5 kv/kp = 500000 s"),
    (["duration=1e7"], "duration = 10000000.0: must be <= 2000 s"),
])
def test_numerics_the_controller_cannot_run_are_refused(overrides, message):
    """Gains the control period cannot realise and horizons too long to
    walk: one line naming the field and its allowed range, before any
    build (these crashed Drake, stalled or exhausted memory)."""
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper_ramp", overrides)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


@pytest.mark.parametrize("mu", ["0", "1e-400"])
def test_a_grasp_friction_cannot_hold_is_refused_before_the_run(tmp_path, mu):
    """contact.mu = 0 (and 1e-400, which reads as 0): exit 2, one line
    naming contact.mu, nothing written (it ran and lost the box at 0.03 s)."""
    from dualarm_drake.cli import main
    out = tmp_path / "run"
    assert main(["run", "paper_ramp", "--set", f"contact.mu={mu}", "--out", str(out)]) == 2
    assert not out.exists()
    from dualarm_drake.simulation.diagram import design_for
    with pytest.raises(ScenarioError, match=r"^contact.mu = 0.0: must let friction hold"):
        design_for(load_scenario("paper_ramp", [f"contact.mu={mu}"]))


def test_compare_refuses_a_bad_tradeoff_duration_before_any_run(tmp_path, capsys):
    from dualarm_drake.cli import main
    out = tmp_path / "cmp"
    assert main(["compare", "paper_ramp", "--tradeoff", "--tradeoff-duration", "0",
                 "--duration", "0.1", "--out", str(out)]) == 2
    assert "--tradeoff-duration 0.0: must be a finite time > 0" in capsys.readouterr().err
    assert not out.exists()


def test_an_ignored_setting_is_warned_about_in_one_line(tmp_path, capsys):
    """disturbance.force with kind none, and theta's gains on a box that
    cannot turn: each named in one warning line; the run still runs."""
    from dualarm_drake.cli import main
    code = main(["run", "paper_ramp", "--duration", "0.05", "--no-figures", "--quiet",
                 "--set", "disturbance.force=[1,1]", "--set", "controller.orientation.kp=50",
                 "--out", str(tmp_path / "o")])
    assert code == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[:2] == [
        "dualarm-sim: warning: disturbance.force = [1.0, 1.0] is ignored: disturbance.kind is "
        "'none'",
        "dualarm-sim: warning: controller.orientation.kp = 50.0 is ignored: object.rotation is "
        "'locked' (the box cannot turn)"]


def test_null_for_a_string_field_is_refused_as_null():
    with pytest.raises(ScenarioError, match=r"controller.mode = null: must be a string"):
        load_scenario("paper_ramp", ["controller.mode=null"])


# ------------------------------------------- every field, every section


def _leaf_fields(hint=None, prefix=""):
    """(dotted key, type hint) of every leaf field of the Scenario schema."""
    import dataclasses
    import typing
    from dualarm_drake.scenario.config import Scenario
    out = []
    for name, h in typing.get_type_hints(hint or Scenario).items():
        if dataclasses.is_dataclass(h):
            out += _leaf_fields(h, f"{prefix}{name}.")
        else:
            out.append((f"{prefix}{name}", h))
    return out


def test_every_field_of_every_section_is_named_in_its_sections_checks():
    """Each config section's fields appear in the checks registered for
    that section (validation.CHECKS) or in the helpers they call: a new
    field without a rule fails here."""
    import inspect
    import re
    import types
    from dualarm_drake.scenario import validation

    def source(function, seen):
        if function in seen:
            return ""
        seen.add(function)
        text = inspect.getsource(function)
        for name in function.__code__.co_names:
            f = getattr(validation, name, None)
            if isinstance(f, types.FunctionType):
                text += source(f, seen)
        return text

    missing = []
    for key, _ in _leaf_fields():
        section, _, leaf = key.rpartition(".")
        checks = [f for s, f in validation.CHECKS if s == section]
        text = "".join(source(f, set()) for f in checks)
        if not checks or not re.search(rf"\b{leaf}\b", text):
            missing.append(key)
    assert not missing, missing


#: Where a field acts (the scenario to refuse its bad value in).
_WHERE = {"arm0.directives": "revolute_urdf", "arm1.directives": "revolute_urdf",
          "arm0.fingertip_frame": "revolute_urdf", "arm1.fingertip_frame": "revolute_urdf"}


@pytest.mark.parametrize("key, hint", _leaf_fields(), ids=[k for k, _ in _leaf_fields()])
def test_every_field_refuses_a_bad_value_naming_it(key, hint):
    """Each leaf field given a bad value (NaN for a number, NaNs in a list,
    a word for a boolean, a negative seed, a number for a string, a
    malformed model directive) through replace() (no YAML typing on the
    way): refused, the message starting with the field's path."""
    import typing
    base = [a for a in typing.get_args(hint) if a is not type(None)]
    h = base[0] if typing.get_origin(hint) is typing.Union else hint
    nan = float("nan")
    if key.endswith(".directives"):
        bad = "[...]"
    elif key == "reference.waypoints":
        bad = [[nan, 0.0], [1.0, 1.0]]
    elif key == "sensors.object_pose_noise":
        bad = [nan] * 4
    elif typing.get_origin(h) is list:
        bad = [nan, nan]
    elif h is bool:
        bad = "yes"
    elif h is int:
        bad = -1
    elif h is str:
        bad = "" if key.endswith("fingertip_frame") else 12
    else:
        bad = nan
    s = load_scenario(_WHERE.get(key, "paper_ramp"))
    with pytest.raises(ScenarioError) as e:
        replace(s, **{key: bad})
    assert str(e.value).startswith(key), str(e.value)


_TIMING = ["duration", "plant.time_step", "controller.control_period", "logging.period",
           "reference.segment_durations", "reference.start_time", "disturbance.start_time",
           "disturbance.duration", "disturbance.frequency", "safety.check_period",
           "contact.relaxation_time"]


@pytest.mark.parametrize("key", _TIMING)
def test_extreme_magnitudes_of_every_timing_field_are_refused_in_one_line(key):
    """1e308, -1e308, 1e-308 and 10**400 spelt out (an integer beyond the
    floats: OverflowError in Drake's YAML reader, and a ratio 1e308 / 1e-3
    = inf rounded: OverflowError in the validation) on every timing field:
    refused or accepted, never another exception; the refusal one line."""
    kind = {"disturbance.frequency": "sinusoid"}.get(key, "impulse")
    context = [f"disturbance.kind={kind}", "disturbance.duration=0.01",
               "disturbance.force=[0.5, 0.5]"] if key.startswith("disturbance.") else []
    for value in ["1e308", "-1e308", "1e-308", "1" + "0" * 400, "-1" + "0" * 400]:
        text = f"[{value}]" if key == "reference.segment_durations" else value
        try:
            load_scenario("paper_ramp", context + [f"{key}={text}"])
        except ScenarioError as e:
            assert "\n" not in str(e) and key in str(e), str(e)
    for value in [1e308, -1e308, 1e-308, 10 ** 400, 5e-324]:
        with pytest.raises(ScenarioError):
            load_scenario("paper_ramp", duration=value) if key == "duration" else \
                replace(load_scenario("paper_ramp", context),
                        **{key: [value] if key == "reference.segment_durations" else value})


@pytest.mark.parametrize("argv, line", [
    (["sweep", "--samples", "0"], "--samples 0: must be an integer in [1, 100000]"),
    (["sweep", "--samples", "1" + "0" * 400], "--samples 1000000000"),
    (["sweep", "--samples", "2", "--workers", "65"], "--workers 65: must be an integer in [1, 64]"),
    (["bench", "--repeats", "0"], "--repeats 0: must be an integer in [1, 100]"),
    (["stability", "--at", "1e308"], "--at 1e+308: must be a finite time > 0 and <= 200000 s"),
    (["stability", "--impulse", "0"], "--impulse 0.0: must be a non-zero number"),
    (["compare", "--tradeoff-duration", "nan"], "--tradeoff-duration nan: must be a finite time"),
    (["envelope", "--x", "contact.mu=0:1:2", "--y", "object.mass=1:2:2", "--workers", "0"],
     "--workers 0: must be an integer in [1, 64]"),
    (["animate", "run_dir", "--fps", "0"], "--fps 0.0: must be a number in [1, 100] frames/s"),
    (["animate", "run_dir", "--speed", "1e9"], "--speed 1000000000.0: must be a number in"),
])
def test_a_command_line_count_out_of_range_is_one_line_exit_2(tmp_path, capsys, argv, line):
    """The commands' counts and times are bounded where they are parsed
    (scenario.cli_types): one line naming the option and its range, exit
    2, nothing written."""
    from dualarm_drake.cli import main
    out = tmp_path / "o"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dualarm-sim: error: " + line), err
    assert not out.exists()
