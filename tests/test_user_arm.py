"""Arms from a model file of the user's (arm*.directives, Drake's
ModelDirectives): the shipped URDF reproduces the generated arms' run, a
chain bent at q = 0 about -z is read as what it is, and a model the
method cannot drive is refused in one line before anything is written."""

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
