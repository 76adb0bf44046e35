"""The controllers (vsplan.controllers): the CBF filter against its analytic solution and an
independent QP solver, the VPC prediction against composed poses and finite differences, and
both in closed loop (rendered images) where classic IBVS loses a feature."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

from vsplan.controllers import CONTROLLERS, controller_settings, make_controller
from vsplan.controllers.base import ControlInput, ControlSetup
from vsplan.controllers.cbf import CBF
from vsplan.controllers.vpc import VPC, exp_twists, predict
from vsplan.errors import InputError
from vsplan.generate import random_scenario
from vsplan.poses import Pose, exp_se3
from vsplan.qp.dense import DenseQP, QPData
from vsplan.scenario import load_scenario, scenario_from_dict
from vsplan.servo import point_interaction

PAPER = load_scenario("paper")


def _setup(scenario=PAPER, controller: str | None = None) -> ControlSetup:
    """The setup of ``controller`` (its settings from ``scenario``) at the exact desired view."""
    T_co_star = scenario.T_wc_desired.inverse() @ scenario.T_wo
    uv_star, _ = scenario.camera.project(scenario.target_points_world, scenario.T_wc_desired)
    settings = None if controller is None else controller_settings(controller, scenario)
    return ControlSetup.from_scenario(scenario, scenario.camera, uv_star, T_co_star, settings)


def _input(setup: ControlSetup, T_wc: Pose, s=PAPER) -> ControlInput:
    uv, Z = s.camera.project(s.target_points_world, T_wc)
    Z_s = setup.T_co_star.transform(s.target_points)[:, 2]
    return ControlInput(0.0, uv, Z, T_wc.inverse() @ s.T_wo, setup.uv_star, None, Z_s)


def _daqp(qp: QPData) -> np.ndarray:
    return qpsolvers.solve_qp(qp.H, qp.c, qp.G, qp.h, None, None, qp.lb, qp.ub, solver="daqp")


def test_the_built_ins_register_through_entry_points_in_their_order():
    from vsplan.plugins import BUILTIN_ORDER, CONTROLLER_GROUP, SENSOR_GROUP, is_builtin, names_of, registered
    from vsplan.settings.records import SENSOR_TYPES

    for group in (CONTROLLER_GROUP, SENSOR_GROUP):  # every built-in has its place in the listing
        assert [ep.name for ep in registered(group) if is_builtin(ep)] == list(BUILTIN_ORDER[group])
    assert tuple(CONTROLLERS) == names_of(CONTROLLER_GROUP)  # the names the command line shows, unloaded
    assert SENSOR_TYPES == names_of(SENSOR_GROUP)


def test_every_controller_is_built_and_gives_a_finite_twist():
    for name in CONTROLLERS:
        setup = _setup(controller=name)
        v = make_controller(name, setup).velocity(_input(setup, PAPER.T_wc_initial))
        assert v.shape == (6,) and np.isfinite(v).all() and np.abs(v).max() > 1e-3, name


EXACT = load_scenario(
    "paper", {"constraints.calibration_uncertainty": 0.0, "constraints.depth_uncertainty": 0.0}
)


def _near_left_border(setup: ControlSetup) -> ControlInput:
    """Features in a row across the image, point 0 18 px from the 22 px margin on the left."""
    inp = _input(setup, PAPER.T_wc_initial)
    uv = inp.uv.copy()
    uv[:, 0] = np.linspace(200.0, 400.0, len(uv))
    uv[:, 1] = 256.0
    uv[0, 0] = 40.0
    return ControlInput(0.0, uv, inp.Z, inp.T_co, inp.uv_s, None, inp.Z_s)


def test_cbf_equals_the_analytic_projection_onto_its_one_active_barrier():
    """One point near the left border, the reference twist pushing it out, an exact model: the
    filter's answer is the projection of ``v_ref`` onto that barrier's half-space, ``v_ref -
    (a.v_ref - alpha h) a / |a|^2``, and the exact penalty leaves the slack at 0."""
    setup, rng = _setup(EXACT, "cbf"), np.random.default_rng(0)
    cbf = CBF(setup)
    inp = _near_left_border(setup)
    rows, rhs, _ = cbf.barrier(inp)
    assert rows.shape == (4 * len(inp.uv), 6)  # no uncertainty: one row per point and border
    a, h = rows[0], rhs[0]  # the left border of point 0 [px/s per twist], [px/s]
    assert h == pytest.approx(cbf.settings.alpha * 18.0)
    for _ in range(20):
        v_ref = 0.05 * rng.normal(size=6)
        v_ref -= (a @ v_ref - h - 0.3) / (a @ a) * a  # pushes point 0 out: a.v_ref = h + 0.3
        qp = cbf.problem(inp, v_ref)
        x = DenseQP().solve(qp)
        np.testing.assert_allclose(x[:6], v_ref - (a @ v_ref - h) / (a @ a) * a, atol=1e-9)
        assert abs(x[6]) < 1e-10
        assert np.all(rows[1:] @ x[:6] < rhs[1:])  # no other barrier is touched


def test_cbf_barrier_holds_for_every_sampled_model_within_the_stated_uncertainty():
    """The filtered twist keeps ``dh/dt >= -alpha h`` for the true image motion of cameras whose
    K and depths differ from the controller's by up to the stated 5 % and 10 %: the rate
    computed with each sampled truth (pixels are measured, so ``h`` is exact), not the model's."""
    setup, rng = _setup(controller="cbf"), np.random.default_rng(4)
    cbf, inp = CBF(setup), _near_left_border(setup)
    rows, rhs, _ = cbf.barrier(inp)
    assert rows.shape == (32 * 4 * len(inp.uv), 6)  # 32 vertex models
    alpha_h = rhs[: 4 * len(inp.uv)]  # the same for every model
    cam, c = PAPER.camera, PAPER.constraints
    worst_nominal = -np.inf
    for _ in range(10):
        v_ref = np.concatenate([rng.uniform(-0.29, 0.29, 3), rng.uniform(-0.58, 0.58, 3)])
        v = DenseQP().solve(cbf.problem(inp, v_ref))[:6]
        for _ in range(50):  # a truth: K = K_model / (1 + e), Z = Z_model / (1 + d)
            e = rng.uniform(-1, 1) * c.calibration_uncertainty
            d = rng.uniform(-1, 1) * c.depth_uncertainty
            true_cam = dataclasses.replace(
                cam, **{k: getattr(cam, k) / (1 + e) for k in ("fx", "fy", "cx", "cy")}
            )
            xy = true_cam.xy_from_uv(inp.uv)
            L = point_interaction(xy, inp.Z / (1 + d)).reshape(-1, 2, 6)
            K2 = np.array([[true_cam.fx, true_cam.skew], [0.0, true_cam.fy]])
            rate = np.einsum("bk,nkj->nbj", cbf.A, K2 @ L).reshape(-1, 6) @ v  # a^T uv_dot [px/s]
            assert np.all(rate <= alpha_h + 1e-6)
            worst_nominal = max(worst_nominal, float((rate - alpha_h).max()))
    assert worst_nominal > -5.0  # some truths came close: the bound is not vacuous


def test_cbf_filter_equals_daqp_and_keeps_every_barrier():
    setup, rng = _setup(controller="cbf"), np.random.default_rng(1)
    cbf = CBF(setup)
    checked = 0
    for _ in range(30):
        T = PAPER.T_wc_desired @ exp_se3(np.concatenate([rng.normal(0, 0.1, 3), rng.normal(0, 0.05, 3)]))
        inp = _input(setup, T)
        if (cbf.barrier(inp)[1] < 0).any():
            continue  # a feature already inside the margin: a slack case, tested below
        v_ref = np.concatenate([rng.uniform(-0.5, 0.5, 3) / 1.8, rng.uniform(-1, 1, 3) / 1.8])
        qp = cbf.problem(inp, v_ref)
        x = DenseQP().solve(qp)
        np.testing.assert_allclose(x, _daqp(qp), atol=1e-7)
        assert x[6] < 1e-9 and np.all(qp.G[:, :6] @ x[:6] <= qp.h + 1e-9)
        checked += 1
    assert checked >= 20


def test_exp_twists_equals_exp_se3():
    rng = np.random.default_rng(2)
    xi = np.vstack([rng.normal(size=(20, 6)), [[0.1, 0.2, 0.3, 0, 0, 0]], [[0.1, 0, 0, 1e-5, 0, 2e-5]]])
    R, t = exp_twists(xi)
    for k, x in enumerate(xi):
        T = exp_se3(x)
        np.testing.assert_allclose(R[k], T.R, atol=1e-13)
        np.testing.assert_allclose(t[k], T.t, atol=1e-13)


def test_vpc_prediction_equals_composed_poses_and_its_jacobian_finite_differences():
    rng = np.random.default_rng(3)
    P0 = PAPER.T_wc_initial.inverse().transform(PAPER.target_points_world)
    U, tau = np.column_stack([rng.normal(0, 0.3, (8, 3)), rng.normal(0, 0.5, (8, 3))]), 0.05
    p = predict(P0, U, tau)
    C = Pose.identity()
    for k in range(len(U)):  # camera k+1 = camera k moved by exp(tau u_k), as the rig moves
        C = C @ exp_se3(tau * U[k])
        X = C.inverse().transform(P0)
        np.testing.assert_allclose(p.xy[k], X[:, :2] / X[:, 2:3], atol=1e-13)
    h = 1e-6
    J_fd = np.empty_like(p.J)
    for m in range(len(U)):
        for j in range(6):
            dU = np.zeros_like(U)
            dU[m, j] = h
            J_fd[:, :, m, j] = (predict(P0, U + dU, tau).xy - predict(P0, U - dU, tau).xy).reshape(
                len(U), -1
            ) / (2 * h)
    assert np.abs(p.J - J_fd).max() <= 1e-7 * np.abs(J_fd).max()
    assert np.all(J_fd[0, :, 1:] == 0.0)  # a later twist does not move an earlier step
    np.testing.assert_allclose(p.P[-1], X, atol=1e-13)  # the points too (the marker rows use them)


def test_vpc_qp_equals_daqp():
    setup = _setup(controller="vpc")
    vpc = VPC(setup)
    inp = _input(setup, PAPER.T_wc_initial)
    P0 = inp.T_co.transform(PAPER.target_points)
    U = np.tile([0.05, -0.02, 0.1, 0.01, 0.02, -0.03], (vpc.settings.horizon, 1))
    d = np.zeros((len(P0), 2))
    H, c, G, h, G_m, h_m, _ = vpc.problem(predict(P0, U, vpc.tau), U, d, vpc.reference(P0, d), inp.uv, inp.Z)
    qp = QPData.make(H, c, G=np.vstack([G, G_m]), h=np.concatenate([h, h_m]), lb=vpc.lb, ub=vpc.ub)
    x = DenseQP().solve(qp)
    ref = _daqp(qp)
    assert np.abs(x - ref).max() <= 1e-6 * max(1.0, np.abs(ref).max())
    assert x.shape == (6 * vpc.settings.horizon + 1,)


def test_vpc_rows_keep_a_marker_wider_than_the_margin_whole_inside():
    """Markers of 0.15 m seen from ``paper``'s desired view: their images (radius ``rho`` =
    ``image_radius``, 48-54 px) are wider than the 22 px margin, and each row's distance is the
    margin's less ``rho + 2 px - 22 px``; with point markers (radius 0) the margin's alone."""
    from vsplan.constraints.separation import image_radius

    near = dataclasses.replace(PAPER, sensor=dataclasses.replace(PAPER.sensor, marker_radius_m=0.15))
    point = dataclasses.replace(PAPER, sensor=dataclasses.replace(PAPER.sensor, marker_radius_m=0.0))
    T_wc = PAPER.T_wc_desired
    rows = {}
    for name, s in (("near", near), ("point", point)):
        vpc = VPC(_setup(s, "vpc"))
        inp = _input(vpc.setup, T_wc)
        P0 = inp.T_co.transform(s.target_points)
        U = np.zeros((vpc.settings.horizon, 6))
        p = predict(P0, U, vpc.tau)
        rows[name] = vpc._image_rows(p, U, np.zeros((len(P0), 2)))[1].reshape(len(U), len(P0), 4)
    rho = image_radius(PAPER.camera, p.P, 0.15)
    assert rho.min() > 22.0 + 10.0  # wider than the margin: the case
    np.testing.assert_allclose(
        rows["point"] - rows["near"], (rho + 2.0 - 22.0)[..., None] * np.ones(4), atol=1e-9
    )


def test_vpc_reference_is_the_ibvs_rollout_and_its_answer_ibvs_twist_where_no_row_binds():
    """The reference over the horizon is classic IBVS rolled out through the model (composed here
    step by step with ``exp_se3``); far from every border and solved to convergence (10 SQP
    iterations, no smoothness or effort cost), the first twist is IBVS's own (the ``ibvs``
    controller's, saturated as the loop does)."""
    from vsplan.controllers.ibvs import IBVS
    from vsplan.servo import saturate

    s = dataclasses.replace(
        EXACT, vpc=dataclasses.replace(EXACT.vpc, iterations=10, smoothness_weight=0.0, effort_weight=1e-12)
    )
    setup = _setup(s, "vpc")
    vpc = VPC(setup)
    T_wc = s.T_wc_desired @ exp_se3([0.05, -0.03, 0.04, 0.1, -0.05, 0.2])  # near the goal: inside
    inp = _input(setup, T_wc)
    P0 = inp.T_co.transform(s.target_points)
    d = np.zeros((len(P0), 2))
    ref = vpc.reference(P0, d)
    C, servo = Pose.identity(), s.servo
    for k in range(len(ref)):
        X = C.inverse().transform(P0)
        uv = s.camera.uv_from_xy(X[:, :2] / X[:, 2:3])
        step = dataclasses.replace(inp, uv=uv, Z=X[:, 2], T_co=C.inverse() @ inp.T_co)
        u = saturate(IBVS(setup).velocity(step), servo.max_linear_speed, servo.max_angular_speed)
        C = C @ exp_se3(vpc.tau * u)
        X = C.inverse().transform(P0)
        np.testing.assert_allclose(ref[k], X[:, :2] / X[:, 2:3], atol=1e-12)
    v = vpc.velocity(inp)
    v_ibvs = saturate(IBVS(setup).velocity(inp), servo.max_linear_speed, servo.max_angular_speed)
    assert np.linalg.norm(v - v_ibvs) <= 1e-4 * np.linalg.norm(v_ibvs)


@pytest.mark.parametrize("index", [18, 19])
def test_vpc_paths_are_as_short_as_cbf_s_where_the_image_error_alone_went_astray(index):
    """``random_varied_s0_018`` (a 0.19 m move with a large turn) and ``_019``: tracking the image
    error itself, ``vpc`` took 12.9 times the straight line on the first (``cbf`` 1.24: lateral
    translations taken back later) and stopped with 94 px of error on the second (a stationary
    point of that cost); tracking IBVS's rollout, both converge with paths within 5 % of ``cbf``'s."""
    from vsplan_sim.episode import run_episode, summary

    d = random_scenario(0, index, "varied")
    s = scenario_from_dict(d, name=d["name"], source="test")
    out = {c: summary(run_episode(s, c, sensor="projection")) for c in ("cbf", "vpc")}
    for c in out:
        assert out[c]["status"] == "converged" and out[c]["min_margin_px"]["true"] >= 20.0, (
            c,
            out[c]["message"],
        )
    assert out["vpc"]["path_length_m"] <= 1.05 * out["cbf"]["path_length_m"], out


@pytest.mark.parametrize(
    ("table", "key", "value"),
    [("cbf", "alpha", -1.0), ("vpc", "horizon", 0), ("vpc", "step_periods", 1.5), ("cbf", "margin_px", -2)],
)
def test_bad_controller_settings_name_the_field(table, key, value):
    d = random_scenario(1, 0)
    d[table] = {key: value}
    with pytest.raises(InputError, match=rf"{table}\.{key}"):
        scenario_from_dict(d, name="x", source="test")


def test_a_feature_inside_the_margin_uses_the_slack_and_is_reported():
    """With ``cbf.margin_px = 120`` the initial view of ``paper`` has features inside it: the
    filter cannot keep every barrier, takes the least violation, and says so."""
    from vsplan_sim.episode import run_episode, summary

    s = load_scenario("paper", {"cbf.margin_px": 120.0, "servo.max_steps": 30})
    out = summary(run_episode(s, "cbf", sensor="projection"))
    assert out["controller_stats"]["slack_steps"] > 0 and out["controller_stats"]["max_violation_px_s"] > 0
    assert out["control_law_ms"]["median"] > 0


@pytest.fixture(scope="module")
def ibvs_loses_a_feature():
    """``random_s1_009``: classic IBVS loses a feature at the border (rendered images)."""
    from vsplan_sim.episode import run_episode, summary

    s = scenario_from_dict(random_scenario(1, 9), name="random_s1_009", source="test")
    return s, {c: summary(run_episode(s, c)) for c in ("ibvs", "cbf", "vpc")}


def test_ibvs_loses_a_feature_that_cbf_and_vpc_keep_in_view(ibvs_loses_a_feature):
    s, out = ibvs_loses_a_feature
    assert out["ibvs"]["status"] == "feature_lost"
    for c in ("cbf", "vpc"):
        assert out[c]["status"] == "converged", out[c]["message"]
        assert out[c]["min_margin_px"]["true"] >= s.constraints.margin_px, c
        assert out[c]["controller_stats"]["slack_steps"] == 0
    assert out["cbf"]["controller_stats"]["filtered_steps"] > 0


@pytest.mark.parametrize(("interaction", "tracking", "expected"), [
    (None, True, "desired"), (None, False, "mean"), ("current", True, "current"), ("mean", True, "mean"),
])  # fmt: skip
def test_the_feedback_uses_the_desired_features_matrix_while_tracking(interaction, tracking, expected):
    """``v = -lambda_ L+ e + L_s+ ds_star``, recomputed with numpy's ``pinv``: ``L`` at the
    desired features (the plan's depths) while a trajectory is tracked, the mean of the current
    and desired ones for classic IBVS, and what ``[servo] interaction`` says when it is set."""
    s = (
        load_scenario("paper")
        if interaction is None
        else load_scenario("paper", {"servo.interaction": interaction})
    )
    setup = _setup(s)
    inp = _input(setup, s.T_wc_initial)
    duv = np.linspace(-30.0, 30.0, inp.uv.size).reshape(inp.uv.shape) if tracking else None  # [px/s]
    inp = dataclasses.replace(inp, duv_s=duv)
    cam = s.camera
    xy, xy_s = cam.xy_from_uv(inp.uv), cam.xy_from_uv(inp.uv_s)
    L, L_s = point_interaction(xy, inp.Z), point_interaction(xy_s, inp.Z_s)
    L_fb = {"current": L, "desired": L_s, "mean": 0.5 * (L + L_s)}[expected]
    v = -s.servo.gain * np.linalg.pinv(L_fb) @ (xy - xy_s).ravel()
    if tracking:
        v += np.linalg.pinv(L_s) @ (cam.xy_from_uv(inp.uv_s + duv) - xy_s).ravel()
    np.testing.assert_allclose(
        make_controller("planned" if tracking else "ibvs", setup).velocity(inp), v, atol=1e-12
    )


def test_planned_tracks_a_nearly_singular_planar_target_under_calibration_error():
    """``random_varied_s1_015`` (a 4-point planar target whose interaction matrix along the path
    has singular values down to 0.0014) under a 5 % calibration error, rendered images: with the
    mean of the current and desired features' ``L`` in the feedback the twist saturated 5.5 s in
    and the camera went 9 m around (``max_steps``); with the desired features' it tracks the plan."""
    from vsplan_sim.episode import run_episode, summary

    d = random_scenario(1, 15, "varied")
    d["faults"] = {"calibration_error": 0.05}
    s = scenario_from_dict(d, name="random_varied_s1_015", source="test")
    out = summary(run_episode(s, "planned"))
    assert out["status"] == "converged", out["message"]
    assert out["min_margin_px"]["true"] >= s.constraints.margin_px
    assert out["path_length_m"] < 1.5 * out["straight_line_length_m"]
