"""Build, run and log one scenario (after Drake's examples/acrobot/spong_sim.py)."""

from __future__ import annotations

import dataclasses
import gc
import math
import time
import typing
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from dualarm_drake.controller.distribution.load_distributor import NonFiniteInput
from dualarm_drake.monitoring.metrics import collect_logs, summarize
from dualarm_drake.report import files as outputs
from dualarm_drake.report.progress import Progress
from dualarm_drake.scenario.config import Scenario, validate_scenario
from dualarm_drake.simulation.diagram import DiagramHandles, build_diagram, set_initial_conditions
from dualarm_drake.simulation.run_loop import SpeculativeRun, chunk_ends

#: What Drake's symbolic evaluation raises on a NaN.
_SYMBOLIC_NAN = "NaN is detected during Symbolic computation"


@dataclasses.dataclass
class RunResult:
    """What a run returns (and writes, when given an output folder).

    Args:
        scenario: the scenario that ran.
        logs: named arrays, samples along axis 0 (see metrics.collect_logs).
        summary: the figures of merit (summary.json).
        handles: the diagram, for further inspection.
        context: the simulator's root context where the run ended (it
            keeps its simulator alive).
    """

    scenario: Scenario
    logs: typing.Dict[str, np.ndarray]
    summary: dict
    handles: DiagramHandles
    context: typing.Any = None

    @property
    def status(self) -> str:
        return self.summary["status"]


def _first_nonfinite(handles: DiagramHandles, root_context):
    """Names the first system (in the controller's data-flow order) whose
    output is not finite."""
    order = ["disturbance", "pose_sensor", "estimator", "reference", "sliding", "object_law",
             "contact_geometry", "arm0_actuation", "arm1_actuation", "distributor"]
    for key in order:
        system = handles.systems.get(key)
        if system is None:
            continue
        ctx = system.GetMyContextFromRoot(root_context)
        for i in range(system.num_output_ports()):
            port = system.get_output_port(i)
            # NaN by definition (documented): the statistics before their
            # first step, the certificate's kkt part on a relaxed step.
            if port.get_name() in ("statistics", "certificate"):
                continue
            try:
                value = port.Eval(ctx)
            except NonFiniteInput:  # the distributor refusing an upstream NaN
                continue
            except RuntimeError as e:
                # A SymbolicVectorSystem refuses to compute a NaN: the first
                # one that does (in data-flow order) is where it came from.
                if _SYMBOLIC_NAN not in str(e):
                    raise
                return f"{system.get_name()}.{port.get_name()}"
            if not np.all(np.isfinite(value)):
                return f"{system.get_name()}.{port.get_name()}"
    return "plant state"


def check_period(scenario: Scenario) -> float:
    """How often simulate() checks the run [s] (safety.check_period; every
    plant step when it is null or when distributor.on_infeasible = stop,
    so that no relaxed distribution is applied after the first)."""
    period = scenario.safety.check_period
    if period is None or scenario.distributor.on_infeasible == "stop":
        return scenario.plant.time_step
    return period


def _logged_states(handles: DiagramHandles, root_context):
    """(sample times, {box_state, arm0_state, arm1_state}: rows x samples)."""
    log = handles.logger.FindLog(root_context)
    data, rows = log.data(), handles.log_layout
    return log.sample_times(), {k: data[rows[k]] for k in ("box_state", "arm0_state", "arm1_state")}


def _first_slip(handles: DiagramHandles, root_context, max_slip):
    """(t, arm, slip) of the first logged sample beyond max_slip, or None."""
    times, x = _logged_states(handles, root_context)
    slips = np.array(handles.slip.from_instance_states(
        x["box_state"], x["arm0_state"], x["arm1_state"]))
    hits = np.flatnonzero(np.any(np.abs(slips) > max_slip, axis=0))
    if not len(hits):
        return None
    k = hits[0]
    i = int(np.argmax(np.abs(slips[:, k])))
    return float(times[k]), i, float(slips[i, k])


def _first_nonfinite_time(handles: DiagramHandles, root_context):
    """Time of the first logged sample with a non-finite plant state, or None."""
    times, x = _logged_states(handles, root_context)
    hits = np.flatnonzero(~np.all(np.isfinite(np.vstack(list(x.values()))), axis=0))
    return float(times[hits[0]]) if len(hits) else None


def make_monitor(handles: DiagramHandles, scenario: Scenario, interrupt: outputs.SigintFlag,
                 consolidate=None):
    """The run's check, called every check_period(scenario): ends the run,
    with a reason, on a SIGINT, a non-finite plant state (naming the system
    it came from), a lost grasp (slip beyond safety.max_slip), an arm near
    a singularity (a revolute arm's manipulability below
    safety.min_manipulability) or an infeasible grasp
    (distributor.on_infeasible = stop). It reads state
    only (no port evaluation): a non-finite command reaches the plant's
    state one step later, and the distributor refuses non-finite inputs
    itself. The times in its reasons are those of the first bad sample
    (from the logs, or the distributor's statistics), not of the check.
    ``consolidate`` (run_loop.SpeculativeRun.finish), when given, gives the
    context with the run's whole log before the log is searched."""
    plant = handles.plant
    slip = handles.slip
    dist = handles.systems["distributor"]
    max_slip = scenario.safety.max_slip
    stop_infeasible = scenario.distributor.on_infeasible == "stop"
    diagram = handles.diagram
    # arms whose J depends on q, and their joints in the plant's state: a
    # run stops where one nears a singularity (the plant's truth)
    min_manipulability = scenario.safety.min_manipulability
    revolute = [(k, j) for k, j in zip(handles.plant_handles.kinematics, slip.joint_indices)
                if not k.linear]
    isfinite = math.isfinite

    def monitor(root_context):
        t = root_context.get_time()
        if interrupt.requested:
            return EventStatus.ReachedTermination(diagram, f"interrupted by SIGINT at t = {t:.3f} s")
        x = plant.GetMyContextFromRoot(root_context).get_discrete_state_vector().value().tolist()
        if not all(isfinite(v) for v in x):
            if consolidate is not None:
                root_context = consolidate()
            where = _first_nonfinite(handles, root_context)
            first = _first_nonfinite_time(handles, root_context)
            t = t if first is None else first
            return EventStatus.Failed(diagram, f"non-finite value from {where} at t = {t:.3f} s")
        if max_slip is not None:
            for i, value in enumerate(slip.from_state(x)):
                if abs(value) > max_slip:
                    if consolidate is not None:
                        root_context = consolidate()
                    t, i, value = _first_slip(handles, root_context, max_slip) or (t, i, value)
                    return EventStatus.ReachedTermination(
                        diagram, f"grasp lost at t = {t:.3f} s: arm {i} slipped "
                                 f"{value:+.4f} m (safety.max_slip = {max_slip} m)")
        for i, (kin, joints) in enumerate(revolute):
            w = kin.manipulability([x[j] for j in joints])
            if w < min_manipulability:
                return EventStatus.ReachedTermination(
                    diagram, f"near a singularity at t = {t:.3f} s: arm {i}'s manipulability "
                             f"{w:.4g} m^2 fell below safety.min_manipulability = "
                             f"{min_manipulability:g}")
        if stop_infeasible and dist.infeasible_steps(root_context):
            first = dist.first_infeasible_time(root_context)
            return EventStatus.ReachedTermination(
                diagram, f"infeasible grasp at t = {first:.3f} s: no distribution meets "
                         "the friction and contact constraints (distributor.on_infeasible = stop)")
        return EventStatus.Succeeded()

    return monitor


def simulate(*, scenario: Scenario, out_dir: typing.Optional[Path] = None,
             overwrite: bool = False, progress: bool = False,
             figures: bool = True, clock=time.process_time, speculate: bool = True,
             csv: bool = False) -> RunResult:
    """Builds the diagram for ``scenario``, runs it for scenario.duration and
    returns its logs and summary. With ``out_dir``, writes log.npz (and
    log.csv with ``csv``), summary.json and the figures there, also when the run stops early,
    fails or is interrupted (summary.json's status says which). ``clock``
    times the simulator's AdvanceTo calls and the run's checks (summary's
    cpu_time_s). The run advances in chunks of check_period(scenario),
    with the distributor's warm start trusted and checked after each
    chunk (run_loop.SpeculativeRun; ``speculate`` false runs the diagram
    as built, its selector every step: the same run, bit for bit)."""
    validate_scenario(scenario)
    # The station, the design from its measured state at t = 0, the
    # controller, the wiring: every refusal before anything is written.
    handles = build_diagram(scenario)
    if out_dir is not None:
        out_dir = outputs.prepare_out_dir(Path(out_dir), overwrite=overwrite)
        outputs.write_started(out_dir, scenario)
    simulator = Simulator(handles.diagram)
    set_initial_conditions(handles, simulator.get_mutable_context(), scenario)
    loop = SpeculativeRun(handles, simulator, speculate=speculate)
    status, reason = "completed", ""
    start = time.perf_counter()
    cpu = 0.0
    # (progress: a line every 2 s of the simulated time reached, and
    # Progress's heartbeat while the summary and files are made)
    meter = Progress("run", scenario.duration, unit="t =") if progress else None
    try:   # the meter's heartbeat ends with the run, however it ends
        with outputs.SigintFlag() as interrupt:
            monitor = make_monitor(handles, scenario, interrupt, consolidate=loop.finish)
            try:
                loop.initialize()
                # Check the initial state too, before its actuation is applied.
                first = monitor(loop.context)
                if first.severity() == EventStatus.Severity.kFailed:
                    raise RuntimeError(first.message())
                if first.severity() == EventStatus.Severity.kReachedTermination:
                    status = "interrupted" if interrupt.requested else "stopped"
                    reason = first.message()
                for chunk_end in chunk_ends(scenario.duration, check_period(scenario)):
                    if status != "completed":
                        break
                    c0 = clock()
                    # Python's cyclic collector is paused inside the simulator
                    # (the distributor's callback makes no cycles; the pause
                    # spares the collector's scans of the build's many objects
                    # every few steps) and runs between chunks.
                    collecting = gc.isenabled()
                    gc.disable()
                    try:
                        loop.advance_to(chunk_end)
                        check = monitor(loop.context)
                    finally:
                        if collecting:
                            gc.enable()
                        cpu += clock() - c0
                    if check.severity() == EventStatus.Severity.kFailed:
                        raise RuntimeError(check.message())
                    if check.severity() == EventStatus.Severity.kReachedTermination:
                        status = "interrupted" if interrupt.requested else "stopped"
                        reason = check.message()
                        break
                    if meter is not None:
                        meter.update(round(loop.context.get_time(), 6), scenario.name)
            except NonFiniteInput:
                root = loop.finish()
                status = "failed"
                reason = (f"non-finite value from {_first_nonfinite(handles, root)} "
                          f"at t = {root.get_time():.3f} s")
            except RuntimeError as e:
                root = loop.finish()
                status, reason = "failed", str(e).strip().splitlines()[-1] if str(e).strip() else repr(e)
                if _SYMBOLIC_NAN in reason:
                    reason = (f"non-finite value from {_first_nonfinite(handles, root)} "
                              f"at t = {root.get_time():.3f} s")
                elif "non-finite" not in reason:
                    reason = f"simulation failed at t = {root.get_time():.3f} s: {reason}"
            except KeyboardInterrupt:
                root = loop.finish()
                status, reason = "interrupted", f"interrupted at t = {root.get_time():.3f} s"
            c0 = clock()
            root = loop.finish()
            cpu += clock() - c0
        wall = time.perf_counter() - start
        if meter is not None and out_dir is not None:
            meter.update(meter.done, f"{scenario.name}: the summary, logs and figures", force=True)
        logs = collect_logs(handles, root)
        if status != "completed" and len(logs["t"]):
            # One stop time everywhere (summary, figures, animation, compare):
            # the log's last sample. An event found at a check (a slip's
            # crossing) keeps its own time in the reason, beside it.
            stop = float(logs["t"][-1])
            if f"t = {stop:.3f} s" not in reason:
                reason = f"{reason}; the run stopped at t = {stop:.3f} s"
        summary = summarize(scenario, handles, logs, status=status, reason=reason, wall_time=wall)
        summary["stop_time"] = float(logs["t"][-1]) if status != "completed" and len(logs["t"]) else None
        summary["cpu_time_s"] = cpu  # of the simulator's AdvanceTo calls and the checks
        summary["rollbacks"] = loop.rollbacks  # chunks run again unpinned (run_loop.py)
        run = RunResult(scenario=scenario, logs=logs, summary=summary, handles=handles, context=root)
        if out_dir is not None:
            outputs.write_run(run, out_dir, figures=figures, csv=csv)
        return run
    finally:
        if meter is not None:
            meter.close()
