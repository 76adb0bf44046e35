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


def test_the_built_in_constraint_kinds_are_registered_and_make_the_problems_rows_in_order():
    from vsplan.constraints import DepthConstraint, VisibilityConstraint, WorkspaceConstraint
    from vsplan.constraints.registry import active_kinds, constraint_kinds

    kinds = constraint_kinds()
    assert list(kinds)[:3] == ["visibility", "depth", "workspace"]
    assert all(kinds[name][1] for name in ("visibility", "depth", "workspace"))  # vsplan's own
    assert len(active_kinds({})) == len(
        [k for k, (spec, builtin) in kinds.items() if builtin or not spec.settings]
    )
    problem = PlanningProblem.from_scenario(load_scenario("paper"))
    s = problem.settings
    free = problem.constraints()
    assert [type(c) for c in free] == [VisibilityConstraint, DepthConstraint]  # no box: no workspace rows
    assert (free[0].margin_u, free[0].margin_v) == (s.planning_margin_u_px, s.planning_margin_v_px)
    hard = problem.constraints(planning=False)[0]
    assert (hard.margin_u, hard.margin_v) == (s.margin_u_px, s.margin_v_px)
    assert free[1].depth_min == s.depth_min_m
    boxed = load_scenario(
        "paper", {"constraints.workspace_min": [-3, -3, -1], "constraints.workspace_max": [1, 1, 1]}
    )
    rows = PlanningProblem.from_scenario(boxed).constraints()
    assert [type(c) for c in rows] == [VisibilityConstraint, DepthConstraint, WorkspaceConstraint]
    assert rows[2].lower.tolist() == [-3, -3, -1] and rows[2].upper.tolist() == [1, 1, 1]
    profile = MarginProfile(np.array([0.0, 1.0]), np.array([[0.0, 0.0], [4.0, 2.0]]))
    along = problem.replaced(margin_profile=profile).constraints(np.array([0.5]))[0]
    assert along.margin_u.tolist() == [s.planning_margin_u_px + 2.0]  # the profile, halfway
    assert along.margin_v.tolist() == [s.planning_margin_v_px + 1.0]
