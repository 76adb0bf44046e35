import dataclasses

import numpy as np
import pytest
from reference import exact_projection

from vsplan.constraints import stack_rows
from vsplan.errors import InfeasibleError
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import summary
from vsplan.poses import Pose
from vsplan.scenario import load_scenario


@pytest.fixture(scope="module")
def paper():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    return problem, plan(problem)


def _margins(problem, p, planned, n=20001):
    """Margins (n, N) on a dense uniform grid of progress, independent of the planner's samples."""
    R, t = p.poses(np.linspace(0.0, 1.0, n), planned)
    return problem.camera.margins_batch(problem.points_w, R, t)


def test_straight_path_of_paper_loses_exactly_one_feature(paper):
    problem, p = paper
    per_point = _margins(problem, p, planned=False).min(axis=0)
    assert (per_point < 20.0).sum() == 1
    assert per_point.min() < 0.0  # it leaves the image, as in Fig. 7b
    assert np.sort(per_point)[1] > 30.0


def test_planned_path_of_paper_keeps_every_feature_inside(paper):
    problem, p = paper
    at_waypoints = np.array([problem.camera.margins(problem.points_w, w.planned) for w in p.waypoints])
    assert at_waypoints.min() >= 20.0
    dense = _margins(problem, p, planned=True)
    assert dense.min() >= 20.0
    # the planner works with the 22 px planning margin: the dense path holds it to 0.02 px
    assert dense.min() >= 22.0 - 0.02
    s = summary(p)
    assert s["min_margin_px"]["planned"] >= 22.0 - 0.02
    assert s["min_margin_px"]["straight"] < 0.0
    assert 0 < s["corrected"] < s["waypoints"]
    assert s["path_length_m"]["planned"] > s["path_length_m"]["straight"]


def test_end_waypoints_are_the_given_poses(paper):
    problem, p = paper
    first, last = p.waypoints[0], p.waypoints[-1]
    np.testing.assert_allclose(first.planned.as_matrix(), problem.T_wc_initial.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(last.planned.as_matrix(), problem.T_wc_desired.as_matrix(), atol=1e-12)
    assert not first.corrected and not last.corrected


def test_corrected_waypoints_are_exact_projections(paper):
    problem, p = paper
    constraints = problem.constraints()
    checked = 0
    for w in p.waypoints:
        rows = stack_rows(constraints, w.straight.R)
        if w.corrected:
            exact = exact_projection(rows.G, rows.h, w.straight.t)
            np.testing.assert_allclose(w.planned.t, exact, atol=1e-9)  # exact, not to a tolerance
            checked += 1
        else:
            np.testing.assert_array_equal(w.planned.t, w.straight.t)
            np.testing.assert_array_equal(w.planned.R, w.straight.R)
    assert checked == sum(w.corrected for w in p.waypoints) > 50


def test_large_step_is_refined_between_waypoints():
    scenario = load_scenario("paper")
    problem = dataclasses.replace(PlanningProblem.from_scenario(scenario), step=0.4)
    p = plan(problem)
    assert sum(w.inserted for w in p.waypoints) > 0
    assert _margins(problem, p, planned=True).min() >= 22.0 - 0.02


def test_workspace_that_excludes_every_viewpoint_names_waypoint_and_groups():
    scenario = load_scenario("paper")
    # Turn the world so that the straight path runs along +x, then allow the camera only a thin
    # box around that line: the ends are inside, every detour that restores visibility is not.
    d = scenario.T_wc_desired.t - scenario.T_wc_initial.t
    x = d / np.linalg.norm(d)
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    turn = Pose(
        np.vstack([x, y, np.cross(x, y)]), -np.vstack([x, y, np.cross(x, y)]) @ scenario.T_wc_initial.t
    )
    initial, desired = turn @ scenario.T_wc_initial, turn @ scenario.T_wc_desired
    np.testing.assert_allclose(desired.t[1:], 0.0, atol=1e-12)
    settings = dataclasses.replace(
        scenario.constraints,
        workspace_min=np.array([-0.01, -0.01, -0.01]),
        workspace_max=np.array([desired.t[0] + 0.01, 0.01, 0.01]),
    )
    problem = PlanningProblem(
        scenario.camera,
        turn.transform(scenario.target_points_world),
        initial,
        desired,
        settings,
        scenario.step,
    )
    with pytest.raises(InfeasibleError) as e:
        plan(problem)
    assert e.value.waypoint is not None and 0 < e.value.waypoint < 250
    assert set(e.value.groups) == {"visibility", "workspace"}
    assert f"waypoint {e.value.waypoint} of" in str(e.value)
    assert "visibility and workspace constraints cannot hold together" in str(e.value)
    # without the box the same problem plans
    assert (
        summary(plan(dataclasses.replace(problem, settings=scenario.constraints)))["min_margin_px"]["planned"]
        > 21.9
    )
