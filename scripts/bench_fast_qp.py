"""Median microseconds per certified solve: ActiveSetQP (fast_qp) against
EnergyQP(solver="clarabel").solve, on the same 2000 problems, same run.

Two problem sequences per row set:
  - "trajectory": f_d and tau' follow a smooth path (as in closed loop:
    the active set changes now and then, so warm starts mostly hold);
  - "random": independent draws, f_d in [-50, 50]^2, tau' in [-20, 20]^4
    (the warm start is then mostly wrong: a worst case).

ActiveSetQP is timed on plain-list data ("lists", the hot path, as
EnergyQP.step_data gives it) and on the numpy arrays EnergyQP.problem
returns ("numpy", with the tolist() conversion), each call warm started
from the previous call's active set as the LoadDistributor does; EnergyQP
(Clarabel) is timed end to end from (f_d, tau') (problem set-up, Clarabel,
certificate).

Usage: python scripts/bench_fast_qp.py [--n 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dualarm_drake.controller.distribution.fast_qp import ActiveSetQP
from dualarm_drake.controller.distribution.energy_qp import EnergyQP, GraspLimits
from dualarm_drake.robot.controller_plant import controller_arm_models
from dualarm_drake.scenario.config import load_scenario

CONFIGS = {
    "grasp (m=6)": GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0),
    "no friction (m=2)": GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                                     friction_constraints=False),
    "grasp + effort (m=10)": GraspLimits(mu=0.5, friction_safety_factor=1.5, min_normal_force=1.0,
                                         effort_limits=[100.0, 100.0, 100.0, 100.0]),
}


def problems(kind, n, rng):
    """n pairs (f_d, tau')."""
    if kind == "random":
        return [(rng.uniform(-50, 50, 2), rng.uniform(-20, 20, 4)) for _ in range(n)]
    t = np.linspace(0.0, 4.0 * np.pi, n)
    f_d = np.stack([40 * np.cos(t) + 5 * np.sin(3.1 * t), 40 * np.sin(0.7 * t)], axis=1)
    tau = np.stack([15 * np.sin(0.5 * t + k) for k in range(4)], axis=1)
    return list(zip(f_d, tau))


def median_us(fn, args):
    times = []
    clock = time.perf_counter_ns
    for a in args:
        t0 = clock()
        fn(*a)
        times.append(clock() - t0)
    return statistics.median(times) / 1e3


def warm_chain(fast):
    """fast.solve warm started from the previous call's active set (cold
    after a failure), as the LoadDistributor does from its Context."""
    warm = [None]

    def solve(b, beq, lb, ub):
        out = fast.solve(b, beq, lb, ub, warm[0])
        warm[0] = None if out is None else out.side
        return out
    return solve


def clarabel_solver(ref, failures):
    """ref.solve, with Clarabel's give-ups (EnergyQP raises RuntimeError on
    some infeasible data) counted instead of raised."""
    def solve(f_d, tau_prime):
        try:
            return ref.solve(f_d, tau_prime)
        except RuntimeError:
            failures.append((f_d, tau_prime))
    return solve


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    # The paper's arms, off the controller plant.
    J = tuple(a.linear_kinematics().J for a in controller_arm_models(load_scenario("paper_ramp")))
    print(f"{'rows':22s} {'sequence':10s} {'fast lists':>11s} {'fast numpy':>11s} "
          f"{'clarabel':>9s} {'ratio':>6s} {'1 KKT':>6s} {'uncert.':>7s} {'cl.fail':>7s}")
    for name, limits in CONFIGS.items():
        for kind in ("trajectory", "random"):
            ref = EnergyQP(limits, J, solver="clarabel")
            pairs = problems(kind, args.n, rng)
            arrays = []
            for f_d, tau in pairs:
                _, b, _, beq, _, lb, ub = ref.problem(f_d, tau)
                arrays.append((b, beq, lb, ub))
            lists = [tuple(v.tolist() for v in a) for a in arrays]
            fast = ActiveSetQP(ref.A)
            # Certification and iteration counts, outside the timed runs.
            uncertified, one_solve = 0, 0
            solve = warm_chain(fast)
            for a in lists:
                out = solve(*a)
                uncertified += out is None
                one_solve += out is not None and out.iterations == 1
            t_lists = median_us(warm_chain(fast), lists)
            t_numpy = median_us(warm_chain(fast), arrays)
            failures = []
            t_clarabel = median_us(clarabel_solver(ref, failures), pairs)
            print(f"{name:22s} {kind:10s} {t_lists:11.2f} {t_numpy:11.2f} {t_clarabel:9.2f} "
                  f"{t_clarabel / t_lists:6.1f} {one_solve / len(lists):6.1%} "
                  f"{uncertified:7d} {len(failures):7d}")
    print("times: median microseconds per solve; ratio = clarabel / fast lists; "
          "1 KKT: calls needing one working-set solve; uncert.: ActiveSetQP returned "
          "None (infeasible or not certified; EnergyQP then relaxes); cl.fail: EnergyQP "
          "raised (Clarabel gave up).")


if __name__ == "__main__":
    main()
