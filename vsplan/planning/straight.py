"""The unconstrained potential-field planner of eq. (9)-(11).

With the parabolic potential ``V(P) = 1/2 ||P||^2`` on the paper's pose vector
``P = [*t, u*theta]`` (the camera relative to the desired one, see :mod:`vsplan.poses`), the
force is ``F = -P`` and eq. (10) becomes eq. (11):

    P_i = P_{i-1} - gamma * P_{i-1} / ||P_{i-1}||

Every step shortens ``P`` by ``gamma`` along the same direction (the last step is shortened to
end exactly at ``P_* = 0``), so ``P_i = (1 - sigma_i) P_0`` with the progress
``sigma_i = 1 - ||P_i|| / ||P_0||`` in [0, 1]: the camera centre moves on the straight line from
the initial to the desired position and the rotation on the geodesic, at the same rate.
``gamma`` is a step in the 6-vector ``P`` (metres and radians together, as in the paper), so a
path has ``ceil(||P_0|| / gamma) + 1`` waypoints counting both ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.errors import InputError
from vsplan.poses import Pose, pose_vector
from vsplan.rotations import skew
from vsplan.settings.limits import check_step_count

__all__ = ["StraightPath", "potential_field_steps"]

Array = NDArray[np.float64]


def potential_field_steps(P0: ArrayLike, gamma: float) -> Array:
    """The iterates of eq. (11) from ``P0`` (6,) to 0: shape (C + 1, 6), first ``P0``, last 0."""
    if not (np.isfinite(gamma) and gamma > 0.0):
        raise InputError("planner.step", gamma, "a positive step gamma")
    P = np.asarray(P0, dtype=float)
    check_step_count(float(np.linalg.norm(P)), gamma)
    out = [P]
    while (n := math.sqrt(float(P @ P))) > 0.0:
        P = np.zeros(6) if n <= gamma else P - (gamma / n) * P
        out.append(P)
    return np.array(out)


@dataclass(frozen=True, eq=False)
class StraightPath:
    """The straight-line path from ``T_wc_initial`` to ``T_wc_desired`` as a function of progress."""

    T_wc_initial: Pose
    T_wc_desired: Pose

    @cached_property
    def P0(self) -> Array:
        """The paper's ``P_0 = [*t_0, (u theta)_0]`` (6,)."""
        return pose_vector(self.T_wc_initial, self.T_wc_desired)

    def sigmas(self, gamma: float) -> Array:
        """Progress ``sigma_i`` of the waypoints of eq. (11), from 0 to exactly 1.

        Eq. (11) shortens ``P`` by ``gamma`` each step, so ``sigma_i = i gamma / ||P_0||`` for
        ``i < C = ceil(||P_0|| / gamma)`` and ``sigma_C = 1``: the iterates of
        :func:`potential_field_steps` in closed form (``tests/test_straight.py`` compares them)."""
        if not (np.isfinite(gamma) and gamma > 0.0):
            raise InputError("planner.step", gamma, "a positive step gamma")
        n0 = float(np.linalg.norm(self.P0))
        check_step_count(n0, gamma)
        if n0 == 0.0:
            return np.zeros(1)
        steps = max(math.ceil(n0 / gamma - 1e-12), 1)
        return np.append(np.arange(steps) * (gamma / n0), 1.0)

    @cached_property
    def _rodrigues(self) -> tuple[float, Array]:
        """The angle ``theta_0`` [rad] of ``(u theta)_0`` and the rows (3, 9) of
        ``R_* [I, K, K^2]`` (``K`` the skew matrix of the unit axis ``u``), flattened."""
        w0 = self.P0[3:]
        theta0 = float(np.linalg.norm(w0))
        K = skew(w0 / theta0) if theta0 > 0.0 else np.zeros((3, 3))
        R = self.T_wc_desired.R
        return theta0, np.stack([R, R @ K, R @ K @ K]).reshape(3, 9)

    def rotation(self, sigma: ArrayLike) -> Array:
        """Camera rotations ``R_wc`` (..., 3, 3) on the geodesic at progress ``sigma`` (...):
        ``R_* exp((1 - sigma) (u theta)_0)``, by Rodrigues' formula about the fixed axis ``u``,
        ``R_* (I + sin(theta) K + (1 - cos(theta)) K^2)``, one matrix product for the batch."""
        s = np.asarray(sigma, dtype=float)
        theta0, rows = self._rodrigues
        theta = (1.0 - s.reshape(-1)) * theta0
        W = np.stack([np.ones_like(theta), np.sin(theta), 1.0 - np.cos(theta)], axis=1)
        return (W @ rows).reshape(*s.shape, 3, 3)

    def camera_points(self, sigma: Array, t: Array, points_w: Array) -> Array:
        """Camera-frame coordinates ``X_c = R(sigma)^T (M - t)`` (P, 3) [m] of P triples: progress
        ``sigma`` (P,), camera centres ``t`` (P, 3) [m] and world points ``M`` (P, 3) [m].

        Without rotation matrices: ``R^T d = A^T d + sin(theta) B^T d + (1 - cos(theta)) C^T d``
        with ``A, B, C = R_* [I, K, K^2]`` (one matrix product for all P), computed with P as the
        inner axis; the result is a view of that layout."""
        theta0, rows = self._rodrigues
        ABC_T = rows.reshape(3, 3, 3).transpose(0, 2, 1).reshape(9, 3)  # [A^T; B^T; C^T]
        Y = ABC_T @ (np.asarray(points_w, dtype=float) - np.asarray(t, dtype=float)).T  # (9, P)
        theta = (1.0 - np.asarray(sigma, dtype=float)) * theta0
        X = Y[0:3] + np.sin(theta) * Y[3:6] + (1.0 - np.cos(theta)) * Y[6:9]
        return X.T

    def angle(self, sigma_a: ArrayLike, sigma_b: ArrayLike) -> Array:
        """The rotation angle [rad] between the poses at progress ``sigma_a`` and ``sigma_b``."""
        d = np.asarray(sigma_b, dtype=float) - np.asarray(sigma_a, dtype=float)
        return np.abs(d) * self._rodrigues[0]

    @property
    def knots(self) -> Array:
        """The progresses where the rotation rate may change: the ends only."""
        return np.array([0.0, 1.0])

    def rate(self, sigma: ArrayLike) -> Array:
        """``d theta / d sigma`` (...) [rad]: the geodesic turns at the constant rate ``theta_0``."""
        return np.full(np.shape(sigma), self._rodrigues[0])

    def position(self, sigma: ArrayLike) -> Array:
        """Camera centres (..., 3) [m] on the straight line at progress ``sigma`` (...)."""
        s = np.asarray(sigma, dtype=float)[..., None]
        return (1.0 - s) * self.T_wc_initial.t + s * self.T_wc_desired.t

    def pose(self, sigma: float) -> Pose:
        return Pose(self.rotation(sigma), self.position(sigma))
