"""vsplan.planning.joint_path: the rows' joint gradients against finite differences, and a plan in
joint space where every waypoint keeping its rotation has no configuration (the wrist must roll
the long way), checked densely by projecting the target from the planned poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vsplan.errors import InfeasibleError
from vsplan.generate import random_scenario
from vsplan.planning.joint_path import _allowed, _linearized
from vsplan.planning.joints import _goals, _with_configurations
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.poses import Pose
from vsplan.robot.ik import pose_error
from vsplan.scenario import scenario_from_dict


def _problem(index: int) -> PlanningProblem:
    data = random_scenario(1, index, "panda")
    return PlanningProblem.from_scenario(scenario_from_dict(data, name=data["name"], source=data["name"]))


@pytest.fixture(scope="module")
def wrist() -> PlanningProblem:
    """random_panda_s1_010: the arm starts with joint 7 at its lower limit, and the geodesic
    (0.68 rad) turns the camera the way that limit stops."""
    return _problem(10)


def test_row_gradients_match_finite_differences(wrist):
    rng = np.random.default_rng(3)
    mount = wrist.mount
    sig = np.array([0.0, 0.3, 0.7, 1.0])
    q = rng.uniform(mount.q_lower, mount.q_upper, size=(4, 7))
    allowed = _allowed(wrist, sig)
    lin = _linearized(wrist, sig, q, allowed)
    h = 1e-6
    for j in range(7):
        dq = np.zeros_like(q)
        dq[:, j] = h
        plus = _linearized(wrist, sig, q + dq, allowed).r
        minus = _linearized(wrist, sig, q - dq, allowed).r
        np.testing.assert_allclose(lin.dr[..., j], (plus - minus) / (2 * h), atol=1e-7)


def test_joint_space_plan_where_keeping_every_rotation_has_no_configuration(wrist):
    mount = wrist.mount
    free = plan(replace(wrist, plan_joints=False))
    for goal in _goals(wrist):  # the waypoint-by-waypoint planning fails with every end
        with pytest.raises(InfeasibleError, match="no arm configuration"):
            _with_configurations(free, goal)
    arm = plan(wrist)
    assert arm.joint_space
    q = arm.configurations
    assert mount.arm.limit_margin(q).min() >= mount.joint_margin_rad - 1e-9
    np.testing.assert_array_equal(q[0], wrist.q_initial)
    assert max(pose_error(mount, q[-1], wrist.T_wc_desired)) < 1e-8
    for q_k, R, t in zip(q, arm.rotations, arm.planned_positions, strict=True):
        assert max(pose_error(mount, q_k, Pose(R, t))) < 1e-6
    # The wrist rolls the long way: joint 7 travels more than half a turn, the camera turns
    # more than the geodesic's angle between the views.
    assert np.ptp(q[:, 6]) > np.pi
    geodesic = float(np.linalg.norm((wrist.T_wc_initial.inverse() @ wrist.T_wc_desired).rotvec))
    assert arm.rotation_path().angle(0.0, 1.0) > geodesic + 1.0
    # Densely, every point stays the planning margin inside the image (the ends only the margin).
    s = np.linspace(0.0, 1.0, 4001)
    R, t = arm.poses(s)
    uv, Z = wrist.camera.project_batch(wrist.points_w, R, t)
    margin = wrist.camera.margin(uv).min(axis=-1)
    assert Z.min() > wrist.settings.depth_min_m
    assert margin.min() >= wrist.settings.margin_px
    inner = (s > wrist.smoothing) & (s < 1.0 - wrist.smoothing)
    planning = min(wrist.settings.planning_margin_u_px, wrist.settings.planning_margin_v_px)
    assert margin[inner].min() >= planning - 1e-6
    # Between waypoints the joints move by small steps (the arm's IK follows the camera path).
    assert np.abs(np.diff(q, axis=0)).max() < 0.3


def test_closed_loop_follows_a_joint_space_plan(wrist, tmp_path):
    """The arm, servoed on the rendered image, rolls the wrist the long way with the plan and
    converges, every true feature 20 px inside and every joint inside its limits; followed with
    the free plan (joints ignored), the arm stops at a joint limit and the episode fails."""
    from vsplan.scenario import load_scenario, scenario_to_toml
    from vsplan_sim.episode import run_episode, summary

    path = tmp_path / "wrist.toml"
    path.write_text(scenario_to_toml(random_scenario(1, 10, "panda")))
    scenario = load_scenario(path)
    f = summary(run_episode(scenario, "planned"))
    assert f["status"] == "converged"
    assert f["min_margin_px"]["true"] >= 20.0
    assert f["min_joint_margin_rad"] >= 0.0
    blind = replace(scenario, robot=replace(scenario.robot, plan_joints=False))
    free = summary(run_episode(blind, "planned"))
    assert free["status"] != "converged"
    assert free["min_joint_margin_rad"] < 0.03  # stopped at a limit by the IK (0.02 rad inside)


def test_a_violation_between_waypoints_too_close_to_split_is_an_infeasible_error(wrist, monkeypatch):
    """The joint-space path splits a violating segment in halves, but not below ``MIN_SEGMENT``
    (its step QPs would be too ill-conditioned to solve): with the floor raised to 0.02 of
    progress, the first split of ``wrist``'s path (27 segments of 0.037; with the default floor
    it splits down to 4.6e-3) is refused with an error that says where."""
    import vsplan.planning.joint_path as jp

    goal = next(_goals(wrist))
    monkeypatch.setattr(jp, "MIN_SEGMENT", 0.02)
    with pytest.raises(InfeasibleError, match=r"waypoints less than 0\.04 of progress apart near progress"):
        jp.joint_space_path(wrist, goal)
