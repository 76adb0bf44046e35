"""A camera rotation along a path through key rotations: the geodesic between neighbouring keys.

The paper keeps the straight path's rotation, one geodesic from the initial to the desired
rotation (:class:`vsplan.planning.straight.StraightPath`). With ``[planner] rotation = "adapt"`` the
planner may turn the camera at some waypoints (:mod:`vsplan.planning.adapt`); the rotation of the path is
then :class:`KeyedRotation`: keys ``R_k`` at progress ``sigma_k`` (the two ends and the turned
waypoints) and, between neighbouring keys, the geodesic ``R_k exp(lam log(R_k^T R_k+1))`` at the
fraction ``lam`` of the progress between them (spherical linear interpolation of key frames).

Both kinds answer the same five questions, which is all the planner, the dense check, the time
law and the closed loop ask of a rotation path (:data:`RotationPath`): the rotation at a
progress, camera-frame points for batches of (progress, centre, point), the angle turned between
two progresses (the rotation's arc length, an upper bound of the angle between the two poses),
the rate ``d theta / d sigma`` [rad per unit of progress] and where that rate may change.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.rotations import log_so3, skew

__all__ = ["KeyedRotation", "RotationPath"]

Array = NDArray[np.float64]


class RotationPath(Protocol):
    """What a path's rotation answers (:class:`KeyedRotation`,
    :class:`vsplan.planning.straight.StraightPath`)."""

    def rotation(self, sigma: ArrayLike) -> Array: ...
    def camera_points(self, sigma: Array, t: Array, points_w: Array) -> Array: ...
    def angle(self, sigma_a: ArrayLike, sigma_b: ArrayLike) -> Array: ...
    def rate(self, sigma: ArrayLike) -> Array: ...
    @property
    def knots(self) -> Array: ...


@dataclass(frozen=True, eq=False)
class KeyedRotation:
    """Rotations ``R_wc`` through keys ``R`` (K, 3, 3) at progress ``sigma`` (K,), strictly
    increasing from 0 to 1, geodesic between neighbours (see the module docstring)."""

    sigma: Array
    R: Array

    def __post_init__(self) -> None:
        s = np.asarray(self.sigma, dtype=float)
        if s.ndim != 1 or len(s) < 2 or s[0] != 0.0 or s[-1] != 1.0 or np.any(np.diff(s) <= 0.0):
            raise ValueError(f"key progresses must increase strictly from 0 to 1, got {s}")
        if np.shape(self.R) != (len(s), 3, 3):
            raise ValueError(f"expected {len(s)} key rotations (K, 3, 3), got shape {np.shape(self.R)}")

    @cached_property
    def _segments(self) -> tuple[Array, Array, Array]:
        """Per segment: its angle (K - 1,) [rad], its progress length (K - 1,) and the rows
        ``R_k [I, U, U^2]`` (K - 1, 3, 3, 3) with ``U`` the skew matrix of its unit axis."""
        R = np.asarray(self.R, dtype=float)
        w = np.array([log_so3(a.T @ b) for a, b in itertools.pairwise(R)])
        theta = np.linalg.norm(w, axis=1)
        U = skew(w / np.where(theta > 0.0, theta, 1.0)[:, None])
        rows = np.stack([R[:-1], R[:-1] @ U, R[:-1] @ U @ U], axis=1)
        return theta, np.diff(self.sigma), rows

    def _where(self, sigma: Array) -> tuple[Array, Array]:
        """The segment (P,) of each progress ``sigma`` (P,) (clipped to [0, 1]) and its angle
        there from the segment's first key (P,) [rad]."""
        s = np.clip(sigma, 0.0, 1.0)
        k = np.clip(np.searchsorted(self.sigma, s, side="right") - 1, 0, len(self.sigma) - 2)
        theta, length, _ = self._segments
        return k, theta[k] * (s - self.sigma[k]) / length[k]

    def rotation(self, sigma: ArrayLike) -> Array:
        """Camera rotations ``R_wc`` (..., 3, 3) at progress ``sigma`` (...)."""
        s = np.asarray(sigma, dtype=float)
        k, phi = self._where(s.reshape(-1))
        rows = self._segments[2][k]  # (P, 3, 3, 3)
        sin, vers = np.sin(phi)[:, None, None], (1.0 - np.cos(phi))[:, None, None]
        out = rows[:, 0] + sin * rows[:, 1] + vers * rows[:, 2]
        return out.reshape(*s.shape, 3, 3)

    def camera_points(self, sigma: Array, t: Array, points_w: Array) -> Array:
        """Camera-frame coordinates ``X_c = R(sigma)^T (M - t)`` (P, 3) [m] of P triples:
        progress ``sigma`` (P,), centres ``t`` (P, 3) [m] and world points ``M`` (P, 3) [m]."""
        R = self.rotation(np.asarray(sigma, dtype=float).reshape(-1))
        d = np.asarray(points_w, dtype=float) - np.asarray(t, dtype=float)
        return np.einsum("pji,pj->pi", R, d)

    @cached_property
    def _turned(self) -> Array:
        """The angle turned from progress 0 to each key (K,) [rad]."""
        return np.concatenate([[0.0], np.cumsum(self._segments[0])])

    def angle(self, sigma_a: ArrayLike, sigma_b: ArrayLike) -> Array:
        """The angle [rad] the rotation turns between progress ``sigma_a`` and ``sigma_b``."""
        return np.abs(self._arc(sigma_b) - self._arc(sigma_a))

    def _arc(self, sigma: ArrayLike) -> Array:
        s = np.asarray(sigma, dtype=float)
        k, phi = self._where(s.reshape(-1))
        return (self._turned[k] + phi).reshape(s.shape)

    @property
    def knots(self) -> Array:
        """The progresses (K,) where the rate may change: the keys."""
        return np.asarray(self.sigma, dtype=float)

    def rate(self, sigma: ArrayLike) -> Array:
        """``d theta / d sigma`` (...) [rad] at progress ``sigma`` (...) (a key: the segment after it)."""
        s = np.asarray(sigma, dtype=float)
        k, _ = self._where(s.reshape(-1))
        theta, length, _ = self._segments
        return (theta[k] / length[k]).reshape(s.shape)
