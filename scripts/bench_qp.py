"""Benchmark of the visibility QP and the whole plan of a scenario.

Prints the median and maximum time per QP solve on the instances the planner solves for the
scenario (default ``paper``): warm (one ProjectionQP object along the path, as the planner
does) and cold (a new object per solve); the time of the whole plan; and, when the optional
independent solver quadprog is installed (``pip install -e ".[bench]"``), its time on the same
instances and its largest disagreement with ProxSuite.

    python scripts/bench_qp.py [SCENARIO] [--repeat N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vsplan import PlanningProblem, load_scenario, plan
from vsplan.constraints import stack_rows
from vsplan.machine import describe_machine
from vsplan.qp import ProjectionQP


def _instances(problem: PlanningProblem):
    p = plan(problem)
    constraints = problem.constraints()
    return [(w.straight.t, stack_rows(constraints, w.straight.R)) for w in p.waypoints if w.corrected]


def _stats(us: list[float]) -> str:
    return f"median {np.median(us):7.1f} us   max {np.max(us):7.1f} us   ({len(us)} solves)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument("--repeat", type=int, default=20, help="repetitions of every measurement")
    args = parser.parse_args()

    problem = PlanningProblem.from_scenario(load_scenario(args.scenario))
    instances = _instances(problem)
    print(f"machine: {describe_machine()}")
    print(f"scenario {args.scenario}: {len(instances)} QP instances ({len(instances[0][1].h)} rows each)")

    warm, cold, solutions = [], [], []
    for _ in range(args.repeat):
        qp = ProjectionQP()
        for t_hat, rows in instances:
            answer = qp.solve(t_hat, rows)
            (warm if answer.warm else cold).append(answer.solve_us)
        for t_hat, rows in instances:
            start = time.perf_counter()
            answer = ProjectionQP().solve(t_hat, rows)
            cold.append((time.perf_counter() - start) * 1e6)
        solutions = [ProjectionQP().solve(t, r).t for t, r in instances]
    print(f"ProxSuite warm: {_stats(warm)}")
    print(f"ProxSuite cold: {_stats(cold)}  (object creation included)")

    try:
        import quadprog
    except ImportError:
        print("quadprog: not installed (pip install -e '.[bench]')")
    else:
        qp_us, worst = [], 0.0
        for _ in range(args.repeat):
            for (t_hat, rows), x in zip(instances, solutions, strict=True):
                C, b = -np.ascontiguousarray(rows.G.T), -rows.h
                start = time.perf_counter()
                t = quadprog.solve_qp(np.eye(3), np.array(t_hat), C, b, 0)[0]
                qp_us.append((time.perf_counter() - start) * 1e6)
                worst = max(worst, float(np.linalg.norm(t - x)))
        print(f"quadprog:       {_stats(qp_us)}  largest difference to ProxSuite {worst:.2e} m")

    plan_ms = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        plan(problem)
        plan_ms.append((time.perf_counter() - start) * 1e3)
    print(f"whole plan:     median {np.median(plan_ms):7.2f} ms   max {np.max(plan_ms):7.2f} ms")


if __name__ == "__main__":
    main()
