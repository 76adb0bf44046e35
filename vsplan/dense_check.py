"""The planner's dense check between waypoints: where a segment of the path violates a row.

Between two waypoints ``a`` and ``b`` the camera centre moves on the segment and the rotation
follows the path's (``problem.rotation_path``: the geodesic, or the turned rotation, see
:mod:`vsplan.plan`). Each segment is sampled so that no point of the problem moves
more than ``PX_PER_SAMPLE`` in the image between samples (:func:`vsplan.plan.samples_of_image`);
a sample violates a row when its residual exceeds the interpolation of that row's residuals at
the two ends (clipped at zero: zero between feasible waypoints; the ends of the path may sit
between the margin and the planning margin) by more than a tolerance of ``SEGMENT_TOL_PX``
pixels, as a distance (``Z_min / f_max`` of the sample).

Most rows cannot come near that along a segment, and are not evaluated at its samples. A row of
a point ``M_k`` (visibility, depth: ``r = -n . X_c + c`` with ``X_c = R^T (M_k - t)`` the
camera-frame point and ``n`` a unit vector of the camera frame) changes along the segment at
most by

    D = l + rho (theta + eps)     per unit of the segment's parameter,

with ``l = |t_b - t_a|``, ``theta`` the angle the rotation turns along the segment, ``rho = max(|M_k - t_a|,
|M_k - t_b|)`` (the distance to a point is convex along a line, so ``|X_c| <= rho``), and
``eps`` the change of ``n`` that margins varying along the path cause (``|d n| <= |d alpha| /
|alpha|``, ``|alpha| >= f``: the margins' total variation over the segment divided by the focal
length). So ``r <= min(r_a + lam D, r_b + (1 - lam) D) <= (r_a + r_b + D) / 2``: a row with
``r_a + r_b + D < 0`` stays feasible over the whole segment, below what it is allowed, and only
the other (segment, point) pairs are evaluated, at every sample of the segment. Rows that do not
depend on the rotation (``rotation_free``, the workspace box) are linear along a segment and
never exceed the interpolation; other constraints are evaluated at every sample. The samples
and the worst sample of each violating segment are those of the full evaluation (a row left out
is below zero excess at every sample of its segment).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints import Constraint
from vsplan.plan import samples_of_image
from vsplan.problem import PlanningProblem
from vsplan.support import margin_change

__all__ = ["SEGMENT_TOL_PX", "segment_violations"]

Array = NDArray[np.float64]

#: A dense sample violates a row when it exceeds the allowed residual by the distance [m] that
#: moves the nearest point this many pixels in the image (Z_min / f_max of the sample).
SEGMENT_TOL_PX = 0.02


def segment_violations(
    problem: PlanningProblem, sig: Array, R_wp: Array, t_wp: Array, full: PlanningProblem | None = None
) -> Array:
    """Progress of the worst dense sample of every segment that violates a row (sorted), for
    waypoints at progress ``sig`` (M,) with rotations ``R_wp`` (M, 3, 3) and centres ``t_wp``
    (M, 3) [m].

    ``full``: the problem with all the target's points, when ``problem`` keeps only its support
    points (:mod:`vsplan.support`). Another point's residual never exceeds the largest of the
    kept ones, so it can only matter at a sample where that largest residual is more than the
    sample's excess (a row allowed a positive residual by its ends, as at the ends of the path);
    there the other points are checked too, with the same bound."""
    X_wp = (problem.points_w - t_wp[:, None, :]) @ R_wp  # (M, N, 3): the points from the waypoints
    uv, Z = problem.camera.project_camera(X_wp)
    seg, lam = samples_of_image(uv)
    if len(seg) == 0:
        return np.zeros(0)
    samples = _Samples.along(sig, t_wp, seg, lam)
    dist = np.sqrt(np.einsum("mnj,mnj->mn", X_wp, X_wp))
    reach = _reach(problem, sig[:-1], sig[1:], t_wp[:-1], t_wp[1:], dist[:-1], dist[1:])
    excess = np.full(len(seg), -np.inf)  # before the tolerance
    largest = np.full(len(seg), -np.inf)  # the largest residual of a point row
    for c_wp, c_s in zip(problem.constraints(sig), problem.constraints(samples.s), strict=True):
        if getattr(c_wp, "rotation_free", False):
            continue
        if hasattr(c_wp, "residual_camera"):
            own = c_wp.points_w is problem.points_w
            r_wp = c_wp.residual_camera(X_wp) if own else _residual(c_wp, R_wp, t_wp)  # (M, m)
            seg_reach = (
                reach
                if own
                else _points_reach(problem, sig[:-1], sig[1:], t_wp[:-1], t_wp[1:], c_wp.points_w)
            )
            i, e, top = _point_rows(problem, c_s, r_wp[:-1], r_wp[1:], seg_reach, samples)
            np.maximum.at(largest, i, top)
        else:  # every row at every sample
            r_wp = _residual(c_wp, R_wp, t_wp)
            i = np.arange(len(seg))
            res = _residual(c_s, problem.rotation_path.rotation(samples.s), samples.t)
            e = (res - samples.allowed(i, r_wp[seg], r_wp[seg + 1])).max(axis=1, initial=-np.inf)
        np.maximum.at(excess, i, e)
    lower = _tolerance_bound(problem, Z, reach)[seg]
    if full is not None and (suspect := np.flatnonzero((largest > excess) & (largest > lower))).size:
        excess[suspect] = np.maximum(excess[suspect], _every_point(full, sig, R_wp, t_wp, seg, lam, suspect))
    over = excess > lower  # the others are not bad
    if not over.any():
        return np.zeros(0)
    excess[~over] = -np.inf
    excess[over] -= _tolerance(problem, samples.s[over], samples.t[over])
    bad = excess > 0.0
    out = []
    for j in np.unique(seg[bad]):
        k = np.flatnonzero(seg == j)
        out.append(samples.s[k[np.argmax(excess[k])]])
    return np.array(out)


@dataclass(frozen=True, eq=False)
class _Samples:
    """Dense samples numbered segment by segment: segment ``seg`` (S,), fraction ``lam`` (S,),
    progress ``s`` (S,) and camera centre ``t`` (S, 3) [m] of each."""

    seg: Array
    lam: Array
    s: Array
    t: Array

    @classmethod
    def along(cls, sig: Array, t_wp: Array, seg: Array, lam: Array) -> _Samples:
        """The samples ``seg``, ``lam`` of the waypoints at progress ``sig`` with centres ``t_wp``."""
        tT = t_wp.T
        t = (tT[:, seg] + lam * (tT[:, seg + 1] - tT[:, seg])).T  # a view of (3, S)
        return cls(seg, lam, sig[seg] + lam * (sig[seg + 1] - sig[seg]), t)

    def subset(self, k: Array, seg: Array) -> _Samples:
        """Samples ``k`` (increasing), renumbered into segments ``seg`` (len(k),)."""
        return _Samples(seg, self.lam[k], self.s[k], self.t[k])

    def allowed(self, i: Array, r_a: Array, r_b: Array) -> Array:
        """What samples ``i`` (P,) may have of rows whose residuals at the segment's ends are
        ``r_a``, ``r_b`` (P, q): their interpolation, clipped at zero."""
        lam = self.lam[i][:, None]
        return np.maximum(0.0, (1.0 - lam) * r_a + lam * r_b)


def _point_rows(
    problem: PlanningProblem, c_s: Constraint, r_a: Array, r_b: Array, reach: Array, samples: _Samples
) -> tuple[Array, Array, Array]:
    """Evaluate a point constraint (``c_s`` at the samples) where the bound of the module
    docstring does not clear it: its residuals at the ends of the J segments ``r_a``, ``r_b``
    (J, q N), ``reach`` (J, N). Returns the samples (P,) of the evaluated (sample, point) pairs,
    their excess (P,) over the point's rows, and their largest residual (P,)."""
    q, n = c_s.rows_per_point, len(c_s.points_w)
    near = (r_a + r_b).reshape(-1, q, n).max(axis=1) + reach >= 0.0
    i, k = _pairs(np.bincount(samples.seg, minlength=len(r_a)), near)
    X_c = problem.rotation_path.camera_points(samples.s[i], samples.t[i], c_s.points_w[k])
    res = _at(c_s, i).residual_camera(X_c[:, None, :])  # (P, q)
    cols = np.arange(q) * n + k[:, None]  # the rows of point k
    j = samples.seg[i][:, None]
    excess = (res - samples.allowed(i, r_a[j, cols], r_b[j, cols])).max(axis=1, initial=-np.inf)
    return i, excess, res.max(axis=1, initial=-np.inf)


def _every_point(
    problem: PlanningProblem, sig: Array, R_wp: Array, t_wp: Array, seg: Array, lam: Array, k: Array
) -> Array:
    """The excess (before the tolerance) of samples ``k`` (increasing) of ``seg``, ``lam`` over
    the rows of every point of ``problem``'s point constraints."""
    ends, local = np.unique(seg[k], return_inverse=True)  # the segments, renumbered
    samples = _Samples.along(sig, t_wp, seg, lam).subset(k, local)
    w = np.concatenate([ends, ends + 1])
    out = np.full(len(k), -np.inf)
    for c_wp, c_s in zip(problem.constraints(sig[w]), problem.constraints(samples.s), strict=True):
        if not hasattr(c_wp, "residual_camera"):
            continue  # rows of the reduced problem already
        r = _residual(c_wp, R_wp[w], t_wp[w])
        J = len(ends)
        reach = _points_reach(problem, sig[ends], sig[ends + 1], t_wp[ends], t_wp[ends + 1], c_wp.points_w)
        i, e, _ = _point_rows(problem, c_s, r[:J], r[J:], reach, samples)
        np.maximum.at(out, i, e)
    return out


def _pairs(count: Array, near: NDArray[np.bool_]) -> tuple[Array, Array]:
    """The (sample, point) pairs (P,), (P,) to evaluate: every sample of a segment ``j`` (of
    ``count[j]`` samples, numbered segment by segment) with every point ``k`` where ``near[j, k]``
    (J, N)."""
    first = np.cumsum(count) - count
    j, k = np.nonzero(near)
    n = count[j]
    pair_first = np.repeat(first[j] - (np.cumsum(n) - n), n)
    return pair_first + np.arange(n.sum()), np.repeat(k, n)


def _points_reach(
    problem: PlanningProblem, sig_a: Array, sig_b: Array, t_a: Array, t_b: Array, points_w: Array
) -> Array:
    """:func:`_reach` of segments for the points ``points_w`` (their distances computed here)."""
    dist = np.linalg.norm(points_w[None, :, :] - np.concatenate([t_a, t_b])[:, None, :], axis=-1)
    return _reach(problem, sig_a, sig_b, t_a, t_b, dist[: len(t_a)], dist[len(t_a) :])


def _reach(
    problem: PlanningProblem, sig_a: Array, sig_b: Array, t_a: Array, t_b: Array, dist_a: Array, dist_b: Array
) -> Array:
    """The bound ``D`` (J, N) [m] of the module docstring of segments from ``sig_a``, ``t_a`` to
    ``sig_b``, ``t_b`` (J,), (J, 3), from the distances (J, N) [m] of the points to both ends."""
    length = np.linalg.norm(t_b - t_a, axis=1)
    turn = problem.rotation_path.angle(sig_a, sig_b) + margin_change(problem, sig_a, sig_b)
    return length[:, None] + np.maximum(dist_a, dist_b) * turn[:, None]


def _at(c: Constraint, i: Array) -> Constraint:
    """``c``, built for a batch of progresses, at those of index ``i`` (its margins there)."""
    if hasattr(c, "margin_u") and np.ndim(c.margin_u):
        return replace(c, margin_u=np.asarray(c.margin_u)[i], margin_v=np.asarray(c.margin_v)[i])
    return c


def _residual(c: Constraint, R: Array, t: Array) -> Array:
    """``G t - h`` of ``c`` for poses ``R``, ``t`` (its ``residual`` where it has one)."""
    return c.residual(R, t) if hasattr(c, "residual") else c.rows(R).residual(t)


def _tolerance_bound(problem: PlanningProblem, Z: Array, reach: Array) -> Array:
    """A lower bound (J,) [m] of the tolerance on each segment, from the depths ``Z`` (M, N) [m]
    of the points at the waypoints: a depth changes by at most ``D`` per unit of the segment as
    well (it is minus a depth row), so it stays above ``(Z_a + Z_b - D) / 2``."""
    Z_low = ((Z[:-1] + Z[1:] - reach) / 2.0).min(axis=1)
    cam = problem.camera
    return SEGMENT_TOL_PX * np.maximum(Z_low, 0.0) / max(cam.fx, cam.fy)


def _tolerance(problem: PlanningProblem, s: Array, t: Array) -> Array:
    """The tolerance [m] (S,) at samples of progress ``s`` (S,) and centres ``t`` (S, 3):
    ``SEGMENT_TOL_PX`` at the depth of the nearest point."""
    n = len(problem.points_w)
    X_c = problem.rotation_path.camera_points(
        np.repeat(s, n), np.repeat(t, n, axis=0), np.tile(problem.points_w, (len(s), 1))
    )
    Z = X_c[:, 2].reshape(len(s), n)
    cam = problem.camera
    return SEGMENT_TOL_PX * np.maximum(Z.min(axis=1), 0.0) / max(cam.fx, cam.fy)
