from dataclasses import dataclass

import numpy as np
import pytest
from reference import random_rotation

from vsplan.camera import Camera
from vsplan.constraints import (
    Constraint,
    DepthConstraint,
    LinearRows,
    PointConstraint,
    VisibilityConstraint,
    WorkspaceConstraint,
    stack_residuals,
    stack_rows,
)
from vsplan.poses import Pose

CAM = Camera(width=512, height=400, fx=900.0, fy=950.0, cx=250.0, cy=210.0, skew=2.0)
M_U, M_V = 20.0, 15.0


def _scene(rng):
    R = random_rotation(rng)
    points = rng.uniform(-0.3, 0.3, size=(4, 3))
    t = points.mean(axis=0) - R[:, 2] * rng.uniform(0.5, 3.0) + rng.normal(size=3) * 0.3
    return R, points, t


def test_visibility_rows_hold_exactly_when_the_margins_hold():
    rng = np.random.default_rng(0)
    agree = 0
    for _ in range(500):
        R, points, t = _scene(rng)
        c = VisibilityConstraint(CAM, points, M_U, M_V)
        r = c.rows(R).residual(t).reshape(4, len(points))  # border-major
        uv, Z = CAM.project(points, Pose(R, t))
        if np.any(Z <= 0):
            continue
        slack = np.stack(
            [uv[:, 0] - M_U, CAM.width - M_U - uv[:, 0], uv[:, 1] - M_V, CAM.height - M_V - uv[:, 1]]
        )
        # each row is satisfied iff the pixel is on the right side of its border line
        assert np.array_equal(r <= 0, slack >= 0) or np.min(np.abs(slack)) < 1e-9
        agree += 1
    assert agree > 300


def test_visibility_row_is_zero_on_the_margin_line():
    # place a point exactly where u = M_U and check the residual of its row vanishes
    R, t = np.eye(3), np.zeros(3)
    xy = CAM.xy_from_uv(np.array([M_U, 100.0]))
    point = np.array([xy[0] * 2.0, xy[1] * 2.0, 2.0])
    rows = VisibilityConstraint(CAM, point[None], M_U, M_V).rows(R)
    assert rows.residual(t)[0] == pytest.approx(0.0, abs=1e-15)
    # rows have unit norm: moving the camera by d along the row normal changes the residual by d
    np.testing.assert_allclose(np.linalg.norm(rows.G, axis=1), 1.0)
    assert rows.residual(t + 1e-3 * rows.G[0])[0] == pytest.approx(1e-3, rel=1e-12)


def test_depth_rows():
    rng = np.random.default_rng(1)
    R, points, t = _scene(rng)
    rows = DepthConstraint(points, 0.1).rows(R)
    _, Z = CAM.project(points, Pose(R, t))
    np.testing.assert_allclose(rows.residual(t), 0.1 - Z, atol=1e-14)


def test_workspace_rows():
    rows = WorkspaceConstraint(np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 3.0])).rows(np.eye(3))
    assert rows.residual([0.0, 0.0, 1.0]).max() < 0
    assert rows.residual([0.0, 2.5, 1.0]).max() == pytest.approx(0.5)
    assert rows.residual([0.0, 0.0, -0.25]).max() == pytest.approx(0.25)


def test_rows_are_batched_over_rotations():
    rng = np.random.default_rng(2)
    R = np.stack([random_rotation(rng) for _ in range(7)])
    points = rng.normal(size=(5, 3))
    cs = [
        VisibilityConstraint(CAM, points, M_U, M_V),
        DepthConstraint(points, 0.05),
        WorkspaceConstraint(-np.ones(3), np.ones(3)),
    ]
    batch = stack_rows(cs, R)
    assert batch.G.shape == (7, 4 * 5 + 5 + 6, 3)
    for k in range(7):
        single = stack_rows(cs, R[k])
        np.testing.assert_allclose(batch.G[k], single.G, atol=1e-15)
        np.testing.assert_allclose(batch.h[k], single.h, atol=1e-15)
    # the residuals computed without the rows are those of the rows
    t = rng.normal(size=(7, 3))
    np.testing.assert_allclose(stack_residuals(cs, R, t), batch.residual(t), atol=1e-12)
    margins = VisibilityConstraint(CAM, points, np.linspace(5.0, 40.0, 7), np.linspace(40.0, 5.0, 7))
    np.testing.assert_allclose(margins.residual(R, t), margins.rows(R).residual(t), atol=1e-12)
    depth = DepthConstraint(points, 0.05)
    X_c = (points - t[:, None, :]) @ R  # R^T (M - t), point by point
    np.testing.assert_allclose(depth.residual_camera(X_c), depth.rows(R).residual(t), atol=1e-12)
    for k in range(7):  # margins per rotation: row k is that of a constraint with margin k
        one = VisibilityConstraint(CAM, points, margins.margin_u[k], margins.margin_v[k])
        np.testing.assert_allclose(margins.rows(R).h[k], one.rows(R[k]).h, atol=1e-12)
    # point_normals: row b of any point M is g_b . (t - M) + c_b
    for c in (margins, depth):
        g, c0 = c.point_normals(R)  # (7, q, 3), (7, q)
        own = np.einsum("kqi,kni->kqn", g, t[:, None, :] - points) + c0[..., None]
        np.testing.assert_allclose(own.reshape(7, -1), c.residual(R, t), atol=1e-12)


def test_binding_rows_have_the_same_feasible_set_in_five_rows():
    """For a fixed rotation the rows of one border share a normal: the tightest point's row is
    the border's, whatever the number of points. Against the full rows, at random positions."""
    rng = np.random.default_rng(4)
    for n in (4, 9, 256):
        R = np.stack([random_rotation(rng) for _ in range(6)])
        points = rng.uniform(-0.3, 0.3, size=(n, 3))
        cs = [VisibilityConstraint(CAM, points, M_U, M_V), DepthConstraint(points, 0.05)]
        full, binding = stack_rows(cs, R), stack_rows(cs, R, binding=True)
        assert full.G.shape == (6, 5 * n, 3) and binding.G.shape == (6, 5, 3)
        for _ in range(50):
            t = points.mean(axis=0) - 2.0 * R[:, :, 2] + rng.normal(size=(6, 3))
            r = full.residual(t)
            borders = r[:, : 4 * n].reshape(6, 4, n).max(axis=-1)
            per_border = np.concatenate([borders, r[:, 4 * n :].max(axis=-1)[:, None]], axis=1)
            np.testing.assert_allclose(binding.residual(t), per_border, atol=1e-12)


@dataclass(frozen=True, eq=False)
class _Plane(Constraint):
    """A constraint of one kind the library does not have: the camera centre below a plane
    ``n . t <= d`` tilted with the camera (its normal the optical axis), written with ``rows`` alone."""

    d: float
    group: str = "plane"

    def rows(self, R_wc):
        n = np.asarray(R_wc)[..., None, :, 2]
        return LinearRows(n, np.full(n.shape[:-1], self.d))


def test_a_constraint_with_rows_alone_gets_residuals_binding_rows_and_batches_from_the_base():
    rng = np.random.default_rng(4)
    R = np.stack([random_rotation(rng) for _ in range(5)])
    t = rng.normal(size=(5, 3))
    plane = _Plane(0.3)
    expected = np.einsum("ki,ki->k", R[:, :, 2], t)[:, None] - 0.3  # n . t - d, by hand
    np.testing.assert_allclose(plane.residual(R, t), expected, atol=1e-14)
    np.testing.assert_allclose(stack_residuals([plane], R, t), expected, atol=1e-14)
    assert plane.binding_rows(R[0]).G.shape == (1, 3) and plane.at(np.arange(2)) is plane
    assert not plane.rotation_free and not isinstance(plane, PointConstraint)
    with pytest.raises(TypeError):  # rows is the one method a constraint must write
        type("NoRows", (Constraint,), {"group": "none"})()


def test_visibility_at_progress_indices_takes_those_margins_and_point_constraints_say_so():
    points = np.array([[0.0, 0.0, 2.0], [0.1, 0.05, 2.2]])
    margins = np.array([10.0, 20.0, 30.0])
    c = VisibilityConstraint(CAM, points, margins, margins + 1.0)
    picked = c.at(np.array([2, 0]))
    assert picked.margin_u.tolist() == [30.0, 10.0] and picked.margin_v.tolist() == [31.0, 11.0]
    fixed = VisibilityConstraint(CAM, points, M_U, M_V)
    assert fixed.at(np.array([1])) is fixed
    assert isinstance(c, PointConstraint) and c.rows_per_point == 4
    assert isinstance(DepthConstraint(points, 0.1), PointConstraint) and DepthConstraint.rows_per_point == 1
    assert WorkspaceConstraint(np.zeros(3), np.ones(3)).rotation_free
