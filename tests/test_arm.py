"""The arm rig in MuJoCo: the eye camera on the flange, the dynamics tracking a twist, the
differential IK's QP against DAQP, and arm episodes end to end (log, summary, success rule)."""

from __future__ import annotations

import json

import mink
import mujoco
import numpy as np
import pytest
import qpsolvers

from vsplan.generate import random_scenario
from vsplan.poses import exp_se3
from vsplan.qp.dense import DenseQP, QPData
from vsplan.rotations import log_so3
from vsplan.scenario import arm_mount, load_scenario, scenario_from_dict
from vsplan_sim.episode import run_episode, summary
from vsplan_sim.log import episode_to_dict
from vsplan_sim.rigs import ArmRig, make_rig
from vsplan_sim.scene import build_scene


@pytest.fixture(scope="module")
def tabletop():
    scenario = load_scenario("arm_tabletop")
    scene = build_scene(scenario)
    return scenario, scene


def _rig(scenario, scene) -> tuple[ArmRig, mujoco.MjData]:
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    assert isinstance(rig, ArmRig)
    return rig, data


def test_the_eye_camera_sits_at_the_hand_eye_transform(tabletop):
    scenario, scene = tabletop
    rig, _ = _rig(scenario, scene)
    mount = arm_mount(scenario.robot)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(mount.q_lower, mount.q_upper)
        rig.set_joints(q)
        np.testing.assert_allclose(rig.pose().as_matrix(), mount.camera_pose(q).as_matrix(), atol=1e-12)


def test_placing_the_initial_view_uses_the_initial_configuration(tabletop):
    scenario, scene = tabletop
    rig, _ = _rig(scenario, scene)
    rig.place(scenario.T_wc_initial)
    np.testing.assert_allclose(rig.joints(), scenario.robot.q_initial, atol=1e-9)
    np.testing.assert_allclose(rig.pose().as_matrix(), scenario.T_wc_initial.as_matrix(), atol=1e-9)


def test_the_arm_tracks_a_twist_through_its_dynamics(tabletop):
    """A constant twist for 1 s: the simulated camera ends within 0.5 mm and 2 mrad of the
    exponential map's pose (servo lag and integration), and every joint stays in its range."""
    scenario, scene = tabletop
    rig, data = _rig(scenario, scene)
    rig.place(scenario.T_wc_initial)
    v = np.array([0.02, 0.01, -0.01, 0.05, -0.05, 0.1])
    dt = scenario.servo.dt
    expected = rig.pose()
    for _ in range(100):
        rig.move(v, dt)
        expected = expected @ exp_se3(v * dt)
    T = rig.pose()
    assert np.linalg.norm(T.t - expected.t) < 5e-4
    assert np.linalg.norm(log_so3(T.R.T @ expected.R)) < 2e-3
    assert np.isclose(data.time, 100 * dt)
    mount = arm_mount(scenario.robot)
    assert mount.arm.limit_margin(rig.joints()).min() > 0.0
    assert scene.substeps == 5 and np.isclose(scene.model.opt.timestep, dt / 5)


@pytest.mark.parametrize(
    "v",
    [
        [0, 0, 0, 0, 0, 1.0],
        [0, 0, 0, 0, 1.0, 0],
        [0.3, 0, 0, 0, 0, 0],
        [0, 0, 0.3, 0, 0, 0],
        [0, 0.3, 0, 1, 0, 0],
    ],
)
def test_the_arm_stops_at_its_limits(tabletop, v):
    """Driven on and on in one direction, the arm stops with every joint inside its range
    (the differential IK's limits, the servos' lag included)."""
    scenario, scene = tabletop
    rig, _ = _rig(scenario, scene)
    rig.place(scenario.T_wc_initial)
    arm = arm_mount(scenario.robot).arm
    least = np.inf
    for _ in range(300):
        rig.move(v, scenario.servo.dt)
        least = min(least, float(arm.limit_margin(rig.joints()).min()))
    assert least > 0.0
    assert least < 0.05  # it did get to a limit


def test_differential_ik_step_equals_daqp(tabletop):
    scenario, scene = tabletop
    rig, _ = _rig(scenario, scene)
    rig.place(scenario.T_wc_initial)
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = rng.normal(size=6) * np.array([0.05] * 3 + [0.3] * 3)
        dq = rig.joint_step(v, scenario.servo.dt)
        problem = mink.build_ik(
            rig.configuration, [rig.frame_task, rig.posture_task], scenario.servo.dt, 1e-8, rig.limits
        )
        ref = qpsolvers.solve_problem(problem, solver="daqp").x
        np.testing.assert_allclose(dq, ref, atol=1e-9)
        x = DenseQP().solve(QPData.make(problem.P, problem.q, G=problem.G, h=problem.h))
        np.testing.assert_allclose(x, ref, atol=1e-9)
        rig.move(v, scenario.servo.dt)


def test_arm_episode_converges_with_joints_in_range_and_logs_them(tmp_path):
    result = run_episode(load_scenario("arm_tabletop"), "planned")
    s = summary(result)
    assert s["status"] == "converged", s["message"]
    assert s["min_margin_px"]["true"] >= 20.0
    mount = arm_mount(result.scenario.robot)
    q = np.array([r.q for r in result.steps])
    assert s["min_joint_margin_rad"] == pytest.approx(mount.arm.limit_margin(q).min())
    assert s["min_joint_margin_rad"] > 0.0
    assert result.plan.configurations is not None
    # The features the controller is given are as close to the truth as the free camera's
    # (tests/test_episode.py): the observer predicts with the motion the encoders sensed, not the
    # command, which the servos follow with a lag (with the command: 0.58 px, mean 0.25).
    error = np.linalg.norm(
        np.array([r.uv_detected for r in result.steps]) - np.array([r.uv_true for r in result.steps]), axis=-1
    )
    assert error.mean() < 0.1 and error.max() < 0.3
    log = json.loads(json.dumps(episode_to_dict(result)))
    assert log["robot"]["model"] == "panda" and log["robot"]["joint_names"][0] == "joint1"
    np.testing.assert_array_equal(log["robot"]["q_min"], mount.arm.q_min)
    assert len(log["steps"][0]["q"]) == 7
    # The logged camera pose is the arm's: its forward kinematics at the logged joints.
    last = result.steps[-1]
    np.testing.assert_allclose(mount.camera_pose(last.q).t, last.T_wc.t, atol=1e-9)


def test_the_redundant_joints_follow_the_plan_away_from_a_limit():
    """``random_panda_s1_001``, planned in joint space: near 4.7 s the plan keeps joint 4 0.05 rad
    inside its limit. Drawn to the plan's configurations with ``POSTURE_COST`` the closed loop
    stays more than 0.04 rad inside (with the weight of the hold posture, 1e-3, it came to
    0.019-0.033 rad, where the IK's limit at 0.02 rad bound, and a feature to 18.8 px in some
    runs)."""
    d = random_scenario(1, 1, "panda")
    result = run_episode(scenario_from_dict(d, name=d["name"], source=d["name"]), "planned")
    s = summary(result)
    assert s["status"] == "converged", s["message"]
    assert result.plan.joint_space
    assert s["min_joint_margin_rad"] > 0.04
    assert s["min_margin_px"]["true"] >= 25.0


def test_an_arm_episode_converges_under_calibration_error_with_the_plan_posture():
    """Under a 5 % calibration error the features converge at a pose a little off the plan's
    last one: after the path's end the posture weighs as the hold posture (with the plan's
    weight there, 1e-2, this episode stopped at the step limit 0.48 px from its goal)."""
    d = random_scenario(1, 0, "panda")
    d.setdefault("faults", {})["calibration_error"] = 0.05
    result = run_episode(scenario_from_dict(d, name=d["name"], source=d["name"]), "planned")
    s = summary(result)
    assert s["status"] == "converged", s["message"]
    assert s["final_feature_error_px"] <= result.scenario.servo.convergence_px
    assert s["min_margin_px"]["true"] >= 20.0


def test_an_arm_plans_from_the_estimated_initial_pose_where_its_joints_stand():
    """``random_panda_s5_003`` under a 5 % calibration error: the initial pose estimated from the
    image is 1.7 cm off the true one. The plan starts there with the arm's base moved to match
    its joints; with the base where it is, the joint-space path's fixed first waypoint was 3.9 mm
    outside its rows, every other way ended out of reach, and the episode raised
    ``InfeasibleError``."""
    d = random_scenario(5, 3, "panda")
    d.setdefault("faults", {})["calibration_error"] = 0.05
    scenario = scenario_from_dict(d, name=d["name"], source=d["name"])
    result = run_episode(scenario, "planned", sensor="projection")
    s = summary(result)
    assert s["status"] == "converged", s["message"]
    assert s["min_margin_px"]["true"] >= 20.0
    problem, q0 = result.plan.problem, result.plan.configurations[0]
    np.testing.assert_allclose(q0, result.scenario.robot.q_initial, atol=1e-9)
    assert np.linalg.norm(problem.mount.T_wb.t - result.scenario.robot.T_wb.t) > 0.01  # moved 2.3 cm
    np.testing.assert_allclose(problem.mount.camera_pose(q0).t, problem.T_wc_initial.t, atol=1e-9)


def test_free_camera_summary_has_no_joint_margin():
    s = summary(run_episode(load_scenario("paper"), "ibvs", sensor="projection"))
    assert s["min_joint_margin_rad"] is None
