"""Support points: the kept points decide every row at every pose of the path."""

import dataclasses

import numpy as np
import pytest

from vsplan.constraints import stack_residuals
from vsplan.problem import PlanningProblem
from vsplan.scenario import load_scenario
from vsplan.support import SMALL_TARGET, support_points
from vsplan.uncertainty import TrackingModel, plan_with_uncertainty


def _many(name: str, n: int, seed: int, planar: bool = False) -> PlanningProblem:
    base = PlanningProblem.from_scenario(load_scenario(name))
    P = base.points_w
    rng = np.random.default_rng(seed)
    size = np.maximum(np.ptp(P, axis=0), 0.05)
    extra = P.mean(0) + (rng.random((n - len(P), 3)) - 0.5) * size * 1.2
    if planar:
        extra[:, 1] = P[0, 1]  # the paper's target plane is y = 0 (three of its points)
    return dataclasses.replace(base, points_w=np.vstack([P, extra]))


@pytest.mark.parametrize(
    ("name", "n", "planar", "uncertain"),
    [("paper", 256, False, False), ("paper", 64, True, True), ("rotation180", 128, False, False),
     ("oblique", 256, False, True)],
)  # fmt: skip
def test_the_kept_points_decide_every_row_along_the_path(name, n, planar, uncertain):
    problem = _many(name, n, seed=n, planar=planar)
    if uncertain:
        scenario = load_scenario(name)
        profile = plan_with_uncertainty(
            dataclasses.replace(problem, points_w=problem.points_w[:4]), TrackingModel.from_scenario(scenario)
        ).problem.margin_profile
        problem = dataclasses.replace(problem, margin_profile=profile)
    keep = support_points(problem)
    assert len(keep) < n / 3  # the reduction is worth having
    kept = dataclasses.replace(problem, points_w=problem.points_w[keep])
    rng = np.random.default_rng(1)
    s = rng.random(4000)
    R = problem.straight.rotation(s)
    t = problem.straight.position(s) + rng.normal(scale=0.3, size=(len(s), 3))  # any position
    every = stack_residuals(problem.constraints(s)[:2], R, t)  # visibility (4 n rows) and depth (n)
    some = stack_residuals(kept.constraints(s)[:2], R, t)
    m, k = len(problem.points_w), len(keep)
    for b in range(5):  # four borders and the depth: the largest residual is a kept point's
        np.testing.assert_allclose(
            some[:, b * k : (b + 1) * k].max(axis=1),
            every[:, b * m : (b + 1) * m].max(axis=1),
            rtol=0,
            atol=1e-12,
        )


def test_small_targets_are_kept_whole():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    assert len(problem.points_w) <= SMALL_TARGET
    np.testing.assert_array_equal(support_points(problem), np.arange(len(problem.points_w)))
