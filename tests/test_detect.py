import os
import subprocess
import sys

import numpy as np
import pytest

from vsplan.camera import Camera
from vsplan_sim.detect import (
    MarkerDetector,
    TrackingDetector,
    border_loss,
    ellipse_area_px,
    sphere_centre_uv,
    sphere_image_bounds,
    sphere_image_centre,
)
from vsplan_sim.scene import marker_colors

RGB = marker_colors(4)


def image_with(discs, size=(200, 300)):
    """A grey image with filled discs ``(k, u, v, r)`` of marker k's colour (0.7 bright, as rendered)."""
    image = np.full((*size, 3), 92, dtype=np.uint8)
    rows, cols = np.mgrid[: size[0], : size[1]]
    for k, u, v, r in discs:  # a pixel is inside when its centre is (OpenCV's pixel convention)
        image[(cols - u) ** 2 + (rows - v) ** 2 <= r * r] = np.round(0.7 * RGB[k]).astype(np.uint8)
    return image


def test_centroids_and_identities():
    discs = [(0, 50.3, 40.7, 8), (1, 240.0, 60.25, 9), (2, 120.5, 150.5, 10), (3, 200.2, 170.1, 8.5)]
    d = MarkerDetector(RGB).detect(image_with(discs))
    assert d.all_found
    for k, u, v, _ in discs:
        np.testing.assert_allclose(d.uv[k], [u, v], atol=0.1)
    assert d.area_px[2] == pytest.approx(np.pi * 100, rel=0.05)


@pytest.mark.parametrize(
    ("discs", "k", "reason"),
    [
        ([(0, 50, 40, 8), (1, 100, 60, 6), (2, 120, 150, 8)], 3, "not found"),
        (
            [(0, 4, 40, 8), (1, 100, 60, 6), (2, 120, 150, 8), (3, 200, 170, 5)],
            0,
            "clipped by the image border",
        ),
        ([(0, 50, 40, 8), (1, 62, 40, 6), (2, 120, 150, 8), (3, 200, 170, 5)], 0, "merged with point 1"),
        ([(0, 50, 40, 8), (1, 62, 40, 6), (2, 120, 150, 8), (3, 200, 170, 5)], 1, "merged with point 0"),
        (
            [(0, 50, 40, 8), (0, 90, 40, 8), (1, 100, 80, 6), (2, 120, 150, 8), (3, 200, 170, 5)],
            0,
            "split into 2 blobs",
        ),
    ],
)
def test_missing_markers_are_reported_not_guessed(discs, k, reason):
    d = MarkerDetector(RGB).detect(image_with(discs))
    assert d.missing[k] is not None and d.missing[k].startswith(reason)
    assert np.isnan(d.uv[k]).all() and not d.found[k]


def test_grey_and_dark_pixels_are_no_marker():
    image = image_with([])
    image[10:20, 10:20] = (30, 0, 0)  # too dark
    image[30:40, 30:40] = (150, 120, 120)  # not saturated
    d = MarkerDetector(RGB).detect(image)
    assert d.missing == ("not found",) * 4


def test_sphere_image_centre_round_trip():
    cam = Camera(512, 512, 1000.0, 1000.0, 256.0, 256.0)
    X_c = np.array([[0.3, -0.2, 0.8], [0.0, 0.0, 2.0]])
    uv = sphere_image_centre(cam, X_c, 0.05)
    # the ellipse centre lies outward of the projected centre, on the same ray from the principal point
    proj = cam.uv_from_xy(X_c[:, :2] / X_c[:, 2:])
    assert np.linalg.norm(uv[0] - [256, 256]) > np.linalg.norm(proj[0] - [256, 256])
    np.testing.assert_allclose(uv[1], proj[1])
    np.testing.assert_allclose(sphere_centre_uv(cam, uv, X_c[:, 2], 0.05), proj, atol=1e-12)


def test_sphere_image_bounds_match_the_projected_silhouette():
    """The analytic box against the extremes of many projected points of the sphere's surface."""
    cam = Camera(640, 480, 800.0, 760.0, 300.5, 250.25)
    rng = np.random.default_rng(3)
    centres = np.column_stack([rng.uniform(-0.4, 0.4, (5, 2)), rng.uniform(0.3, 2.0, 5)])
    radius = 0.05
    bounds = sphere_image_bounds(cam, centres, radius)
    directions = rng.normal(size=(400_000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for c, (u0, u1, v0, v1) in zip(centres, bounds, strict=True):
        surface = c + radius * directions
        uv = cam.uv_from_xy(surface[:, :2] / surface[:, 2:])
        extremes = [uv[:, 0].min(), uv[:, 0].max(), uv[:, 1].min(), uv[:, 1].max()]
        np.testing.assert_allclose([u0, u1, v0, v1], extremes, atol=0.02)
    # the centre of the box is the centre of the ellipse
    np.testing.assert_allclose(
        bounds.reshape(-1, 2, 2).mean(axis=2), sphere_image_centre(cam, centres, radius), atol=1e-9
    )
    assert np.isnan(sphere_image_bounds(cam, [[0.0, 0.0, 0.04]], radius)).all()  # the camera is inside


def test_ellipse_area_of_a_sphere_on_the_optical_axis_is_the_discs():
    """On the axis the image of a sphere of radius r at depth Z is a disc of radius
    f r / sqrt(Z^2 - r^2) [px] (the tangent cone's half angle is asin(r / Z))."""
    cam = Camera(640, 480, 800.0, 800.0, 320.0, 240.0)
    for r, Z in ((0.01, 2.0), (0.05, 0.3), (0.014, 15.0)):
        bounds = sphere_image_bounds(cam, np.array([[0.0, 0.0, Z]]), r)
        disc = np.pi * (800.0 * r) ** 2 / (Z * Z - r * r)
        np.testing.assert_allclose(ellipse_area_px(bounds), [disc], rtol=1e-9)


def test_border_rule():
    W, H = 100, 80
    boxes = [[10, 20, 10, 20], [-0.2, 5, 10, 20], [90, 99.0, 10, 20], [10, 20, 79.5, 85], [-9, -0.5, 10, 20],
             [np.nan] * 4]  # fmt: skip
    assert border_loss(boxes, W, H) == [
        None, "clipped by the image border", "clipped by the image border", "not found", "not found",
        "behind the camera",
    ]  # fmt: skip


def moving_discs(frames):
    """Frames of four discs with every event the loss rules know: disc 2 leaves through the
    border (clipped, not found) and comes back; discs 0 and 1 meet (merged), one hides the
    other (not found) and they part; a black bar splits disc 3, then a block hides part of it
    (it shrinks); and at frame 110 every disc jumps (a push)."""
    for k in range(frames):
        u2 = 280.0 + 3.0 * (np.clip(k - 20, 0, 10) - np.clip(k - 30, 0, 10))
        meet = 2.0 * np.clip(k - 45, 0, 30)
        discs = [(0, 100.0 + meet, 50.0), (1, 200.0 - meet, 50.5), (2, u2, 150.0)]
        discs.append((3, 150.3, 150.0 + 0.1 * k))
        jump = (-25.0, -18.0) if k >= 110 else (0.0, 0.0)
        image = image_with([(j, u + jump[0], v + jump[1], 7.0) for j, u, v in discs])
        u3, v3 = int(150.3 + jump[0]), int(150.0 + 0.1 * k + jump[1])
        if 85 <= k < 95:  # a bar through disc 3's centre
            image[v3 - 12 : v3 + 12, u3 - 1 : u3 + 2] = 0
        elif 95 <= k < 105:  # a block over its right part
            image[v3 - 12 : v3 + 12, u3 + 3 : u3 + 12] = 0
        yield image


def test_tracking_detector_gives_the_whole_image_answer_frame_by_frame():
    """The regions of interest decide most frames, and every frame's detection is exactly the
    whole image's: the same centroids to the bit and the same loss reasons."""
    whole, tracking = MarkerDetector(RGB), TrackingDetector(MarkerDetector(RGB))
    reasons = set()
    for image in moving_discs(130):
        expected, got = whole.detect(image), tracking.detect(image)
        assert got.missing == expected.missing
        np.testing.assert_array_equal(got.uv, expected.uv)
        np.testing.assert_array_equal(got.area_px, expected.area_px)
        reasons |= {m.split(" with")[0].split(" into")[0] for m in expected.missing if m}
    assert reasons == {"merged", "clipped by the image border", "not found", "split"}, reasons
    assert tracking.frames == 130
    assert tracking.full_searches < 0.5 * tracking.frames, tracking.full_searches


@pytest.mark.parametrize(("user", "expected"), [(None, 1), ("2", 2)])
def test_opencv_runs_on_one_thread_unless_the_user_chose(user, expected):
    """``opencv_one_thread`` (called by the loop's render sensor) leaves OpenCV one thread, or
    the number the user set in ``OPENCV_FOR_THREADS_NUM``."""
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FOR_THREADS_NUM"}
    if user is not None:
        env["OPENCV_FOR_THREADS_NUM"] = user
    code = "import cv2, vsplan_sim.detect; vsplan_sim.detect.opencv_one_thread(); print(cv2.getNumThreads())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert int(out.stdout) == expected
