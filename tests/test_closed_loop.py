"""The closed loop as a whole: the paper's ramp, real contact, the grasp."""

import numpy as np
import pytest

from dualarm_drake.scenario.config import load_scenario, replace
from dualarm_drake.simulation.simulate import simulate


def short_ramp(**changes):
    """paper_ramp on a 2 m ramp (2 s of motion) and 2 s of hold."""
    base = {"reference.waypoints": [[0.0, 0.0], [2.0, 2.0]],
            "reference.segment_durations": [2.0], "duration": 4.0}
    base.update(changes)
    return replace(load_scenario("paper_ramp"), **base)


@pytest.fixture(scope="module")
def ramp_run():
    return simulate(scenario=short_ramp())


def assert_ramp_claims(s, *, final, cross_track, slip, kkt):
    """The ramp run's figures of merit in its summary: the requirements (final
    error < 1 mm, cross-track < 1 cm, slip < 1 mm, KKT residual <= the
    certificate's 1e-8) and, tighter, this run's own figures: final
    position error < final, cross-track error < cross_track, slip < slip,
    KKT residual <= kkt (each caller passes about twice what it measured)."""
    assert s["status"] == "completed"
    assert s["final_position_error"] < min(final, 1e-3)
    assert s["cross_track_error_max"] < min(cross_track, 1e-2)
    assert s["slip_max"] < min(slip, 1e-3)
    assert s["grasp_held"] and s["contact_lost_samples"] == 0
    assert s["infeasible_steps"] == 0 and s["uncertified_steps"] == 0
    assert s["kkt_residual_max"] <= min(kkt, 1e-8)


def test_ramp_tracks_and_holds(ramp_run):
    # measured on the 2 m ramp (4 s): final 0.120 mm, cross-track 0.086 mm,
    # slip 0.018 mm, KKT residual 1.1e-15
    assert_ramp_claims(ramp_run.summary, final=2.5e-4, cross_track=1.7e-4, slip=3.5e-5,
                       kkt=2.5e-15)
    assert ramp_run.summary["distributor_steps"] == 4000


def test_measured_contact_forces_follow_the_distribution(ramp_run):
    """In steady motion the plant's contact forces follow f_d0, f_d1 to
    0.1 mN (measured 0.044 mN, on forces of ~24 N) and stay inside the
    friction cone, on the QP's cone of mu / 1.5 less the tangential
    reserve delta_i: where the friction row is active, mu/1.5 f_n - |f_t| =
    delta_i, so the friction margin 1 - |f_t| / (mu f_n) is 1/3 + delta_i /
    (mu f_n)."""
    from dualarm_drake.monitoring.metrics import steady_mask
    L = ramp_run.logs
    steady = steady_mask(L["t"], ramp_run.handles.path)
    assert steady.sum() > 1000
    for i in (0, 1):
        measured, desired = L[f"f_contact{i}"][steady], L[f"f_d{i}"][steady]
        assert np.all(np.abs(measured - desired) <= 1e-4)  # measured 4.4e-5 N
        normal = measured[:, 0] * (1 if i == 0 else -1)
        assert np.all(normal > 10.0)                        # measured 14.5 N
        # inside the QP's cone of mu / 1.5, not only the plant's mu
        assert np.all(np.abs(measured[:, 1]) <= (ramp_run.scenario.contact.mu / 1.5 + 1e-5) * normal)
    s = ramp_run.summary
    assert s["contact_force_error_ss_max"] < 1e-4           # measured 4.4e-5 N
    assert s["contact_force_error_ss_rel"] < 2e-5           # measured 8.9e-6
    # The 1.5 safety factor and the reserve: the margin 1/3 + delta / (mu f_n).
    delta = ramp_run.handles.design.limits.tangential_margin[0]   # 3 N: M_y ut_ub,y
    mu = ramp_run.scenario.contact.mu
    normals = np.abs(np.concatenate([L["f_contact0"][steady, 0], L["f_contact1"][steady, 0]]))
    assert delta == pytest.approx(3.0, rel=1e-12)
    assert (1 / 3 + delta / (mu * normals.max()) - 2e-4 <= s["friction_margin_min"]
            <= 1 / 3 + delta / (mu * normals.min()) + 2e-4)


def test_distribution_minimises_energy_along_the_run(ramp_run):
    """At every logged step the applied split is the QP's optimum: no
    perturbation in the null space of f_d0 + f_d1 = f_d (delta onto arm 0,
    off arm 1) that keeps the QP's own rows (this step's squeeze release
    limit included) lowers 1/2 |tau_act|^2. Checked on a sample of steps,
    in 16 directions and along each fingertip's friction-cone edge (both
    cones are active in steady motion, so moving tangential load alone is
    infeasible: the edges are where the feasible perturbations are)."""
    run, L = ramp_run, ramp_run.logs
    qp = run.handles.systems["distributor"].qp
    JT = qp.JT  # blockdiag(J_i^T) of the controller plant's arms
    mu = qp.limits.mu_eff
    release = run.scenario.distributor.squeeze_release_rate * run.scenario.control_period()
    angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    directions = [np.array([np.cos(a), np.sin(a)]) for a in angles]
    directions += [np.array([1.0 / mu, dy]) for dy in (-1.0, 1.0)]  # along the cone edges
    checked = 0
    for k in range(100, len(L["t"]), 250):
        assert L["kkt_residual"][k] <= 1e-14 and L["feasible"][k] == 1  # measured <= 4.7e-16
        f, tau = np.r_[L["f_d0"][k], L["f_d1"][k]], L["tau"][k]
        squeeze = min(L["f_d0"][k - 1][0], -L["f_d1"][k - 1][0]) - release
        *_, A, lb, ub = qp.problem(L["f_d"][k], L["tau_prime"][k], (squeeze, squeeze))
        base = 0.5 * tau @ tau
        for direction in directions:
            delta = 1e-3 * direction
            f2 = f + np.r_[delta, -delta]
            if np.all(A @ f2 >= lb - 1e-9) and np.all(A @ f2 <= ub + 1e-9):
                t2 = tau + JT @ np.r_[delta, -delta]
                assert 0.5 * t2 @ t2 >= base - 1e-10  # rounding of |tau|^2 / 2 ~ 1.4e3
                checked += 1
    # measured 48 of 288: at the vertex of both cones only the squeeze's rise
    # and the two edges (which span the feasible directions) keep the rows
    assert checked >= 40


def test_friction_matters():
    """With the friction rows removed and a low mu the squeeze is only the
    minimum normal force: the same plant drops the box. With the QP's
    friction rows it holds."""
    weak = simulate(scenario=short_ramp(**{"contact.mu": 0.2,
                                           "distributor.friction_constraints": False,
                                           "duration": 1.0}))
    assert weak.summary["status"] == "stopped"
    assert weak.summary["reason"].startswith("grasp lost")
    assert not weak.summary["grasp_held"]
    strong = simulate(scenario=short_ramp(**{"contact.mu": 0.2, "duration": 1.0}))
    assert strong.summary["status"] == "completed" and strong.summary["grasp_held"]
    assert strong.summary["slip_max"] < 1.3e-5  # measured 6.3e-6 m


def test_same_scenario_and_seed_give_identical_logs():
    s = short_ramp(**{"duration": 0.3, "sensors.position_noise": 1e-5})
    a, b = simulate(scenario=s), simulate(scenario=s)
    assert a.logs.keys() == b.logs.keys()
    for key in a.logs:
        np.testing.assert_array_equal(a.logs[key], b.logs[key], err_msg=key)
    c = simulate(scenario=replace(s, seed=1))
    assert not np.array_equal(a.logs["x_obj_est"], c.logs["x_obj_est"])


@pytest.mark.slow
def test_paper_ramp_full():
    """The paper's experiment as shipped: (0, 0) to (10, 10) in 10 s."""
    run = simulate(scenario=load_scenario("paper_ramp"), figures=False)
    s = run.summary
    # measured (the README's figures): final 0.104 mm, cross-track 0.108 mm,
    # slip 0.047 mm, KKT residual 1.44e-15
    assert_ramp_claims(s, final=2e-4, cross_track=2.2e-4, slip=1e-4, kkt=2.5e-15)
    assert s["tirt_error_max"] < 2.7e-4  # measured 0.134 mm, |x_t - x| all along
    # The measured contact forces against the distribution, over the whole
    # steady window (the ramp's middle is where they part most: 3.5 mN at
    # t = 4.1 s), the friction margin of the 1.5 safety factor, and the
    # moment the rails take.
    assert s["contact_force_error_ss_max"] < 7e-3          # measured 3.54e-3 N
    assert s["contact_force_error_ss_rel"] < 1.5e-3        # measured 7.2e-4
    # the cone of mu / 1.5 with the 3 N tangential reserve: 1/3 + 3 / (0.5 x ~24 N)
    assert s["friction_margin_min"] == pytest.approx(0.5842, abs=1e-3)  # measured 0.58423
    assert s["friction_margin_min_all"] > 0.2  # the start and the corner included: 0.217
    assert s["contact_moment_ss_mean_abs"] < 5.2e-4        # measured 2.59e-4 N m
    # The run loop: the Python solver on 5 steps, 3 of 240 chunks run again.
    assert s["python_steps"] == 5 and s["rollbacks"] == 3


def test_controller_slower_than_the_plant():
    """control_period = 2 plant steps: the measurement is sampled and held
    (one control period of delay), the controller predicts it by that
    period, and the TIRT starts at the measured state."""
    run = simulate(scenario=short_ramp(**{"controller.control_period": 0.002, "duration": 1.0}))
    L = run.logs
    np.testing.assert_array_equal(L["x_t"][0], L["x_obj_est"][0])
    assert np.all(L["s"][0] == 0.0)
    s = run.summary
    assert s["status"] == "completed" and s["grasp_held"]
    assert s["slip_max"] < 1.3e-5  # measured 6.3e-6 m
    assert s["distributor_steps"] == 500
    # The held measurement is one control period late, 2 mm at 1 m/s per
    # axis; predicted by that period, the estimate is the box's own state
    # within microns (measured 1.6 to 4.8 um past 0.5 s).
    assert run.handles.design.measurement_delay == 0.002
    lag = np.abs(L["x_obj_est"] - L["x_obj"])[L["t"] > 0.5]
    assert lag.max() < 1e-5


def test_hydroelastic_contact():
    """contact.model = hydroelastic: the same loop on compliant contact
    surfaces; the initial squeeze is solved from SceneGraph's surfaces, so
    the start is static too."""
    run = simulate(scenario=short_ramp(**{"contact.model": "hydroelastic", "duration": 1.5,
                                          "reference.start_time": 0.5}))
    s = run.summary
    assert s["status"] == "completed" and s["grasp_held"] and s["contact_lost_samples"] == 0
    assert s["slip_max"] < 1e-4  # measured 5.1e-5 m
    # At rest before the path starts, the first step's contact force (logged
    # with the actuation that produces it) is the planned squeeze and half
    # the weight (measured to 3.3e-5 of it).
    L = run.logs
    np.testing.assert_allclose(L["f_contact0"][0], L["f_d0"][0], rtol=1e-4)
    np.testing.assert_allclose(L["f_contact1"][0], L["f_d1"][0], rtol=1e-4)


def test_without_the_release_limit_a_fingertip_leaves_the_box():
    """At the ramp's end the friction need drops at once; released at once,
    the squeeze's elastic contact rings through zero."""
    run = simulate(scenario=short_ramp(**{"distributor.squeeze_release_rate": None,
                                          "distributor.tangential_margin": [0.0, 0.0],
                                          "duration": 2.5}))
    assert run.summary["contact_lost_samples"] > 0 and not run.summary["grasp_held"]


def test_sign_chatter_does_not_ratchet_the_squeeze():
    """mode sign switches f_dx every few samples; the release limit acts on
    the squeeze, so the normal forces stay near what friction needs instead
    of climbing (limiting each normal force took them to ~3300 N): the
    squeeze peaks at 27.8 N, against 25.5 N in mode sat."""
    run = simulate(scenario=short_ramp(**{"controller.mode": "sign", "duration": 2.5}))
    L = run.logs
    normal = np.minimum(L["f_d0"][:, 0], -L["f_d1"][:, 0])
    assert normal.max() < 40.0  # measured 27.8 N
    assert run.summary["grasp_held"]


@pytest.mark.parametrize("name", ["paper_ramp", "robust_ramp"])
def test_logged_actuation_is_the_applied_one(name):
    """The plant alone, driven open loop by the logged joint forces (and the
    scenario's disturbance), retraces the closed loop's motion bit for bit:
    the logs hold exactly what was applied, sample for sample."""
    from dualarm_drake.simulation.replay import replay_actuation
    run = simulate(scenario=replace(load_scenario(name), duration=0.5))
    _, x = replay_actuation(run)
    plant, ph, L = run.handles.plant, run.handles.plant_handles, run.logs
    n = plant.num_positions()
    def positions(instance):
        return np.array([plant.GetPositionsFromArray(instance, row[:n]) for row in x])
    np.testing.assert_array_equal(positions(ph.box), L["x_obj"])
    np.testing.assert_array_equal(positions(ph.arms[0]), L["q0"])
    np.testing.assert_array_equal(positions(ph.arms[1]), L["q1"])
    np.testing.assert_array_equal(
        np.array([plant.GetVelocitiesFromArray(ph.box, row[n:]) for row in x]), L["xd_obj"])
    assert np.abs(L["x_obj"][-1] - L["x_obj"][0]).max() > 1e-3   # the box did move


def test_tirt_starts_at_the_noisy_measurement():
    """With joint noise, the TIRT starts at the measured (noisy) object
    state at t = 0, the sensor's first draw included, bit for bit."""
    run = simulate(scenario=replace(load_scenario("robust_ramp"), duration=0.05,
                                    **{"sensors.position_noise": 1e-4,
                                       "sensors.velocity_noise": 1e-3}))
    L = run.logs
    measured = np.hstack([L["x_obj_est"][0], L["xd_obj_est"][0]])
    assert not np.array_equal(measured, np.hstack([L["x_obj"][0], L["xd_obj"][0]]))
    np.testing.assert_array_equal(np.hstack([L["x_t"][0], L["xd_t"][0]]), measured)


def test_checking_the_run_does_not_change_it():
    """The run's checks read state only: checked after every step or every
    0.1 s, the logs are the same, bit for bit."""
    base = replace(load_scenario("robust_ramp"), duration=0.3)
    a = simulate(scenario=replace(base, **{"safety.check_period": None})).logs
    b = simulate(scenario=replace(base, **{"safety.check_period": 0.1})).logs
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_two_contexts_of_one_diagram_run_the_same():
    """The Context holds the whole state of a run: two simulators of one
    diagram, advanced in turns, log the same, bit for bit (noise draws,
    the distributor's warm start and squeeze memory, the TIRT, the
    statistics: nothing is kept in a Python object), and the same as a
    fresh run of the scenario."""
    from pydrake.systems.analysis import Simulator

    from dualarm_drake.simulation.diagram import build_diagram, set_initial_conditions
    from dualarm_drake.monitoring.metrics import collect_logs
    s = replace(load_scenario("robust_ramp"), duration=0.4,
                **{"sensors.position_noise": 1e-5, "sensors.velocity_noise": 1e-4,
                   "sensors.object_pose_noise": [1e-5, 1e-4, 1e-4, 1e-3]})
    h = build_diagram(s)
    sims = [Simulator(h.diagram, h.diagram.CreateDefaultContext()) for _ in range(2)]
    for sim in sims:
        set_initial_conditions(h, sim.get_mutable_context(), s)
        sim.Initialize()
    for k in range(1, 9):  # in turns: a state shared in Python would diverge
        for sim in sims:
            sim.AdvanceTo(0.05 * k)
    a, b = (collect_logs(h, sim.get_context()) for sim in sims)
    fresh = simulate(scenario=s).logs
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        np.testing.assert_array_equal(a[key], fresh[key], err_msg=key)
    assert np.std(np.diff(a["x_obj_est"][:, 0])) > 0  # the noise is there
