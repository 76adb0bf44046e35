"""Time laws of a planned path: when the trajectory is where (``[servo] timing``).

- ``"waypoints"`` (the default): the quintic ``sigma(t) = q(t / T)`` with ``T = (||P_0|| /
  gamma) waypoint_period_s`` (:mod:`vsplan.planning.trajectory`): each step of eq. (11) is given
  ``waypoint_period_s`` on average, whatever the path; slowed where the camera centre would
  move faster than the speed limit allows (:func:`slowed_quintic`).
- ``"limits"`` (:func:`limits_time_law`): as fast as the camera's limits allow on this path,
  from rest to rest. The speed of the camera centre ``|c'(sigma)| sigma_dot`` stays within
  ``TIME_LAW_SHARE`` of ``max_linear_speed`` and its rotation rate ``theta' sigma_dot`` (the
  geodesic turns at the constant rate ``theta' = theta_0`` in progress, a turned rotation at its
  rate between keys, :mod:`vsplan.rotation_path`) within that share of ``max_angular_speed``
  (the rest of the twist's saturation is the feedback's, which corrects the tracking error);
  the accelerations stay within ``max_linear_acceleration`` and ``max_angular_acceleration``:
  ``|c''| sigma_dot^2 + |c'| |sigma_ddot| <= a_max`` (a bound of ``|c'' sigma_dot^2 + c'
  sigma_ddot|``) and ``theta' |sigma_ddot| <= alpha_max``.

The limits law is the time-optimal one on a grid of progress (the classic velocity-profile
construction): the largest ``sigma_dot(sigma)`` under the speed limits and the curvature bound
``sqrt(a_max / |c''|)``, lowered by a forward pass from rest at the start (the most the
acceleration allows from each grid point to the next, ``sigma_dot^2`` growing by at most
``2 d_sigma sigma_ddot_max``) and a backward pass to rest at the end; between grid points
``sigma_ddot`` is constant, so ``dt = 2 d_sigma / (sigma_dot_k + sigma_dot_k+1)``. ``c'`` is the
slope of the planned polyline, ``c''`` the change of slope between neighbouring segments over
the progress between their midpoints: a corner of the paper's path is a large ``c''`` that the
camera must slow down for, a smooth path (``[planner] method = "path"``) is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.planning.result import Plan
from vsplan.rotation_path import RotationPath

__all__ = [
    "TIME_LAW_SHARE",
    "TimeLaw",
    "limits_time_law",
    "quintic",
    "quintic_inverse",
    "slowed_law",
    "slowed_quintic",
]

Array = NDArray[np.float64]

#: The share of the speed limits the planned trajectory may use (the rest is the feedback's).
TIME_LAW_SHARE = 0.8
#: Grid points of progress per waypoint segment, and at least this many in all.
GRID_PER_SEGMENT = 4
MIN_GRID = 2000


def quintic(tau: ArrayLike) -> tuple[Array, Array]:
    """``q(tau)`` and ``dq/dtau`` of the quintic time scaling, ``tau`` clipped to [0, 1]."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau)), 30.0 * tau**2 * (1.0 - tau) ** 2


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """Progress against time: at times ``t`` (K,) [s] (from the law's start, 0 but for a replan's,
    to :attr:`duration`, non-decreasing: a repeated time is a jump of the rate) the progress
    ``sigma`` (K,) (0 to 1) and its rate ``sigma_dot`` (K,) [1/s]; constant ``sigma_ddot``
    between grid points."""

    t: Array
    sigma: Array
    sigma_dot: Array

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def progress(self, t: ArrayLike) -> tuple[Array, Array]:
        """``sigma(t)`` and ``d sigma / dt`` [1/s] at times ``t`` (...) [s] (clipped to the law's times)."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.duration)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        dt = self.t[k + 1] - self.t[k]
        change = self.sigma_dot[k + 1] - self.sigma_dot[k]
        accel = np.where(dt > 0.0, change / np.where(dt > 0.0, dt, 1.0), 0.0)
        s = t - self.t[k]
        return self.sigma[k] + self.sigma_dot[k] * s + 0.5 * accel * s * s, self.sigma_dot[k] + accel * s

    def time_at(self, sigma: ArrayLike) -> tuple[Array, Array]:
        """The time ``t`` (...) [s] at which the progress reaches ``sigma`` (...) (clipped to the
        law's range) and the rate there [1/s] (at a jump, the one after): the inverse of
        :meth:`progress`, solving each interval's quadratic."""
        s = np.clip(np.asarray(sigma, dtype=float), self.sigma[0], self.sigma[-1])
        k = np.clip(np.searchsorted(self.sigma, s, side="right") - 1, 0, len(self.t) - 2)
        dt = self.t[k + 1] - self.t[k]
        rate = self.sigma_dot[k]
        accel = np.where(dt > 0.0, (self.sigma_dot[k + 1] - rate) / np.where(dt > 0.0, dt, 1.0), 0.0)
        ds = s - self.sigma[k]
        root = rate + np.sqrt(np.maximum(rate * rate + 2.0 * accel * ds, 0.0))
        u = np.divide(2.0 * ds, root, out=np.zeros_like(ds), where=root > 0.0)  # sigma_k + rate u + a u^2 / 2
        return self.t[k] + u, rate + accel * u


def limits_time_law(
    plan: Plan,
    max_linear_speed: float,
    max_angular_speed: float,
    max_linear_acceleration: float,
    max_angular_acceleration: float,
    planned: bool = True,
) -> TimeLaw:
    """The fastest time law of ``plan``'s planned (or straight) path under the limits [m/s,
    rad/s, m/s^2, rad/s^2] (see the module docstring)."""
    sig_wp, c = plan.sigmas, plan.positions(planned)
    n = max(MIN_GRID, GRID_PER_SEGMENT * (len(sig_wp) - 1))
    rotation = plan.rotation_path(planned)
    grid = np.unique(np.concatenate([np.linspace(0.0, 1.0, n + 1), sig_wp, rotation.knots]))
    theta = _rotation_rate(rotation, grid)
    d1, d2 = _derivatives(sig_wp, c, grid)
    speed_rate, curvature = np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)
    v, w = TIME_LAW_SHARE * max_linear_speed, TIME_LAW_SHARE * max_angular_speed
    with np.errstate(divide="ignore"):
        limit = np.minimum.reduce([
            v / speed_rate, w / theta,
            np.sqrt(max_linear_acceleration / curvature),
        ])  # fmt: skip
    limit = np.minimum(limit, 1e6)  # a camera that does not move: still a finite rate

    def most_accel(k: int, rate: float) -> float:  # the largest |sigma_ddot| at grid point k
        room = max(max_linear_acceleration - curvature[k] * rate * rate, 0.0)
        a = room / speed_rate[k] if speed_rate[k] > 0.0 else np.inf
        return min(a, max_angular_acceleration / theta[k] if theta[k] > 0.0 else np.inf, 1e12)

    ds = np.diff(grid)
    x = limit**2  # sigma_dot^2
    x[0] = x[-1] = 0.0  # from rest, to rest
    for k in range(len(grid) - 1):  # forward: what can be reached from rest
        x[k + 1] = min(x[k + 1], x[k] + 2.0 * ds[k] * most_accel(k, np.sqrt(x[k])))
    for k in range(len(grid) - 1, 0, -1):  # backward: what can still stop at the end
        x[k - 1] = min(x[k - 1], x[k] + 2.0 * ds[k - 1] * most_accel(k, np.sqrt(x[k])))
    rate = np.sqrt(np.maximum(x, 0.0))
    dt = 2.0 * ds / np.maximum(rate[:-1] + rate[1:], 1e-12)
    return TimeLaw(np.concatenate([[0.0], np.cumsum(dt)]), grid, rate)


#: The table :func:`quintic_inverse` starts from: ``tau`` on [0, 1/2] against ``q(tau)^(1/3)``
#: (nearly linear, also near 0 where ``q ~ 10 tau^3``), and its Newton steps.
_TAU_TABLE = np.linspace(0.0, 0.5, 513)
_CBRT_Q_TABLE = np.cbrt(_TAU_TABLE**3 * (10.0 + _TAU_TABLE * (-15.0 + 6.0 * _TAU_TABLE)))
_NEWTON_STEPS = 4
#: :func:`slowed_quintic`'s grid near each end: this many points from this ``tau`` to that,
#: in geometric progression (the uniform grid's first intervals would be off by a third).
_END_POINTS, _END_TAU, _END_SPAN = 400, 1e-6, 0.05
_ENDS = np.geomspace(_END_TAU, _END_SPAN, _END_POINTS)
_ENDS = np.concatenate([_ENDS, 1.0 - _ENDS])
_ENDS.setflags(write=False)


def quintic_inverse(sigma: ArrayLike) -> Array:
    """The normalized time ``tau`` (...) in [0, 1] at which the quintic reaches ``sigma`` (...)
    (clipped to [0, 1]): ``q(tau) = sigma``, from a table and Newton's steps on the half
    ``sigma <= 1/2`` (``q(1 - tau) = 1 - q(tau)``; ``tests/test_timing.py`` checks ``q(tau)``)."""
    s = np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0)
    low = np.minimum(s, 1.0 - s)
    tau = np.interp(np.cbrt(low), _CBRT_Q_TABLE, _TAU_TABLE)
    for _ in range(_NEWTON_STEPS):
        q, dq = quintic(tau)
        step = np.divide(q - low, dq, out=np.zeros_like(tau), where=dq > 0.0)
        tau = np.clip(tau - step, 0.0, 0.5)
    return np.where(s <= 0.5, tau, 1.0 - tau)


def slowed_quintic(
    plan: Plan, duration: float, max_linear_speed: float, planned: bool = True, start_s: float = 0.0
) -> TimeLaw | None:
    """The quintic over ``duration`` [s] along ``plan``'s planned (or straight) path, slowed
    where its camera centre would move faster than ``max_linear_speed`` [m/s]; ``None`` where it
    never does (the quintic itself is the law). With ``start_s`` [s], ``plan`` is run over the
    share of the quintic that remains from then (a replan, :class:`~vsplan.servo.
    FeatureTrajectory`): the law starts there with progress 0.

    On the polyline of the centres the speed is ``|c'| q'(tau) / T``, ``c'`` the slope of the
    segment; ``q'`` peaks at ``tau = 1/2``, so each segment's fastest is known exactly from its
    ends. Where the limit binds, the progress rate is lowered to ``max_linear_speed / |c'|``, on
    a grid of the quintic's progress (uniform in ``tau``, finer toward the ends, where the
    quintic's rate is far from linear) with the waypoints, each interval's time from its two
    rates (constant ``sigma_ddot``, as :class:`TimeLaw` interpolates). At a waypoint the rate
    may jump (a zero-length interval): the speed changes there as its direction does at a
    corner of the polyline. The trajectory takes longer where the limit binds and follows the
    paper's timing elsewhere (delayed by the time added before). A path whose corrected centres
    jump (a rail whose feasible stretch moves as the camera turns) would otherwise ask many
    times the limit over a few control periods."""
    sig_wp, slope = _slopes(plan, planned)
    tau0 = min(max(start_s / duration, 0.0), 1.0) if duration > 0.0 else 1.0
    q0 = float(quintic(tau0)[0])
    rest = 1.0 - q0  # the share of the quintic's progress left to the plan
    if slope is None or rest <= 0.0:
        return None
    tau_wp = quintic_inverse(q0 + sig_wp * rest)
    top = quintic(np.clip(0.5, tau_wp[:-1], tau_wp[1:]))[1] / duration / rest  # each segment's fastest rate
    if np.all(slope * top <= max_linear_speed):
        return None
    n = max(MIN_GRID, GRID_PER_SEGMENT * (len(sig_wp) - 1))
    tau = np.concatenate([np.linspace(0.0, 1.0, n + 1), _ENDS])
    tau = np.concatenate([[tau0], tau[tau > tau0], tau_wp])
    q = np.clip((quintic(tau[: -len(sig_wp)])[0] - q0) / rest, 0.0, 1.0)  # may round past the ends
    grid, first = np.unique(np.concatenate([q, sig_wp]), return_index=True)
    rate = quintic(tau[first])[1] / duration / rest
    return _capped(grid, rate, sig_wp, slope, max_linear_speed, start_s)


def slowed_law(
    law: TimeLaw, plan: Plan, max_linear_speed: float, planned: bool = True, start_s: float = 0.0
) -> TimeLaw | None:
    """``plan`` run over the share of ``law``'s progress that remains from ``start_s`` [s] (a
    replan during an episode timed by ``law``), slowed where its camera centre would move faster
    than ``max_linear_speed`` [m/s], as :func:`slowed_quintic` slows the quintic: starts at
    ``start_s`` with progress 0. ``law``'s own grid is kept (its rate at each point, at a jump
    the one before), with the plan's waypoints inserted, so where nothing is slowed the progress
    is ``law``'s remaining share; ``None`` where nothing is (that share is the law)."""
    sig_wp, slope = _slopes(plan, planned)
    if slope is None:  # the camera does not move
        return None
    q0, r0 = (float(x[0]) for x in law.progress(np.array([start_s])))
    rest = 1.0 - q0  # the share of the law's progress left to the plan
    if rest <= 0.0:  # as slowed_quintic: nothing left to slow
        return None
    later = law.t > start_s
    grid = np.concatenate([[0.0], np.clip((law.sigma[later] - q0) / rest, 0.0, 1.0)])
    base = np.concatenate([[r0], law.sigma_dot[later]]) / rest
    at_wp = law.time_at(q0 + sig_wp * rest)[1] / rest
    grid, first = np.unique(np.concatenate([grid, sig_wp]), return_index=True)
    rate = np.concatenate([base, at_wp])[first]
    return _capped(grid, rate, sig_wp, slope, max_linear_speed, start_s)


def _slopes(plan: Plan, planned: bool) -> tuple[Array, Array | None]:
    """The waypoints' progress (M,) and the speed of the centre per unit of progress on each
    segment, ``|c'|`` (M - 1,) [m]; ``None`` for a plan of one waypoint."""
    sig_wp, c = plan.sigmas, plan.positions(planned)
    if len(sig_wp) < 2:
        return sig_wp, None
    return sig_wp, np.linalg.norm(np.diff(c, axis=0), axis=1) / np.diff(sig_wp)


def _capped(
    grid: Array, rate: Array, sig_wp: Array, slope: Array, max_linear_speed: float, start_s: float
) -> TimeLaw | None:
    """The law through the progresses ``grid`` (G,) (sorted, with the waypoints ``sig_wp``) at
    the rates ``rate`` (G,) [1/s], each lowered to ``max_linear_speed / |c'|`` of the segments
    ``slope`` (M - 1,) it is on (a waypoint's two: an entry for each where they differ), each
    interval's time from its two rates, from ``start_s`` [s]; ``None`` where no rate is lowered."""
    last = len(slope) - 1
    right = np.searchsorted(sig_wp, grid, side="right") - 1  # the segment after each point
    left = np.clip(
        right - (sig_wp[np.minimum(right, last)] == grid), 0, last
    )  # before: at a waypoint, the previous
    right = np.clip(right, 0, last)
    with np.errstate(divide="ignore"):
        before, after = (np.minimum(rate, max_linear_speed / slope[j]) for j in (left, right))
    if np.all(before >= rate) and np.all(after >= rate):
        return None
    jump = before != after  # a waypoint between segments of different rates: two entries
    sigma = np.repeat(grid, 1 + jump)
    rates = np.empty(len(sigma))
    final = np.cumsum(1 + jump) - 1
    rates[final - jump] = before
    rates[final] = after
    dt = 2.0 * np.diff(sigma) / np.maximum(rates[:-1] + rates[1:], 1e-12)
    return TimeLaw(start_s + np.concatenate([[0.0], np.cumsum(dt)]), sigma, rates)


def _rotation_rate(rotation: RotationPath, grid: Array) -> Array:
    """The rotation rate [rad per unit of progress] (S,) that limits each grid point (S,): the
    larger of the rates of its two intervals (the rate changes only at the rotation's knots,
    which are grid points, so it is constant over each interval)."""
    mid = rotation.rate(0.5 * (grid[:-1] + grid[1:]))
    out = rotation.rate(grid)
    out[1:] = np.maximum(out[1:], mid)
    out[:-1] = np.maximum(out[:-1], mid)
    return out


def _derivatives(sig: Array, c: Array, at: Array) -> tuple[Array, Array]:
    """``dc/dsigma`` and ``d2c/dsigma2`` (S, 3) of the polyline ``c`` (M, 3) through progress
    ``sig`` (M,) at progress ``at`` (S,): the slope of the segment there, and the change of
    slope between neighbouring segments over the progress between their midpoints (linear
    between waypoints)."""
    if len(sig) < 2:
        return np.zeros((len(at), 3)), np.zeros((len(at), 3))
    h = np.diff(sig)
    slope = np.diff(c, axis=0) / h[:, None]  # (M - 1, 3)
    seg = np.clip(np.searchsorted(sig, at, side="right") - 1, 0, len(h) - 1)
    bend = np.zeros((len(sig), 3))  # at the waypoints
    if len(sig) > 2:
        bend[1:-1] = np.diff(slope, axis=0) / (0.5 * (h[:-1] + h[1:]))[:, None]
    lam = np.clip((at - sig[seg]) / h[seg], 0.0, 1.0)[:, None]
    return slope[seg], (1.0 - lam) * bend[seg] + lam * bend[seg + 1]
