"""Rigid poses: SE(3) as a rotation and a translation, exp/log, the paper's pose vector.

Conventions:

- ``T_ab = Pose(R_ab, t_ab)`` maps coordinates in frame b to frame a:
  ``p_a = R_ab @ p_b + t_ab``; ``t_ab`` is the origin of b expressed in a [m].
- ``T_wc`` is the camera pose in the world; its translation is the camera centre in the world.
  The camera frame is x right, y down, z forward (OpenCV).
- Composition is ``T_ac = T_ab @ T_bc``; ``T_ab.inverse() == T_ba``.
- A twist is ``xi = [v, w]`` (linear [m], angular [rad]) in the body frame, and
  ``T @ exp_se3(xi)`` moves ``T`` by ``xi`` held constant over one unit of time.
- The paper's pose vector (section III) is ``P = [t, u*theta]`` of ``*T_i``, the current camera
  in the desired camera frame: ``t`` its position [m], ``u*theta`` its rotation vector [rad].
  ``P_* = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.rotations import exp_so3, geodesic, log_so3, skew

__all__ = [
    "Pose",
    "after_camera_motion",
    "exp_se3",
    "interpolate",
    "log_se3",
    "pose_from_vector",
    "pose_vector",
]

Array = NDArray[np.float64]


def _frozen(a: ArrayLike, shape: tuple[int, ...]) -> Array:
    """``a`` as a read-only float array of ``shape``: as it is when it already is one (a view of a
    read-only array cannot change), else a copy."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == shape and not a.flags.writeable:
        return a
    out = np.array(a, dtype=float)
    if out.shape != shape:
        raise ValueError(f"expected shape {shape}, got {out.shape}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform ``T_ab`` (see the module docstring). Arrays are read-only."""

    R: Array
    t: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "R", _frozen(self.R, (3, 3)))
        object.__setattr__(self, "t", _frozen(self.t, (3,)))

    @classmethod
    def _owned(cls, R: Array, t: Array) -> Pose:
        """A pose of arrays just computed here, (3, 3) and (3,) float, that nothing else holds:
        made read-only in place instead of copied (poses are made several times per frame)."""
        R.setflags(write=False)
        t.setflags(write=False)
        pose = object.__new__(cls)
        object.__setattr__(pose, "R", R)
        object.__setattr__(pose, "t", t)
        return pose

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_rotvec(cls, position: ArrayLike, rotvec: ArrayLike) -> Pose:
        return cls(exp_so3(rotvec), position)

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> Pose:
        T = np.asarray(T, dtype=float)
        return cls(T[:3, :3], T[:3, 3])

    @property
    def rotvec(self) -> Array:
        return log_so3(self.R)

    def as_matrix(self) -> Array:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T

    def inverse(self) -> Pose:
        return Pose._owned(self.R.T.copy(), -self.R.T @ self.t)

    def __matmul__(self, other: Pose) -> Pose:
        return Pose._owned(self.R @ other.R, self.R @ other.t + self.t)

    def transform(self, points: ArrayLike) -> Array:
        """``p_a`` for points ``p_b`` of shape (N, 3) (or (3,))."""
        return np.asarray(points, dtype=float) @ self.R.T + self.t

    def to_dict(self) -> dict[str, list[float]]:
        """``{"position": t, "rotvec": u*theta}``, the form used in plan and log files."""
        return {"position": self.t.tolist(), "rotvec": self.rotvec.tolist()}


def _sinc(x: float) -> float:
    """``sin(x) / x``, 1 at 0."""
    return math.sin(x) / x if abs(x) > 1e-4 else 1.0 - x * x / 6.0


def _series_coefficients(theta: float) -> tuple[float, float, float]:
    """``a = sin/theta``, ``b = (1-cos)/theta^2``, ``c = (theta-sin)/theta^3`` without 0/0
    (``b = sinc(theta/2)^2 / 2``, free of the cancellation in ``1 - cos``)."""
    a = _sinc(theta)
    b = 0.5 * _sinc(0.5 * theta) ** 2
    c = (1.0 - a) / theta**2 if theta > 1e-3 else 1.0 / 6.0 - theta**2 / 120.0
    return a, b, c


def _exp_rt(xi: ArrayLike) -> tuple[Array, Array]:
    """The rotation (3, 3) and translation (3,) of ``exp_se3(xi)``, written out on scalars (the
    tracker and pose estimation use it every frame, and numpy's per-call cost on 3 x 3 arrays
    was most of its time)."""
    vx, vy, vz, x, y, z = (float(c) for c in np.asarray(xi, dtype=float).reshape(6))
    a, b, c = _series_coefficients(math.sqrt(x * x + y * y + z * z))
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    # K = [w]x and K^2 = w w^T - |w|^2 I: the rotation I + a K + b K^2, and V = I + b K + c K^2
    R = [
        [1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
        [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
        [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)],
    ]
    V = [
        [1.0 - c * (yy + zz), c * xy - b * z, c * xz + b * y],
        [c * xy + b * z, 1.0 - c * (xx + zz), c * yz - b * x],
        [c * xz - b * y, c * yz + b * x, 1.0 - c * (xx + yy)],
    ]
    return np.array(R), np.array([row[0] * vx + row[1] * vy + row[2] * vz for row in V])


def exp_se3(xi: ArrayLike) -> Pose:
    """Exponential of a body twist ``xi = [v, w]`` (6,): the motion of a constant twist in 1 s
    (Rodrigues' formula for the rotation, as :func:`vsplan.rotations.exp_so3`)."""
    return Pose._owned(*_exp_rt(xi))


def after_camera_motion(T_co: Pose, xi: ArrayLike) -> Pose:
    """``exp_se3(xi).inverse() @ T_co``: the pose of an object in the camera after the camera
    has moved by the body twist ``xi`` (6,) [m, rad]."""
    R, t = _exp_rt(xi)
    return Pose._owned(R.T @ T_co.R, R.T @ (T_co.t - t))


def log_se3(T: Pose) -> Array:
    """Twist ``[v, w]`` (6,) with ``exp_se3(log_se3(T)) == T`` (rotation angle in [0, pi])."""
    w = log_so3(T.R)
    theta = float(np.linalg.norm(w))
    a, b, _ = _series_coefficients(theta)
    d = (1.0 - a / (2.0 * b)) / theta**2 if theta > 1e-3 else 1.0 / 12.0 + theta**2 / 720.0
    K = skew(w)
    V_inv = np.eye(3) - 0.5 * K + d * (K @ K)
    return np.concatenate([V_inv @ T.t, w])


def pose_vector(T_wc: Pose, T_wc_star: Pose) -> Array:
    """The paper's ``P = [*t, u*theta]`` (6,) of camera ``T_wc`` relative to ``T_wc_star``."""
    T_sc = T_wc_star.inverse() @ T_wc
    return np.concatenate([T_sc.t, T_sc.rotvec])


def pose_from_vector(P: ArrayLike, T_wc_star: Pose) -> Pose:
    """Inverse of :func:`pose_vector`: the camera pose in the world for ``P`` (6,)."""
    P = np.asarray(P, dtype=float)
    return T_wc_star @ Pose.from_rotvec(P[:3], P[3:])


def interpolate(T0: Pose, T1: Pose, s: float) -> Pose:
    """Pose at fraction ``s``: translation on the straight line, rotation on the geodesic."""
    return Pose(geodesic(T0.R, T1.R, s), (1.0 - s) * T0.t + s * T1.t)
