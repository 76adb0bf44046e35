"""Markers kept apart in the image: the planner's rounds with linearized separation rows.

The paper's constraints keep every feature inside the image; they do not keep two features
apart, and a plan that moves the camera off the straight line can bring the images of two
markers together until a detector sees one blob (``random_s22_001``: the straight path keeps
markers 2 and 4 9.3 px apart, the plan made them overlap by 2.4 px, and the closed loop lost
them). The gap between two markers' images (:mod:`vsplan.constraints.separation`) is not linear
in the camera centre, so it enters the QP as rows linearized about a path, in rounds:

1. Plan as usual. Evaluate the gap of every pair of markers along the plan (at the waypoints
   and the dense samples between them, :func:`vsplan.plan.dense_samples`).
2. A pair whose least gap is below what it must keep by more than ``SEPARATION_TOL_PX`` joins the
   separated pairs (and stays). What a pair must keep is ``[constraints] separation_px``, or
   less where an end view has less (the views are given; the detector took them).
3. Plan again with a :class:`~vsplan.constraints.separation.SeparationConstraint` of the
   separated pairs, linearized at the last plan's centre at each progress (its exact residual
   in the dense check), and go to 1: a Newton step on the gap per round, the plan's centres
   moved until the true gaps hold (at most ``MAX_SEPARATION_ROUNDS`` plans more).

A plan whose markers keep their gaps is the plan of step 1, to the last bit. The rounds apply
to targets of at most ``SEPARATION_MAX_POINTS`` points (pairs grow as ``N^2``; a target of
more is a pattern found otherwise than as separate blobs), and the gap is that of the planned
features: the tracking error the uncertainty margins allow for moves both markers of a close
pair alike, and is not added to it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import camera_points
from vsplan.constraints.separation import Separation, image_radius, marker_gaps
from vsplan.errors import InfeasibleError, SolverError
from vsplan.plan import Plan, dense_samples, path_poses
from vsplan.problem import PlanningProblem

__all__ = [
    "MAX_SEPARATION_ROUNDS",
    "SEPARATION_MAX_POINTS",
    "SEPARATION_TOL_PX",
    "least_gaps",
    "separated",
]

Array = NDArray[np.float64]

#: A pair is separated when its least gap along the plan is below what it must keep by more [px].
SEPARATION_TOL_PX = 0.1
#: Plans with separation rows after the first, at most.
MAX_SEPARATION_ROUNDS = 6
#: Targets of more points are not checked.
SEPARATION_MAX_POINTS = 16


def pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The pairs ``(a, b)``, ``a < b``, of ``n`` points."""
    return np.triu_indices(n, 1)


def applies(problem: PlanningProblem) -> bool:
    """Whether the separation rounds run for ``problem`` (see the module docstring)."""
    return problem.separate and 2 <= len(problem.points_w) <= SEPARATION_MAX_POINTS


def least_gaps(plan: Plan) -> Array:
    """The least gap (P,) [px] of every pair of :func:`pairs` along ``plan``'s path (the planned
    features, the camera model of its problem): at the waypoints, and at the dense samples
    (:func:`vsplan.plan.dense_samples`) of the segments where it could be less. Along a segment
    a gap falls below the lesser of its ends' by at most what the two images move and grow over
    it (twice their change between the ends, for the curve of the path between them)."""
    problem = plan.problem
    sig, t = plan.sigmas, plan.planned_positions
    a, b = pairs(len(problem.points_w))
    uv, rho = _images(problem, plan.rotations, t)
    g = np.linalg.norm(uv[:, a] - uv[:, b], axis=-1) - rho[:, a] - rho[:, b]  # (M, P)
    least = g.min(axis=0)
    change = np.linalg.norm(np.diff(uv, axis=0), axis=-1) + np.abs(np.diff(rho, axis=0))  # (M - 1, N)
    low = np.minimum(g[:-1], g[1:]) - 2.0 * (change[:, a] + change[:, b])  # (M - 1, P)
    open_ = np.flatnonzero((low < least).any(axis=1))  # segments that may hold a pair's least gap
    seg, lam = dense_samples(problem, sig, t)
    inside = np.isin(seg, open_)
    if inside.any():
        s = sig[seg[inside]] + lam[inside] * (sig[seg[inside] + 1] - sig[seg[inside]])
        R_s, t_s = path_poses(problem.rotation_path, sig, t, s)
        least = np.minimum(least, _pair_gaps(problem, R_s, t_s).min(axis=0))
    return least


def _pair_gaps(problem: PlanningProblem, R: Array, t: Array) -> Array:
    """The gaps (..., P) [px] of every pair of :func:`pairs` from the poses ``R``, ``t``."""
    a, b = pairs(len(problem.points_w))
    M = problem.points_w
    return marker_gaps(problem.camera, M[a], M[b], problem.marker_radius_m, R, t)[0]


def _images(problem: PlanningProblem, R: Array, t: Array) -> tuple[Array, Array]:
    """The markers' pixels (M, N, 2) and image radii (M, N) [px] from the poses ``R``, ``t``."""
    uv, _ = problem.camera.project_batch(problem.points_w, R, t)
    return uv, image_radius(problem.camera, camera_points(problem.points_w, R, t), problem.marker_radius_m)


def required_gaps(problem: PlanningProblem) -> Array:
    """What each pair (P,) must keep [px]: ``separation_px``, or an end view's gap where less."""
    ends = [problem.T_wc_initial, problem.T_wc_desired]
    R, t = np.array([T.R for T in ends]), np.array([T.t for T in ends])
    return np.minimum(problem.settings.separation_px, _pair_gaps(problem, R, t).min(axis=0))


def separated(problem: PlanningProblem, plan_once: Callable[[PlanningProblem, Plan | None], Plan]) -> Plan:
    """The plan of ``problem`` by ``plan_once(problem, previous)``, in rounds with separation rows
    where markers come too close (module docstring; ``previous`` the last round's plan, whose
    rotation a round keeps, ``None`` at first); its ``min_separation_px`` the least gap of any
    pair (``None`` when the rounds do not apply)."""
    current = plan_once(problem, None)
    if not applies(problem):
        return current
    required = required_gaps(problem)
    a, b = pairs(len(problem.points_w))
    kept, cuts = np.zeros(len(a), dtype=bool), problem.separation
    for _ in range(MAX_SEPARATION_ROUNDS):
        gaps = least_gaps(current)
        short = gaps < required - SEPARATION_TOL_PX
        if not short.any():
            break
        kept |= short
        M, path = problem.points_w, (current.sigmas, current.planned_positions)
        cuts = (*cuts, Separation(M[a[kept]], M[b[kept]], required[kept], *path))
        try:
            current = plan_once(problem.replaced(separation=cuts), current)
        except (InfeasibleError, SolverError):  # no path keeps them apart: the last plan, its gap said
            current = replace(current, problem=current.problem.replaced(separate=False))
            break
    else:
        gaps = least_gaps(current)
    short = float(np.maximum(required - gaps, 0.0).max())
    return replace(current, min_separation_px=float(gaps.min()), separation_short_px=short)
