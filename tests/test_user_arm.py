"""Arms from a model file of the user's (arm*.directives, Drake's
ModelDirectives): the shipped URDF reproduces the generated arms' run, a
chain bent at q = 0 about -z is read as what it is, and a model the
method cannot drive is refused in one line before anything is written."""

import math
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake.cli import EXIT_BAD_INPUT, main
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.robot.planar_chain import arm_kinematics
from dualarm_drake.scenario.config import (SCENARIO_DIR, ScenarioError, dump_scenario,
                                           load_scenario, scenario_from_yaml)
from dualarm_drake.simulation.simulate import simulate

SHIPPED = (SCENARIO_DIR / "revolute_urdf.yaml").read_text()
URL = "package://dualarm_drake/models/planar_two_link.urdf"


def write_urdf(path: Path, *, axis1="0 0 1", axis2="0 0 1", elbow_rpy="0 0 0",
               transmissions=True, tip_offset="0.45 0 0") -> str:
    """A two-link arm like models/planar_two_link.urdf, with its joints'
    axes, the elbow's rotation at q = 0 and its transmissions as given;
    returns its file:// URL."""
    text = (Path(__file__).parents[1] / "dualarm_drake/models/planar_two_link.urdf").read_text()
    text = text.replace('<axis xyz="0 0 1"/>', "AXIS")
    text = text.replace("AXIS", f'<axis xyz="{axis1}"/>', 1).replace("AXIS", f'<axis xyz="{axis2}"/>', 1)
    text = text.replace('<origin xyz="0.5 0 0"/>\n    <axis', f'<origin xyz="0.5 0 0" rpy="{elbow_rpy}"/>\n    <axis')
    text = text.replace('<origin xyz="0.45 0 0"/>', f'<origin xyz="{tip_offset}"/>')
    if not transmissions:
        text = text[:text.index("  <transmission")] + "</robot>\n"
    path.write_text(text)
    return f"file://{path}"


def scenario_with(tmp_path, url=URL, extra=""):
    """revolute_urdf with both arms' file replaced by ``url`` (and the YAML
    ``extra`` appended to arm0's section)."""
    text = SHIPPED.replace(URL, url)
    if extra:
        text = text.replace("  fingertip_frame: tip\n", f"  fingertip_frame: tip\n{extra}", 1)
    file = tmp_path / "user.yaml"
    file.write_text(text)
    return file


def test_the_urdf_arms_run_as_the_generated_ones():
    """revolute_urdf (two copies of the shipped URDF, welded by directives)
    and revolute_ramp (the same arms generated from the scenario's fields)
    are the same physics and the same controller: over a 1.5 s run the box,
    the joints and the contact forces agree to rounding (measured: 2e-15 m,
    1e-14 rad, 5e-11 N over the whole 5 s run)."""
    runs = [simulate(scenario=load_scenario(name, duration=1.5), figures=False).logs
            for name in ("revolute_ramp", "revolute_urdf")]
    (a, b) = runs
    assert a["t"].shape == b["t"].shape
    for key, tol in (("x_obj", 1e-12), ("q0", 1e-12), ("q1", 1e-12), ("x_ee0", 1e-12),
                     ("f_contact0", 1e-8), ("f_contact1", 1e-8), ("f_d", 1e-8)):
        assert np.max(np.abs(a[key] - b[key])) < tol, key
    assert np.max(np.abs(a["x_obj"][-1] - a["x_obj"][0])) > 0.05   # it did move


def test_a_scenario_with_directives_reads_back_equal():
    """dump_scenario writes the directives as Drake does (the weld's !Rpy
    kept) and scenario_from_yaml reads back the same scenario."""
    s = load_scenario("revolute_urdf")
    text = dump_scenario(s)
    assert "!Rpy" in text
    assert dump_scenario(scenario_from_yaml(text)) == text


def test_a_chain_bent_at_zero_about_minus_z_is_read_as_it_is(tmp_path):
    """An elbow turned 0.4 rad at q = 0 whose axis is -z, the fingertip off
    the link's line: the chain read off the model (offsets, signs) has the
    plant's fingertip, J(q) and Jd qd at random (q, qd) to 1e-12, and its
    inverse kinematics returns q's fingertip."""
    url = write_urdf(tmp_path / "bent.urdf", axis2="0 0 -1", elbow_rpy="0 0 0.4",
                     tip_offset="0.45 0.05 0")
    s = load_scenario(str(scenario_with(tmp_path, url)))
    rng = np.random.default_rng(7)
    for name, model in zip(("arm0", "arm1"), controller_arm_models(s)):
        chain = arm_kinematics(s, name, model)
        assert chain.signs == (1.0, -1.0) and abs(chain.offsets[1]) > 0.3
        for _ in range(20):
            q, qd = rng.uniform(-2.5, 2.5, 2), rng.uniform(-3, 3, 2)
            np.testing.assert_allclose(chain.fingertip(q), model.fingertip(q), rtol=0, atol=1e-12)
            np.testing.assert_allclose(chain.jacobian(q), model.jacobian(q), rtol=0, atol=1e-12)
            np.testing.assert_allclose(chain.jdot_qdot(q, qd), model.jdot_qdot(q, qd),
                                       rtol=0, atol=1e-12)
            back = chain.joint_positions(chain.fingertip(q))
            np.testing.assert_allclose(chain.fingertip(back), chain.fingertip(q), rtol=0,
                                       atol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"axis2": "1 0 0"}, "arm0.directives: joint 'elbow' turns about [1.0, 0.0, 0.0]"),
    ({"transmissions": False}, "arm0.directives: every joint must have an actuator"),
])
def test_a_model_the_method_cannot_drive_is_refused_in_one_line(tmp_path, kwargs, message):
    """A joint off z, or joints without actuators: exit 2, one line naming
    the arm's directives, no output folder."""
    url = write_urdf(tmp_path / "arm.urdf", **kwargs)
    out = tmp_path / "out"
    with pytest.raises(ScenarioError, match=r"^" + message.replace("[", r"\[").replace(
            "]", r"\]").replace(".", r"\.")):
        from dualarm_drake.simulation.diagram import build_diagram
        build_diagram(load_scenario(str(scenario_with(tmp_path, url))))
    assert main(["run", str(scenario_with(tmp_path, url)), "--out", str(out)]) == EXIT_BAD_INPUT
    assert not out.exists()


@pytest.mark.parametrize("url, extra, message", [
    ("package://dualarm_drake/models/no_such_arm.urdf", "",
     "arm0.directives[0].add_model.file = 'package://dualarm_drake/models/no_such_arm.urdf': "
     "must be a package:// URL"),
    (URL, "  link_lengths: [0.5, 0.45]\n",
     "arm0.link_lengths = [0.5, 0.45]: must be null for an arm given by arm0.directives"),
    (URL, "  model_mass_scale: 1.2\n",
     "arm0.model_mass_scale = 1.2: must be left at 1.0 for an arm given by arm0.directives"),
])
def test_directives_that_do_not_give_an_arm_are_refused_by_validation(tmp_path, url, extra,
                                                                      message):
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(scenario_with(tmp_path, url, extra)))
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


# ------------------------------------------- a user's own arm, like a shipped one

EXAMPLE = Path(__file__).parents[1] / "dualarm_drake/scenario/examples"


def own_arm(folder: Path, effort="200", velocity="3", urdf_text=None) -> Path:
    """The shipped example own_arm.yaml with its URDF beside it (given by a
    relative path), in ``folder``, the URDF's effort and velocity limits as
    given; returns the scenario file."""
    folder.mkdir(parents=True, exist_ok=True)
    text = urdf_text or (EXAMPLE / "two_link_arm.urdf").read_text()
    text = text.replace('effort="200"', f'effort="{effort}"').replace(
        'velocity="3"', f'velocity="{velocity}"')
    (folder / "two_link_arm.urdf").write_text(text)
    (folder / "own_arm.yaml").write_text((EXAMPLE / "own_arm.yaml").read_text())
    return folder / "own_arm.yaml"


def refusal(capsys, argv, out):
    """main(argv)'s one line on stderr, after checking the exit code 2 and
    that nothing was written."""
    assert main(argv) == EXIT_BAD_INPUT
    assert not out.exists()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_urdf_effort_limit_too_low_to_hold_is_refused_naming_the_file(tmp_path, capsys,
                                                                        monkeypatch):
    """The issue's user: effort="5" in the URDF. The plant would clamp at
    5 N m and the grasp be lost 0.4 s in (exit 1); the design reads the
    file's limits and refuses the hold before the run, in one line naming
    the file's limit and what the hold needs (measured 18.7 N m, arm 1's
    shoulder, the farther base from the box's start). The figure is the
    least common limit that holds: 18.75 is accepted, 18.6 refused."""
    scenario = own_arm(tmp_path / "arm", effort="5")
    monkeypatch.chdir(tmp_path)   # (the URDF's path is read from the scenario's folder)
    out = tmp_path / "out"
    line = refusal(capsys, ["run", str(scenario), "--out", str(out)], out)
    assert line.startswith("dualarm-sim: error: arm1: effort limit 5 N m from two_link_arm.urdf "
                           "joint 'shoulder': too low to hold the box at rest"), line
    need = float(line.split("the joint needs ")[1].split(" N m")[0])
    assert 18.6 < need < 18.8, line   # measured 18.7
    from dualarm_drake.simulation.diagram import design_for
    design = design_for(load_scenario(str(own_arm(tmp_path / "enough", effort="18.75"))))
    assert design.limits.effort_limits == [18.75] * 4
    with pytest.raises(ScenarioError, match="effort limit 18.6 N m from two_link_arm.urdf"):
        design_for(load_scenario(str(own_arm(tmp_path / "short", effort="18.6"))))


def test_the_same_urdf_at_200_given_by_a_relative_path_runs(tmp_path, monkeypatch):
    """effort="200", the file beside the scenario (file:two_link_arm.urdf),
    run from another folder: the run holds the box (0.5 s), and the
    controller's effort rows are the file's (the distributor's limits
    [200] * 4; at 19.5 N m, above the 18.7 N m hold at rest but below the
    20.1 N m the first steps' motion asks, the distributor flags the
    steps it cannot meet: 77 in the first 0.1 s, none at 200)."""
    scenario = own_arm(tmp_path / "arm")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--duration", "0.5", "--out", str(out), "--quiet"]) == 0
    import json
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["grasp_held"]
    assert summary["infeasible_steps"] == 0
    s = load_scenario(str(scenario), duration=0.1)
    assert s.arm0.directives[0].add_model.file == f"file://{tmp_path / 'arm/two_link_arm.urdf'}"
    run = simulate(scenario=s, figures=False)
    assert run.handles.design.limits.effort_limits == [200.0] * 4
    assert run.summary["infeasible_steps"] == 0
    tight = simulate(scenario=load_scenario(str(own_arm(tmp_path / "tight", effort="19.5")),
                                            duration=0.1), figures=False)
    assert tight.handles.design.limits.effort_limits == [19.5] * 4
    assert tight.summary["infeasible_steps"] > 50   # measured 77


@pytest.mark.parametrize("url", ["file:two_link_arm.urdf", "file://two_link_arm.urdf",
                                 "file:./two_link_arm.urdf", "file:../arm/two_link_arm.urdf"])
def test_a_relative_file_path_is_read_from_the_scenarios_folder(tmp_path, monkeypatch, url):
    """Each spelling of a relative file: path becomes the absolute
    file:///... Drake reads, from the scenario file's folder whatever the
    current folder."""
    scenario = own_arm(tmp_path / "arm")
    scenario.write_text(scenario.read_text().replace("file:two_link_arm.urdf", url))
    monkeypatch.chdir(tmp_path)
    s = load_scenario(str(scenario))
    for arm in (s.arm0, s.arm1):
        assert arm.directives[0].add_model.file == f"file://{tmp_path}/arm/two_link_arm.urdf"


def test_a_relative_path_in_a_set_is_read_from_the_current_folder(tmp_path, monkeypatch, capsys):
    """--set arm0.directives[0].add_model.file=file:REL: from the current
    folder; a path to no file is refused in one line naming the field, the
    folder it was read from and the file it looked for."""
    scenario = own_arm(tmp_path / "arm")
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.urdf").write_text((tmp_path / "arm/two_link_arm.urdf").read_text())
    monkeypatch.chdir(other)
    s = load_scenario(str(scenario), ["arm0.directives[0].add_model.file=file:mine.urdf"])
    assert s.arm0.directives[0].add_model.file == f"file://{other}/mine.urdf"
    assert s.arm1.directives[0].add_model.file == f"file://{tmp_path}/arm/two_link_arm.urdf"
    out = tmp_path / "out"
    line = refusal(capsys, ["run", str(scenario), "--out", str(out), "--set",
                            "arm0.directives[0].add_model.file=file:gone.urdf"], out)
    assert line == ("dualarm-sim: error: arm0.directives[0].add_model.file = 'file:gone.urdf': "
                    f"must name an existing file (a relative path is read from the current "
                    f"folder {other} (--set): {other}/gone.urdf is not a file)")


def test_set_reaches_list_entries(tmp_path, capsys):
    """--set KEY[i]...: an entry of a list, or a field inside one (a
    directive's weld, Drake's !Rpy kept), the rest of the list as it was;
    an index past the end is refused in one line naming the list and its
    length."""
    s = load_scenario("revolute_urdf", ["arm0.directives[1].add_weld.X_PC.translation=[-0.31, 0.15, 0]",
                                        "reference.waypoints[1]=[0.3, 0.2]",
                                        "reference.waypoints[0][1]=0.01"])
    base = load_scenario("revolute_urdf")
    np.testing.assert_array_equal(s.arm0.directives[1].add_weld.X_PC.translation,
                                  [-0.31, 0.15, 0.0])
    assert s.reference.waypoints == [[0.0, 0.01], [0.3, 0.2]]
    assert dump_scenario(s.arm1) == dump_scenario(base.arm1)   # (the mirrored weld's !Rpy kept)
    assert s.arm0.directives[0].add_model.file == base.arm0.directives[0].add_model.file
    out = tmp_path / "out"
    for key, message in (
            ("arm0.directives[2].add_weld.X_PC.translation=[0.1, 0, 0]",
             "index 2 is out of range: arm0.directives has 2 entries (indices 0 to 1)"),
            ("reference.waypoints[5]=[5, 5]",
             "index 5 is out of range: reference.waypoints has 2 entries (indices 0 to 1)"),
            ("reference.waypoints[-1]=[5, 5]", "must be a whole number >= 0")):
        line = refusal(capsys, ["run", "revolute_urdf", "--out", str(out), "--set", key], out)
        assert message in line, line


def test_a_scenario_effort_limit_beside_the_files_is_refused(tmp_path, capsys):
    """The file gives the effort limits: arm0.effort_limit as well is a
    second source, refused in one line naming the file's (as joint_lower
    is beside the file's travel); on a file without effort limits it is
    the arm's limit, as on a generated arm."""
    out = tmp_path / "out"
    line = refusal(capsys, ["run", str(own_arm(tmp_path / "arm")), "--out", str(out),
                            "--set", "arm0.effort_limit=50"], out)
    assert line == ("dualarm-sim: error: arm0.effort_limit = 50.0: must be null for an arm whose "
                    "model file gives its effort limits (effort limit 200 N m from "
                    "two_link_arm.urdf joint 'shoulder'; change the file's to change them)")
    from dualarm_drake.simulation.diagram import design_for
    design = design_for(load_scenario("revolute_urdf", ["arm0.effort_limit=50"]))
    assert design.limits.effort_limits == [50.0, 50.0, math.inf, math.inf]


def three_link_urdf(effort) -> str:
    """two_link_arm.urdf with a third link (0.1 m) after the elbow, its
    joint 'wrist' limited to ``effort`` (None: no effort given)."""
    text = (EXAMPLE / "two_link_arm.urdf").read_text()
    limit = '<limit lower="-2.9" upper="2.9"' + ("" if effort is None else f' effort="{effort}"') \
        + ' velocity="3"/>'
    wrist = ('  <link name="link3"><inertial><origin xyz="0.05 0 0"/><mass value="0.2"/>'
             '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="2e-4"/></inertial>'
             '</link>\n  <joint name="wrist" type="revolute"><parent link="link2"/>'
             f'<child link="link3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>{limit}</joint>\n'
             '  <transmission name="wrist_transmission"><type>transmission_interface/'
             'SimpleTransmission</type><joint name="wrist"><hardwareInterface>'
             'EffortJointInterface</hardwareInterface></joint><actuator name="wrist_motor"/>'
             '</transmission>\n')
    text = text.replace('<parent link="link2"/>\n    <child link="tip"/>\n    <origin xyz="0.5 0 0"/>',
                        '<parent link="link3"/>\n    <child link="tip"/>\n    <origin xyz="0.1 0 0"/>')
    text = text.replace('effort="200" ', "")
    return text.replace("</robot>", wrist + "</robot>")


def test_a_three_joint_file_arm_with_effort_limits_is_refused(tmp_path, capsys):
    """The distributor's effort rows are built for 2 joints an arm: a
    3-joint arm whose file gives an effort limit is refused in one line
    naming it (not run with the limit ignored); without one the chain is
    read (3 joints)."""
    out = tmp_path / "out"
    line = refusal(capsys, ["run", str(own_arm(tmp_path / "arm", urdf_text=three_link_urdf(5))),
                            "--out", str(out)], out)
    assert line == ("dualarm-sim: error: arm0: effort limit 5 N m from two_link_arm.urdf joint "
                    "'wrist': must be absent for an arm of 3 joints (the distributor's effort "
                    "rows are built for 2 joints an arm; a URDF <limit> without effort, an SDF "
                    "without <effort>, is unlimited)")
    s = load_scenario(str(own_arm(tmp_path / "free", urdf_text=three_link_urdf(None))))
    chain = arm_kinematics(s, "arm0", controller_arm_models(s)[0])
    assert chain.num_joints == 3 and chain.joint_names == ("shoulder", "elbow", "wrist")
    assert chain.effort_limits == (math.inf,) * 3


def test_the_files_velocity_limits_are_checked_along_the_path(tmp_path, capsys):
    """No plant enforces a velocity limit: the design checks the joint
    rates the path asks (the shoulder's 0.374 rad/s at its start,
    measured) against the file's, and refuses 0.3 rad/s in one line naming
    the segment, the joint and the file; 0.4 passes."""
    out = tmp_path / "out"
    line = refusal(capsys, ["run", str(own_arm(tmp_path / "arm", velocity="0.3")), "--out",
                            str(out)], out)
    assert line.startswith("dualarm-sim: error: reference.segment_durations[0] = 3.0: must let "
                           "arm0's joints follow the path within their velocity limits (at t = ")
    assert "joint 'shoulder' would turn at 0.374 rad/s, beyond [-0.3, 0.3] rad/s from " \
        "two_link_arm.urdf)" in line
    from dualarm_drake.simulation.diagram import design_for
    design_for(load_scenario(str(own_arm(tmp_path / "ok", velocity="0.4"))))


def test_scenario_yaml_is_what_ran_and_runs_again_the_same(tmp_path, monkeypatch):
    """A run's scenario.yaml records the arm as read from its file (in
    comments: the file is what a load reads) and no field that did not
    apply; run again from it, elsewhere, it gives the same logs bit for
    bit."""
    scenario = own_arm(tmp_path / "arm")
    first = tmp_path / "first"
    assert main(["run", str(scenario), "--duration", "0.2", "--out", str(first), "--quiet"]) == 0
    text = (first / "scenario.yaml").read_text()
    import yaml
    data = yaml.safe_load(text.replace("!Rpy", ""))
    for name in ("arm0", "arm1"):
        arm = data[name]
        for key in ("link1_mass", "link2_mass", "joint_lower", "joint_upper", "link_lengths",
                    "model_mass_scale", "posture_kp", "base_angle"):
            assert key not in arm, (name, key)
        assert arm["directives"][0]["add_model"]["file"].startswith(f"file://{tmp_path}/arm/")
    block = text.split("arm0:\n")[1].split("  kind:")[0]
    read = yaml.safe_load("\n".join(line.split("#", 1)[1][3:] for line in block.splitlines()[1:]))
    assert read["link_lengths"] == pytest.approx([0.6, 0.5], abs=1e-12)
    assert read["link_masses"] == [1.5, 1.0] and read["joints"] == ["shoulder", "elbow"]
    assert read["position_limits"] == [[-2.9, 2.9]] * 2
    assert read["velocity_limits"] == [[-3.0, 3.0]] * 2 and read["effort_limits"] == [200.0] * 2
    assert read["base_position"] == pytest.approx([-0.4, 0.25], abs=1e-12)
    import hashlib
    assert read["sha256"] == hashlib.sha256((tmp_path / "arm/two_link_arm.urdf").read_bytes()
                                            ).hexdigest()
    monkeypatch.chdir(tmp_path)
    again = tmp_path / "again"
    assert main(["run", str(first / "scenario.yaml"), "--out", str(again), "--quiet"]) == 0
    with np.load(first / "log.npz") as a, np.load(again / "log.npz") as b:
        assert a.files == b.files
        for key in a.files:
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert (again / "scenario.yaml").read_text() == text


@pytest.mark.parametrize("name, dropped, kept", [
    ("paper_ramp", ("directives", "link_lengths", "elbow", "posture_kp", "base_angle"),
     ("link1_mass", "joint_lower")),
    ("revolute_ramp", ("link1_mass", "link2_mass", "directives", "posture_kp"),
     ("link_lengths", "joint_lower")),
    ("revolute_turn", ("link1_mass", "directives"), ("posture_kp", "link_lengths")),
])
def test_the_recorded_scenario_leaves_out_the_fields_of_the_other_kind(name, dropped, kept):
    """record_scenario on the shipped arms: the fields of the other kind of
    arm left out, the rest kept, and it reads back as the same scenario
    (those fields at their defaults)."""
    from dualarm_drake.scenario.config import record_scenario
    import yaml
    s = load_scenario(name)
    text = record_scenario(s)
    arm = yaml.safe_load(text)["arm0"]
    assert not set(dropped) & set(arm) and set(kept) <= set(arm)
    assert scenario_from_yaml(text) == s
