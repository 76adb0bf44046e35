"""Markers kept apart in the image: the planner's rounds with linearized separation rows.

The paper's constraints keep every feature inside the image; they do not keep two features
apart, and a plan that moves the camera off the straight line can bring the images of two
markers together until a detector sees one blob (``random_s22_001``: the straight path keeps
markers 2 and 4 9.3 px apart, the plan made them overlap by 2.4 px, and the closed loop lost
them). The gap between two markers' images (:mod:`vsplan.constraints.separation`) is not linear
in the camera centre, so it enters the QP as rows linearized about a path, in rounds:

1. Plan as usual. Evaluate the least gap of every pair of markers along the plan (at the
   waypoints, and at the dense samples where a gap may dip between them: :func:`least_gaps`).
2. A pair whose least gap is below what it must keep by more than ``SEPARATION_TOL_PX`` joins the
   separated pairs (and stays). What a pair must keep is ``[constraints] separation_px``, or
   less where an end view has less (the views are given; the detector took them).
3. Plan again with a :class:`~vsplan.constraints.separation.SeparationConstraint` of the
   separated pairs, linearized at the last plan's centre at each progress (its exact residual
   in the dense check), and go to 1: a Newton step on the gap per round, the plan's centres
   moved until the true gaps hold (at most ``MAX_SEPARATION_ROUNDS`` plans more). The rows of
   every round stay (cuts about each round's path: with the last round's rows only, the path of
   ``random_s22_001`` swung back and forth and its least gap did not settle in 6 rounds; with
   all of them it rose in every round, -2.9, 1.8, 3.5, 3.9 px), and a round keeps the last
   round's rotation (with ``rotation = "adapt"`` it is not turned again).
4. Where a round has no solution, the last plan is kept, its shortfall said
   (``Plan.separation_short_px``; ``vsplan plan`` prints it).

The uncertainty margins' rounds (:mod:`vsplan.planning.uncertainty`) start each plan from the rows of
the last, and do not try again where no path kept the markers apart.

A plan whose markers keep their gaps is the plan of step 1, to the last bit. The rounds apply
to targets of at most ``SEPARATION_MAX_POINTS`` points (pairs grow as ``N^2``; the plan of a
larger target reports no gaps), and the gap is that of the planned
features: the tracking error the uncertainty margins allow for moves both markers of a close
pair alike, and is not added to it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import camera_points
from vsplan.constraints.separation import Separation, image_radius
from vsplan.errors import InfeasibleError, SolverError
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import Plan, path_poses, samples_per_segment, segment_samples

__all__ = [
    "GAP_TOL_PX",
    "MAX_SEPARATION_ROUNDS",
    "SEPARATION_MAX_POINTS",
    "SEPARATION_TOL_PX",
    "applies",
    "least_gaps",
    "pairs",
    "required_gaps",
    "separated",
]

Array = NDArray[np.float64]

#: A pair is separated when its least gap along the plan is below what it must keep by more [px].
SEPARATION_TOL_PX = 0.1
#: Plans with separation rows after the first, at most.
MAX_SEPARATION_ROUNDS = 6
#: What a segment's gap may dip below its chord beyond its second difference's share [px].
SAMPLE_SLACK_PX = 0.01
#: :func:`least_gaps` is at most this above the least gap over the dense samples [px].
GAP_TOL_PX = 0.05
#: Targets of more points are not checked.
SEPARATION_MAX_POINTS = 16


@functools.cache
def pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The pairs ``(a, b)``, ``a < b``, of ``n`` points (read-only arrays)."""
    a, b = np.triu_indices(n, 1)
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b


def applies(problem: PlanningProblem) -> bool:
    """Whether the planner keeps ``problem``'s markers apart (see the module docstring)."""
    return 2 <= len(problem.points_w) <= SEPARATION_MAX_POINTS


def least_gaps(plan: Plan) -> Array:
    """The least gap (P,) [px] of every pair of :func:`pairs` along ``plan``'s path (the planned
    features, the camera model of its problem), to ``GAP_TOL_PX``: at the waypoints, and at the
    dense samples (:func:`vsplan.planning.result.dense_samples`) of the segments where it may be less by
    more. A gap is smooth along a segment: it leaves the chord between its ends' values by about
    an eighth of its second difference there; a segment is sampled where a pair's lesser end,
    less the larger second difference at its ends (eight times that estimate) and
    ``SAMPLE_SLACK_PX``, is below the pair's least gap so far by more than ``GAP_TOL_PX``
    (``tests/test_separation.py`` compares with every sample)."""
    problem = plan.problem
    sig, t = plan.sigmas, plan.planned_positions
    uv, rho = _images(problem, plan.rotations, t)
    g = _gaps(uv, rho)  # (M, P)
    least = g.min(axis=0)
    if len(g) > 2:
        d2 = np.abs(g[2:] - 2.0 * g[1:-1] + g[:-2])  # at the interior waypoints
        d2 = np.concatenate([d2[:1], d2, d2[-1:]])  # the ends take their neighbour's
        low = np.minimum(g[:-1], g[1:]) - np.maximum(d2[:-1], d2[1:]) - SAMPLE_SLACK_PX  # (M - 1, P)
        open_ = np.flatnonzero((low < least - GAP_TOL_PX).any(axis=1))
    else:
        open_ = np.arange(len(g) - 1)
    if len(open_):
        seg, lam = segment_samples(samples_per_segment(uv), open_)  # those of dense_samples
        s = sig[seg] + lam * (sig[seg + 1] - sig[seg])
        least = np.minimum(
            least, _gaps(*_images(problem, *path_poses(problem.rotation_path, sig, t, s))).min(axis=0)
        )
    return least


def _images(problem: PlanningProblem, R: Array, t: Array) -> tuple[Array, Array]:
    """The markers' pixels (M, N, 2) and image radii (M, N) [px] from the poses ``R``, ``t``."""
    X = camera_points(problem.points_w, R, t)
    uv, _ = problem.camera.project_camera(X)
    return uv, image_radius(problem.camera, X, problem.marker_radius_m)


def _gaps(uv: Array, rho: Array) -> Array:
    """The gaps (M, P) [px] of every pair of :func:`pairs` from the markers' pixels (M, N, 2) and
    image radii (M, N) (:func:`vsplan.constraints.separation.marker_gaps`, for all points at once)."""
    a, b = pairs(uv.shape[1])
    d = uv[:, a] - uv[:, b]
    return np.hypot(d[..., 0], d[..., 1]) - rho[:, a] - rho[:, b]


def required_gaps(problem: PlanningProblem) -> Array:
    """What each pair (P,) must keep [px]: ``separation_px``, or an end view's gap where less."""
    ends = [problem.T_wc_initial, problem.T_wc_desired]
    R, t = np.array([T.R for T in ends]), np.array([T.t for T in ends])
    return np.minimum(problem.settings.separation_px, _gaps(*_images(problem, R, t)).min(axis=0))


def separated(
    problem: PlanningProblem, plan_once: Callable[[PlanningProblem, Plan | None], Plan]
) -> tuple[Plan, float | None, float | None]:
    """The plan of ``problem`` by ``plan_once(problem, previous)``, in rounds with separation rows
    where markers come too close (module docstring; ``previous`` the last round's plan, whose
    rotation a round keeps, ``None`` at first), its least gap of any pair [px] and how far a
    pair's falls short of what it must keep [px] (``None``, ``None`` when the planner does not
    keep markers apart)."""
    current = plan_once(problem, None)
    if not applies(problem):
        return current, None, None
    gaps, wanted = least_gaps(current), problem.settings.separation_px
    if gaps.min() >= wanted - SEPARATION_TOL_PX:  # every pair keeps it (what a pair must keep is no more)
        return current, float(gaps.min()), 0.0
    required = required_gaps(problem)
    a, b = pairs(len(problem.points_w))
    kept, cuts = np.zeros(len(a), dtype=bool), problem.separation
    for _ in range(MAX_SEPARATION_ROUNDS if problem.separate else 0):  # (no path did, with less margin)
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
        gaps = least_gaps(current)
    return current, float(gaps.min()), float(np.maximum(required - gaps, 0.0).max())
