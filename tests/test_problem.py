"""The planning problem: derived values carried over by ``replaced`` only where still valid."""

import numpy as np

from vsplan.hull import hull_vertices
from vsplan.planning.problem import MarginProfile, PlanningProblem
from vsplan.poses import Pose
from vsplan.scenario import load_scenario


def test_replaced_keeps_the_derived_values_the_changes_leave_valid_and_no_others():
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    rng = np.random.default_rng(0)
    problem = problem.replaced(points_w=np.vstack([problem.points_w, rng.random((40, 3)) * 0.1]))
    assert "hull" not in problem.replaced(step=0.01).__dict__  # nothing computed, nothing carried
    hull, straight = problem.hull, problem.straight
    profile = MarginProfile(np.array([0.0, 1.0]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    same = problem.replaced(margin_profile=profile)
    assert same.margin_profile is profile
    assert same.hull is hull and same.straight is straight
    fewer = problem.replaced(points_w=problem.points_w[:20])
    assert fewer.straight is straight
    np.testing.assert_array_equal(fewer.hull, hull_vertices(problem.points_w[:20]))
    assert len(fewer.hull) != len(hull)
    moved = problem.replaced(T_wc_initial=Pose(problem.T_wc_initial.R, problem.T_wc_initial.t + 0.1))
    assert moved.hull is hull and moved.straight is not straight
    np.testing.assert_allclose(
        moved.straight.position(np.zeros(1))[0], problem.T_wc_initial.t + 0.1, atol=1e-12
    )
