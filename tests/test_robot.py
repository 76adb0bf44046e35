"""vsplan.robot: the Panda's kinematics against its MJCF, Jacobians against finite differences,
the joint QP against DAQP, IK, the joint-aware projection against SciPy's SLSQP, joint-aware
plans, and the [robot] table's errors."""

from __future__ import annotations

import json
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.optimize import minimize

from vsplan.constraints import stack_rows
from vsplan.errors import InputError
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import path_min_margin
from vsplan.poses import Pose
from vsplan.qp import ProjectionQP
from vsplan.qp.dense import EPS_ABS
from vsplan.robot import PANDA, ArmMount
from vsplan.robot.ik import inverse_kinematics, joint_aware_step, pose_error
from vsplan.rotations import exp_so3, log_so3
from vsplan.scenario import arm_mount, load_scenario, scenario_from_dict

MODEL = "models/panda.xml"
HAND_EYE = Pose(exp_so3([0.1, -0.2, 0.3]), np.array([0.02, -0.01, 0.06]))
MOUNT = ArmMount(PANDA, Pose(exp_so3([0.0, 0.0, 0.4]), np.array([0.1, -0.2, 0.05])), HAND_EYE)


def _random_q(rng: np.random.Generator, mount: ArmMount = MOUNT) -> np.ndarray:
    return rng.uniform(mount.q_lower, mount.q_upper)


def test_mjcf_forward_kinematics_equals_the_dh_table():
    model = mujoco.MjModel.from_xml_path(MODEL)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(PANDA.q_min, PANDA.q_max)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames = PANDA.joint_frames(q)
        for i in range(7):  # every link's frame: its joint's axis is its z
            b = model.body(f"link{i + 1}").id
            np.testing.assert_allclose(data.xpos[b], frames[i][:3, 3], atol=1e-12)
            np.testing.assert_allclose(data.xmat[b].reshape(3, 3), frames[i][:3, :3], atol=1e-12)
        b = model.body("flange").id
        np.testing.assert_allclose(data.xpos[b], frames[-1][:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.xmat[b].reshape(3, 3), frames[-1][:3, :3], atol=1e-12)


def test_mjcf_limits_are_franka_s():
    model = mujoco.MjModel.from_xml_path(MODEL)
    np.testing.assert_array_equal(model.jnt_range[:, 0], PANDA.q_min)
    np.testing.assert_array_equal(model.jnt_range[:, 1], PANDA.q_max)
    velocity = [model.actuator(f"dq{i + 1}").ctrlrange[1] for i in range(7)]
    np.testing.assert_allclose(velocity, PANDA.dq_max)


def test_zero_configuration_flange_is_franka_s():
    """At q = 0 the flange is at (a7, 0, d1 + d3 + d5 - d_flange) pointing down (Franka's figure)."""
    T = PANDA.flange(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-15)


def test_camera_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(10):
        q = _random_q(rng)
        T, J = MOUNT.camera_jacobian(q)
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            Tp, Tm = MOUNT.camera_pose(q + dq), MOUNT.camera_pose(q - dq)
            np.testing.assert_allclose((Tp.t - Tm.t) / (2 * h), J[:3, j], atol=1e-7)
            w = log_so3(Tp.R @ Tm.R.T) / (2 * h)  # world-frame angular velocity
            np.testing.assert_allclose(w, J[3:, j], atol=1e-7)
        _, J_c = MOUNT.twist_jacobian(q)
        np.testing.assert_allclose(J_c, np.vstack([T.R.T @ J[:3], T.R.T @ J[3:]]), atol=1e-15)


def test_inverse_kinematics_reaches_reachable_poses():
    rng = np.random.default_rng(3)
    for _ in range(15):
        T = MOUNT.camera_pose(_random_q(rng))
        q = inverse_kinematics(MOUNT, T)
        assert q is not None
        assert max(pose_error(MOUNT, q, T)) < 1e-9
        assert np.all(q >= MOUNT.q_lower) and np.all(q <= MOUNT.q_upper)


def test_inverse_kinematics_refuses_a_pose_out_of_reach():
    assert inverse_kinematics(MOUNT, Pose(np.eye(3), np.array([2.0, 0.0, 0.5]))) is None


def _tabletop() -> PlanningProblem:
    return PlanningProblem.from_scenario(load_scenario("arm_tabletop"))


def test_joint_aware_step_equals_the_visibility_projection_where_joints_do_not_bind():
    problem = _tabletop()
    p = plan(replace(problem, plan_joints=False))
    i = int(np.flatnonzero(p.corrected)[len(np.flatnonzero(p.corrected)) // 2])
    rows = stack_rows(problem.constraints(p.sigmas[i]), p.rotations[i], binding=True)
    t_qp = ProjectionQP().solve(p.straight_positions[i], rows).t
    q0 = inverse_kinematics(problem.mount, Pose(p.rotations[i], p.planned_positions[i]))
    q = joint_aware_step(problem.mount, q0, p.rotations[i], p.straight_positions[i], rows)
    T = problem.mount.camera_pose(q)
    np.testing.assert_allclose(T.t, t_qp, atol=1e-9)
    assert np.linalg.norm(log_so3(T.R @ p.rotations[i].T)) < 1e-9


def test_joint_aware_step_is_the_optimum_where_a_joint_binds():
    """With the elbow (joint 4) kept from stretching as far as the visibility plan needs, the
    step must move the camera; SciPy's SLSQP on the nonlinear problem (no linearization) finds
    no better feasible configuration."""
    problem = _tabletop()
    p = plan(replace(problem, plan_joints=False))
    i = int(np.flatnonzero(p.corrected)[0]) + 20
    R, t_hat = p.rotations[i], p.straight_positions[i]
    rows = stack_rows(problem.constraints(p.sigmas[i]), R, binding=True)
    q_free = inverse_kinematics(problem.mount, Pose(R, p.planned_positions[i]))
    arm = replace(PANDA, q_min=PANDA.q_min.copy(), q_max=PANDA.q_max.copy())
    arm.q_max[3] = q_free[3] - 0.1 + problem.mount.joint_margin_rad  # the elbow may not reach q_free
    mount = replace(problem.mount, arm=arm)
    q0 = q_free.copy()
    q0[3] = mount.q_upper[3]
    q = joint_aware_step(mount, q0, R, t_hat, rows)
    T = mount.camera_pose(q)
    tol = 10 * EPS_ABS  # the step QPs' primal tolerance (on the bounds too), with room for the SQP
    assert np.all(q <= mount.q_upper + tol) and np.all(q >= mount.q_lower - tol)
    assert rows.residual(T.t).max() < 1e-9
    assert np.linalg.norm(log_so3(R @ T.R.T)) < 1e-9
    cost = float(np.sum((T.t - t_hat) ** 2))
    assert np.linalg.norm(T.t - p.planned_positions[i]) > 1e-4  # the joint did bind

    def rotation(x):
        return log_so3(R @ mount.camera_pose(x).R.T)

    best = minimize(
        lambda x: float(np.sum((mount.camera_pose(x).t - t_hat) ** 2)), q, method="SLSQP",
        bounds=list(zip(mount.q_lower, mount.q_upper, strict=True)),
        constraints=[{"type": "eq", "fun": rotation},
                     {"type": "ineq", "fun": lambda x: -rows.residual(mount.camera_pose(x).t)}],
        options={"ftol": 1e-14, "maxiter": 500},
    )  # fmt: skip
    assert best.success
    assert cost <= best.fun + 1e-9


def test_joint_aware_plan_is_the_visibility_plan_where_joints_do_not_bind():
    problem = _tabletop()
    free, arm = plan(replace(problem, plan_joints=False)), plan(problem)
    np.testing.assert_array_equal(arm.sigmas, free.sigmas)
    np.testing.assert_allclose(arm.planned_positions, free.planned_positions, atol=1e-12)
    for q, R, t in zip(arm.configurations, arm.rotations, arm.planned_positions, strict=True):
        assert max(pose_error(problem.mount, q, Pose(R, t))) < 1e-8
    assert problem.mount.arm.limit_margin(arm.configurations).min() >= problem.mount.joint_margin_rad - 1e-12


@pytest.mark.parametrize("name", ["arm_joint_limit", "arm_elbow_limit"])
def test_joint_aware_plan_keeps_joints_and_features_where_the_free_plan_cannot(name):
    scenario = load_scenario(name)
    problem = PlanningProblem.from_scenario(scenario)
    mount = problem.mount
    free = plan(replace(problem, plan_joints=False))
    # Followed by the least joint motion, the free plan leaves the joint range.
    q, least = problem.q_initial, np.inf
    for R, t in zip(free.rotations, free.planned_positions, strict=True):
        q = _continue(mount, q, R, t)
        least = min(least, float(mount.arm.limit_margin(q).min()))
    assert least < 0.0
    arm = plan(problem)
    assert mount.arm.limit_margin(arm.configurations).min() >= mount.joint_margin_rad - 1e-9
    assert path_min_margin(arm.problem, arm.sigmas, arm.planned_positions) >= 20.0
    for q, R, t in zip(arm.configurations, arm.rotations, arm.planned_positions, strict=True):
        assert max(pose_error(mount, q, Pose(R, t))) < 1e-8


def _continue(mount: ArmMount, q: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Least-norm steps to the pose with no joint limit (the joints a limit-blind plan asks for)."""
    for _ in range(50):
        T, J = mount.camera_jacobian(q)
        e = np.concatenate([t - T.t, log_so3(R @ T.R.T)])
        if np.linalg.norm(e) < 1e-12:
            break
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), e)
    return q


ARM = {
    "camera": {"width": 512, "height": 512, "fx": 700.0, "fy": 700.0, "cx": 256.0, "cy": 256.0},
    "target": {"points": [[0.08, 0.08, 0.0], [-0.08, 0.08, 0.0], [-0.08, -0.08, 0.0], [-0.06, -0.06, 0.04]],
               "position": [0.55, 0.0, 0.0]},
    "initial": {"position": [0.35, 0.25, 0.45], "look_at": [0.55, 0.0, 0.0]},
    "desired": {"position": [0.6, -0.05, 0.4], "look_at": [0.56, 0.0, 0.0]},
    "robot": {"model": "panda"},
}  # fmt: skip


def _with(table: str, **keys) -> dict:
    return {**ARM, table: {**ARM.get(table, {}), **keys}}


@pytest.mark.parametrize(
    ("data", "field", "words"),
    [
        (_with("robot", model="ur5"), "robot.model", "one of free, panda"),
        (_with("robot", model="free", q_initial=[0.0] * 7), "robot.q_initial", "free camera"),
        (_with("robot", q_initial=[0.0] * 6), "robot.q_initial", "7 finite joint angles"),
        (_with("robot", q_initial=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), "robot.q_initial[3]", "joint4 within its limits"),
        (_with("robot", q_initial=[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7]), "robot.q_initial", "mm and"),
        (_with("robot", joint_margin_rad=0.7), "robot.joint_margin_rad", "[0, 0.5)"),
        (_with("robot", plan_joints="yes"), "robot.plan_joints", "true or false"),
        (_with("robot", base_rotvec=[0, 0, 1], base_rpy=[0, 0, 1]), "robot.base_rpy", "exactly one orientation"),
        (_with("robot", base_position=[3.0, 0.0, 0.0]), "initial", "panda reaches"),
        (_with("desired", position=[0.55, 0.0, 1.6], look_at=[0.55, 0.01, 0.0]), "desired", "panda reaches"),
    ],
)  # fmt: skip
def test_robot_table_errors(data, field, words):
    with pytest.raises(InputError) as e:
        scenario_from_dict(data, name="arm", source="test")
    assert e.value.field == field
    assert words in str(e.value)


def test_a_view_beyond_reach_says_how_far_and_a_base_position_that_reaches_both():
    """The base 0.45 m back: both views are beyond reach. The error gives the gap to the
    nearest pose the arm reaches, and a base position from which it reaches both views; that
    scenario then loads (its views reached with the joints inside the margin)."""
    import re

    with pytest.raises(InputError) as e:
        scenario_from_dict(_with("robot", base_position=[-0.45, 0.0, 0.0]), name="arm", source="test")
    message = str(e.value)
    gap = re.search(r"it is (\d+) mm and ([\d.]+) deg from the nearest pose it reaches", message)
    assert gap and 5 < int(gap.group(1)) < 300, message
    base = re.search(r"robot\.base_position = (\[[^]]+\]) reaches both views", message)
    assert base, message
    moved = scenario_from_dict(
        _with("robot", base_position=json.loads(base.group(1))), name="arm", source="t"
    )
    assert max(pose_error(arm_mount(moved.robot), moved.robot.q_initial, moved.T_wc_initial)) < 1e-9


def test_robot_table_resolves_the_initial_configuration():
    s = scenario_from_dict(ARM, name="arm", source="test")
    mount = arm_mount(s.robot)
    assert max(pose_error(mount, s.robot.q_initial, s.T_wc_initial)) < 1e-9
    again = scenario_from_dict(
        _with("robot", q_initial=(s.robot.q_initial + 1e-5).tolist()), name="a", source="t"
    )
    assert max(pose_error(mount, again.robot.q_initial, s.T_wc_initial)) < 1e-9
    np.testing.assert_allclose(again.robot.q_initial, s.robot.q_initial + 1e-5, atol=1e-4)


def test_the_farthest_reaching_failure_counts_waypoint_0_as_reached():
    from vsplan.errors import InfeasibleError, SolverError
    from vsplan.planning.joints import _reach

    at_start = InfeasibleError("at the start", waypoint=0, groups=("visibility",))
    errors = [SolverError("no waypoint"), at_start]
    assert max(errors, key=_reach) is at_start  # waypoint 0 was ranked with "no waypoint" (0 or -1)
    later = InfeasibleError("later", waypoint=7, groups=("joints",))
    assert max([*errors, later], key=_reach) is later


def test_an_anchored_mount_puts_the_camera_at_the_estimate_and_keeps_the_arm_s_motion():
    rng = np.random.default_rng(3)
    q, q2 = _random_q(rng), _random_q(rng)
    T_est = Pose(exp_so3([0.02, -0.01, 0.03]), np.array([0.01, 0.02, -0.015])) @ MOUNT.camera_pose(q)
    anchored = MOUNT.anchored(q, T_est)
    assert max(pose_error(anchored, q, T_est)) < 1e-12
    # The camera's motion between two configurations, seen from the camera, is the arm's own.
    before = MOUNT.camera_pose(q).inverse() @ MOUNT.camera_pose(q2)
    after = anchored.camera_pose(q).inverse() @ anchored.camera_pose(q2)
    np.testing.assert_allclose(after.R, before.R, atol=1e-12)
    np.testing.assert_allclose(after.t, before.t, atol=1e-12)
    assert anchored.T_fc is MOUNT.T_fc and anchored.joint_margin_rad == MOUNT.joint_margin_rad


def test_an_arm_problem_from_estimated_poses_starts_where_the_arm_stands():
    """The closed loop plans from poses estimated in the images: the base is moved so that
    the arm's configuration (the scenario's, or the joints where it is now) puts the camera
    at the initial estimate; a problem from the scenario's own poses keeps its base."""
    s = scenario_from_dict(ARM, name="arm", source="test")
    assert PlanningProblem.from_scenario(s).mount.T_wb.t.tolist() == arm_mount(s.robot).T_wb.t.tolist()
    T_est = Pose(exp_so3([0.0, 0.01, -0.02]), s.T_wc_initial.t + np.array([0.01, -0.005, 0.02]))
    problem = PlanningProblem.from_scenario(s, T_wc_initial=T_est)
    assert max(pose_error(problem.mount, problem.q_initial, T_est)) < 1e-12
    q_now = s.robot.q_initial + 0.01
    now = PlanningProblem.from_scenario(s, T_wc_initial=T_est, q_initial=q_now)
    np.testing.assert_array_equal(now.q_initial, q_now)
    assert max(pose_error(now.mount, q_now, T_est)) < 1e-12


def test_a_pose_beyond_reach_becomes_the_nearest_pose_the_arm_reaches():
    """``within_reach`` keeps a reachable pose and moves one 5 cm beyond the arm's reach to the
    nearest it reaches: reachable, ``REACH_INSIDE_RAD`` inside the range, and nearer than 2000
    sampled configurations' poses."""
    from vsplan.robot.ik import REACH_INSIDE_RAD, nearest_reachable, within_reach

    rng = np.random.default_rng(7)
    q = _random_q(rng)
    T = MOUNT.camera_pose(q)
    assert within_reach(MOUNT, q, T) is T
    base = MOUNT.T_wb.t
    far = Pose(T.R, base + (T.t - base) / np.linalg.norm(T.t - base) * 1.25)  # beyond the Panda's reach
    assert inverse_kinematics(MOUNT, far) is None
    q_near, near = nearest_reachable(MOUNT, far, q)
    inside = np.minimum(q_near - MOUNT.q_lower, MOUNT.q_upper - q_near)
    assert inside.min() >= REACH_INSIDE_RAD - 1e-15  # not on a limit, which a path would press
    assert max(pose_error(MOUNT, q_near, near)) < 1e-12
    # The same descent from the same starts: ProxSuite's last bits move its end by about 1e-16 m,
    # another local optimum would be centimetres away.
    np.testing.assert_allclose(within_reach(MOUNT, q, far).t, near.t, rtol=0, atol=1e-9)

    def distance(q_):
        dp, dR = pose_error(MOUNT, q_, far)
        return np.hypot(dp, dR)

    sampled = min(distance(_random_q(rng)) for _ in range(2000))
    assert distance(q_near) < sampled
    assert np.linalg.norm(near.t - far.t) > 0.01


def test_descents_that_stall_stop_early_with_the_verdict_and_nearly_the_error_of_all_steps(monkeypatch):
    """The stall test of the box-constrained descent, on the descents that ``arm_joint_limit``'s
    plan runs (its waypoints' poses, some beyond the joint range): each ends with the verdict
    of all ``MAX_ITERATIONS`` steps and the least error they meet (to 1e-6 of it: a descent that
    cycles stops after three rounds); most that fail stop early."""
    import vsplan.robot.ik as ik
    from vsplan.qp.dense import DenseQP

    runs = []
    descend = ik._descend
    monkeypatch.setattr(ik, "_descend", lambda *a: runs.append(a) or descend(*a))
    plan(PlanningProblem.from_scenario(load_scenario("arm_joint_limit")))
    monkeypatch.setattr(ik, "_descend", descend)
    steps = []
    errors = ik._errors
    monkeypatch.setattr(ik, "_errors", lambda *a: steps.append(1) or errors(*a))

    def run(mount, q0, R, t, tol, stall):
        monkeypatch.setattr(ik, "STALL_REL", stall)
        steps.clear()
        _, size = descend(mount, q0, R, t, DenseQP(), tol)
        return size, len(steps)

    saved = failed = 0
    for mount, q0, R, t, _, tol in runs:
        (early, n_early), (full, n_full) = (run(mount, q0, R, t, tol, s) for s in (1e-6, -1.0))
        assert (early < tol) == (full < tol)  # (ProxSuite's last bits may differ between runs)
        if full >= tol:
            assert n_early <= n_full and abs(early - full) <= 1e-6 * full
            failed += 1
            saved += n_early < n_full / 2
    assert failed >= 10 and saved >= failed / 2
