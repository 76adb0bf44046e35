"""Planning margins from stated uncertainty: how far the closed loop's real image can stray.

The controller (:mod:`vsplan.servo`) tracks the desired features ``s_star(t)`` [px] with
``v = -lambda_ L+ (s - s_star) + L_star+ ds_star/dt``, computed with its own camera model
(``fx, fy, cx, cy``) and its own depths ``Z``. When these are off, the feed-forward twist
``v_ff = L_star+ ds_star/dt`` moves the real features at ``J v_ff`` instead of ``ds_star/dt``
(``J``: the real camera's interaction matrix in pixels, at ``s_star``), and the tracking error
``e = s - s_star`` [px] obeys, to first order,

    de/dt = -lambda_ e + f,      f = J v_ff - ds_star/dt,

so each coordinate of each point is bounded by ``b`` with ``db/dt = -lambda_ b + |f|``,
``b(0) = 0`` (the exact bound of that linear system; :func:`tracking_bound` integrates it at the
control period, the error decaying by ``exp(-lambda_ dt)`` a period, which the sampled loop's
``1 - lambda_ dt`` does not exceed while ``lambda_ dt <= 1.278``: the default 4 /s at 10 ms is
0.04; beyond, the loop overshoots and the bound is not proven, though ``paper`` kept its margin
up to ``lambda_ dt = 10`` against the speed limits, see the README). The trajectory-tracking
controllers see features filtered with the motion they sent
(:class:`~vsplan.servo.FeatureObserver`, gain ``K``): these trail the true ones by ``eps`` with
``eps_k = (1 - K) (eps_{k-1} + |f| dt)``, the controller drives ``e + eps`` to zero, so
``de/dt = -lambda_ (e + eps) + f`` and ``b`` integrates ``|f| + lambda_ eps``.

Over the box of stated uncertainties (``[constraints] calibration_uncertainty`` on each of
``fx, fy, cx, cy`` on its own, ``depth_uncertainty`` on each point's depth on its own), ``|f|``
is taken at the 16 vertices of the calibration box
(``f`` is nearly linear in it); for a given camera a point's ``f`` is affine in the relative
error of its ``1/Z`` (depths enter ``J`` through the translation only), so its largest value over
the depth errors is exact: ``|f| + d |f_translation|``. The depths come
from pose estimates made with the same camera model, and a focal length off by ``d`` scales the
estimated distance by up to ``d``, so the depth error bound is ``(1 + d_Z)(1 + d_c) - 1``; depths
too small by that fraction also slow the feedback to ``lambda_ (1 - d)``, the rate used for ``b``.

Two more terms, known when planning: pixel noise of ``sigma`` px (``[sensor] noise_px``) leaves
``3 sigma / sqrt(F)`` in the taught images (means of ``F = teaching_frames`` frames) and passes
``3 sigma sqrt(lambda_ dt / 2)`` into the camera's motion; and ``s_star(t)`` is the projection
the planner constrains plus an offset that fades from the initial to the desired image
(:mod:`vsplan.planning.trajectory`), which moves it by ``|offset(sigma)|``.

The extra planning margin at progress ``sigma``, for the u borders and for the v borders, is
the largest over the points of ``b + |offset|``, plus the noise term
(:func:`margin_profile`). It depends on the plan (the features' speed along it), so
:func:`plan_with_uncertainty` plans, derives the margins, and plans again with them until the
plan keeps the margins derived from itself. ``tests/test_uncertainty.py`` checks the bound
against closed-loop episodes with sampled perturbed cameras.

With stated pixel noise the trajectory-tracking law damps its feedback
(:func:`vsplan.controllers.ibvs.tracking_damping`): the directions the image barely sees are then
corrected more slowly than the rate ``lambda_`` assumed here; the bound does not model that,
and the closed-loop figures with noise are what shows the margins hold (README).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import InfeasibleError
from vsplan.linalg import row_max
from vsplan.planning.planner import plan
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan
from vsplan.planning.timing import TimeLaw
from vsplan.planning.trajectory import FeatureTrajectory
from vsplan.servo import point_interaction
from vsplan.servo.interaction import image_velocity_t
from vsplan.settings.margins import MarginProfile, Margins
from vsplan.settings.records import Scenario, ServoSettings, depth_error_bound

__all__ = [
    "TrackingBound",
    "TrackingModel",
    "first_order_filter",
    "margin_profile",
    "plan_scenario",
    "plan_with_uncertainty",
    "planned_trajectory",
    "tracking_bound",
    "worst_velocity_error",
]

Array = NDArray[np.float64]

#: Noise terms: this many standard deviations.
NOISE_Z = 3.0
#: Most plans with margins of :func:`plan_with_uncertainty`; the margins only grow. On 250
#: random and varied scenarios they settled after 1 to 5; one of 30 random rails did not in 6.
MAX_ROUNDS = 6
#: A plan keeps the margins derived from itself when none exceeds those it was planned with by more [px].
SETTLED_PX = 0.05
#: The ``limits`` time law's scales tried in turn where the margins at full speed have no
#: solution (the tracking bound grows with the features' speed): speeds times the scale,
#: accelerations times its square (:attr:`vsplan.planning.result.Plan.time_scale`).
SLOWER_SCALES = (1.0, 0.5, 0.25)


@dataclass(frozen=True)
class TrackingModel:
    """What the bound needs to know of the closed loop: the servo settings (the controller's
    gain ``lambda_`` [1/s], its period ``dt`` [s], the feature filter's gain and the
    trajectory's time law) and the stated uncertainties."""

    servo: ServoSettings
    calibration_uncertainty: float
    depth_uncertainty: float
    noise_px: float = 0.0
    teaching_frames: int = 1

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> TrackingModel | None:
        """The scenario's model; ``None`` when it sets a planning margin itself (kept as given)."""
        c, sensor = scenario.constraints, scenario.sensor
        if Margins.of(c).stated:
            return None
        return cls(
            scenario.servo, c.calibration_uncertainty, c.depth_uncertainty, sensor.noise_px,
            sensor.teaching_frames,
        )  # fmt: skip

    @property
    def gain(self) -> float:
        return self.servo.gain

    @property
    def dt(self) -> float:
        return self.servo.dt

    @property
    def observer_gain(self) -> float:
        return self.servo.feature_filter_gain

    def __post_init__(self) -> None:
        depth_error_bound(self.calibration_uncertainty, self.depth_uncertainty, "depth_uncertainty")

    @property
    def depth_error_bound(self) -> float:
        """The largest relative error of the controller's depths (``(1 + d_Z) (1 + d_c) - 1``,
        :func:`vsplan.scenario.depth_error_bound`)."""
        return depth_error_bound(self.calibration_uncertainty, self.depth_uncertainty)

    @property
    def noise_margin_px(self) -> float:
        """The pixel noise's share of the margin [px]."""
        taught = 1.0 / math.sqrt(self.teaching_frames)
        loop = math.sqrt(self.gain * self.dt / 2.0)
        return NOISE_Z * self.noise_px * (taught + loop)


@dataclass(frozen=True, eq=False)
class TrackingBound:
    """The bound on the tracking error along a trajectory, at the control period.

    ``t`` (S,) [s], ``sigma`` (S,) progress, ``bound`` (S, N, 2) [px] on ``|e|`` per point and
    coordinate (u, v), ``offset`` (S, N, 2) [px] of ``s_star`` from the planned projection.
    """

    t: Array
    sigma: Array
    bound: Array
    offset: Array


def worst_velocity_error(
    camera: Camera, uv: Array, Z: Array, duv: Array, v_ff: Array, d_c: float, d_z: float
) -> Array:
    """``|f| = |J v_ff - duv|`` (S, N, 2) [px/s], the largest over real cameras whose ``fx, fy,
    cx, cy`` are each within ``d_c`` (relative) of ``camera`` and real depths whose inverse is
    each within ``d_z`` of ``1 / Z`` (see the module docstring); ``uv``, ``duv`` (S, N, 2), ``Z``
    (S, N), ``v_ff`` (S, 6).

    Without skew, a point's ``x`` depends only on ``fx, cx`` and its ``y`` on ``fy, cy``, and
    ``u' = fx (P(x) + y Q(x))``, ``v' = fy (R(y) - x T(y))``: the 16 vertices are the products of
    4 values of ``x`` and 4 of ``y``, and the terms are computed on those. ``|u' - du|`` is
    convex in ``y`` for each ``x`` (``u'`` is affine in it), so of the 4 values of ``y`` only the
    least and the largest can give its maximum; likewise ``x`` for ``v'``: 8 of the 16 vertices
    per coordinate, the same maximum (``tests/test_uncertainty.py`` compares with the 16 cameras)."""
    if camera.skew != 0.0:
        return _worst_at_vertices(camera, uv, Z, duv, v_ff, d_c, d_z)
    k = 1.0 + d_c * np.array([-1.0, 1.0])
    first, second = np.repeat(k, 2)[:, None, None], np.tile(k, 2)[:, None, None]  # (4, 1, 1): the pairs
    fx, cx, fy, cy = camera.fx * first, camera.cx * second, camera.fy * first, camera.cy * second
    iz = 1.0 / Z.T  # (N, S)
    x, y = (uv[..., 0].T - cx) / fx, (uv[..., 1].T - cy) / fy  # (4, N, S): of (fx, cx) and of (fy, cy)
    vx, vy, vz, wx, wy, wz = np.ascontiguousarray(v_ff.T)
    Pb, Rb = (x * vz - vx) * iz, (y * vz - vy) * iz  # the translation's part, per unit of 1 / Z's error
    y_ends = np.stack([y.min(axis=0), y.max(axis=0)])  # (2, N, S): where |u' - du| can be largest
    x_ends = np.stack([x.min(axis=0), x.max(axis=0)])
    du = (fx * (Pb - (1.0 + x * x) * wy))[:, None] + (fx * (x * wx + wz))[:, None] * y_ends[None]
    dv = (fy * (Rb + (1.0 + y * y) * wx))[None] - (fy * (y * wy + wz))[None] * x_ends[:, None]
    # (N, S) each; the depth term does not depend on the ends, so it is added after their largest
    fu = (np.abs(du - duv[..., 0].T).max(axis=1) + d_z * np.abs(fx * Pb)).max(axis=0)
    fv = (np.abs(dv - duv[..., 1].T).max(axis=0) + d_z * np.abs(fy * Rb)).max(axis=0)
    return np.stack([fu, fv], axis=-1).swapaxes(0, 1)


def _worst_at_vertices(
    camera: Camera, uv: Array, Z: Array, duv: Array, v_ff: Array, d_c: float, d_z: float
) -> Array:
    """:func:`worst_velocity_error` evaluated at the 16 cameras of the box's vertices (any skew)."""
    v_lin = np.concatenate([v_ff[:, :3], np.zeros_like(v_ff[:, 3:])], axis=1)
    vertices = 1.0 + d_c * np.array(list(itertools.product((-1.0, 1.0), repeat=4)))  # (16, 4)
    u, v_px, Zt = uv[..., 0].T, uv[..., 1].T, Z.T  # (N, S)
    a = image_velocity_t(camera, u, v_px, Zt, v_ff, vertices)  # f + duv at the controller's depths
    b = image_velocity_t(camera, u, v_px, Zt, v_lin, vertices)  # its change per relative error of 1/Z
    f = [(np.abs(a[j] - duv[..., j].T) + d_z * np.abs(b[j])).max(axis=0) for j in range(2)]  # (N, S) each
    return np.stack(f, axis=-1).swapaxes(0, 1)


def _feed_forward(L: Array, ds: Array) -> Array:
    """The controller's feed-forward twists ``L+ ds`` (S, 6) for ``L`` (S, 2N, 6), ``ds`` (S, 2N):
    the least-squares solution, by the normal equations (``pinv`` where ``L`` is singular)."""
    Lt = np.swapaxes(L, -1, -2)
    try:
        return np.linalg.solve(Lt @ L, (Lt @ ds[..., None]))[..., 0]
    except np.linalg.LinAlgError:
        return np.einsum("sij,sj->si", np.linalg.pinv(L), ds)


def tracking_bound(trajectory: FeatureTrajectory, model: TrackingModel) -> TrackingBound:
    """The bound of the module docstring along ``trajectory`` (its camera is the controller's)."""
    cam = trajectory.camera
    t = np.arange(trajectory.start_s, trajectory.duration + model.dt / 2, model.dt)
    sigma, dsigma = trajectory.progress(t)
    uv, duv, Z = trajectory.at_progress(sigma, dsigma)
    xy = cam.xy_from_uv(uv)
    ds = (cam.xy_from_uv(uv + duv) - xy).reshape(len(t), -1)  # normalized, per second
    v_ff = _feed_forward(point_interaction(xy, Z), ds)
    d_z = model.depth_error_bound
    f = worst_velocity_error(cam, uv, Z, duv, v_ff, model.calibration_uncertainty, d_z)
    gain = model.gain * (1.0 - d_z)  # depths too small slow the feedback down as much
    a = math.exp(-gain * model.dt)
    K = model.observer_gain  # the observer's features lag the truth by eps, which the feedback sees
    eps = first_order_filter(1.0 - K, (1.0 - K) * model.dt * f) if K < 1.0 else np.zeros_like(f)
    push = f + model.gain * (1.0 + d_z) * eps  # de/dt = -lambda_ (e + eps) + f
    out = first_order_filter(a, (1.0 - a) / gain * push)  # db/dt = -gain b + |push|, held over each period
    return TrackingBound(t, sigma, out, trajectory.offset(sigma))


#: Samples per block of :func:`first_order_filter`.
_BLOCK = 64


def first_order_filter(a: float, c: Array) -> Array:
    """``b_k = a b_{k-1} + c_k`` from ``b_{-1} = 0`` along the first axis of ``c`` (K, ...), for
    ``0 <= a <= 1``: by blocks of ``_BLOCK`` samples, each one matrix product with the powers of
    ``a`` (a loop over the samples is 5x slower for a plan's thousand control periods)."""
    K = len(c)
    flat = c.reshape(K, -1)
    i = np.arange(_BLOCK)
    powers = np.tril(a ** np.maximum(i[:, None] - i[None, :], 0))  # (L, L): a^(i - j) for j <= i
    decay = a ** (i + 1)  # the carry from the previous block
    out = np.empty_like(flat)
    carry = np.zeros(flat.shape[1])
    for start in range(0, K, _BLOCK):
        block = flat[start : start + _BLOCK]
        L = len(block)
        out[start : start + L] = powers[:L, :L] @ block + decay[:L, None] * carry
        carry = out[start + L - 1]
    return out.reshape(c.shape)


def margin_profile(trajectory: FeatureTrajectory, model: TrackingModel) -> MarginProfile:
    """The extra planning margins along ``trajectory`` (see the module docstring)."""
    tb = tracking_bound(trajectory, model)
    extra = row_max(np.moveaxis(tb.bound + np.abs(tb.offset), 1, -1)) + model.noise_margin_px  # (S, 2)
    sigma, keep = np.unique(tb.sigma, return_index=True)
    return MarginProfile(sigma, extra[keep])


def plan_with_uncertainty(
    problem: PlanningProblem,
    model: TrackingModel | None,
    *,
    uv_start: Array | None = None,
    uv_end: Array | None = None,
    start_s: float = 0.0,
    duration_s: float | None = None,
    law: TimeLaw | None = None,
) -> Plan:
    """Plan ``problem`` with the margins that ``model``'s uncertainties call for.

    ``uv_start``, ``uv_end`` (N, 2) [px]: the features measured in the initial and desired
    images, when known (their offsets from the projection then count, see the module docstring);
    without them, the projections. ``start_s``, ``duration_s``: the timing of the trajectory
    that will track the plan (see :class:`~vsplan.planning.trajectory.FeatureTrajectory`; default: from the
    start, over the plan's own duration and time law; ``law``, the episode's time law, with
    ``duration_s``). Plans until the plan keeps the margins derived from itself, each round
    with the larger of all margins derived so far (after ``MAX_ROUNDS`` plans with margins, or
    when a round's margins have no solution, the last plan with margins that had one; a problem
    without solution under the first margins is an :class:`~vsplan.errors.InfeasibleError`
    that names the uncertainties); the plan's ``plan_time_ms`` is the time of all rounds, its
    ``margin_excess_px`` how far its own margins exceed those it keeps (at most ``SETTLED_PX``
    when the rounds settled). Under the ``limits`` time law (and not a replan, whose duration
    is given), where the first round's margins have no solution, the rounds start again on the
    law slowed down by each of ``SLOWER_SCALES`` in turn: the plan's ``time_scale``. Without a
    model (a scenario that sets its planning margin), the plain plan.
    """
    if model is None:
        return plan(problem)
    start = time.perf_counter()
    base = problem.replaced(margin_profile=None)  # its rounds share what it derives (hull, straight path)
    slower = model.servo.timing == "limits" and duration_s is None  # a replan keeps its duration
    scales = SLOWER_SCALES if slower else (1.0,)
    clock = _Stages()
    for k, scale in enumerate(scales):
        try:
            current = _rounds(base, model, scale, uv_start, uv_end, start_s, duration_s, law, clock)
            break
        except _NoMarginsError as e:
            if k == len(scales) - 1:
                raise _with_margins(e.error, e.profile, model, scales[1:]) from None
    total_ms = (time.perf_counter() - start) * 1e3
    return replace(current, plan_time_ms=total_ms, plans=clock.plans, stage_ms=dict(clock.ms))


class _Stages:
    """The plans made by the rounds, and the time [ms] of their stages (:attr:`Plan.stage_ms`)."""

    def __init__(self) -> None:
        self.plans, self.ms = 0, {"plans": 0.0, "bounds": 0.0}

    def plan(self, problem: PlanningProblem) -> Plan:
        start = time.perf_counter()
        try:
            return plan(problem)
        finally:
            self.plans += 1
            self.ms["plans"] += (time.perf_counter() - start) * 1e3

    def bound(self, trajectory: FeatureTrajectory, model: TrackingModel) -> MarginProfile:
        start = time.perf_counter()
        out = margin_profile(trajectory, model)
        self.ms["bounds"] += (time.perf_counter() - start) * 1e3
        return out


class _NoMarginsError(Exception):
    """The first round's margins had no solution (``error``, with those margins ``profile``)."""

    def __init__(self, error: InfeasibleError, profile: MarginProfile) -> None:
        super().__init__(str(error))
        self.error, self.profile = error, profile


def _rounds(
    base: PlanningProblem,
    model: TrackingModel,
    scale: float,
    uv_start: Array | None,
    uv_end: Array | None,
    start_s: float,
    duration_s: float | None,
    law: TimeLaw | None,
    clock: _Stages,
) -> Plan:
    """The rounds of :func:`plan_with_uncertainty` for a trajectory with ``time_scale`` ``scale``,
    each plan and bound made and timed by ``clock``; :class:`_NoMarginsError` where the first
    round's margins have no solution."""

    def trajectory(p: Plan) -> FeatureTrajectory:  # the one that will track p
        if duration_s is None:
            return planned_trajectory(p, model.servo, uv_start, uv_end)
        ends = _ends(p, uv_start, uv_end)
        return FeatureTrajectory.replanned(
            p, camera=p.problem.camera, servo=model.servo, duration=duration_s, uv_start=ends[0],
            uv_end=ends[1], start_s=start_s, law=law,
        )  # fmt: skip

    current = replace(clock.plan(base), time_scale=scale)
    derived = clock.bound(trajectory(current), model)
    profile = derived
    for round_ in range(MAX_ROUNDS):
        seed = (current.sigmas, current.configurations) if current.joint_space else None
        sep = {"separation": current.problem.separation, "separate": current.problem.separate}
        try:
            current = replace(
                clock.plan(base.replaced(margin_profile=profile, joint_seed=seed, **sep)), time_scale=scale
            )
        except InfeasibleError as error:
            if round_ == 0:
                raise _NoMarginsError(error, profile) from None
            break  # the margins grew past what has a solution: the last plan that had one
        derived = clock.bound(trajectory(current), model)
        kept = profile.at(derived.sigma)
        excess = max(float((derived.extra - kept).max()), 0.0)
        if np.all(derived.extra <= kept + SETTLED_PX):
            break
        profile = MarginProfile(derived.sigma, np.maximum(derived.extra, kept))
    return replace(current, margin_excess_px=excess)


def _with_margins(
    error: InfeasibleError, profile: MarginProfile, model: TrackingModel, slowed: tuple[float, ...] = ()
) -> InfeasibleError:
    """``error`` of a plan with the margins ``profile``, saying that they come from ``model``'s
    stated uncertainties and how to change them (the user may have set no margin at all), and
    at which ``slowed`` time scales it was tried too."""
    u, v = profile.largest
    also = ""
    if slowed:
        also = f" (with the time law slowed down to {slowed[-1]:g} of the speed limits too)"
    return InfeasibleError(
        f"{error}; the margins included up to {u:.1f} / {v:.1f} px (u / v) for the stated "
        f"uncertainties{also} (constraints.calibration_uncertainty = {model.calibration_uncertainty:g}, "
        f"constraints.depth_uncertainty = {model.depth_uncertainty:g}, sensor.noise_px = "
        f"{model.noise_px:g}): lower them, or set constraints.planning_margin_px",
        waypoint=error.waypoint,
        groups=error.groups,
    )


def planned_trajectory(
    p: Plan, servo: ServoSettings, uv_start: Array | None = None, uv_end: Array | None = None
) -> FeatureTrajectory:
    """The trajectory that ``planned`` tracks along ``p`` from the start of an episode, timed by
    ``servo``'s time law (:meth:`~vsplan.planning.trajectory.FeatureTrajectory.timed`), from the features
    ``uv_start`` to ``uv_end`` (N, 2) [px] measured in the two images (default: the
    projections at the path's ends)."""
    ends = _ends(p, uv_start, uv_end)
    return FeatureTrajectory.timed(
        p, planned=True, camera=p.problem.camera, servo=servo, uv_start=ends[0], uv_end=ends[1]
    )


def _ends(p: Plan, uv_start: Array | None, uv_end: Array | None) -> tuple[Array, Array]:
    """The features at the ends of ``p``'s trajectory: those given, or the projections."""
    uv, _ = p.problem.camera.project_batch(p.problem.points_w, *p.poses(np.array([0.0, 1.0])))
    return (uv[0] if uv_start is None else uv_start, uv[1] if uv_end is None else uv_end)


def plan_scenario(scenario: Scenario) -> Plan:
    """The plan of ``scenario`` as ``vsplan plan`` makes it: from its poses, with the margins
    its uncertainties call for (those of the projected images: no measured ones yet)."""
    problem = PlanningProblem.from_scenario(scenario)
    return plan_with_uncertainty(problem, TrackingModel.from_scenario(scenario))
