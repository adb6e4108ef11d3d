"""Benchmark the control stack against the physics alone, in one process.

    dualarm-sim bench [SCENARIO] [--out DIR] [--duration S] [--set KEY=VALUE ...]

(DIR by default out/bench/<scenario's name>.)

These machines are shared and noisy: every figure is reported beside a
baseline measured in the same run, the ratios are what to read, and the
clock is this process's CPU time (time.process_time), which another
process's load does not inflate the way it does wall time. Each case runs
--repeats times, interleaved with the others, and the fastest run of each
counts (the run the host's other tenants disturbed least: medians of 3
moved by 1.5x between runs here); the medians are in "medians".

- physics_only_us_per_step: the same plant and contact, stepped with
  constant actuation (the static-hold joint forces), no Python system;
- closed_loop_us_per_step: the scenario as the product runs it (all
  LeafSystems, the KKT certificate every step, logging), CPU time of
  Simulator.AdvanceTo per plant step;
- physics_over_closed_loop = physics_only / closed_loop (1.0: the control
  stack costs nothing); every ratio's key names its numerator first;
- physics_replay_us_per_step: the same plant stepping through the closed
  loop's own motion (its logged actuation replayed by a C++
  TrajectorySource, which retraces the motion bit for bit: replay.py).
  A moving, changing contact costs SAP more than the static hold, so this
  is the physics share of closed_loop; control_stack_us_per_step =
  closed_loop - physics_replay is what the controller costs, and
  replay_over_closed_loop = physics_replay / closed_loop;
  closed_loop_rollbacks: the chunks simulate()'s run loop ran again
  unpinned (run_loop.py), in each closed-loop run;
- distributor_us_median: one step through the distributor alone (the
  LoadDistribution system: the C++ warm start, the Python leaf only where
  that cannot certify; its inputs fixed, its applied output evaluated), on
  the inputs recorded from the closed loop; distributor_python_us_median:
  the Python LoadDistributor leaf's solve alone on the same steps, and
  distributor_python_share the share of those steps the warm start left
  to it;
  the largest force difference to the certified Clarabel path
  (EnergyQP(solver="clarabel"));
  fresh_program_us_median: a
  MathematicalProgram built from scratch and solved with Clarabel each
  call (the naive baseline), on the same inputs; their ratio, and the
  largest force difference between the two;
- time_per_sim_second at three durations (linear growth means no hidden
  per-step growth);
- sweep_efficiency: a Monte Carlo sweep with 2 workers against 1
  (T1 / (2 T2); 1.0 is perfect), with each sample's mean run CPU and
  wall time at 1 and 2 workers and the machine's steal fraction over each
  sweep (sweep_run_time_per_sample: on a shared host the wall time can
  grow with both cores busy while the CPU time does not);
- peak_rss_mb of a run in a fresh process, at two log periods and two
  durations (how the log period bounds memory);
- per_system_us: what each controller system costs per plant step inside
  the closed loop, by ablation: the same closed loop with that one system
  replaced by a C++ TrajectorySource replaying its logged outputs (which
  retraces the same motion bit for bit: ``per_system_retraced``), its cost
  the median difference to a run of the full loop just before it (half-
  length runs, at least 7 pairs); "logging" is the loop with its logger
  sampling once a run; "rest" is what no single ablation removes (the
  simulator's event dispatch over every system, the multiplexers, the
  replay sources' own evaluation), closed_loop - physics_replay - the
  named systems. per_system_spread_us is each one's noise: half the
  interquartile range of its pairs' differences (half the pairs lie within
  it of their median). A system costing less than that noise can come out
  negative (its ablated run the dearer of a pair by chance): within the
  noise, not a saving.

Progress: every timed run is an item of known simulated length; each
kind's cost per simulated second is measured as its first items finish
(BenchProgress), so the time left is the work left at the measured rates.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import json
import math
import shutil
import statistics
import subprocess
import sys
import time
import typing
from pathlib import Path

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from dualarm_drake.controller.design import make_energy_qp
from dualarm_drake.controller.distribution.energy_qp import EnergyQP
from dualarm_drake.controller.distribution.load_distributor import LoadDistribution, split_packed
from dualarm_drake.controller.distribution.warm_start import active_set_code
from dualarm_drake.controller.laws.grasp_matrix import contact_geometry
from dualarm_drake.experiments import sweep
from dualarm_drake.report.files import writable_dir, write_json
from dualarm_drake.report.progress import Progress, note
from dualarm_drake.scenario.cli_types import REPEATS
from dualarm_drake.scenario.config import ScenarioError, load_scenario, replace, validate_scenario
from dualarm_drake.simulation.diagram import build_diagram, design_for, set_initial_conditions
from dualarm_drake.simulation.replay import replay_actuation
from dualarm_drake.simulation.run_loop import SpeculativeRun, chunk_ends
from dualarm_drake.simulation.simulate import check_period, simulate
from dualarm_drake.station.plant import add_plant, set_initial_state, static_penetrations

#: This process's CPU time: on a shared machine, other processes' load
#: inflates wall time but not (much) this.
CLOCK = time.process_time


#: The output folder without --out: out/bench/<the scenario's name>.
DEFAULT_OUT = Path("out") / "bench"


def add_arguments(p, scenario_args):
    scenario_args(p)
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/bench/SCENARIO)")
    p.add_argument("--repeats", type=REPEATS, default=5,
                   help="interleaved timed repeats of each case (the fastest counts; default 5)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep efficiency case")
    p.add_argument("--no-memory", action="store_true", help="skip the peak RSS runs")


def physics_only_us_per_step(scenario, duration):
    """The plant alone with the static-hold actuation."""
    builder = DiagramBuilder()
    h = add_plant(builder, scenario)
    d = design_for(scenario)
    f = d.f_static
    for i, (m, arm) in enumerate(zip(h.arms, d.arms)):
        # the static hold's joint forces: g_i and J_i at the start
        tau = arm.g + arm.J.T @ f[2 * i:2 * i + 2]
        src = builder.AddSystem(ConstantVectorSource(tau))
        builder.Connect(src.get_output_port(), h.plant.get_actuation_input_port(m))
    diagram = builder.Build()
    sim = Simulator(diagram)
    set_initial_state(h, h.plant.GetMyMutableContextFromRoot(sim.get_mutable_context()),
                      scenario, static_penetrations(scenario, d.initial_normal_forces))
    sim.Initialize()
    start = CLOCK()
    sim.AdvanceTo(duration)
    return 1e6 * (CLOCK() - start) / round(duration / scenario.plant.time_step)


def closed_loop_us_per_step(scenario, duration):
    """simulate() as the product runs it; the clock runs over its
    Simulator.AdvanceTo calls and its checks (logging and certificate
    included, building and writing excluded)."""
    run = simulate(scenario=replace(scenario, duration=duration), figures=False, clock=CLOCK)
    steps = round(duration / scenario.plant.time_step)
    return 1e6 * run.summary["cpu_time_s"] / steps, run


def distributor_timings(scenario, run, samples=2000):
    """Median us of one step through the distributor alone, on the closed
    loop's recorded inputs and held previous step: the LoadDistribution
    system as the scenario builds it (the C++ warm start, the Python leaf
    where that cannot certify), its inputs fixed and its applied output
    evaluated; the same of the Python LoadDistributor leaf's solve alone;
    and a fresh MathematicalProgram + Clarabel (the paper's program: level
    rows, force balance), with the largest force differences between
    them. No squeeze release limit, so that all three solve the same
    problem."""
    L = run.logs
    idx = np.linspace(0, len(L["t"]) - 1, min(samples, len(L["t"]))).astype(int)
    f_d, tau_prime = L["f_d"][idx], L["tau_prime"][idx]
    m_d = L["m_d"][idx]
    # The ContactGeometry signal from the logged joints and object estimate.
    radii = (scenario.arm0.fingertip_radius, scenario.arm1.fingertip_radius)
    turning = scenario.object.rotation == "free"
    kin = run.handles.design.kinematics
    grasp = np.array([contact_geometry(L["q0"][k], L["q1"][k], L["x_obj_est"][k],
                                       float(L["theta_est"][k]) if turning else 0.0, radii, kin)
                      for k in idx])
    # The previous logged sample's forces and active set (the loop feeds
    # back the previous step's: its warm start).
    before = np.maximum(idx - 1, 0)
    previous = np.hstack([L["f_d0"][before], L["f_d1"][before], L["active_set"][before],
                          active_set_code(L["active_set"][before].T)[:, None]])
    system = LoadDistribution(make_energy_qp(scenario), rows_turn=turning,
                              compiled_warm_start=scenario.distributor.compiled_warm_start)
    varying = system.qp.varying_jacobians
    # arms whose J depends on q: each step's J_c,i(q), as logged
    jac = (np.hstack([L["jacobian0"][idx], L["jacobian1"][idx]]) if varying
           else np.zeros((len(idx), 0)))
    context = system.CreateDefaultContext()
    hold = system.GetSubsystemByName("previous_step").GetMyMutableContextFromRoot(context)
    names = ("f_d", "m_d", "tau_prime0", "tau_prime1", "grasp") + (("jacobians",) if varying else ())
    inputs = [system.GetInputPort(n) for n in names]
    applied = system.applied
    applied_context = applied.get_system().GetMyContextFromRoot(context)
    leaf = system.leaf
    leaf_context = leaf.GetMyContextFromRoot(context)
    step_us, python_us, forces, python_steps = [], [], [], 0
    for k in range(len(idx)):
        n0 = system.qp.joints[0]
        for port, value in zip(inputs, (f_d[k], m_d[k:k + 1], tau_prime[k, :n0],
                                        tau_prime[k, n0:], grasp[k], jac[k])):
            port.FixValue(context, value)
        hold.SetDiscreteState(previous[k])
        t0 = CLOCK()
        value = applied.Eval(applied_context)
        step_us.append(CLOCK() - t0)
        parts = split_packed(value)
        forces.append(parts["f"].copy())
        python_steps += int(parts["status"][6])
        # The Python leaf's own solve of this step, whichever the applied
        # output was (on a free box it is the leaf's, and a second Eval
        # would read its cache, not solve).
        packed = leaf.get_input_port().Eval(leaf_context).tolist()
        t0 = CLOCK()
        leaf.distribute(packed)
        python_us.append(CLOCK() - t0)

    solver = ClarabelSolver()
    fresh, fresh_forces = [], []
    for k in range(len(idx)):
        t0 = CLOCK()
        prog = MathematicalProgram()
        f = prog.NewContinuousVariables(4, "f")
        Q, b, _, _, A_k, lb, ub = system.qp.problem(f_d[k], tau_prime[k],
                                                    jacobians=jac[k] if varying else None)
        prog.AddQuadraticCost(Q, b, f, is_convex=True)
        prog.AddLinearEqualityConstraint(np.hstack([np.eye(2), np.eye(2)]), f_d[k], f)
        prog.AddLinearConstraint(A_k, lb, ub, f)
        result = solver.Solve(prog)
        fresh_forces.append(result.GetSolution(f))
        fresh.append(CLOCK() - t0)
    clarabel = EnergyQP(system.qp.limits, system.qp.J, solver="clarabel",
                        moment_balance=system.qp.moment_balance, varying_jacobians=varying)
    certified_clarabel = np.array([clarabel.solve(
        f_d[k], tau_prime[k], grasp=grasp[k], m_d=m_d[k],
        jacobians=jac[k] if varying else None).f for k in range(len(idx))])

    def rel(a, b):
        a, b = np.asarray(a), np.asarray(b)
        return float(np.max(np.abs(a - b) / (1.0 + np.abs(b).max(axis=1, keepdims=True))))
    return {"distributor_us_median": 1e6 * statistics.median(step_us),
            "distributor_python_us_median": 1e6 * statistics.median(python_us),
            "distributor_python_share": python_steps / len(idx),
            "fresh_program_us_median": 1e6 * statistics.median(fresh),
            "fresh_over_distributor": statistics.median(fresh) / statistics.median(step_us),
            "distributor_vs_clarabel_path_max_force_difference": rel(forces, certified_clarabel),
            "distributor_vs_fresh_max_force_difference": rel(forces, fresh_forces),
            "solver": system.qp.solver_name}


#: Each ablated system's outputs as logged signals (log_layout keys; a
#: tuple is their concatenation).
LOGGED_OUTPUTS = {
    "reference": {"reference": "reference", "tirt": "tirt"},
    "estimator": {"x_measured": "x_measured"},
    "sliding": {"u": "u", "s": "s", "integral": "integral"},
    "object_law": {"f_d": "f_d", "m_d": "m_d", "w_d": ("f_d", "m_d")},
    "distributor": {"f_d0": "f_d0", "f_d1": "f_d1",
                    "certificate": ("kkt", "status", "active_set")},
    "arm0_actuation": {"tau_prime": "tau_prime0", "tau_act": "tau_act0", "jacobian": "jacobian0"},
    "arm1_actuation": {"tau_prime": "tau_prime1", "tau_act": "tau_act1", "jacobian": "jacobian1"},
    "contact": {"f_contact": "f_contact"},
}


def _replay_source(times, values):
    """A C++ TrajectorySource holding values[k] (rows: samples) over
    [t_k, t_k+1): the logged output of a system at each plant step."""
    h = times[1] - times[0]
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        np.append(times, times[-1] + h), np.vstack([values, values[-1]]).T))


def _replace_by_replay(key, times, data, layout):
    """An ``edit`` for build_diagram: system ``key`` removed, each of its
    connected or exported outputs fed from a replay of its logged values
    instead (in the builder that holds it: the controller's, or the closed
    loop's for the monitors)."""

    def edit(builder, systems, exports):
        system = systems.get(key)
        if system is None:
            return
        outgoing = [(dest, index, src_port) for (dest, index), (src, src_port)
                    in builder.connection_map().items() if src is system]
        exported = {port: output for port, (k, output) in (exports or {}).items() if k == key}
        ports = LOGGED_OUTPUTS[key]
        names = sorted({system.get_output_port(p).get_name() for _, _, p in outgoing}
                       | set(exported.values()))
        rows = [np.vstack([data[layout[k]] for k in (ports[n] if isinstance(ports[n], tuple)
                                                     else (ports[n],))]) for n in names]
        source = builder.AddNamedSystem(f"{key}_replay", _replay_source(times, np.vstack(rows).T))
        split = builder.AddNamedSystem(f"{key}_replay_split", Demultiplexer([len(r) for r in rows]))
        builder.Connect(source.get_output_port(), split.get_input_port())
        builder.RemoveSystem(system)
        for dest, index, src_port in outgoing:
            name = system.get_output_port(src_port).get_name()
            builder.Connect(split.get_output_port(names.index(name)), dest.get_input_port(index))
        for port, output in exported.items():
            exports[port] = (split, split.get_output_port(names.index(output)).get_name())
        systems[key] = None
    return edit


def _timed_loop(scenario, design, edit=None, x_measured=None):
    """(CPU us per plant step of AdvanceTo, the log, the logged plant
    states, the handles) of the closed loop, with ``edit`` applied to its
    wiring and the TIRT started at x_measured (default: as measured)."""
    h = build_diagram(scenario, design, edit=edit)
    sim = Simulator(h.diagram)
    set_initial_conditions(h, sim.get_mutable_context(), scenario, x_measured)
    loop = SpeculativeRun(h, sim)  # in chunks, as simulate() runs it
    loop.initialize()
    steps = round(scenario.duration / scenario.plant.time_step)
    gc.disable()
    try:
        t0 = CLOCK()
        for t in chunk_ends(scenario.duration, check_period(scenario)):
            loop.advance_to(t)
        root = loop.finish()
        us = 1e6 * (CLOCK() - t0) / steps
    finally:
        gc.enable()
    log = h.logger.FindLog(root)
    states = np.vstack([log.data()[h.log_layout[k]] for k in ("box_state", "arm0_state", "arm1_state")])
    return us, log, states, h


def per_system_us(scenario, duration, repeats, physics_replay_us, progress=None):
    """per_system_us (see the module docstring), with each ablation's
    check that it retraced the full loop's motion bit for bit, and
    per_system_spread_us, each one's noise. Each variant runs ``repeats``
    times, each run right after a run of the full loop, and a block's cost
    is the median of those pairs' differences: a difference of two ~250 us
    figures is a few us, and a pair run back to back shares the host's
    speed of that moment, where the fastest runs of two series need not.
    ``progress``: a BenchProgress, told of each timed run ("ablation")."""
    progress = progress or BenchProgress.silent()
    s = replace(scenario, duration=duration, **{"logging.period": None})
    design = design_for(s)
    with progress.item("ablation"):
        full_us, log, states, h = _timed_loop(s, design)
    x0 = log.data()[h.log_layout["x_measured"], 0]
    times, data, layout = log.sample_times(), log.data(), h.log_layout
    keys = [k for k in LOGGED_OUTPUTS if k in h.systems]
    progress.set_count("ablation", 1 + 2 * repeats * (len(keys) + 1))
    ablated = {k: [] for k in keys + ["logging"]}
    full = [full_us]
    retraced = {}
    quiet = replace(s, **{"logging.period": duration})
    for _ in range(repeats):
        for k in keys + ["logging"]:
            with progress.item("ablation"):
                before = _timed_loop(s, design, x_measured=x0)[0]
            full.append(before)
            with progress.item("ablation"):
                if k == "logging":
                    us = _timed_loop(quiet, design, x_measured=x0)[0]
                else:
                    us, _, x, _ = _timed_loop(s, design, _replace_by_replay(k, times, data, layout),
                                              x0)
                    retraced[k] = bool(np.array_equal(x, states))
            ablated[k].append(before - us)
    loop = min(full)
    out = {k: float(np.median(v)) for k, v in ablated.items()}
    out["rest"] = loop - physics_replay_us - sum(out.values())
    spread = {k: float(np.subtract(*np.percentile(v, [75, 25])) / 2) for k, v in ablated.items()}
    return {"per_system_us": out, "per_system_spread_us": spread,
            "per_system_pairs": repeats, "per_system_loop_us_per_step": loop,
            "per_system_retraced": retraced}


def peak_rss_mb(scenario_name, overrides, duration, log_period):
    """Peak resident memory of a run in a fresh process."""
    # VmHWM, the peak of this process image: getrusage's ru_maxrss would
    # carry the parent's (the benchmark's) size across fork and exec.
    code = ("from dualarm_drake.scenario.config import load_scenario\n"
            "from dualarm_drake.simulation.simulate import simulate\n"
            f"s = load_scenario({scenario_name!r}, {list(overrides)!r} + "
            f"['logging.period={log_period}'], duration={duration})\n"
            "simulate(scenario=s, figures=False)\n"
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
            "print(int(hwm.split()[1]) / 1024)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _cpu_ticks():
    """(steal, all) jiffies of this machine from /proc/stat, or None."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal (guest and guest_nice
    # are already counted in user and nice).
    return fields[7] if len(fields) > 7 else 0, sum(fields[:8])


#: The sweep efficiency case: its samples and each run's length [s].
SWEEP_SAMPLES, SWEEP_DURATION = 16, 3.0


def sweep_efficiency(scenario, out_dir, samples=SWEEP_SAMPLES, duration=SWEEP_DURATION,
                     progress=None):
    """T1 / (2 T2) of the same sweep with 1 and 2 local workers (wall
    time: the work is in the worker processes)."""
    progress = progress or BenchProgress.silent()
    short = replace(scenario, duration=duration)
    times, per_sample = {}, {}
    for workers in (1, 2):
        folder = out_dir / f"sweep_w{workers}"
        shutil.rmtree(folder, ignore_errors=True)  # a sweep skips finished samples
        ticks = _cpu_ticks()
        start = time.perf_counter()
        with progress.item(f"sweep_w{workers}"):
            sweep.sweep(short, samples, folder, workers=workers)
        times[workers] = time.perf_counter() - start
        after = _cpu_ticks()
        runs = [json.loads((folder / "runs" / f"{i}.json").read_text()) for i in range(samples)]
        # Each sample's own run (AdvanceTo) times: with both cores busy, a
        # CPU time that stays while the wall time grows is the host giving
        # each worker less of a core, not the sweep's own overhead.
        per_sample[workers] = {
            key: statistics.mean(r["summary"][src] for r in runs if "summary" in r)
            for key, src in (("cpu_s", "cpu_time_s"), ("wall_s", "wall_time_s"))}
        if ticks and after and after[1] > ticks[1]:
            # The hypervisor's "steal": time this VM's CPUs were runnable
            # but given to another guest.
            per_sample[workers]["host_steal_fraction"] = (after[0] - ticks[0]) / (after[1] - ticks[1])
    return times[1] / (2.0 * times[2]), times, per_sample


class BenchProgress:
    """bench's progress line (report.progress.Progress). Each timed run is
    an item of a phase, of known simulated seconds and runs (diagrams
    built); an item of kind k is predicted to cost runs * overhead_k +
    seconds * rate_k, both measured as k's items finish: rate_k the wall
    time of a simulated second (the closed loop's from its runs' own
    simulated wall time, Item.simulated; another kind's the closed loop's,
    or its own wall time per simulated second where that is less),
    overhead_k the rest of k's wall time per run (its building). A kind not measured yet costs as its fallback does (then
    as the closed loop, then as all items so far). So the time left is the
    items left at the measured costs, and the item under way is credited
    as it runs (Progress's ``current``)."""

    #: A kind not measured yet costs as this one does (else as "closed"):
    #: an ablation builds its loop from a design made once, as a replay
    #: builds its plant (the closed loop's runs design theirs each).
    FALLBACK = {"sweep_w2": "sweep_w1", "ablation": "replay"}

    @dataclasses.dataclass
    class Phase:
        what: str
        kind: str
        seconds: typing.List[float]   # each item's simulated seconds
        runs: int = 1                 # the runs (diagrams built) in each item
        done: int = 0

    class Item:
        """The item under way: ``simulated(wall)`` tells the wall time its
        simulators took (the rest is its overhead)."""

        def __init__(self):
            self.simulated_wall = None

        def simulated(self, wall: float) -> None:
            self.simulated_wall = float(wall)

    def __init__(self, phases: typing.Dict[str, "BenchProgress.Phase"], clock=time.perf_counter):
        self.phases, self.clock = phases, clock
        # kind -> {"wall", "simulated_wall" (None: not told), "seconds", "runs"}
        self.measured = {}
        self.meter = Progress("bench", 1.0, counts=False, clock=clock) if phases else None
        self._under_way = None

    @classmethod
    def silent(cls) -> "BenchProgress":
        return cls({})

    def set_count(self, name: str, count: int) -> None:
        """Phase ``name`` has ``count`` items (of its first's seconds)."""
        phase = self.phases.get(name)
        if phase is not None:
            phase.seconds = phase.seconds[:1] * count

    @contextlib.contextmanager
    def item(self, name: str):
        """One item of phase ``name`` runs in the block (yields an Item)."""
        phase, item = self.phases.get(name), BenchProgress.Item()
        if phase is None or self.meter is None:
            yield item
            return
        self._under_way = phase
        self._show(force=phase.done == 0)
        start = self.clock()
        yield item
        m = self.measured.setdefault(phase.kind, {"wall": 0.0, "simulated_wall": None,
                                                  "seconds": 0.0, "runs": 0})
        m["wall"] += self.clock() - start
        if item.simulated_wall is not None:
            m["simulated_wall"] = (m["simulated_wall"] or 0.0) + item.simulated_wall
        m["seconds"] += phase.seconds[min(phase.done, len(phase.seconds) - 1)]
        m["runs"] += phase.runs
        phase.done += 1
        self._show()

    def _source(self, kind: str):
        """The measured kind whose figures ``kind`` takes (None: none yet)."""
        for k in (kind, self.FALLBACK.get(kind), "closed"):
            if k in self.measured:
                return k
        return None

    def rate(self, kind: str):
        """Wall seconds per simulated second of ``kind`` (None: nothing
        measured yet)."""
        k = self._source(kind)
        if k is None:
            wall = sum(m["wall"] for m in self.measured.values())
            simulated = sum(m["seconds"] for m in self.measured.values())
            return wall / simulated if simulated > 0 else None
        m = self.measured[k]
        if m["simulated_wall"] is not None:
            return m["simulated_wall"] / m["seconds"]
        own = m["wall"] / m["seconds"]
        # (no split told: the closed loop's rate, the rest overhead, or
        # all of it rate where that is cheaper)
        return min(own, self.rate("closed")) if k != "closed" and "closed" in self.measured else own

    def overhead(self, kind: str) -> float:
        """Wall seconds per run of ``kind`` beyond its simulated seconds'."""
        k = self._source(kind)
        if k is None:
            return 0.0
        m = self.measured[k]
        return max(m["wall"] - m["seconds"] * self.rate(k), 0.0) / m["runs"]

    def cost(self, phase: "BenchProgress.Phase", seconds: float) -> float:
        return phase.runs * self.overhead(phase.kind) + seconds * self.rate(phase.kind)

    def _show(self, force: bool = False) -> None:
        phase = self._under_way
        what = f"{phase.what}: {min(phase.done + 1, len(phase.seconds))}/{len(phase.seconds)}"
        if not self.measured:   # nothing measured: no estimate
            self.meter.update(0.0, what, total=1.0, force=force)
            return
        total = sum(self.cost(ph, t) for ph in self.phases.values() for t in ph.seconds)
        done = sum(self.cost(ph, t) for ph in self.phases.values() for t in ph.seconds[:ph.done])
        current = (self.cost(phase, phase.seconds[phase.done])
                   if phase.done < len(phase.seconds) else 0.0)
        self.meter.update(done, what, total=total, current=current, force=force)

    def finish(self) -> None:
        if self.meter is not None:
            self.meter.update(self.meter.total, "done", force=True)
            self.meter.close()


#: Distributor steps bench times alone (distributor_timings' samples).
DISTRIBUTOR_SAMPLES = 2000


def bench_phases(scenario, duration, repeats, *, replay: bool, sweep_case: bool,
                 memory: bool) -> typing.Dict[str, BenchProgress.Phase]:
    """bench's work, in order, as BenchProgress phases."""
    Phase = BenchProgress.Phase
    h = scenario.plant.time_step
    steps = min(DISTRIBUTOR_SAMPLES, round(duration / scenario.log_period()) + 1)
    phases = {"physics": Phase("physics only", "physics", [duration] * repeats),
              "closed": Phase("closed loop", "closed", [duration] * repeats)}
    if replay:
        phases["replay"] = Phase("physics replay", "replay", [duration] * repeats)
    phases["distributor"] = Phase("the distributor alone", "distributor", [steps * h])
    if replay:
        pairs = max(repeats, 7)
        phases["ablation"] = Phase("each system replaced by its replay", "ablation",
                                   [duration / 2] * (1 + 2 * pairs * (len(LOGGED_OUTPUTS) + 1)))
    for d in (duration / 4, duration / 2, duration):
        phases[f"per_second_{d:g}"] = Phase(f"time per simulated second, {d:g} s runs",
                                            "closed", [d] * repeats)
    if sweep_case:
        for workers in (1, 2):
            phases[f"sweep_w{workers}"] = Phase(
                f"sweep efficiency, {workers} worker{'s' if workers > 1 else ''}",
                f"sweep_w{workers}", [SWEEP_SAMPLES * SWEEP_DURATION], runs=SWEEP_SAMPLES)
    if memory:
        D = scenario.duration
        phases["memory"] = Phase("peak memory, each run in a fresh process", "memory",
                                 [D] + [d for d in (D, 4 * D) for _ in (0.001, 0.01)])
    return phases


def out_dir(args, scenario) -> Path:
    """--out, or DEFAULT_OUT / the scenario's name."""
    return Path(args.out) if args.out is not None else DEFAULT_OUT / scenario.name


def check_arguments(args) -> None:
    """bench's own options, refused in one line before anything runs."""
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ScenarioError(f"--duration {args.duration}: must be a finite time > 0")


def main(args) -> int:
    check_arguments(args)
    scenario = load_scenario(args.scenario, args.overrides)
    duration = 4.0 if args.duration is None else args.duration
    # Every run length bench times (the full one, its half and quarter) is
    # checked before the first run: a multiple of the log period.
    for d in (duration, duration / 2, duration / 4):
        try:
            validate_scenario(replace(scenario, duration=d))
        except ScenarioError as e:
            raise ScenarioError(f"--duration {duration:g}: bench also times runs of {d:g} s, "
                                f"and {e}") from None
    out = writable_dir(out_dir(args, scenario))
    replayable = abs(scenario.log_period() - scenario.plant.time_step) < 1e-12
    progress = BenchProgress(bench_phases(scenario, duration, args.repeats, replay=replayable,
                                          sweep_case=not args.no_sweep,
                                          memory=not args.no_memory))
    physics, closed, replay, runs = [], [], [], []
    for k in range(args.repeats):
        with progress.item("physics"):
            physics.append(physics_only_us_per_step(scenario, duration))
        with progress.item("closed") as item:
            us, run = closed_loop_us_per_step(scenario, duration)
            item.simulated(run.summary["wall_time_s"])
        closed.append(us)
        runs.append(run)
        if replayable:
            with progress.item("replay"):
                replay.append(replay_actuation(run, clock=CLOCK)[0])
    # The fastest of the interleaved repeats: on a shared host the run the
    # other tenants disturbed least (medians beside, in "medians").
    p, c = min(physics), min(closed)
    r = min(replay) if replay else None
    with progress.item("distributor"):
        distributor = distributor_timings(scenario, runs[0], samples=DISTRIBUTOR_SAMPLES)
    # Half-length runs, at least 7 pairs of each (per_system_us).
    systems = (per_system_us(scenario, duration / 2, max(args.repeats, 7), min(replay),
                             progress=progress)
               if r is not None else {})
    per_second = {}
    for d in (duration / 4, duration / 2, duration):
        timed = []
        for _ in range(args.repeats):
            with progress.item(f"per_second_{d:g}") as item:
                us, run = closed_loop_us_per_step(scenario, d)
                item.simulated(run.summary["wall_time_s"])
            timed.append(us)
        per_second[f"{d:g}"] = min(timed) * 1e-6 * round(1.0 / scenario.plant.time_step)
    result = {
        "scenario": scenario.name,
        "duration": duration,
        "physics_only_us_per_step": p,
        "closed_loop_us_per_step": c,
        # Each ratio's key reads numerator over denominator.
        "physics_over_closed_loop": p / c,
        # None when the log period is coarser than the plant step (no replay).
        "physics_replay_us_per_step": r,
        "replay_over_closed_loop": None if r is None else r / c,
        "control_stack_us_per_step": None if r is None else c - r,
        # Chunks the run loop ran again (run_loop.py), in each closed-loop run.
        "closed_loop_rollbacks": runs[0].summary["rollbacks"],
        **distributor,
        **systems,
        "time_per_sim_second": per_second,
        "repeats": {"physics_only_us_per_step": physics, "closed_loop_us_per_step": closed,
                    "physics_replay_us_per_step": replay},
        "medians": {"physics_only_us_per_step": statistics.median(physics),
                    "closed_loop_us_per_step": statistics.median(closed),
                    "physics_replay_us_per_step": statistics.median(replay) if replay else None},
    }
    if not args.no_sweep:
        eff, times, per_sample = sweep_efficiency(scenario, out, progress=progress)
        result["sweep_efficiency"] = eff
        result["sweep_wall_times_s"] = times
        result["sweep_run_time_per_sample"] = per_sample
    if not args.no_memory:
        runs_by = [(scenario.duration, 0.001)] + [(d, lp) for d in (scenario.duration,
                                                                     4 * scenario.duration)
                                                  for lp in (0.001, 0.01)]
        rss = []
        for d, lp in runs_by:
            with progress.item("memory"):
                rss.append(peak_rss_mb(args.scenario, args.overrides, d, lp))
        result["peak_rss_mb"] = rss[0]
        result["peak_rss_mb_by_log_period"] = {
            f"duration {d:g} s, log period {lp:g} s": v for (d, lp), v in zip(runs_by[1:], rss[1:])}
    progress.finish()
    write_json(out / "bench.json", result)
    print(format_result(result))
    note(f"wrote {out}/bench.json")
    return 0


def format_result(result: dict) -> str:
    """bench's printout: one line per figure, per_system_us as a table
    beside each system's noise (per_system_spread_us) and why a cost can
    come out negative."""
    shown = {k: v for k, v in result.items()
             if k not in ("per_system_us", "per_system_spread_us", "per_system_pairs")}
    width = max(len(k) for k in result)
    lines = []
    for key, value in shown.items():
        if key == "per_system_loop_us_per_step" and "per_system_us" in result:
            lines += _per_system_table(result, width)
        if isinstance(value, float):
            lines.append(f"{key:<{width}}  {value:12.4g}")
        elif not isinstance(value, dict):
            lines.append(f"{key:<{width}}  {value}")
        else:
            lines.append(f"{key:<{width}}  {json.dumps(value)}")
    return "\n".join(lines)


def _per_system_table(result: dict, width: int) -> typing.List[str]:
    costs, spread = result["per_system_us"], result["per_system_spread_us"]
    lines = [f"{'per_system_us':<{width}}  each system's cost per plant step by ablation [us]: "
             f"the median of {result['per_system_pairs']} pairs' differences, +- their noise "
             "(half their interquartile range);",
             f"{'':<{width}}  a cost within its noise of 0 is not measured, and can come out "
             "negative (the ablated run the dearer by chance)"]
    for name, value in costs.items():
        noise = f" +- {spread[name]:6.1f}" if name in spread else "  (the loop less the replay and the above)"
        flag = "   (within the noise)" if name in spread and abs(value) <= spread[name] else ""
        lines.append(f"{'  ' + name:<{width}}  {value:8.1f}{noise}{flag}")
    return lines
