"""Logs from the diagram's VectorLogSinks, and the figures of merit that
summary.json reports."""

from __future__ import annotations

import numpy as np

from dualarm_drake.controller.laws.sliding import boundary_layer
from dualarm_drake.controller.laws.chi import chi_from_forces
from dualarm_drake.controller.laws.grasp_matrix import contact_geometry, face_components, moment_row
from dualarm_drake.controller.distribution.load_distributor import STATISTICS as STAT_FIELDS
from dualarm_drake.monitoring.grasp import fingertip_contact_force

#: Seconds after each corner of the reference (and the start) before the
#: motion counts as steady.
SETTLE_TIME = 1.0
#: A fingertip whose measured normal force is below this has lost contact [N].
CONTACT_THRESHOLD = 1e-6
#: Seconds after a step of the commanded or applied force (the start, each
#: corner of the path, each edge of a step or impulse disturbance) before
#: the realised perturbation u~ counts against ut_ub: the compliant contact
#: needs a few milliseconds to build a step of f_d, which uncertainty.py's
#: rigid-grasp model does not see. Measured on robust_ramp and paper_ramp:
#: from 20 ms after the start and the corner on, the rigid model predicts
#: the logged u~ to 0.1 m/s^2 (0.6 m/s^2 at 10 ms; in the first step after
#: the corner u~_x is 11.9 m/s^2 against its rigid value of 2.4).
CONTACT_SETTLE_TIME = 0.02


def collect_logs(handles, root_context) -> dict:
    """Named arrays (samples along axis 0) from the diagram's loggers."""
    log = handles.logger.FindLog(root_context)
    dist = handles.systems["distributor"]
    times = log.sample_times().copy()
    data = log.data()
    raw = {name: data[rows].T.copy() for name, rows in handles.log_layout.items()}
    kin = handles.plant_handles.kinematics  # the station's arms (the plant's truth)
    n0, n1 = (k.num_joints for k in kin)
    slips = handles.slip.from_instance_states(
        raw["box_state"].T, raw["arm0_state"].T, raw["arm1_state"].T)
    ref, tirt, box = raw["reference"], raw["tirt"], raw["box_state"]
    nq = box.shape[1] // 2  # 2 (locked box) or 3 (free: x, y, theta)
    if "f_contact" in raw:
        f_contact = raw["f_contact"]
    else:   # arms whose J depends on q: from the logged generalized contact forces
        theta = box[:, 2] if nq == 3 else np.zeros(len(times))
        f_contact = np.array([np.concatenate([
            fingertip_contact_force(raw[f"arm{i}_contact_forces"][k],
                                    raw[f"arm{i}_state"][k, :kin[i].num_joints], kin[i],
                                    float(theta[k])) for i in (0, 1)])
            for k in range(len(times))]).reshape(len(times), 4)
    logs = {
        "t": times,
        "x_ref": ref[:, 0:2], "xd_ref": ref[:, 3:5], "xdd_ref": ref[:, 6:8],
        "theta_ref": ref[:, 2], "thetad_ref": ref[:, 5],
        "x_t": tirt[:, 0:2], "xd_t": tirt[:, 3:5], "theta_t": tirt[:, 2],
        "x_obj": box[:, 0:2], "xd_obj": box[:, nq:nq + 2],
        "theta_obj": box[:, 2] if nq == 3 else np.zeros(len(times)),
        "x_obj_est": raw["x_measured"][:, 0:2], "xd_obj_est": raw["x_measured"][:, 3:5],
        "theta_est": raw["x_measured"][:, 2],
        "q0": raw["arm0_state"][:, 0:n0], "q1": raw["arm1_state"][:, 0:n1],
        "qd0": raw["arm0_state"][:, n0:2 * n0], "qd1": raw["arm1_state"][:, n1:2 * n1],
        "x_ee0": kin[0].fingertip(raw["arm0_state"][:, 0:n0].T).T,
        "x_ee1": kin[1].fingertip(raw["arm1_state"][:, 0:n1].T).T,
        "f_d": raw["f_d"], "m_d": raw["m_d"][:, 0], "f_d0": raw["f_d0"], "f_d1": raw["f_d1"],
        "tau_prime": np.hstack([raw["tau_prime0"], raw["tau_prime1"]]),
        "tau": np.hstack([raw["tau_act0"], raw["tau_act1"]]),
        "f_contact0": f_contact[:, 0:2], "f_contact1": f_contact[:, 2:4],
        "chi": chi_from_forces(np.hstack([raw["f_d0"], raw["f_d1"]]), raw["f_d"],
                               dist.internal_force)[0],
        "u": raw["u"], "integral": raw["integral"], "s": raw["s"],
        "active_set": raw["active_set"],
        "kkt": raw["kkt"], "kkt_residual": raw["kkt"][:, 0],
        "feasible": raw["status"][:, 0], "certified": raw["status"][:, 1],
        "refined": raw["status"][:, 2], "case_id": raw["status"][:, 3],
        "slip0": slips[0], "slip1": slips[1],
        # The distributor's run statistics where the run ended (its Context
        # keeps them; not a time series, hence the meta_ prefix).
        "meta_statistics": dist.statistics(root_context),
        "f_disturbance": raw["disturbance"] if "disturbance" in raw else np.zeros((len(times), 2)),
        "torque_disturbance": (raw["disturbance_torque"][:, 0] if "disturbance_torque" in raw
                               else np.zeros(len(times))),
    }
    for name in ("jacobian0", "jacobian1"):   # J_c,i(q) of arms whose J depends on q
        if name in raw:
            logs[name] = raw[name]
    d = handles.design
    logs["thetad_obj"] = box[:, nq + 2] if nq == 3 else np.zeros(len(times))
    logs["u_tilde"] = realized_perturbation(
        times, np.column_stack([logs["xd_obj"], logs["thetad_obj"]]),
        np.column_stack([logs["f_d"], logs["m_d"]]),
        [d.model_object_mass, d.model_object_mass, d.model_object_inertia], d.gravity,
        d.control_period)
    logs["orientation_error"] = logs["theta_ref"] - logs["theta_obj"]
    # The grasp as the plant has it: the contact points on the faces of the
    # box at its true pose, the measured forces in each face's frame, and
    # their moment about the box's centre (the world absorbs it for a
    # locked box; the moment balance drives it to m_d for a free one).
    theta, x_b = logs["theta_obj"], logs["x_obj"]
    grasp = contact_geometry(logs["q0"].T, logs["q1"].T, x_b.T, theta, d.fingertip_radii, kin)
    logs["p_contact0"], logs["p_contact1"] = x_b + grasp[0:2].T, x_b + grasp[2:4].T
    logs["m_contact"] = sum(a * f for a, f in zip(moment_row(grasp), np.hstack(
        [logs["f_contact0"], logs["f_contact1"]]).T))
    for i in range(2):
        logs[f"f_face{i}"] = np.column_stack(face_components(logs[f"f_contact{i}"], theta, i))
    logs["tracking_error"] = np.linalg.norm(logs["x_ref"] - logs["x_obj"], axis=1)
    logs["tirt_error"] = np.linalg.norm(logs["x_t"] - logs["x_obj"], axis=1)
    return logs


def realized_perturbation(t, xd_obj, f_d, model_mass, gravity, control_period):
    """The realised perturbation u~ (N x n) of eq (82), xdd = a' - u~:

        u~_k = a'_k - (xd_k+1 - xd_k) / (t_k+1 - t_k),   a'_k = f_d,k / m^0 - g,

    the box's true acceleration against the one the controller's model
    predicts from its command, per task axis: n = 2 (x, y: f_d, m^0) or 3
    (and theta: the moment m_d and the inertia I^0, model_mass = [m^0, m^0,
    I^0]). a' is eq (2) solved for the commanded acceleration of eq (3):
    f_d is what the object law computed from
    a' (f_d = m^0 (a' + g)), so this is the controller's own prediction,
    read from one logged signal rather than recomputing eq 3 from the
    reference, the measurement and u (the same number, up to rounding).
    xd is the box's true velocity (plant state, ``xd_obj``).

    Why a forward difference: a log row at t_k holds the plant state at
    t_k and the command computed from it, which the discrete plant then
    applies over [t_k, t_k+1] (diagram.py, "The clock"): its step is
    v_k+1 = v_k + h vdot_k, so (v_k+1 - v_k) / h is exactly the
    acceleration that command produced (m0 (xdd + g) equals the logged
    contact forces plus the disturbance to 3e-8 N with it on paper_ramp,
    3 mN on robust_ramp; a backward difference is off by 3-20 N). A
    central difference would mix two commands.
    With a control period of several plant steps the command is held
    over them and the difference over one control period is the mean
    acceleration under that held command, which is what a' predicts.

    Defined only between consecutive control instants: where two
    samples are further apart than control_period (a logging.period
    coarser than the control period averages the acceleration over
    commands the log does not hold, so u~ is not observable) the row is
    NaN, as is the last row (no next state). m^0 is the controller's box
    mass, g the gravity magnitude (along -y) [m/s^2]."""
    t = np.asarray(t, float)
    f_d = np.asarray(f_d, float)
    g = np.zeros(f_d.shape[1] if f_d.ndim == 2 else len(f_d))
    g[1] = gravity
    a_cmd = f_d / np.asarray(model_mass, float) - g
    out = np.full(a_cmd.shape, np.nan)
    if len(t) < 2:
        return out
    dt = np.diff(t)
    ok = np.abs(dt - control_period) <= 1e-6 * control_period
    xdd = np.diff(np.asarray(xd_obj, float), axis=0)[ok] / dt[ok, None]
    out[:-1][ok] = a_cmd[:-1][ok] - xdd
    return out


def force_step_times(path, disturbance) -> np.ndarray:
    """Times where the commanded or applied force steps: t = 0 (the
    contact's static friction builds from zero), each corner of the path
    (a velocity step makes a' jump by Kv dv) and each edge of a step or
    impulse disturbance (a DisturbanceConfig)."""
    times = [0.0, *path.corner_times]
    if disturbance.kind in ("step", "impulse"):
        times.append(disturbance.start_time)
        if disturbance.duration > 0:
            times.append(disturbance.start_time + disturbance.duration)
    return np.unique(np.asarray(times, float))


def u_tilde_counted(t, step_times, f_disturbance, disturbance_bound, settle=CONTACT_SETTLE_TIME):
    """N x n mask (n axes) of the samples where eq (92)'s assumption is checked:
    not within `settle` seconds after a force step (force_step_times),
    and, per axis, the logged disturbance within its declared bound
    (uncertainty.disturbance_force; a fault beyond it is outside the
    assumption)."""
    t = np.asarray(t, float)
    near = np.zeros(len(t), bool)
    for s in np.asarray(step_times, float):
        near |= (t >= s - 1e-9) & (t < s + settle - 1e-9)
    inside = np.abs(np.asarray(f_disturbance, float)) <= np.asarray(disturbance_bound, float) + 1e-12
    return ~near[:, None] & inside


def steady_mask(t, path, settle=SETTLE_TIME):
    """Samples at least `settle` seconds after the latest corner of the
    path or the start (t = 0), whichever is later."""
    corners = np.concatenate([[0.0], path.corner_times])
    last = corners[np.clip(np.searchsorted(corners, t, side="right") - 1, 0, None)]
    return (t - last) >= settle


def chatter_index(t, u):
    """Total variation of u per second of simulated time, summed over the
    axes: sum_j sum_k |u_j(t_k+1) - u_j(t_k)| / (t_end - t_0) [m/s^3].
    A smooth u that tracks a smooth path has a small index whatever its
    size; a u that switches sign every sample has an index of about
    2 |u| / T. NaN (summary: null) for fewer than two samples or no
    elapsed time: nothing was measured."""
    if len(t) < 2 or t[-1] <= t[0]:
        return float("nan")
    return float(np.sum(np.abs(np.diff(u, axis=0))) / (t[-1] - t[0]))


def friction_margin(f_contact, mu):
    """1 - |f_t| / (mu f_n) of each sample where the fingertip touches
    (f_n > 0): 1 means no tangential load, 0 the cone's edge, < 0 outside
    the cone (sliding). f_contact = [f_n, f_t] per sample, in the face's
    frame (grasp_matrix.face_components). Returns (f_n, margin)."""
    fn, ft = f_contact[:, 0], f_contact[:, 1]
    return fn, np.where(fn > CONTACT_THRESHOLD, 1.0 - np.abs(ft) / np.maximum(mu * fn, 1e-300), np.nan)


def summarize(scenario, handles, logs, *, status, reason, wall_time):
    s = scenario
    t = logs["t"]
    steady = steady_mask(t, handles.path)
    after_settle = t >= SETTLE_TIME
    stats = dict(zip(STAT_FIELDS, logs["meta_statistics"])) if len(t) else {}
    cross = handles.path.distance_to_path(logs["x_obj"]) if len(t) else np.zeros(0)
    along = handles.path.along_track_error(t, logs["x_obj"]) if len(t) else np.zeros(0)
    slip = np.maximum(np.abs(logs["slip0"]), np.abs(logs["slip1"]))
    fn0, m0 = friction_margin(logs["f_face0"], s.contact.mu)
    fn1, m1 = friction_margin(logs["f_face1"], s.contact.mu)
    # A sample's contact force is that of the step its actuation produces
    # (diagram.py, "The clock"), so the t = 0 sample has one too.
    in_contact = (fn0 > CONTACT_THRESHOLD) & (fn1 > CONTACT_THRESHOLD)
    max_slip = s.safety.max_slip if s.safety.max_slip is not None else np.inf
    f_err = np.hstack([np.abs(logs["f_contact0"] - logs["f_d0"]),
                       np.abs(logs["f_contact1"] - logs["f_d1"])])
    f_ref = np.hstack([np.abs(logs["f_d0"]), np.abs(logs["f_d1"])])
    gains = handles.design.gains
    phi = boundary_layer(handles.design.u_tilde_ub, gains["eta"], gains["omega_max"])
    tau = logs["tau"]
    dt = np.diff(t, prepend=t[0]) if len(t) else t

    def extreme(a, pick):
        """pick (np.max or np.min) of a's finite entries, or None."""
        a = np.asarray(a, float)
        a = a[np.isfinite(a)]
        return float(pick(a)) if a.size else None

    def mx(a):
        return extreme(a, np.max)

    def mn(a):
        return extreme(a, np.min)

    def stat(key):
        """A statistics entry, None where it is NaN (no such step yet)."""
        value = stats.get(key, np.nan)
        return None if np.isnan(value) else float(value)

    final = logs["x_obj"][-1] if len(t) else np.full(2, np.nan)
    final_ref = logs["x_ref"][-1] if len(t) else np.full(2, np.nan)
    ub = np.asarray(handles.design.u_tilde_ub, float)
    ut_abs = np.abs(logs["u_tilde"])
    counted = u_tilde_counted(
        t, force_step_times(handles.path, s.disturbance),
        np.column_stack([logs["f_disturbance"], logs["torque_disturbance"]]),
        [*s.uncertainty.disturbance_force, s.uncertainty.disturbance_torque])
    # A locked box has no theta axis to measure: null there, not a 0 that
    # reads as a perfect result.
    axes = range(3) if handles.design.rotation_free else range(2)
    ut_max = [mx(ut_abs[counted[:, j], j]) for j in axes] + [None] * (3 - len(axes))
    ut_max_all = [mx(ut_abs[:, j]) for j in axes] + [None] * (3 - len(axes))
    turns = handles.design.rotation_free and len(t)

    def ratio(values):
        """max |u~_j| / ut_ub,j; None where either is missing or ut_ub,j = 0."""
        return [None if v is None or ub[j] <= 0 else v / float(ub[j]) for j, v in enumerate(values)]

    chatter = chatter_index(t, logs["u"])
    why = infeasible_violations(handles, logs)
    summary = {
        "status": status,
        "reason": reason,
        "scenario": s.name,
        "seed": s.seed,
        "mode": s.controller.mode,
        "duration": float(t[-1]) if len(t) else None,  # simulated, to the last sample
        "duration_requested": s.duration,
        "samples": int(len(t)),
        "object_final_position": [float(v) for v in final],
        # Against the reference at the run's end (the logged x_r's last
        # sample, the path at the final time), not the path's last waypoint:
        # a --duration shorter than the path stops before it ends.
        "final_position_error": float(np.linalg.norm(final - final_ref)),
        # theta_r - theta of the box [rad] (null for a locked box);
        # _ss over the steady samples (as tracking_error_ss_max), final at
        # the run's end.
        "orientation_error_max": mx(np.abs(logs["orientation_error"])) if turns else None,
        "orientation_error_ss_max": mx(np.abs(logs["orientation_error"][steady])) if turns else None,
        "orientation_final_error": float(abs(logs["orientation_error"][-1])) if turns else None,
        # The moment of the measured contact forces about the box's centre
        # (log m_contact, from the contact points p_contact) [N m]: mean
        # |m| and max |m| over the steady samples. For a free box the
        # moment balance drives it to m_d; a locked box's rails absorb it.
        "contact_moment_ss_mean_abs": (float(np.mean(np.abs(logs["m_contact"][steady])))
                                       if np.any(steady) else None),
        "contact_moment_ss_max_abs": mx(np.abs(logs["m_contact"][steady])),
        "tracking_error_max": mx(logs["tracking_error"]),
        "tracking_error_rms": float(np.sqrt(np.mean(logs["tracking_error"] ** 2))) if len(t) else None,
        "tracking_error_ss_max": mx(logs["tracking_error"][steady]),
        "tirt_error_max": mx(logs["tirt_error"]),
        "tirt_error_ss_max": mx(logs["tirt_error"][steady]),
        "cross_track_error_max": mx(cross[after_settle]),
        "cross_track_error_max_all": mx(cross),
        # The reference's lead over the box along the path [m]
        # (PiecewiseLinearPath.along_track_error): the largest |lead| over
        # the steady samples and over the whole run (the start and the
        # corners, where the TIRT's transient is the designed reference).
        "along_track_error_ss_max": mx(np.abs(along[steady])) if len(t) else None,
        "along_track_error_max_all": mx(np.abs(along)) if len(t) else None,
        "estimate_error_max": mx(np.linalg.norm(logs["x_obj_est"] - logs["x_obj"], axis=1)),
        "slip_max": mx(slip),
        "contact_lost_samples": int(np.sum(~in_contact)),
        "grasp_held": bool(len(t) and np.all(in_contact) and (mx(slip) or 0.0) <= max_slip),
        "kkt_residual_max": stat("kkt_residual_max"),
        "infeasible_steps": int(stats.get("infeasible_steps", 0)),
        "uncertified_steps": int(stats.get("uncertified_steps", 0)),
        "refined_steps": int(stats.get("refined_steps", 0)),
        "python_steps": int(stats.get("python_steps", 0)),
        "distributor_steps": int(stats.get("steps", 0)),
        "first_infeasible_time": stat("first_infeasible_time"),
        "last_infeasible_time": stat("last_infeasible_time"),
        # The regularised friction of the discrete solver builds the static
        # friction force from zero in the first steps, sliding on the cone's
        # edge (margin 0) meanwhile: _all includes those steps.
        "infeasible_violation_max": why,
        "friction_margin_min": mn(np.concatenate([m0[steady], m1[steady]])),
        "friction_margin_min_all": mn(np.concatenate([m0, m1])),
        "contact_force_error_ss_max": mx(f_err[steady]),
        "contact_force_error_ss_rel": mx((f_err[steady] / np.maximum(f_ref[steady], 1.0))),
        "energy": float(np.sum(0.5 * np.sum(tau ** 2, axis=1) * dt)) if len(t) > 1 else None,
        "chatter_index": None if np.isnan(chatter) else chatter,
        "boundary_layer": [float(v) for v in phi],
        "boundary_layer_fraction": (float(np.mean(np.all(np.abs(logs["s"][steady]) <= phi, axis=1)))
                                    if np.any(steady) else None),
        "u_tilde_ub": [float(v) for v in handles.design.u_tilde_ub],
        # The realised perturbation u~ of eq 82 (log u_tilde, metrics.
        # realized_perturbation) against eq 92's |u~| <= ut_ub, per axis:
        # max |u~_j| over the samples the bound's rigid-grasp model covers,
        # i.e. without the first CONTACT_SETTLE_TIME = 20 ms after the start,
        # each corner of the path and each edge of a step or impulse
        # disturbance (the compliant contact still building a step of f_d),
        # and without samples whose disturbance exceeds
        # uncertainty.disturbance_force (metrics.u_tilde_counted); _all over
        # every sample where u~ is defined. The ratios divide by ut_ub
        # (null where ut_ub = 0): <= 1 means the assumption held.
        "u_tilde_realized_max": ut_max,
        "u_tilde_realized_max_all": ut_max_all,
        "u_tilde_ratio": ratio(ut_max),
        "u_tilde_ratio_all": ratio(ut_max_all),
        "initial_normal_forces": [float(v) for v in handles.design.initial_normal_forces],
        "wall_time_s": wall_time,
        "realtime_factor": (float(t[-1]) / wall_time) if len(t) and wall_time > 0 else None,
    }
    return summary


def infeasible_violations(handles, logs) -> dict:
    """Why the infeasible steps were infeasible: the largest violation [N]
    of each group of the distributor's rows (contact h3-h4, friction h5-h8,
    effort) by the least-violating distribution it applied, over the
    logged infeasible samples; {} when there were none."""
    bad = logs["feasible"] == 0
    if not np.any(bad):
        return {}
    qp = handles.systems["distributor"].qp
    f = np.hstack([logs["f_d0"], logs["f_d1"]])[bad]
    lb0 = qp.bounds(np.zeros(4))[0]
    # Each step's rows in the faces' frames of the orientation it measured.
    A = np.array([qp.rows(float(theta)) for theta in logs["theta_est"][bad]])
    out = {}
    groups = {"contact": ("h3", "h4"), "friction": ("h5", "h6", "h7", "h8"),
              "effort": ("tau01", "tau02", "tau11", "tau12")}
    for group, names in groups.items():
        rows = [j for j, n in enumerate(qp.row_names) if n in names]
        if not rows:
            continue
        if group == "effort":
            tau = logs["tau"][bad]
            lim = qp.limits.effort_limits
            viol = np.abs(tau) - np.asarray(lim)
        else:
            viol = lb0[rows] - np.einsum("kj,krj->kr", f, A[:, rows])
        out[group] = float(max(0.0, np.max(viol)))
    return out
