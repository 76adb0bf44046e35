"""Rotations: SO(3) exponential and logarithm, Euler angles, quaternions, look-at, geodesics.

Conventions (used everywhere in vsplan):

- A rotation is a 3x3 orthonormal matrix ``R`` with det +1 acting on column vectors.
  ``R_ab`` maps coordinates in frame b to coordinates in frame a: ``p_a = R_ab @ p_b``.
- A rotation vector ``rotvec = u * theta`` (the paper's ``u theta``) has unit axis ``u`` and
  angle ``theta`` in [0, pi] [rad]; ``exp_so3(rotvec)`` is the rotation by ``theta`` about ``u``
  (right-hand rule).
- ``rpy = [roll, pitch, yaw]`` [rad] means ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
- Quaternions are ``[w, x, y, z]`` (MuJoCo's order), ``w >= 0`` on output.

All functions are exact (closed forms with series expansions where a closed form divides by a
vanishing angle), including at ``theta`` near 0 and near pi.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "exp_so3",
    "from_quat_wxyz",
    "from_rpy",
    "geodesic",
    "log_so3",
    "look_at",
    "rotation_angle",
    "skew",
    "to_quat_wxyz",
    "vee",
]

Array = NDArray[np.float64]


def skew(w: ArrayLike) -> Array:
    """The matrix ``[w]x`` with ``[w]x @ v == cross(w, v)``; ``w`` has shape (..., 3)."""
    w = np.asarray(w, dtype=float)
    S = np.zeros((*w.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def vee(S: ArrayLike) -> Array:
    """Inverse of :func:`skew` applied to the skew part of ``S`` (shape (..., 3, 3))."""
    S = np.asarray(S, dtype=float)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def exp_so3(rotvec: ArrayLike) -> Array:
    """Rotation matrix of ``rotvec = u * theta`` (Rodrigues), shape (..., 3) -> (..., 3, 3)."""
    w = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    a = np.sinc(theta / np.pi)  # sin(theta) / theta, exact at 0
    b = 0.5 * np.sinc(theta / (2.0 * np.pi)) ** 2  # (1 - cos(theta)) / theta^2
    return np.eye(3) + a * K + b * (K @ K)


def log_so3(R: ArrayLike) -> Array:
    """Rotation vector ``u * theta`` with ``theta`` in [0, pi] of a rotation matrix (3, 3).

    Near pi the axis is read from the symmetric part of ``R`` (the antisymmetric part vanishes
    there), so the result is accurate to machine precision over the whole range.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"log_so3 expects a (3, 3) matrix, got shape {R.shape}")
    w = vee(R)  # sin(theta) * u
    s = np.linalg.norm(w)
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, c)
    if c > 0.0:  # theta < pi/2: the antisymmetric part is well conditioned
        return w / np.sinc(theta / np.pi)
    # theta >= pi/2: u u^T = (sym(R) - cos(theta) I) / (1 - cos(theta)), take its largest column
    uuT = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)
    k = int(np.argmax(np.diag(uuT)))
    u = uuT[:, k] / np.sqrt(uuT[k, k])
    if u @ w < 0.0:
        u = -u
    return theta * u


def rotation_angle(R: ArrayLike) -> float:
    """Angle [rad] in [0, pi] of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    return float(np.arctan2(np.linalg.norm(vee(R)), 0.5 * (np.trace(R) - 1.0)))


def geodesic(R0: ArrayLike, R1: ArrayLike, s: ArrayLike) -> Array:
    """Rotation at fraction ``s`` along the shortest geodesic from ``R0`` (s=0) to ``R1`` (s=1).

    ``R(s) = R0 @ exp(s * log(R0^T R1))``; ``s`` may be an array, giving shape (..., 3, 3).
    """
    R0 = np.asarray(R0, dtype=float)
    w = log_so3(R0.T @ np.asarray(R1, dtype=float))
    s = np.asarray(s, dtype=float)
    return R0 @ exp_so3(s[..., None] * w)


def _axis_rotation(axis: int, angle: float) -> Array:
    w = np.zeros(3)
    w[axis] = angle
    return exp_so3(w)


def from_rpy(rpy: ArrayLike) -> Array:
    """``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` for ``rpy = [roll, pitch, yaw]`` [rad]."""
    roll, pitch, yaw = np.asarray(rpy, dtype=float)
    return _axis_rotation(2, yaw) @ _axis_rotation(1, pitch) @ _axis_rotation(0, roll)


def from_quat_wxyz(q: ArrayLike) -> Array:
    """Rotation matrix of a quaternion ``[w, x, y, z]`` (normalized here)."""
    w, x, y, z = (np.asarray(q, dtype=float) / np.linalg.norm(q)).tolist()  # floats: fast arithmetic
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def to_quat_wxyz(R: ArrayLike) -> Array:
    """Unit quaternion ``[w, x, y, z]`` with ``w >= 0`` of a rotation matrix.

    Shepperd's method: the largest of the four components is taken from the trace or a diagonal
    entry, the others from sums of off-diagonal entries divided by it (well conditioned).
    """
    R = np.asarray(R, dtype=float).tolist()  # floats: 3 x 3 arithmetic is faster than numpy's
    m = [R[0][0] + R[1][1] + R[2][2], R[0][0], R[1][1], R[2][2]]
    k = m.index(max(m))
    q = [0.0] * 4
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + m[0])
        q[:] = w, (R[2][1] - R[1][2]) / (4 * w), (R[0][2] - R[2][0]) / (4 * w), (R[1][0] - R[0][1]) / (4 * w)
    else:
        a, b, c = k - 1, k % 3, (k + 1) % 3  # the axis with the largest component, then the others
        s = 0.5 * math.sqrt(1.0 + 2.0 * R[a][a] - m[0])
        q[0] = (R[c][b] - R[b][c]) / (4 * s)
        q[1 + a], q[1 + b], q[1 + c] = s, (R[b][a] + R[a][b]) / (4 * s), (R[c][a] + R[a][c]) / (4 * s)
    out = np.array(q)
    out /= np.linalg.norm(out)
    return out if out[0] >= 0.0 else -out


def look_at(position: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """Camera orientation ``R_wc`` whose optical axis (+z) points from ``position`` to ``target``.

    Camera frame: x right, y down, z forward (OpenCV); the world direction ``up`` appears up in
    the image (along -y). Raises ``ValueError`` if ``target == position`` or the optical axis is
    parallel to ``up``.
    """
    z = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    dist = np.linalg.norm(z)
    if dist < 1e-9:
        raise ValueError("look_at target coincides with the camera position")
    z = z / dist
    up = np.asarray(up, dtype=float)
    x = np.cross(z, up)
    nx = np.linalg.norm(x)
    if nx < 1e-6 * max(np.linalg.norm(up), 1e-300):
        raise ValueError("look_at direction is parallel to up")
    x = x / nx
    return np.column_stack([x, np.cross(z, x), z])
