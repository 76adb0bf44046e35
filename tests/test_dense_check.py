"""The planner's dense check against the plain one (every row, every sample, matrix exponentials)."""

import dataclasses

import numpy as np
import pytest
from reference import naive_segment_violations

from vsplan.dense_check import segment_violations
from vsplan.planner import plan
from vsplan.problem import PlanningProblem
from vsplan.scenario import load_scenario
from vsplan.uncertainty import TrackingModel, plan_with_uncertainty


def _cases():
    for name in ("paper", "oblique", "rotate_translate", "rotation180", "near_margin"):
        scenario = load_scenario(name)
        problem = PlanningProblem.from_scenario(scenario)
        yield name, problem, plan(problem)
        if name in ("paper", "rotation180"):  # margins that vary along the path
            p = plan_with_uncertainty(problem, TrackingModel.from_scenario(scenario))
            yield f"{name}+uncertainty", p.problem, p


@pytest.mark.parametrize("case", list(_cases()), ids=lambda c: c[0])
def test_the_dense_check_finds_what_the_plain_one_finds(case):
    _, problem, p = case
    rng = np.random.default_rng(0)
    found = 0
    for stride, noise in [(1, 0.0), (1, 0.005), (4, 0.0), (8, 0.002), (16, 0.0), (32, 0.01)]:
        # fewer waypoints (segments then cut corners) and moved a little: segments violate rows
        k = np.unique(np.append(np.arange(0, len(p.sigmas), stride), len(p.sigmas) - 1))
        sig, R, t = p.sigmas[k], p.rotations[k], p.planned_positions[k].copy()
        t[1:-1] += rng.normal(scale=noise, size=t[1:-1].shape)
        fast = segment_violations(problem, sig, R, t)
        slow = naive_segment_violations(problem, sig, t)
        assert len(fast) == len(slow)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
        found += len(fast)
    assert found > 20  # the comparison saw violations, not only clean paths


def test_a_plan_has_no_violation_left():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    p = plan(problem)
    assert len(segment_violations(problem, p.sigmas, p.rotations, p.planned_positions)) == 0


def test_many_points_plan_as_with_all_points_and_keep_every_point_inside(monkeypatch):
    base = PlanningProblem.from_scenario(load_scenario("paper"))
    P = base.points_w
    rng = np.random.default_rng(3)
    extra = P.mean(0) + (rng.random((252, 3)) - 0.5) * np.maximum(np.ptp(P, axis=0), 0.05) * 0.98
    problem = dataclasses.replace(base, points_w=np.vstack([P, extra]))
    p = plan(problem)
    R, t = p.poses(np.linspace(0.0, 1.0, 20001))
    margins = problem.camera.margins_batch(problem.points_w, R, t).min(axis=1)
    # some of the random points start (and end) inside the margin; from there on they are kept
    assert margins.min() >= min(problem.settings.margin_px, margins[0], margins[-1]) - 1e-6
    assert margins[200:-200].min() >= problem.settings.margin_px
    # the same plan with every point in every step (no support points)
    monkeypatch.setattr("vsplan.planner.support_points", lambda q: np.arange(len(q.points_w)))
    every = plan(problem)
    assert len(every.sigmas) == len(p.sigmas)
    np.testing.assert_allclose(every.planned_positions, p.planned_positions, rtol=0, atol=1e-9)
