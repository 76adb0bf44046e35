"""The rendered image matches the scenario's pinhole K (MuJoCo 4 intrinsics pitfalls)."""

import dataclasses

import mujoco
import numpy as np
import pytest

from vsplan.camera import Camera
from vsplan.errors import InputError
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, look_at
from vsplan.scenario import load_scenario
from vsplan_sim.detect import MarkerDetector, TrackingDetector, sphere_image_bounds, sphere_image_centre
from vsplan_sim.episode import TIMED, run_episode
from vsplan_sim.render import WINDOW_BUFFER_PX, SceneRenderer, window_draws
from vsplan_sim.rigs import FreeCameraRig
from vsplan_sim.scene import build_scene
from vsplan_sim.sensors import ProjectionSensor, RenderSensor

CAMERAS = [
    Camera(512, 512, 1000.0, 1000.0, 256.0, 256.0),
    Camera(640, 480, 800.0, 760.0, 300.5, 250.25),
    Camera(320, 400, 420.0, 450.0, 170.0, 190.0),
]


def random_views(scenario, rng, n, radius):
    """Poses from which every marker is at least 30 px inside the image and clear of the others,
    at distances that give the markers the same size in pixels whatever the focal length."""
    centre = scenario.target_points_world.mean(axis=0)
    views = []
    while len(views) < n:
        direction = rng.normal(size=3)
        direction[1] = -abs(direction[1]) - 0.5  # the side the markers face (-y)
        direction /= np.linalg.norm(direction)
        position = centre + direction * rng.uniform(0.8, 3.0) * scenario.camera.fx / 1000.0
        R = look_at(position, centre + rng.normal(size=3) * 0.1) @ exp_so3(
            [0.0, 0.0, rng.uniform(-np.pi, np.pi)]
        )
        T_wc = Pose(R, position)
        margins = scenario.camera.margins(scenario.target_points_world, T_wc)
        uv, Z = scenario.camera.project(scenario.target_points_world, T_wc)
        gaps = np.linalg.norm(uv[:, None] - uv[None], axis=-1) + 1e9 * np.eye(len(uv))
        clear = gaps.min() > 2.5 * scenario.camera.fx * radius / Z.min() + 4.0
        if margins.min() > 30.0 and clear:
            views.append(T_wc)
    return views


@pytest.mark.parametrize("camera", CAMERAS, ids=["paper", "640x480", "320x400"])
def test_detected_centroids_match_the_analytic_projection(camera):
    base = load_scenario("paper")
    scenario = dataclasses.replace(base, camera=camera)
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = FreeCameraRig(scene, data)
    detector = MarkerDetector(scene.marker_rgb)
    errors = []
    rng = np.random.default_rng(0)
    with SceneRenderer(scene) as renderer:
        for T_wc in random_views(scenario, rng, 100 if camera is CAMERAS[0] else 40, scene.marker_radius):
            rig.place(T_wc)
            np.testing.assert_allclose(rig.pose().as_matrix(), T_wc.as_matrix(), atol=1e-9)
            image = renderer.eye(data)
            assert image.shape == (camera.height, camera.width, 3)
            detection = detector.detect(image)
            assert detection.all_found, detection.missing
            X_c = T_wc.inverse().transform(scene.points_w)
            expected = sphere_image_centre(camera, X_c, scene.marker_radius)
            errors.append(np.linalg.norm(detection.uv - expected, axis=1))
    errors = np.concatenate(errors)
    assert errors.mean() <= 0.1, errors.mean()
    assert errors.max() <= 0.3, errors.max()


def test_camera_pose_is_fresh_after_a_step():
    scenario = load_scenario("paper")
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = FreeCameraRig(scene, data)
    rig.place(scenario.T_wc_initial)
    v = np.array([0.1, -0.05, 0.2, 0.3, -0.2, 0.1])
    expected = scenario.T_wc_initial
    from vsplan.poses import exp_se3

    for _ in range(10):
        rig.move(v, scenario.servo.dt)
        expected = expected @ exp_se3(v * scenario.servo.dt)
        np.testing.assert_allclose(rig.pose().as_matrix(), expected.as_matrix(), atol=1e-9)
    assert data.time == pytest.approx(10 * scenario.servo.dt)


def test_skewed_camera_is_refused():
    scenario = dataclasses.replace(
        load_scenario("paper"), camera=Camera(512, 512, 1000.0, 1000.0, 256.0, 256.0, skew=2.0)
    )
    with pytest.raises(
        InputError,
        match=r"camera\.skew = 2\.0: expected 0: the MuJoCo renderer cannot show a skewed pixel grid",
    ):
        build_scene(scenario)


def test_both_sensors_lose_a_marker_at_the_same_place_by_the_border_rule():
    """Pan the camera so that the leftmost marker crosses the left border in 0.2 px steps: the
    rendered image (detector) and the analytic projection report it clipped, then not found, at
    the same steps (within one)."""
    scenario = load_scenario("paper")
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = FreeCameraRig(scene, data)
    T0 = scenario.T_wc_initial
    k = int(np.argmin(scenario.camera.project(scene.points_w, T0)[0][:, 0]))

    def left_edge(angle):  # u_min of marker k's image with the camera panned by `angle` about its y
        T = Pose(T0.R @ exp_so3([0.0, angle, 0.0]), T0.t)
        X_c = T.inverse().transform(scene.points_w)
        return sphere_image_bounds(scenario.camera, X_c, scene.marker_radius)[k, 0], T

    # the pan that puts the marker's left edge 3 px inside, by bisection
    lo, hi = 0.0, 0.5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if left_edge(mid)[0] > 3.0 else (lo, mid)
    step = 0.2 / scenario.camera.fx
    with SceneRenderer(scene) as renderer:
        render, projection = RenderSensor(scene, renderer, data), ProjectionSensor(scene, rig)
        reasons = {"render": [], "projection": []}
        for i in range(150):  # 30 px: from 3 px inside until the whole marker is out
            rig.place(left_edge(lo + i * step)[1])
            for name, sensor in (("render", render), ("projection", projection)):
                reasons[name].append(sensor.measure(dict.fromkeys(TIMED, 0.0)).missing[k])
    first = {
        name: {why: r.index(why) for why in ("clipped by the image border", "not found")}
        for name, r in reasons.items()
    }
    assert first["render"]["clipped by the image border"] > 5  # found at first
    for why in ("clipped by the image border", "not found"):
        assert abs(first["render"][why] - first["projection"][why]) <= 1, first


def test_eye_images_give_the_same_detections_in_windows_and_without_the_scenery():
    """Along the camera path of `straight` on `paper` (which ends when a marker is clipped by
    the border): the tracking detector's windows and the whole image agree on every frame, to
    the bit, and so do images rendered with and without the backdrop."""
    scenario = load_scenario("paper")
    path = [r.T_wc for r in run_episode(scenario, "straight", sensor="projection").steps]
    assert len(path) > 200
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = FreeCameraRig(scene, data)
    whole, tracking = MarkerDetector(scene.marker_rgb), TrackingDetector(MarkerDetector(scene.marker_rgb))
    lost = 0
    with SceneRenderer(scene) as renderer:
        for T_wc in path:
            rig.place(T_wc)
            with_board = renderer.eye(data)  # for people: with the backdrop
            renderer.draw_eye(data)  # the detector's frame, read whole and in windows
            image = renderer.read()
            assert (with_board != image).any(axis=2).mean() > 0.5  # the board fills the image
            expected = whole.detect(with_board)
            got = tracking.detect_from(renderer.read, scene.camera.width, scene.camera.height)
            for d in (got, whole.detect(image)):
                assert d.missing == expected.missing
                np.testing.assert_array_equal(d.uv, expected.uv)
            lost += not expected.all_found
    assert lost >= 1  # the marker clipped at the end
    assert tracking.full_searches <= lost + 2, (tracking.full_searches, lost)


def test_windows_drawn_alone_have_the_whole_frames_pixels_and_detections():
    """Along `straight` and `planned` on `paper`: each tracker window drawn through its part of the
    frustum, alone or with its neighbours in one draw, covers exactly the whole frame's pixels
    there (values within one grey level of shading), and the detector finds the same features in
    it; windows that need too many draws, or too large, are not drawn alone."""
    scenario = load_scenario("paper")
    path = [r.T_wc for r in run_episode(scenario, "straight", sensor="projection").steps][::5]
    path += [r.T_wc for r in run_episode(scenario, "planned", sensor="projection").steps][::10]
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = FreeCameraRig(scene, data)
    detector = MarkerDetector(scene.marker_rgb)
    tracking = TrackingDetector(MarkerDetector(scene.marker_rgb))
    w, h = scene.camera.width, scene.camera.height
    compared = grouped = 0
    with SceneRenderer(scene) as renderer:
        for T_wc in path:
            rig.place(T_wc)
            renderer.draw_eye(data)
            windows = tracking.windows(w, h)
            tracking.detect_from(renderer.read, w, h)
            if windows is None:
                continue
            got = renderer.eye_windows(data, windows)
            if got is None:
                continue
            alone, drawing, reading = got
            assert drawing > 0.0 and reading > 0.0
            renderer.draw_eye(data)
            whole = renderer.read(windows)
            for a, b in zip(alone, whole, strict=True):
                np.testing.assert_array_equal(a.max(axis=2) > 0, b.max(axis=2) > 0)
                assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
            d_alone = detector.detect_in(alone, windows, w, h)
            d_whole = detector.detect_in(whole, windows, w, h)
            assert (d_alone is None) == (d_whole is None)
            if d_whole is not None:
                np.testing.assert_array_equal(d_alone.uv, d_whole.uv)
                assert d_alone.missing == d_whole.missing
            compared += 1
            grouped += len(window_draws(windows.tolist(), WINDOW_BUFFER_PX)) < len(windows)
        assert compared >= 100 and grouped >= 30, (compared, grouped)
        apart = np.array(
            [[130 * (k % 4), 130 * (k // 4), 130 * (k % 4) + 5, 130 * (k // 4) + 5] for k in range(7)]
        )
        assert len(window_draws(apart.tolist(), WINDOW_BUFFER_PX)) == 7
        assert renderer.eye_windows(data, apart) is None  # seven draws
        u, v = np.round(tracking.last.uv[0]).astype(int)  # seven 5 px windows across a marker
        side_by_side = np.array([[u - 21 + 6 * k, v - 2, u - 16 + 6 * k, v + 3] for k in range(7)])
        assert len(window_draws(side_by_side.tolist(), WINDOW_BUFFER_PX)) == 1
        alone, _, _ = renderer.eye_windows(data, side_by_side)
        renderer.draw_eye(data)
        whole = renderer.read(side_by_side)
        assert sum(int((b.max(axis=2) > 0).sum()) for b in whole) > 20  # the marker is in them
        for a, b in zip(alone, whole, strict=True):
            np.testing.assert_array_equal(a.max(axis=2) > 0, b.max(axis=2) > 0)
            assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
        assert renderer.eye_windows(data, np.array([[0, 0, 200, 50]])) is None
        assert renderer.eye_windows(data, np.array([[0, 0, 0, 50]])) is None  # empty


def test_window_draws_groups_windows_whose_box_fits():
    """First fit, in order: a window joins the first group whose bounding box stays within the
    size, and each group's box is the bounding box of its windows."""
    boxes = [[0, 0, 10, 10], [200, 0, 210, 10], [100, 100, 128, 128], [60, 20, 70, 30], [250, 100, 260, 110]]
    assert window_draws(boxes, 128) == [([0, 0, 128, 128], [0, 2, 3]), ([200, 0, 260, 110], [1, 4])]
    boxes[4] = [250, 120, 260, 130]  # 130 px below the second window's top: a third draw
    assert window_draws(boxes, 128)[1:] == [([200, 0, 210, 10], [1]), ([250, 120, 260, 130], [4])]
    assert window_draws(boxes, 260) == [([0, 0, 260, 130], [0, 1, 2, 3, 4])]
