"""AprilTag targets: the convention of the corners, the scenario table, the texture, detection and
its accuracy in rendered images, and episodes with a tag (plan, run, teach)."""

import json
import tomllib
from importlib import resources

import cv2
import mujoco
import numpy as np
import pytest

from vsplan.camera import Camera
from vsplan.errors import InputError
from vsplan.poses import Pose
from vsplan.rotations import exp_so3, rotation_angle
from vsplan.scenario import load_scenario, scenario_from_dict, scenario_to_toml
from vsplan.target import TAG_FAMILIES, AprilTag
from vsplan_sim.apriltag import TagDetector, quad_area, refine_corners, tag_image
from vsplan_sim.episode import summary
from vsplan_sim.record import record_episode
from vsplan_sim.rigs import make_rig
from vsplan_sim.scene import build_scene
from vsplan_sim.sensors import ProjectionSensor
from vsplan_sim.snapshot import render_view, write_png
from vsplan_sim.tag_study import corner_errors, random_views, tag_scenario
from vsplan_sim.teach import load_scenario as teach_load

TAG = AprilTag("36h11", 7, 0.16)
CAMERA = Camera(512, 512, 800.0, 800.0, 256.0, 256.0)
TAG_TABLE = {"family": "36h11", "id": 7, "size_m": 0.2}


def test_families_are_opencvs():
    for name, family in TAG_FAMILIES.items():
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, f"DICT_APRILTAG_{name}"))
        assert d.markerSize == family.bits and len(d.bytesList) == family.count, name


def test_corners_follow_opencvs_ippe_square_convention():
    """solvePnP with SOLVEPNP_IPPE_SQUARE (which fixes the corners' order and object
    coordinates) recovers the pose from the corners' projections; a 90 degree turn of the
    order does not."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        R = exp_so3(rng.normal(scale=0.3, size=3))
        T_co = Pose(R, np.array([0.05, -0.03, 1.0]) + rng.normal(scale=0.05, size=3))
        uv, _ = CAMERA.project(TAG.corners_o(), T_co.inverse())
        ok, rvec, tvec = cv2.solvePnP(TAG.corners_o(), uv, CAMERA.K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        assert ok and np.allclose(tvec.ravel(), T_co.t, atol=1e-6)
        assert rotation_angle(cv2.Rodrigues(rvec)[0].T @ T_co.R) < 1e-6
        ok, rvec, tvec = cv2.solvePnP(TAG.corners_o(), np.roll(uv, 1, axis=0), CAMERA.K, None,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)  # fmt: skip
        assert rotation_angle(cv2.Rodrigues(rvec)[0].T @ T_co.R) > 1.0
    h = TAG.size_m / 2
    assert np.array_equal(TAG.corners_o(), [[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    assert TAG.plate_size_m == pytest.approx(0.16 * 10 / 8)


def test_the_texture_is_opencvs_tag_in_a_white_border():
    image = tag_image(TAG, 10)
    assert image.shape == (100, 100)
    assert (image[:10] == 255).all() and (image[:, -10:] == 255).all()  # the white border cell
    assert (image[10:20, 10:90] == 0).all()  # the black border cell
    corners, ids, _ = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    ).detectMarkers(np.pad(image, 20, constant_values=255))
    assert ids.ravel().tolist() == [7]
    # the first corner is the printed tag's top-left one: at the black square's top-left
    assert np.allclose(corners[0][0, 0], [30, 30], atol=1.5)


def tag_data(**target):
    return {
        "camera": {"width": 512, "height": 512, "fx": 800.0, "fy": 800.0, "cx": 256.0, "cy": 256.0},
        "target": {"apriltag": TAG_TABLE, "position": [0.0, 0.0, 0.0], **target},
        "initial": {"position": [0.0, 0.0, 1.0], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]},
        "desired": {"position": [0.1, 0.0, 1.2], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]},
    }  # fmt: skip


def test_a_tag_scenario_has_the_corners_as_points_and_writes_back():
    s = scenario_from_dict(tag_data(), name="t", source="t")
    assert s.apriltag == AprilTag("36h11", 7, 0.2)
    assert np.array_equal(s.target_points, s.apriltag.corners_o())
    assert s.marker_radius_m == 0.0
    text = scenario_to_toml(tag_data())
    assert 'apriltag = {family = "36h11", id = 7, size_m = 0.2}' in text
    again = scenario_from_dict(tomllib.loads(text), name="t", source="t")
    assert again.apriltag == s.apriltag


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"points": [[0, 0, 0]] * 4},
            r"target\.points = 'both points and apriltag': expected exactly one of",
        ),
        (
            {"apriltag": {"family": "36h12", "id": 1, "size_m": 0.2}},
            r"target\.apriltag\.family = '36h12': expected one of 16h5",
        ),
        (
            {"apriltag": {"family": "16h5", "id": 30, "size_m": 0.2}},
            r"target\.apriltag\.id = 30: expected a tag id of family 16h5: an integer 0 \.\. 29",
        ),
        (
            {"apriltag": {"id": -1, "size_m": 0.2}},
            r"target\.apriltag\.id = -1: expected a tag id of family 36h11",
        ),
        (
            {"apriltag": {"id": 1, "size_m": 0.0}},
            r"target\.apriltag\.size_m = 0\.0: expected a positive number \[m\]",
        ),
        ({"apriltag": {"id": 1}}, r"target\.apriltag\.size_m is missing"),
        (
            {"apriltag": {"id": 1, "size_m": 0.2, "side": 1}},
            r"target\.apriltag\.side = 1: expected a known key",
        ),
        (
            {"rotvec": [np.pi, 0.0, 0.0]},
            r"initial\.position = \[0\.0, 0\.0, 1\.0\]: expected a camera in front of the AprilTag",
        ),
    ],
)
def test_bad_tag_tables_are_named(change, message):
    data = tag_data(**change)
    if "apriltag" in change:
        data["target"]["apriltag"] = change["apriltag"]
    with pytest.raises(InputError, match=message):
        scenario_from_dict(data, name="t", source="t")


def test_no_points_and_no_tag_is_named():
    data = tag_data()
    del data["target"]["apriltag"]
    with pytest.raises(InputError, match=r"target\.points is missing: expected exactly one of points"):
        scenario_from_dict(data, name="t", source="t")


def test_a_marker_radius_with_a_tag_is_refused():
    with pytest.raises(
        InputError, match=r"sensor\.marker_radius_m = 0\.01: expected no marker radius: the target is a tag"
    ):
        scenario_from_dict({**tag_data(), "sensor": {"marker_radius_m": 0.01}}, name="t", source="t")


def _coverage(x, y, quad, blur_px):
    """How much of a convex quadrilateral ``quad`` (4, 2) [px] an imaging system that blurs by
    ``blur_px`` sees at ``(x, y)``: the product over its edges of a sigmoid of the distance inside
    the edge (0.5 on the edge; each edge's profile is odd about it)."""
    c = np.asarray(quad, dtype=float)
    (ax, ay), (bx, by) = c[1] - c[0], c[2] - c[0]
    area = ax * by - ay * bx
    out = np.ones_like(x)
    for a, b in zip(c, np.roll(c, -1, axis=0), strict=True):
        side = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
        inside = np.sign(area) * side / np.hypot(*(b - a))
        out = out * 0.5 * (1.0 + np.tanh(0.85 * inside / blur_px))
    return out


def synthetic_tag(corners, size=320, blur_px=0.7):
    """An image (size x size) of a black square (20) with corners ``corners`` (4, 2) [px], a
    white (200) cell inside it as a tag's code has, on a white plate one cell wider, on black,
    seen through a blur of ``blur_px`` and sampled at the pixel centres (OpenCV's convention:
    pixel (i, j) at (j, i))."""
    c = np.asarray(corners, dtype=float)
    centre = c.mean(axis=0)
    y, x = np.mgrid[0:size, 0:size].astype(float)
    inner = centre + 0.5 * (c - centre)
    cell = np.array([inner[0], centre, inner[2], inner[3]])
    value = 200.0 * _coverage(x, y, centre + 1.25 * (c - centre), blur_px)
    value += 180.0 * (_coverage(x, y, cell, blur_px) - _coverage(x, y, c, blur_px))
    return np.round(value).astype(np.uint8)


def test_refined_corners_are_exact_on_a_drawn_square():
    """On an image of known corners blurred by 0.7 px, the edge fit finds them to a few
    hundredths of a pixel from a start half a cell (10 px) inside, where ArUco's can be."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        centre = rng.uniform(140, 180, 2)
        R = cv2.getRotationMatrix2D((0, 0), rng.uniform(0, 90), 1.0)[:, :2]
        square = np.array([[-80, -80], [80, -80], [80, 80], [-80, 80]]) * rng.uniform(0.8, 1.1, (4, 2))
        corners = centre + square @ R.T
        image = synthetic_tag(corners)
        start = corners + 10.0 * (corners.mean(axis=0) - corners) / 113.0
        refined = refine_corners(image, start, 8)
        assert np.linalg.norm(refined - corners, axis=1).max() < 0.05


def test_rendered_corners_are_found_to_a_tenth_of_a_pixel():
    """30 random views of a rendered tag, 40 to 350 px wide, up to 60 deg off its normal: every
    tag found, corners within 0.1 px on average and 0.5 px at most of their projection (the
    study in scripts/bench_apriltag.py: 100 views)."""
    scenario = tag_scenario(CAMERA, TAG)
    views = random_views(scenario, 30, np.random.default_rng(5), (0.35, 2.5))
    result = corner_errors(scenario, views)
    assert result.found.all()
    assert result.error_px.mean() <= 0.1 and result.error_px.max() <= 0.5
    assert result.side_px.min() < 60 and result.side_px.max() > 150  # small and large tags were seen


def test_a_hidden_or_other_tag_is_not_found_and_never_guessed():
    detector = TagDetector(TAG)
    blank = np.full((200, 200, 3), 128, dtype=np.uint8)
    d = detector.detect(blank)
    assert not d.found.any() and np.isnan(d.uv).all()
    assert d.missing == ("tag 36h11 id 7 not found",) * 4
    other = np.pad(tag_image(AprilTag("36h11", 8, 0.16), 10), 30, constant_values=0)
    assert not TagDetector(TAG).detect(cv2.cvtColor(other, cv2.COLOR_GRAY2RGB)).found.any()
    mine = np.pad(tag_image(TAG, 10), 30, constant_values=0)
    d = TagDetector(TAG).detect(cv2.cvtColor(mine, cv2.COLOR_GRAY2RGB))
    assert d.all_found and quad_area(d.uv) == pytest.approx(80.0**2, rel=0.02)
    twice = np.hstack([mine, mine])
    d = TagDetector(TAG).detect(cv2.cvtColor(twice, cv2.COLOR_GRAY2RGB))
    assert d.missing[0] == "tag 36h11 id 7 seen 2 times"


def test_the_projection_sensor_loses_the_tag_whole():
    scenario = scenario_from_dict(tag_data(), name="t", source="t")
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    sensor = ProjectionSensor(scene, rig)
    timings = {"detect": 0.0}
    rig.place(scenario.T_wc_initial)
    assert sensor.measure(timings).all_found
    rig.place(scenario.T_wc_initial @ Pose(exp_so3(np.array([0.0, 0.31, 0.0])), np.zeros(3)))
    uv, _ = scenario.camera.project(scenario.target_points_world, rig.pose())
    inside = (uv >= 0).all(axis=1) & (uv <= 511).all(axis=1)
    assert inside.any() and not inside.all()  # some corners still in the image ...
    d = sensor.measure(timings)
    assert not d.found.any()  # ... and all lost
    assert d.missing[0].startswith("tag 36h11 id 7 not found: a corner")


@pytest.fixture(scope="module")
def tag_episode(tmp_path_factory):
    log = tmp_path_factory.mktemp("tag") / "log.json"
    result = record_episode(load_scenario("apriltag"), "planned", log=log)
    return result, json.loads(log.read_text())


def test_planned_with_a_tag_converges_and_keeps_every_corner_inside(tag_episode):
    """The built-in `apriltag`: rendered, the tag detected with ArUco, planned and servoed; the
    straight path would lose a corner (test_cli's plan figures), this keeps all four."""
    result, log = tag_episode
    s = summary(result)
    assert s["status"] == "converged"
    assert s["min_margin_px"]["true"] >= 20.0
    assert s["final_position_error_m"] < 0.005
    detected = np.array([r.uv_detected for r in result.steps])
    true = np.array([r.uv_true for r in result.steps])
    error = np.linalg.norm(detected - true, axis=-1)
    assert error.mean() < 0.1 and error.max() < 0.5
    scenario = load_scenario("apriltag")
    assert np.allclose(log["target_points_world"], scenario.target_points_world)


def test_views_taught_from_tag_images(tmp_path):
    """`apriltag` with both views given as the images `vsplan snapshot` writes: the poses
    estimated from the tag's corners are the scenario's to a fraction of a mm and mrad."""
    scenario = load_scenario("apriltag")
    for view in ("initial", "desired"):
        write_png(tmp_path / f"{view}.png", render_view(scenario, view))
    text = (resources.files("vsplan.scenarios") / "apriltag.toml").read_text()
    head, _, _ = text.partition("[initial]")
    _, _, tail = text.partition("[constraints]")
    path = tmp_path / "taught.toml"
    views = '[initial]\nimage = "initial.png"\n\n[desired]\nimage = "desired.png"\n\n'
    path.write_text(f"{head}{views}[constraints]{tail}")
    taught = teach_load(path)
    for view, mm, mrad in (("initial", 0.5, 0.2), ("desired", 1.5, 1.0)):  # measured 0.08/0.01, 0.32/0.27
        true, estimated = getattr(scenario, f"T_wc_{view}"), getattr(taught, f"T_wc_{view}")
        assert np.linalg.norm(estimated.t - true.t) < mm * 1e-3, view
        assert rotation_angle(true.R.T @ estimated.R) < mrad * 1e-3, view
        assert np.linalg.norm(estimated.t - true.t) > 1e-7  # estimated, not copied


def test_the_tracker_window_gives_the_whole_images_corners():
    """Along `apriltag`'s planned path (60 rendered frames, then a jump back to the start): the
    corners found in the tracker's window are those of the whole image to 0.01 px (ArUco's start
    differs a little in a crop, the edge fit does not), and the whole image is searched only at
    the first frame and after the jump, where the window no longer holds the tag."""
    from vsplan.planning.uncertainty import plan_scenario
    from vsplan_sim.detect import window_pixels
    from vsplan_sim.render import SceneRenderer

    scenario = load_scenario("apriltag")
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    R, t = plan_scenario(scenario).poses(np.linspace(0.0, 1.0, 60))
    poses = [Pose(R[k], t[k]) for k in range(60)] + [scenario.T_wc_initial]
    tracker, whole = TagDetector(scenario.apriltag), TagDetector(scenario.apriltag)
    searches = []
    with SceneRenderer(scene) as renderer:
        for T_wc in poses:
            rig.place(T_wc)
            renderer.draw_eye(data)
            image = renderer.read()
            before = tracker.full_searches
            tracked = tracker.detect_from(
                lambda w, image=image: image if w is None else window_pixels(image, w), 512, 512
            )
            searches.append(tracker.full_searches - before)
            expected = whole.detect(image)
            assert tracked.all_found and expected.all_found
            assert np.abs(tracked.uv - expected.uv).max() < 0.01
    assert searches[0] == 1 and searches[-1] == 1  # the first frame, and the jump
    assert sum(searches[1:-1]) == 0  # the window decided in every frame in between
