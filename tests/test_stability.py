"""The closed loop's one-step map and its spectrum (simulation/linearize.py,
experiments/stability.py), and the grasp envelope (experiments/envelope.py):
small diagrams with a known answer, the distributor's derivative on its
active set against differences, and the spectra the README reports."""

import json
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain

from dualarm_drake.cli import main
from dualarm_drake.controller.design import make_energy_qp, static_hold
from dualarm_drake.experiments.envelope import OUTCOMES, envelope
from dualarm_drake.experiments.stability import (at_rest, fit_damped_mode, linearize,
                                                 parse_range)
from dualarm_drake.scenario.config import ScenarioError, load_scenario
from dualarm_drake.simulation.linearize import (OneStepMap, central_jacobian,
                                                discrete_state, spectrum, unread_states)

T = 0.01


def two_systems(k: float, period2=T):
    """x1+ = 0.9 x1 + T u1, x2+ = 0.8 x2 + T x1, u1 = -k x2: two discrete
    LinearSystems (two state groups, which System.Linearize refuses) in a
    loop through a MatrixGain. The one-step map's matrix is [[0.9, -T k],
    [T, 0.8]]."""
    b = DiagramBuilder()
    s1 = b.AddSystem(LinearSystem([[0.9]], [[T]], [[1.0]], [[0.0]], T))
    s2 = b.AddSystem(LinearSystem([[0.8]], [[T]], [[1.0]], [[0.0]], period2))
    gain = b.AddSystem(MatrixGain([[-k]]))
    b.Connect(s1.get_output_port(), s2.get_input_port())
    b.Connect(s2.get_output_port(), gain.get_input_port())
    b.Connect(gain.get_output_port(), s1.get_input_port())
    d = b.Build()
    c = d.CreateDefaultContext()
    s1.GetMyMutableContextFromRoot(c).SetDiscreteState([0.3])
    s2.GetMyMutableContextFromRoot(c).SetDiscreteState([-0.2])
    return d, c


def test_the_linearisation_of_a_small_loop_is_its_matrix():
    """Two groups, one period: the central differences are the loop's
    matrix to 1e-9, its eigenvalues the matrix's, the rates log|l| / T."""
    d, c = two_systems(k=3.0)
    phi = OneStepMap(d, c)
    assert phi.period == T and len(phi.x0) == 2
    A = np.array([[0.9, -T * 3.0], [T, 0.8]])
    np.testing.assert_allclose(phi(phi.x0), A @ phi.x0, rtol=0, atol=1e-15)
    J = central_jacobian(phi, 1e-6)
    np.testing.assert_allclose(J, A, rtol=0, atol=1e-9)   # (rounding over h = 1e-6)
    sp = spectrum(J, phi.period)
    np.testing.assert_allclose(np.sort_complex(sp.eigenvalues),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-8)
    np.testing.assert_allclose(sp.rates, np.log(np.abs(sp.eigenvalues)) / T)
    np.testing.assert_allclose(sp.participation.sum(axis=1), 1.0)


def test_a_negative_gain_gives_an_unstable_mode():
    """k = -300, a positive feedback: the loop's eigenvalues are 0.85 +-
    sqrt(0.05^2 + 300 T^2), one of them 1.030 > 1; the spectrum reports it
    first, with a positive rate."""
    d, c = two_systems(k=-300.0)
    phi = OneStepMap(d, c)
    sp = spectrum(central_jacobian(phi, 1e-6), phi.period)
    lam = 0.85 + math.sqrt(0.05 ** 2 + T * T * 300.0)
    assert abs(abs(sp.eigenvalues[0]) - lam) < 1e-9 and lam > 1.0
    assert sp.rates[0] > 0


def test_several_periods_run_the_least_common_multiple():
    """Periods T and 2T: the map over 2T (a Simulator from t to t + 2T) is
    the two steps' composition, x2 updated once on the first step."""
    d, c = two_systems(k=3.0, period2=2 * T)
    with pytest.raises(ValueError, match="several periods"):
        OneStepMap(d, c)
    phi = OneStepMap(d, c, period=2 * T)
    x = phi.x0
    one = np.array([0.9 * x[0] - T * 3.0 * x[1], 0.8 * x[1] + T * x[0]])   # both at t
    two = np.array([0.9 * one[0] - T * 3.0 * one[1], one[1]])              # x1 only at t + T
    np.testing.assert_allclose(phi(x), two, rtol=0, atol=1e-15)


def test_a_state_nothing_reads_keeps_its_own_eigenvalue():
    """A counter (its column zero off the diagonal) whose row jumps: its
    eigenvalue is its diagonal, and cutting its row leaves the others'."""
    J = np.array([[0.5, 0.0, 0.0], [0.1, 0.7, 0.0], [5e6, -3e6, 1.0]])
    assert unread_states(J).tolist() == [2]
    sp = spectrum(J, 1.0, unread_states(J))
    np.testing.assert_allclose(np.sort(np.abs(sp.eigenvalues)), [0.5, 0.7, 1.0], atol=1e-12)
    k = int(np.argmin(np.abs(sp.eigenvalues - 1.0)))
    assert sp.participation[k, 2] > 0.999


def test_the_distributors_derivative_on_its_active_set_is_its_kkt_system():
    """free_ramp's static hold with the moment balance: the solution on its
    active set (EnergyQP.solve_step_on) equals the certified solve, and
    its derivative in the step's data from the KKT system (the implicit
    function theorem) equals central differences of solve_step_on to 1e-9."""
    s = load_scenario("free_ramp")
    qp = make_energy_qp(s)
    d = static_hold(s, qp)
    grasp = (-0.1, 0.0, 0.1, 0.0, 0.0)
    step = qp.step_data([0.0, 9.81], [0.0, 29.43, 0.0, 29.43], grasp=grasp, m_d=0.01)
    certified = qp.solve_step(step, d.side.tolist())
    f, side, cert, *_ = qp.solve_step_on(step, certified[1])
    np.testing.assert_allclose(f, certified[0], rtol=0, atol=1e-12)
    dfdb, dfdbeq = qp.active_set_derivative(step, side)
    for which, D in ((0, dfdb), (1, dfdbeq)):
        for j in range(len(step[which])):
            h = 1e-3   # linear on the set: a large step is exact to rounding
            steps = []
            for sign in (1, -1):
                moved = list(step)
                v = list(moved[which])
                v[j] += sign * h
                moved[which] = v
                steps.append(np.array(qp.solve_step_on(tuple(moved), side)[0]))
            np.testing.assert_allclose((steps[0] - steps[1]) / (2 * h), D[:, j], rtol=0,
                                       atol=1e-9)


def test_a_damped_mode_is_fitted_to_its_rate():
    t = np.linspace(1.0, 2.0, 1001)
    y = 3e-7 + 2e-5 * np.exp(-6.8 * (t - 1.0)) * np.cos(2 * np.pi * 1.5 * t + 0.3)
    rate, f, residual = fit_damped_mode(t, y)
    assert abs(rate + 6.8) <= 0.05 and abs(f - 1.5) <= 0.02 and residual < 0.01


@pytest.fixture(scope="module")
def rest_spectra():
    return {mb: linearize(at_rest(load_scenario(
        "free_ramp", [f"distributor.moment_balance={mb}"], duration=2.0)), 1.0)
        for mb in ("true", "false")}


def test_free_ramp_at_rest_turns_back_at_its_slowest_theta_mode(rest_spectra):
    """free_ramp held at rest, T = 1 s: no mode grows; the slowest mode
    that moves theta decays at -6.75 /s with the moment balance (1.47 Hz)
    and -4.52 /s with the paper's force balance (0.78 Hz) (measured).
    The leading eigenvalue at the two difference steps (1e-6, 1e-7):
    measured 5.0e-15 apart with the moment balance, 3.2e-11 without
    (README: 5e-15, 4e-11 on another CPU); AutoDiffXd's eigenvalues
    against the differences' (h = 1e-6): 1.03e-8 and 3.4e-9 (README 1e-8,
    3e-9). Both are the differences' rounding (eps |Phi| / h, a noise of
    the same size on any CPU, another realisation of it): allowed 1e-12
    and 3e-9 (200 and 100 times), and 1e-7 (10 and 30 times)."""
    expected = {"true": -6.75, "false": -4.52}
    apart = {"true": 1e-12, "false": 3e-9}
    for mb, r in rest_spectra.items():
        assert r["counts"]["unstable"] == 0 and r["largest_rate"] < -1.0
        theta = r["slowest_theta_mode"]
        assert abs(theta["rate"] - expected[mb]) < 0.05, (mb, theta)
        assert r["step_agreement"]["leading"] < apart[mb], (mb, r["step_agreement"])
        assert r["jacobian"] == "autodiff"
        assert r["autodiff_vs_differences"]["step0"]["eigenvalue_max_difference"] < 1e-7
        neutral = [m for m in r["modes"] if m["kind"] == "neutral"]
        assert any("box y" in m["participation"] and "stiction" in m["reason"] for m in neutral)


def test_paper_ramp_in_steady_motion_has_no_growing_mode(tmp_path):
    """paper_ramp at T = 5 s (CLI): exit 0, no rate above +0.01 /s, the
    box's y on its stuck contacts neutral at |lambda| = 1, stability.json
    and stability.png written."""
    out = tmp_path / "st"
    assert main(["stability", "paper_ramp", "--at", "5", "--out", str(out)]) == 0
    r = json.loads((out / "stability.json").read_text())
    assert (out / "stability.png").stat().st_size > 10_000
    assert all(m["rate"] is None or m["rate"] <= 0.01 for m in r["modes"])
    assert len(r["eigenvalues"]) == r["states"] == len(r["modes"])
    box_y = [m for m in r["modes"] if m["kind"] == "neutral"
             and m["participation"].get("box y", 0) > 0.9]
    assert box_y and abs(box_y[0]["magnitude"] - 1.0) < 1e-9
    assert r["step_agreement"]["leading"] < 1e-6
    assert {m["kind"] for m in r["modes"]} <= {"structural", "neutral", "stable"}


@pytest.mark.parametrize("argv, message", [
    (["--at", "0"], "--at 0.0: must be a finite time > 0"),
    (["--sweep", "contact.mu=0.2:x:3"], "--sweep 'contact.mu=0.2:x:3': expected KEY=a:b:n"),
    (["--sweep", "contact.nope=0.2:0.4:3"], "unknown key 'contact.nope'"),
])
def test_bad_stability_input_is_one_line_exit_2(tmp_path, capsys, argv, message):
    assert main(["stability", "free_ramp", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_a_small_envelope_agrees_with_its_prediction(tmp_path):
    """A 2 x 2 grid of paper_ramp (1 s runs, effort limits 80 N, the 1 m/s
    ramp whose TIRT starts at its peak, 10 m/s^2 an axis) over mass and mu,
    each cell's outcome against the physics by hand, and the prediction
    (not constant: two cells each way) agreeing in every cell:

    - 0.5 kg, either mu: held, predicted feasible. Each fingertip carries
      m (g + a) / 2 = 4.95 N along its face, each vertical joint its arm's
      3 kg of links and that, 3 x 19.81 + 4.95 = 64.4 N < 80 N, and the
      friction rows ask a squeeze of 1.5 (4.95 + 3) / mu <= 19.9 N.
    - 4.5 kg on mu = 0.6: lost, predicted infeasible. Arm 0 pushes the box
      and its own 1 kg second link at a: its squeeze is at most 80 - 10 =
      70 N, arm 1's that less m a = 45 N, so friction carries at most
      0.6 (70 + 25) = 57 N of the m (g + a) = 89.1 N the box needs: it
      slips (measured: arm 1, lost at t = 0.080 s).
    - 4.5 kg on mu = 1.0: not held within the rows, predicted infeasible:
      the vertical joints need 2 x 59.4 + 89.1 = 208 N > 2 x 80 N
      (measured relaxed, 87 infeasible steps).

    envelope.json and envelope.png are written."""
    from dualarm_drake.controller.uncertainty import max_tirt_acceleration
    s = load_scenario("paper_ramp", ["arm0.effort_limit=80", "arm1.effort_limit=80"],
                      duration=1.0)
    np.testing.assert_allclose(max_tirt_acceleration(s)[:2], [10.0, 10.0], rtol=1e-5)
    E, a, g = 80.0, 10.0, 9.81
    assert 0.6 * ((E - a) + (E - a - 4.5 * a)) < 4.5 * (g + a)     # 57 < 89.1 N
    assert 2 * 3.0 * (g + a) + 4.5 * (g + a) > 2 * E                # 208 > 160 N
    assert 3.0 * (g + a) + 0.5 * (g + a) / 2 < E                    # 64.4 < 80 N
    r = envelope(s, parse_range("object.mass=0.5:4.5:2", "--x"),
                 parse_range("contact.mu=0.6:1.0:2", "--y"), tmp_path)
    cells = {(c["x"], c["y"]): c for c in r["cells"]}
    assert len(cells) == 4 and {c["outcome"] for c in r["cells"]} <= set(OUTCOMES)
    assert cells[0.5, 0.6]["outcome"] == cells[0.5, 1.0]["outcome"] == "held"
    assert cells[4.5, 0.6]["outcome"] == "lost"
    assert cells[4.5, 1.0]["outcome"] in ("relaxed", "lost")
    assert [cells[k]["predicted"] for k in sorted(cells)] == [True, True, False, False]
    assert all("peak acceleration" in cells[4.5, mu]["predicted_why"] for mu in (0.6, 1.0))
    assert r["agreement"] == 1.0 and not r["disagreements"]
    assert json.loads((tmp_path / "envelope.json").read_text())["cells"]
    assert (tmp_path / "envelope.png").stat().st_size > 10_000


def test_noise_and_a_slower_controller_do_not_fake_modes():
    """Sensor noise (a random source, abstract state) with a controller
    slower than its plant (the map over the control period, run by a
    Simulator): each call of the map draws the same noise, so no mode
    grows, and the noise samples are structural, not neutral (measured:
    0 unstable, 2 neutral: the box's y and arm 1's q1)."""
    s = load_scenario("free_ramp", ["controller.control_period=0.002",
                                    "sensors.position_noise=1e-5", "sensors.velocity_noise=1e-5"])
    r = linearize(s, 1.0)
    assert r["jacobian"] == "differences" and r["period"] == 0.002
    assert r["counts"]["unstable"] == 0 and r["counts"]["neutral"] == 2


def test_the_envelope_predicts_revolute_arms_at_their_grasp():
    """The prediction takes each arm's J at its grasp of the box (a
    straight revolute arm at q = 0 is singular; a 3-joint arm's J is 2 x 3):
    both shipped revolute scenarios, which run with every step feasible,
    are predicted feasible, and so is revolute_ramp with 30 N m effort
    limits. With 4 N m it is predicted infeasible at the static hold: at
    the grasp the shoulders' rows are tau_0 = 0.15 f_0x + 0.20 f_0y + 6.47
    and tau_1 = 0.15 f_1x - 0.50 f_1y - 7.32 N m (J_c and g at q0), and
    with f_0 + f_1 = (0, 9.81) N and a squeeze f_0x = -f_1x >= 0 the
    smaller of max(|tau_0|, |tau_1|) over every split is 8.12 N m (at
    f_0y = 8.23 N, no squeeze), friction or not."""
    from dualarm_drake.experiments.envelope import predict
    assert predict(load_scenario("revolute_ramp"))["feasible"]
    assert predict(load_scenario("revolute_turn"))["feasible"]
    limited = ["arm0.effort_limit={0}", "arm1.effort_limit={0}"]
    assert predict(load_scenario("revolute_ramp", [v.format(30) for v in limited]))["feasible"]
    weak = predict(load_scenario("revolute_ramp", [v.format(4) for v in limited]))
    assert not weak["feasible"] and "static hold" in weak["why"]
