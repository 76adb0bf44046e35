"""An episode's figures (:func:`summary`, what ``vsplan run --json`` prints) and its convergence test."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from vsplan.planning.result import Plan
from vsplan.planning.uncertainty import SETTLED_PX
from vsplan.rotations import rotation_angle
from vsplan.scenario import arm_mount
from vsplan.settings.records import Scenario
from vsplan_sim.records import EpisodeResult

__all__ = ["convergence_threshold_px", "summary", "unsettled"]

Array = NDArray[np.float64]

#: Convergence test: the feature error averaged over n frames may exceed ``convergence_px`` by
#: this many standard deviations of that mean, ``sigma / sqrt(n)`` per coordinate.
CONVERGENCE_Z = 3.0


def convergence_threshold_px(scenario: Scenario) -> float:
    """The largest feature error [px], averaged over ``convergence_window`` frames, that counts as
    converged: ``convergence_px + CONVERGENCE_Z * noise_px / sqrt(convergence_window)``.

    Without noise this is ``convergence_px``. With Gaussian pixel noise of ``sigma`` the mean of
    ``n`` frames still scatters by ``sigma / sqrt(n)`` per coordinate around where the features
    really are, so a camera at the goal passes the test (a 3-sigma excursion of one point of N
    fails it, about 1 % per point and frame, and the next frame is tested again), while a camera
    whose features are off by more than that scatter does not.
    """
    servo, sigma = scenario.servo, scenario.sensor.noise_px
    return servo.convergence_px + CONVERGENCE_Z * sigma / math.sqrt(servo.convergence_window)


def _least(values: Array) -> float | None:
    """The least value but NaN (not measured), ``-inf`` included (behind the camera); ``None``
    when there is none (no step, nothing measured)."""
    measured = values[~np.isnan(values)]
    return float(measured.min()) if measured.size else None


def unsettled(plan: Plan) -> bool:
    """Whether ``plan``'s margin rounds ended unsettled (its own margins exceed those it keeps)."""
    return plan.margin_excess_px is not None and plan.margin_excess_px > SETTLED_PX


def _replans(result: EpisodeResult) -> dict | None:
    """How many replans ran in the loop, how many failed, and their time [ms]; ``None`` when
    the scenario does not replan."""
    if result.scenario.replan_period_s is None:
        return None
    ms = np.array(result.replan_ms)
    return {
        "count": len(ms),
        "failed": result.replan_failures,
        "unsettled": result.replan_unsettled,
        "median_ms": float(np.median(ms)) if len(ms) else None,
        "max_ms": float(ms.max()) if len(ms) else None,
    }


def _law_ms(result: EpisodeResult) -> dict | None:
    """The controller's own time per control step [ms], median and max; ``None`` without steps."""
    if not result.law_ms:
        return None
    ms = np.array(result.law_ms)
    return {"median": float(np.median(ms)), "max": float(ms.max())}


def _joint_margin(result: EpisodeResult) -> float | None:
    """The least distance of any joint to its limit over the steps [rad] (negative: a joint
    left its range); ``None`` for the free camera or an episode of zero steps."""
    mount = arm_mount(result.scenario.robot)
    if mount is None or not result.steps:
        return None
    return float(mount.arm.limit_margin(np.array([r.q for r in result.steps])).min())


def _peak_acceleration(positions: Array, dt: float) -> float | None:
    """The largest acceleration [m/s^2] of the camera centre ``positions`` (n, 3), one per
    control period ``dt`` (second differences)."""
    if len(positions) < 3:
        return None
    return float(np.linalg.norm(np.diff(positions, n=2, axis=0), axis=1).max() / dt**2)


def _workspace_excess(s: Scenario, positions: Array) -> float | None:
    """The farthest [m] the camera centre ``positions`` (n, 3) went outside the scenario's
    workspace box (0 inside it), or ``None`` without a box."""
    lo, hi = s.constraints.workspace_min, s.constraints.workspace_max
    if lo is None or len(positions) == 0:
        return None
    out = np.maximum(lo - positions, 0.0) + np.maximum(positions - hi, 0.0)
    return float(np.linalg.norm(out, axis=1).max())


def _push_summary(result: EpisodeResult) -> dict | None:
    """The ``[faults] push`` fault: when it was set and when it displaced the camera (``None``:
    it did not, the episode having ended first), or ``None`` without one."""
    faults = result.scenario.faults
    if faults.push_at_s is None:
        return None
    return {
        "at_s": faults.push_at_s,
        "position_m": list(faults.push_position_m),
        "applied_at_s": result.pushed_at_s,
    }


def summary(result: EpisodeResult) -> dict:
    """The figures of an episode, as printed by ``vsplan run --json`` (``None`` where an episode
    of zero steps, one whose teaching failed, has no value)."""
    s, steps = result.scenario, result.steps
    cam, n, N = s.camera, len(steps), len(s.target_points)
    detected = np.array([r.uv_detected for r in steps]).reshape(n, N, 2)
    with np.errstate(invalid="ignore"):
        m_det = cam.margin(detected)
    positions = np.array([r.T_wc.t for r in steps]).reshape(n, 3)
    R = np.array([r.T_wc.R for r in steps]).reshape(n, 3, 3)
    m_true = cam.margins_batch(s.target_points_world, R, positions)
    last = steps[-1] if steps else None
    final_error = np.linalg.norm(last.uv_detected - result.uv_star, axis=1) if last else np.full(N, np.nan)
    bridged = np.array([r.bridged for r in steps]).reshape(n, N)
    busy = sum(result.timings_s.values())
    return {
        "scenario": s.name,
        "controller": result.controller,
        "sensor": result.sensor,
        "status": result.status,
        "message": result.message,
        "converged": result.converged,
        "steps": n,
        "dt_s": s.servo.dt,
        "convergence_threshold_px": convergence_threshold_px(s),
        "final_feature_error_px": float(np.nanmax(final_error)) if np.isfinite(final_error).any() else None,
        "final_position_error_m": float(np.linalg.norm(last.T_wc.t - s.T_wc_desired.t)) if last else None,
        "final_rotation_error_rad": rotation_angle(last.T_wc.R.T @ s.T_wc_desired.R) if last else None,
        "min_margin_px": {"detected": _least(m_det), "true": _least(m_true)},
        "bridged_frames": int(bridged.any(axis=1).sum()),
        "bridged_features": int(bridged.sum()),
        "margin_px": s.constraints.margin_px,
        "path_length_m": float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()),
        "peak_acceleration_m_s2": _peak_acceleration(positions, s.servo.dt),
        "workspace_excess_m": _workspace_excess(s, positions),
        "straight_line_length_m": float(np.linalg.norm(s.T_wc_desired.t - s.T_wc_initial.t)),
        "trajectory_duration_s": result.trajectory_duration_s,
        "min_joint_margin_rad": _joint_margin(result),
        "replans": _replans(result),
        "uncertainty_excess_px": None if result.plan is None else result.plan.margin_excess_px,
        "plan_min_separation_px": None if result.plan is None else result.plan.min_separation_px,
        "plan_separation_short_px": None if result.plan is None else result.plan.separation_short_px,
        "control_law_ms": _law_ms(result),
        "saturated_steps": result.saturated_steps,
        "push": _push_summary(result),
        "controller_stats": result.controller_stats,
        "wall_time_s": result.wall_time_s,
        "ms_per_step": 1e3 * busy / n if n else None,
        "ms_per_step_split": {k: 1e3 * v / n if n else None for k, v in result.timings_s.items()},
    }
