"""Desired features along a planned path, as functions of time: ``s_star(t)``, ``ds_star/dt``.

Timing. The path is parametrized by the progress ``sigma`` in [0, 1] of eq. (11) (see
:mod:`vsplan.planning.straight`); eq. (11) takes ``||P_0|| / gamma`` steps of size ``gamma``. Each step
is given ``waypoint_period_s`` on average, so the trajectory lasts
``T = (||P_0|| / gamma) * waypoint_period_s`` and, with the control period ``dt``, each waypoint
lasts ``waypoint_period_s / dt`` control steps on average. Progress follows the quintic time
scaling ``sigma(t) = q(t / T)``, ``q(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, which starts and ends
at rest (zero speed and acceleration), so the controller is not asked for a velocity step; the
peak speed in ``P`` is ``1.875`` times the mean ``gamma / waypoint_period_s``. Two limits are
kept (``SPEED_SHARE`` of the servo's speed limits): the whole duration is stretched where the
rotation would turn too fast (a path that turns more than the geodesic), and the quintic is
slowed locally where the planned centre would move too fast (a corrected path whose centres
jump; :func:`vsplan.planning.timing.slowed_quintic`).

Features. ``uv_star(t)`` is the target model projected at the path's pose at ``sigma(t)``
(camera centre interpolated between waypoints, rotation on the geodesic, see
:mod:`vsplan.planning.result`), plus an offset that fades from the difference between the features
measured in the initial image and the projection at the start, to the difference between the
features measured in the desired image and the projection at the end. So ``uv_star(0)`` is
what the camera sees at the start and ``uv_star(T)`` exactly the features of the desired image,
whatever the error of the pose estimates the plan was made from ("teach by showing").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera
from vsplan.planning.result import Plan
from vsplan.planning.timing import TimeLaw, limits_time_law, quintic, slowed_law, slowed_quintic
from vsplan.settings.records import ServoSettings

__all__ = ["FeatureTrajectory", "quintic"]

Array = NDArray[np.float64]

_H = 1e-5  # progress step of the finite difference d uv / d sigma


@dataclass(frozen=True, eq=False)
class FeatureTrajectory:
    """Desired features [px] along ``plan`` (its planned or its straight path) over ``duration`` [s].

    ``camera`` is the controller's camera model; ``uv_start`` and ``uv_end`` (N, 2) [px] are the
    features measured in the initial and the desired image.

    A plan made during the episode (replanning) starts at ``start_s`` [s], from the features
    measured then, and keeps the episode's time scaling: its progress is the remaining share of
    the quintic, ``(q(t/T) - q(start/T)) / (1 - q(start/T))`` (or of the episode's time law
    ``law``, :mod:`vsplan.planning.timing`), so that the path's speed goes on as it was and the
    trajectory still ends, at rest, at ``T = duration``; :meth:`replanned` slows that share
    where the new path's centre would pass the speed limit (it then ends later).
    """

    plan: Plan
    planned: bool
    camera: Camera
    duration: float
    uv_start: Array
    uv_end: Array
    start_s: float = 0.0
    law: TimeLaw | None = None  # the time law of the episode; None: the quintic over duration

    @classmethod
    def timed(
        cls,
        plan: Plan,
        *,
        planned: bool,
        camera: Camera,
        servo: ServoSettings,
        uv_start: Array,
        uv_end: Array,
    ) -> FeatureTrajectory:
        """The trajectory of ``plan`` with the time law ``servo.timing`` (:mod:`vsplan.planning.timing`).

        With ``"waypoints"``, the paper's duration, or longer where the quintic's peak angular
        speed along the path would exceed ``SPEED_SHARE`` of the servo's limit (a path that
        turns much more than the geodesic, as the arm's joint-space paths can); and where the
        camera centre would move faster than that share of ``max_linear_speed``, the quintic
        slowed there (:func:`~vsplan.planning.timing.slowed_quintic`, the trajectory's ``law``).
        With ``"limits"``, the fastest law under the servo's limits, speeds scaled by the plan's
        ``time_scale`` and accelerations by its square."""
        if servo.timing == "waypoints":
            out = cls.from_plan(
                plan, planned=planned, camera=camera, waypoint_period_s=servo.waypoint_period_s,
                uv_start=uv_start, uv_end=uv_end,
            )  # fmt: skip
            duration = max(out.duration, _speed_floor(plan, planned, servo))
            law = slowed_quintic(plan, duration, SPEED_SHARE * servo.max_linear_speed, planned)
            return replace(out, duration=duration if law is None else law.duration, law=law)
        k = plan.time_scale  # slowed for the margins (vsplan.planning.uncertainty.plan_with_uncertainty)
        law = limits_time_law(
            plan, k * servo.max_linear_speed, k * servo.max_angular_speed,
            k * k * servo.max_linear_acceleration, k * k * servo.max_angular_acceleration, planned,
        )  # fmt: skip
        return cls(plan, planned, camera, law.duration, np.asarray(uv_start), np.asarray(uv_end), 0.0, law)

    @classmethod
    def replanned(
        cls,
        plan: Plan,
        *,
        camera: Camera,
        servo: ServoSettings,
        duration: float,
        uv_start: Array,
        uv_end: Array,
        start_s: float,
        law: TimeLaw | None,
    ) -> FeatureTrajectory:
        """The trajectory of ``plan`` made at ``start_s`` [s] of an episode whose trajectory ends
        at ``duration`` [s] with the time law ``law`` (``None``: the quintic): the share of that
        law's progress that remains (see the class docstring), slowed where the new plan's
        centre would move faster than ``SPEED_SHARE`` of ``servo.max_linear_speed``
        (:func:`~vsplan.planning.timing.slowed_quintic`, :func:`~vsplan.planning.timing.slowed_law`),
        so that it may end later than ``duration``."""
        uv_start, uv_end = np.asarray(uv_start), np.asarray(uv_end)
        cap = SPEED_SHARE * servo.max_linear_speed
        if law is None:
            slowed = slowed_quintic(plan, duration, cap, True, start_s)
        else:
            slowed = slowed_law(law, plan, cap, True, start_s)
        if slowed is None:
            return cls(plan, True, camera, duration, uv_start, uv_end, start_s, law)
        return cls(plan, True, camera, slowed.duration, uv_start, uv_end, start_s, slowed)

    @classmethod
    def from_plan(
        cls,
        plan: Plan,
        *,
        planned: bool,
        camera: Camera,
        waypoint_period_s: float,
        uv_start: Array,
        uv_end: Array,
    ) -> FeatureTrajectory:
        steps = float(np.linalg.norm(plan.problem.straight.P0)) / plan.problem.step
        return cls(plan, planned, camera, steps * waypoint_period_s, np.asarray(uv_start), np.asarray(uv_end))

    def progress(self, t: ArrayLike) -> tuple[Array, Array]:
        """``sigma(t)`` and ``d sigma / dt`` [1/s] at times ``t`` (...) [s]."""
        t = np.asarray(t, dtype=float)
        if self.duration <= 0.0:
            return np.ones_like(t), np.zeros_like(t)
        q, dq = self._base(np.maximum(t, self.start_s))
        q0, rest = self._q_start
        return (q - q0) / rest, dq / rest

    def _base(self, t: Array) -> tuple[Array, Array]:
        """The episode's progress and its rate [1/s] at ``t``: the time law, or the quintic."""
        if self.law is not None:
            return self.law.progress(t)
        q, dq = quintic(t / self.duration)
        return q, dq / self.duration

    @cached_property
    def _q_start(self) -> tuple[float, float]:
        """The progress at ``start_s`` and the share of it that remains (for every control step)."""
        q0 = float(self._base(np.array([self.start_s]))[0][0])
        return q0, max(1.0 - q0, 1e-12)

    def _projection(self, sigma: ArrayLike) -> tuple[Array, Array]:
        R, t = self.plan.poses(sigma, self.planned)
        return self.camera.project_batch(self.plan.problem.points_w, R, t)

    @cached_property
    def _offsets(self) -> tuple[Array, Array]:
        """Measured minus projected features at the start and at the end (N, 2) [px]."""
        uv, _ = self._projection(np.array([0.0, 1.0]))
        return self.uv_start - uv[0], self.uv_end - uv[1]

    def at(self, t: float) -> tuple[Array, Array, Array]:
        """``uv_star`` (N, 2) [px], ``d uv_star / dt`` (N, 2) [px/s] and depths ``Z_star`` (N,) [m]."""
        uv_star, duv, Z = self.sample(np.array([t]))
        return uv_star[0], duv[0], Z[0]

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """:meth:`at` at times ``t`` (S,) [s]: ``uv_star`` (S, N, 2), ``d uv_star / dt`` (S, N, 2),
        ``Z_star`` (S, N)."""
        return self.at_progress(*self.progress(np.asarray(t, dtype=float)))

    def at_progress(self, sigma: Array, dsigma: Array) -> tuple[Array, Array, Array]:
        """:meth:`sample` at the progress ``sigma`` (S,) and its rate ``dsigma`` (S,) [1/s] of
        :meth:`progress`."""
        lo, hi = np.maximum(sigma - _H, 0.0), np.minimum(sigma + _H, 1.0)
        uv, Z = self._projection(np.concatenate([sigma, lo, hi]))
        n = len(sigma)
        uv0, uv_lo, uv_hi = uv[:n], uv[n : 2 * n], uv[2 * n :]  # slices: np.split costs 40 us a step
        offset_start, offset_end = self._offsets
        s = sigma[:, None, None]
        uv_star = uv0 + (1.0 - s) * offset_start + s * offset_end
        slope = (uv_hi - uv_lo) / (hi - lo)[:, None, None]
        duv = (slope + offset_end - offset_start) * dsigma[:, None, None]
        return uv_star, duv, Z[:n]

    def offset(self, sigma: ArrayLike) -> Array:
        """The offset (..., N, 2) [px] of ``uv_star`` from the path's projection at ``sigma`` (...)."""
        s = np.asarray(sigma, dtype=float)[..., None, None]
        offset_start, offset_end = self._offsets
        return (1.0 - s) * offset_start + s * offset_end

    def path_uv(self, samples: int = 400) -> Array:
        """The whole desired image trajectory (samples, N, 2) [px], for drawing."""
        sigma = np.linspace(0.0, 1.0, samples)
        uv, _ = self._projection(sigma)
        offset_start, offset_end = self._offsets
        s = sigma[:, None, None]
        return uv + (1.0 - s) * offset_start + s * offset_end


#: The share of the servo's speed limits the ``"waypoints"`` time law may ask for at its peak.
SPEED_SHARE = 0.95
#: Samples of the quintic's normalized time at which :func:`_speed_floor` takes the peak.
FLOOR_SAMPLES = 4001


def _speed_floor(plan: Plan, planned: bool, servo: ServoSettings) -> float:
    """The least duration [s] at which the quintic's angular speed along ``plan`` stays within
    ``SPEED_SHARE`` of ``servo``'s limit: over a duration ``T`` the camera turns at
    ``rate(q(tau)) q'(tau) / T`` (``rate = d theta / d sigma``, the rotation path's), so ``T`` is
    the peak of the numerator over the limit. (The centre's speed is kept locally instead, by
    :func:`~vsplan.planning.timing.slowed_quintic`: where it passes the limit, the corrected
    centres jump over a short stretch, and stretching the whole duration for it would make a
    trajectory many times longer.)"""
    tau = np.linspace(0.0, 1.0, FLOOR_SAMPLES)
    sigma, dq = quintic(tau)
    peak = (plan.rotation_path(planned).rate(sigma) * dq).max()
    return float(peak) / (SPEED_SHARE * servo.max_angular_speed)
