"""Support points: the kept points decide every row at every pose of the path."""

import dataclasses

import numpy as np
import pytest

from vsplan.constraints import stack_residuals
from vsplan.hull import hull_vertices
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.support import SMALL_TARGET, support_points
from vsplan.planning.uncertainty import TrackingModel, plan_with_uncertainty
from vsplan.scenario import load_scenario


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


def test_hull_vertices_of_a_cube_a_square_and_a_line_and_the_extremes_of_random_points():
    """The cube's 8 corners and not its inside, a flat square's 4 corners (the plane's hull), a
    line's two ends; for random points, the least value of random linear functions is always a
    vertex's (the property the support test relies on)."""
    rng = np.random.default_rng(0)
    corners = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    cube = np.vstack([corners, 0.1 + 0.8 * rng.random((30, 3))])
    assert hull_vertices(cube).tolist() == list(range(8))
    square = np.vstack(
        [[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.c_[rng.random((20, 2)) * 0.8 + 0.1, np.zeros(20)]]
    )
    assert hull_vertices(square).tolist() == [0, 1, 2, 3]
    line = np.outer(rng.random(12), [1.0, 2.0, -1.0])
    assert sorted(hull_vertices(line).tolist()) == sorted(
        {int(np.argmin(line[:, 0])), int(np.argmax(line[:, 0]))}
    )
    M = rng.normal(size=(256, 3))
    vertices = set(hull_vertices(M).tolist())
    assert len(vertices) < 128
    g = rng.normal(size=(2000, 3))
    assert set(np.argmin(g @ M.T, axis=1).tolist()) <= vertices
