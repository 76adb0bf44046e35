"""Benchmark of the visibility QP and the whole plan of a scenario.

Prints the median and maximum time per QP solve on the instances the planner solves for the
scenario (default ``paper``), on the full rows (5 N) of each waypoint: ProxSuite warm (one
ProjectionQP object along the path) and cold (a new object per solve); on the binding rows (5):
ProxSuite warm, and the planner's batch solver (all waypoints at once by active-set enumeration
with a KKT check, ``vsplan.qp.project_batch``), time per waypoint; when the optional independent
solver quadprog is installed (``pip install -e ".[bench]"``), its time on the full rows and its
largest disagreement with ProxSuite. Then the whole plan: with the scenario's planning margin
as a constant (``plan``) and with the margins of its stated uncertainties (``plan_scenario``,
what ``vsplan plan`` reports), and how the plan time grows with the number of target points
(the scenario's points and random ones in their bounding box, seed 0: 4 to 256) and with the
number of waypoints (planner steps 2x to 1/4x the scenario's). The plans of each of these two
series are timed in turns, five plans of each problem per turn (the machine's speed drifts by
tens of percent over seconds: compared in turns, the problems see the same phases), and the
256-point median is given as a multiple of the 4-point one.

    python scripts/bench_qp.py [SCENARIO] [--repeat N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from vsplan import PlanningProblem, load_scenario, plan
from vsplan.constraints import LinearRows, stack_rows
from vsplan.machine import describe_machine
from vsplan.planning.support import support_points
from vsplan.planning.uncertainty import plan_scenario
from vsplan.qp import ProjectionQP, project_batch
from vsplan_cli.script import positive_int, run_script


def _instances(problem: PlanningProblem, *, binding: bool = False):
    p = plan(problem)
    constraints = problem.constraints()
    return [
        (w.straight.t, stack_rows(constraints, w.straight.R, binding=binding))
        for w in p.waypoints
        if w.corrected
    ]


def _stats(us: list[float]) -> str:
    return f"median {np.median(us):7.1f} us   max {np.max(us):7.1f} us   ({len(us)} solves)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    parser.add_argument("--repeat", type=positive_int, default=20, help="repetitions of every measurement")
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

    binding = _instances(problem, binding=True)
    t_hat = np.array([t for t, _ in binding])
    rows = LinearRows(np.array([r.G for _, r in binding]), np.array([r.h for _, r in binding]))
    warm_b, batch_us = [], []
    for _ in range(args.repeat):
        qp = ProjectionQP()
        warm_b += [qp.solve(t, r).solve_us for t, r in binding][1:]
        start = time.perf_counter()
        t_batch, verified = project_batch(t_hat, rows)
        batch_us.append((time.perf_counter() - start) * 1e6 / len(binding))
    worst = float(np.abs(t_batch - np.array(solutions)).max())
    print(f"binding rows ({len(binding[0][1].h)} each):")
    print(f"  ProxSuite warm: {_stats(warm_b)}")
    print(
        f"  batch exact:    median {np.median(batch_us):7.1f} us   max {np.max(batch_us):7.1f} us / waypoint "
        f"({len(binding)} at once, {int(verified.sum())} verified)"
    )
    print(f"                  largest difference to ProxSuite {worst:.2e} m")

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

    scenario = load_scenario(args.scenario)
    print(f"whole plan, constant planning margin: {_ms_stats(_plan_ms([problem], 2 * args.repeat)[0])}")
    unc = [plan_scenario(scenario).plan_time_ms for _ in range(args.repeat)]
    print(
        f"whole plan, uncertainty margins:      median {np.median(unc):7.2f} ms   max {np.max(unc):7.2f} ms"
    )

    rng = np.random.default_rng(0)
    P = problem.points_w
    many = {}
    for n in (len(P), 16, 64, 256):
        extra = (
            P.mean(axis=0) + (rng.random((n - len(P), 3)) - 0.5) * np.maximum(np.ptp(P, axis=0), 0.05) * 0.98
        )
        many[n] = dataclasses.replace(problem, points_w=np.vstack([P, extra]))
    print("points (kept by vsplan.planning.support) and plan time, constant margin, in turns:")
    ms = _plan_ms(list(many.values()), args.repeat)
    for (n, p), row in zip(many.items(), ms, strict=True):
        print(f"  {n:4d} points ({len(support_points(p)):3d} kept): {_ms_stats(row)}")
    print(f"  256 points / {len(P)} points: {np.median(ms[-1]) / np.median(ms[0]):.2f}x (medians)")
    print("waypoints and plan time, constant margin, in turns:")
    finer = [dataclasses.replace(problem, step=problem.step * k) for k in (2.0, 1.0, 0.5, 0.25)]
    for p, row in zip(finer, _plan_ms(finer, args.repeat), strict=True):
        print(f"  {len(plan(p).sigmas):5d} waypoints: {_ms_stats(row)}")


def _plan_ms(problems: list[PlanningProblem], turns: int, per_turn: int = 5) -> list[list[float]]:
    """The times [ms] of ``turns * per_turn`` plans of each of ``problems``, planned in turns
    (``per_turn`` plans of each problem per turn, after one to warm up)."""
    ms: list[list[float]] = [[] for _ in problems]
    for _ in range(turns):
        for p, row in zip(problems, ms, strict=True):
            plan(p)
            for _ in range(per_turn):
                start = time.perf_counter()
                plan(p)
                row.append((time.perf_counter() - start) * 1e3)
    return ms


def _ms_stats(ms: list[float]) -> str:
    return f"median {np.median(ms):7.2f} ms   max {np.max(ms):7.2f} ms"


if __name__ == "__main__":
    run_script(main)
