import numpy as np
import pytest

from vsplan.camera import Camera, camera_points
from vsplan.errors import InputError
from vsplan.poses import Pose
from vsplan.rotations import exp_so3

CAM = Camera(width=640, height=480, fx=800.0, fy=820.0, cx=320.0, cy=240.0, skew=3.0)


def test_projection_hand_computed():
    # Camera at (1, 2, 3), rotated 90 degrees about the world z: camera x = world y, camera y = -world x.
    R_wc = exp_so3([0.0, 0.0, np.pi / 2])
    T_wc = Pose(R_wc, [1.0, 2.0, 3.0])
    # world point = centre + 0.1 * camera x + 0.05 * camera y + 2 * camera z
    point_w = np.array([1.0, 2.0, 3.0]) + R_wc @ np.array([0.1, 0.05, 2.0])
    uv, Z = CAM.project(point_w[None], T_wc)
    # x = 0.05, y = 0.025: u = 800*0.05 + 3*0.025 + 320 = 360.075, v = 820*0.025 + 240 = 260.5
    np.testing.assert_allclose(uv, [[360.075, 260.5]], atol=1e-12)
    assert Z[0] == pytest.approx(2.0)


def test_K_matches_uv_from_xy_and_inverse():
    rng = np.random.default_rng(0)
    xy = rng.normal(size=(10, 2))
    uv = CAM.uv_from_xy(xy)
    np.testing.assert_allclose((CAM.K @ np.c_[xy, np.ones(10)].T).T[:, :2], uv, atol=1e-12)
    np.testing.assert_allclose(CAM.xy_from_uv(uv), xy, atol=1e-14)


def test_margin_definition_and_sign():
    uv = np.array(
        [[10.0, 200.0], [630.0, 100.0], [300.0, 5.0], [300.0, 470.0], [-3.0, 100.0], [320.0, 240.0]]
    )
    np.testing.assert_allclose(CAM.margin(uv), [10.0, 10.0, 5.0, 10.0, -3.0, 240.0])


def test_points_behind_the_camera_have_minus_infinite_margin():
    points = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    m = CAM.margins(points, Pose.identity())
    assert m[0] == pytest.approx(240.0) and m[1] == -np.inf


def test_batched_projection_equals_single():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(4, 3)) + np.array([0.0, 0.0, 5.0])
    R = exp_so3(rng.normal(size=(6, 3)) * 0.2)
    t = rng.normal(size=(6, 3)) * 0.1
    uv, Z = CAM.project_batch(points, R, t)
    for k in range(6):
        uv_k, Z_k = CAM.project(points, Pose(R[k], t[k]))
        np.testing.assert_allclose(uv[k], uv_k, atol=1e-12)
        np.testing.assert_allclose(Z[k], Z_k, atol=1e-15)


@pytest.mark.parametrize("n", [1, 4, 16])
def test_camera_points_are_each_poses_transform(n):
    """``camera_points`` (one matrix product for all poses) against ``Pose.inverse().transform``
    pose by pose: ``X_c = R^T (M - t)``, each coordinate a contiguous array."""
    rng = np.random.default_rng(n)
    points = rng.normal(size=(n, 3)) + np.array([0.0, 0.0, 5.0])
    R = exp_so3(rng.normal(size=(7, 3)))
    t = rng.normal(size=(7, 3))
    X = camera_points(points, R, t)
    assert X.shape == (7, n, 3) and X[..., 2].flags.c_contiguous
    for k in range(7):
        np.testing.assert_allclose(X[k], Pose(R[k], t[k]).inverse().transform(points), rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"fx": -1.0}, "camera.fx"),
        ({"fy": 0.0}, "camera.fy"),
        ({"width": 0}, "camera.width"),
        ({"cx": 700.0}, "camera.cx"),
        ({"cy": -1.0}, "camera.cy"),
        ({"skew": float("nan")}, "camera.skew"),
    ],
)
def test_invalid_camera_names_the_field(kwargs, field):
    args = {"width": 640, "height": 480, "fx": 800.0, "fy": 800.0, "cx": 320.0, "cy": 240.0} | kwargs
    with pytest.raises(InputError) as e:
        Camera(**args)
    assert e.value.field == field
    assert str(e.value).startswith(f"{field} = ")


def test_frustum_corners_project_to_the_image_corners_at_their_depth():
    cam = Camera(640, 480, 800.0, 760.0, 300.5, 250.25, skew=1.5)
    T_wc = Pose(exp_so3([0.3, -0.2, 1.1]), np.array([0.4, -1.0, 0.7]))
    uv, Z = cam.project(cam.frustum(T_wc, 0.35), T_wc)
    np.testing.assert_allclose(uv, [[0, 0], [640, 0], [640, 480], [0, 480]], atol=1e-9)
    np.testing.assert_allclose(Z, 0.35)
