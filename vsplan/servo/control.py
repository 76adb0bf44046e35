"""Control laws (see :mod:`vsplan.servo` for the conventions)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.linalg import lstsq, solve
from vsplan.poses import Pose

__all__ = ["damped_times", "ibvs_velocity", "pbvs_velocity", "saturate", "saturation_scale"]

Array = NDArray[np.float64]


def ibvs_velocity(
    s: ArrayLike,
    s_star: ArrayLike,
    L: ArrayLike,
    lambda_: float,
    ds_star: ArrayLike | None = None,
    L_star: ArrayLike | None = None,
    damping: float = 0.0,
) -> Array:
    """IBVS twist ``v = -lambda_ L+ (s - s_star) + L_star+ ds_star/dt`` (6,).

    With the feed-forward term the error obeys ``de/dt = -lambda_ e`` while ``s_star`` moves
    (classic IBVS, as in ViSP, has no such term and lags a moving target). The feed-forward term
    uses ``L_star``, the interaction matrix at the desired features (default ``L``): the desired
    features move as ``ds_star/dt = L_star v_star`` under the trajectory's own twist ``v_star``,
    so ``L_star+ ds_star/dt`` is exactly ``v_star``; with another ``L`` the pseudo-inverse picks
    the least-norm twist with nearly that image motion, which for a small or distant target
    (nearly ambiguous translation and rotation) drifts off the planned path.
    ``s``, ``s_star``, ``ds_star`` are (2N,) [normalized coordinates, and per second].
    With ``damping`` ``mu > 0`` the feedback's ``L+ e`` is the damped least-squares solution
    (:func:`damped_times`; ``[servo] feedback_damping``, for the trajectory-tracking laws).
    """
    e = np.asarray(s, dtype=float) - np.asarray(s_star, dtype=float)
    v = -lambda_ * (
        damped_times(np.asarray(L, dtype=float), e, damping) if damping > 0.0 else _pinv_times(L, e)
    )
    if ds_star is not None:
        v = v + _pinv_times(L if L_star is None else L_star, ds_star)
    return v


def damped_times(L: Array, b: Array, mu: float) -> Array:
    """The damped least-squares solution ``(L^T L + mu^2 I)^-1 L^T b`` (n,) for ``L`` (m, n),
    ``b`` (m,): along each right singular vector of ``L``, ``sigma / (sigma^2 + mu^2)`` times
    ``b``'s component on the left one instead of ``1 / sigma`` (at most ``1 / (2 mu)``)."""
    return solve(L.T @ L + (mu * mu) * np.eye(L.shape[1]), L.T @ b)


def _pinv_times(L: ArrayLike, b: ArrayLike) -> Array:
    """``L+ b``: the least-norm least-squares solution (by SVD, as ``pinv``; 8 against 24 us for an
    8 x 6 ``L``, in one run)."""
    return lstsq(np.asarray(L, dtype=float), np.asarray(b, dtype=float))


def pbvs_velocity(T_sc: Pose, lambda_: float) -> Array:
    """PBVS twist (6,) from the current camera's pose ``T_sc`` in the desired camera frame.

    With ``e = [t, u theta]`` of ``T_sc``: ``v = -lambda_ R^T t`` and ``w = -lambda_ u theta``
    (camera frame). The camera centre then moves on the straight line to the desired one,
    ``dt/dt = -lambda_ t``, and the rotation on the geodesic.
    """
    return np.concatenate([-lambda_ * (T_sc.R.T @ T_sc.t), -lambda_ * T_sc.rotvec])


def saturate(v: ArrayLike, max_linear: float, max_angular: float) -> Array:
    """``v`` scaled down (as a whole, keeping its direction) to ``|v_lin| <= max_linear`` [m/s]
    and ``|w| <= max_angular`` [rad/s]."""
    v = np.asarray(v, dtype=float)
    return v / saturation_scale(v, max_linear, max_angular)


def saturation_scale(v: ArrayLike, max_linear: float, max_angular: float) -> float:
    """The factor (>= 1) :func:`saturate` divides ``v`` (6,) by; 1 when it is within both limits."""
    v = np.asarray(v, dtype=float)
    return max(float(np.linalg.norm(v[:3])) / max_linear, float(np.linalg.norm(v[3:])) / max_angular, 1.0)
