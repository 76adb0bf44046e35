"""A serial arm of revolute joints described by a modified-DH table (Craig's convention).

Joint ``i`` (0-based here) contributes ``T_i = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i)``,
the flange follows at ``TransZ(d_flange)`` along the last joint's z axis, and the flange pose in
the base frame is ``T_bf(q) = T_0 T_1 ... T_6 TransZ(d_flange)``. Lengths [m], angles [rad].

Jacobians are geometric, in the base frame, rows ``[linear (3); angular (3)]``, of a point
rigidly attached to the flange: ``d p = J_p dq``, ``d R = [J_w dq]x R``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SerialArm", "dh_transform"]

Array = NDArray[np.float64]


def dh_transform(a: float, d: float, alpha: float, q: ArrayLike) -> Array:
    """``RotX(alpha) TransX(a) RotZ(q) TransZ(d)`` as 4x4 matrices of shape (..., 4, 4)."""
    q = np.asarray(q, dtype=float)
    c, s = np.cos(q), np.sin(q)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros((*q.shape, 4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 3] = c, -s, a
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = s * ca, c * ca, -sa, -sa * d
    T[..., 2, 0], T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = s * sa, c * sa, ca, ca * d
    T[..., 3, 3] = 1.0
    return T


@dataclass(frozen=True, eq=False)
class SerialArm:
    """An arm of ``n`` revolute joints: DH rows ``a``, ``d``, ``alpha`` (n,), the flange offset,
    joint position limits ``q_min``, ``q_max`` (n,) [rad] and speed limits ``dq_max`` (n,) [rad/s]."""

    name: str
    joint_names: tuple[str, ...]
    a: Array
    d: Array
    alpha: Array
    d_flange: float
    q_min: Array
    q_max: Array
    dq_max: Array
    q_neutral: Array  # a comfortable configuration, the start of IK searches

    @property
    def dof(self) -> int:
        return len(self.a)

    def joint_frames(self, q: ArrayLike) -> Array:
        """``T_b,i`` (n + 1, 4, 4): the frame of every joint (its z axis is the joint axis) and,
        last, the flange."""
        q = np.asarray(q, dtype=float)
        links = dh_transform(self.a, self.d, self.alpha, q)  # (n, 4, 4)
        T = np.eye(4)
        out = np.empty((self.dof + 1, 4, 4))
        for i in range(self.dof):
            T = T @ links[i]
            out[i] = T
        flange = np.eye(4)
        flange[2, 3] = self.d_flange
        out[-1] = T @ flange
        return out

    def flange(self, q: ArrayLike) -> Array:
        """``T_bf(q)`` (4, 4): the flange in the base frame."""
        return self.joint_frames(q)[-1]

    def point_jacobian(self, q: ArrayLike, p_f: ArrayLike) -> tuple[Array, Array]:
        """``T_bx`` (4, 4) of the frame at ``p_f`` (3,) [m] in the flange frame, and the
        Jacobian (6, n) of that point and the flange orientation, in the base frame."""
        frames = self.joint_frames(q)
        T = frames[-1].copy()
        T[:3, 3] = T[:3, :3] @ np.asarray(p_f, dtype=float) + T[:3, 3]
        z = frames[:-1, :3, 2]  # joint axes (n, 3)
        o = frames[:-1, :3, 3]  # points on them (n, 3)
        J = np.vstack([np.cross(z, T[:3, 3] - o).T, z.T])
        return T, J

    def within_limits(self, q: ArrayLike, margin: float = 0.0) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.q_min + margin) and np.all(q <= self.q_max - margin))

    def limit_margin(self, q: ArrayLike) -> Array:
        """Distance of each joint to its nearer limit [rad] (..., n), negative outside."""
        q = np.asarray(q, dtype=float)
        return np.minimum(q - self.q_min, self.q_max - q)
