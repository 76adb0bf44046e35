"""Separation: the images of two markers keep a gap between them, linearized about a path.

A marker is a sphere of radius ``r`` [m] about a target point (``r = 0``: a point feature). Its
image is close to an ellipse whose largest semi-axis, along the line from the principal point,
is ``rho = f r |X_c| / Z^2`` [px] (``f`` the larger focal length, ``X_c`` the centre in the
camera frame, ``Z`` its depth: the angular radius ``r / |X_c|`` seen ``1 / cos^2`` larger off
the axis). The gap between the images of markers ``a`` and ``b`` is

    g = |uv_a - uv_b| - rho_a - rho_b        [px]

(negative: they overlap, and a detector sees one blob). For a fixed rotation ``g`` is not linear
in the camera centre ``t`` (two depths divide), so the constraint ``g >= gap`` is linearized
about a position ``t0`` per rotation (a previous plan's centre at the same progress, see
:mod:`vsplan.planning.separation`): ``g(t0) + grad g(t0) . (t - t0) >= gap``, the row
``-grad g . t <= g(t0) - gap - grad g . t0``, scaled to unit norm as every row. Its
:meth:`SeparationConstraint.residual` is the exact one, ``(gap - g(t)) / |grad g(t0)|``, equal
to the row's at ``t0``; the dense check between waypoints then sees the true gap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.constraints.base import Constraint, LinearRows
from vsplan.linalg import interp_columns

__all__ = ["Separation", "SeparationConstraint", "image_radius", "marker_gaps"]

Array = NDArray[np.float64]


def marker_gaps(
    camera: Camera, M_a: Array, M_b: Array, radius_m: float, R_wc: Array, t: Array, gradient: bool = False
) -> tuple[Array, Array | None]:
    """The gaps ``g`` (..., P) [px] between the images of markers at ``M_a``, ``M_b`` (P, 3) [m]
    (radius ``radius_m``) seen from rotations ``R_wc`` (..., 3, 3) and centres ``t`` (..., 3)
    [m] (see the module docstring; points behind the camera give meaningless values, the depth
    rows keep them in front), and with ``gradient`` their gradients in ``t`` (..., P, 3) [px/m]."""
    R = np.asarray(R_wc, dtype=float)
    t = np.asarray(t, dtype=float)[..., None, :]
    X = [np.einsum("...pi,...ij->...pj", M - t, R) for M in (M_a, M_b)]  # X_c = R^T (M - t)
    parts = [_image(camera, X_c, radius_m, gradient) for X_c in X]
    (uv_a, rho_a, J_a, D_a), (uv_b, rho_b, J_b, D_b) = parts
    d = uv_a - uv_b
    dist = np.linalg.norm(d, axis=-1)
    g = dist - rho_a - rho_b
    if not gradient:
        return g, None
    n = d / np.maximum(dist, 1e-12)[..., None]
    grad_X = (n[..., None, :] @ (J_a - J_b))[..., 0, :] - D_a - D_b  # both X_c move alike with t
    return g, -np.einsum("...ij,...pj->...pi", R, grad_X)  # dX_c / dt = -R^T


def image_radius(camera: Camera, X: Array, radius_m: float) -> Array:
    """The largest semi-axis ``f r |X_c| / Z^2`` (...) [px] of the images of markers of radius
    ``radius_m`` at camera-frame ``X`` (..., 3) [m] (module docstring)."""
    return max(camera.fx, camera.fy) * radius_m * np.linalg.norm(X, axis=-1) / X[..., 2] ** 2


def _image(camera: Camera, X: Array, radius_m: float, gradient: bool) -> tuple[Array, Array, Array, Array]:
    """Pixels ``uv`` (..., 2), image radius ``rho`` (...) [px] of markers at camera-frame ``X``
    (..., 3), and with ``gradient`` their Jacobians in ``X``: (..., 2, 3) and (..., 3)."""
    c, f = camera, max(camera.fx, camera.fy)
    uv, _ = camera.project_camera(X)
    rho = image_radius(camera, X, radius_m)
    if not gradient:
        return uv, rho, np.zeros(0), np.zeros(0)
    x, y, Z = X[..., 0], X[..., 1], X[..., 2]
    norm = np.linalg.norm(X, axis=-1)
    J = np.zeros((*X.shape[:-1], 2, 3))
    J[..., 0, 0], J[..., 0, 1], J[..., 0, 2] = c.fx / Z, c.skew / Z, -(c.fx * x + c.skew * y) / Z**2
    J[..., 1, 1], J[..., 1, 2] = c.fy / Z, -c.fy * y / Z**2
    D = f * radius_m * X / (np.maximum(norm, 1e-12) * Z**2)[..., None]
    D[..., 2] -= 2.0 * rho / Z
    return uv, rho, J, D


@dataclass(frozen=True, eq=False)
class SeparationConstraint(Constraint):
    """The images of the markers at ``M_a[p]`` and ``M_b[p]`` (P, 3) [m] (radius ``radius_m``)
    at least ``gap_px[p]`` (P,) apart, linearized about the centres ``t0`` (..., 3) [m], one per
    rotation given to :meth:`rows` (see the module docstring)."""

    camera: Camera
    M_a: Array
    M_b: Array
    radius_m: float
    gap_px: Array
    t0: Array
    group: str = "separation"

    def _linear(self, R_wc: Array) -> tuple[Array, Array, Array]:
        """The gaps at ``t0`` (..., P), their gradients (..., P, 3) and the gradients' norms."""
        g, grad = self.gaps(R_wc, self.t0, gradient=True)
        return g, grad, np.maximum(np.linalg.norm(grad, axis=-1), 1e-12)

    def gaps(self, R_wc: Array, t: Array, gradient: bool = False) -> tuple[Array, Array | None]:
        """:func:`marker_gaps` of the constraint's pairs."""
        return marker_gaps(self.camera, self.M_a, self.M_b, self.radius_m, R_wc, t, gradient)

    def rows(self, R_wc: Array) -> LinearRows:
        g, grad, norm = self._linear(R_wc)
        G = -grad / norm[..., None]
        h = (g - self.gap_px - (grad * self.t0[..., None, :]).sum(axis=-1)) / norm
        return LinearRows(G, h)

    def residual(self, R_wc: Array, t: Array) -> Array:
        """The exact ``(gap - g(t)) / |grad g(t0)|`` (..., P) [m] (the rows' at ``t0``)."""
        _, _, norm = self._linear(R_wc)
        g, _ = self.gaps(R_wc, t)
        return (self.gap_px - g) / norm


@dataclass(frozen=True, eq=False)
class Separation:
    """Pairs of markers ``M_a``, ``M_b`` (P, 3) [m] kept ``gap_px`` (P,) apart, linearized about
    the path through the centres ``t0`` (K, 3) [m] at progress ``sigma`` (K,)."""

    M_a: Array
    M_b: Array
    gap_px: Array
    sigma: Array
    t0: Array

    def constraint(self, camera: Camera, radius_m: float, sigma: Array) -> SeparationConstraint:
        """The constraint at progress ``sigma`` (...): linearized at the path's centres there."""
        t0 = interp_columns(sigma, self.sigma, self.t0)
        return SeparationConstraint(camera, self.M_a, self.M_b, radius_m, self.gap_px, t0)
