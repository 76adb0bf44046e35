"""The planner's dense check between waypoints: where a segment of the path violates a row.

Between two waypoints ``a`` and ``b`` the camera centre moves on the segment and the rotation
follows the path's (``problem.rotation_path``: the geodesic, or the turned rotation, see
:mod:`vsplan.planning.result`). Each segment is sampled so that no point of the problem moves
more than ``PX_PER_SAMPLE`` in the image between samples (:func:`vsplan.planning.result.samples_of_image`);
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
``r_a + r_b + D < 0`` stays feasible over the whole segment, below what it is allowed, and so
do all rows of a point whose largest residuals at the two ends, ``max r_a + max r_b`` (taken
once per waypoint), are below ``-D``; only the other (segment, point) pairs are considered.
Of those, most sit at the margin at both ends (a corrected waypoint is on its binding rows) and
cannot leave the chord by the tolerance:
where the rotation turns at a constant rate on the segment (no knot of ``rotation_path`` inside)
``X_c`` has ``|X_c'| <= l + theta rho`` and ``|X_c''| <= theta^2 rho + 2 theta l``, and with the
margin replaced by its chord between the two ends, ``n`` moves with ``|n'| <= mu`` and
``|n''| <= 3 mu^2`` (``mu`` the margin's change over the segment divided by the focal length:
``n`` is the direction of ``alpha``, which moves on a line at that rate over ``|alpha| >= f``), so

    C = theta^2 rho + 2 theta l + 2 mu (l + theta rho) + 3 mu^2 rho

bounds the row's second derivative, and the row stays below its chord by ``lam (1 - lam) C / 2 <=
C / 8`` plus ``nu rho`` for the margin's own distance ``nu`` from its chord (over the focal
length; the profile is piecewise linear, so a knot's). A pair with ``C / 8 + nu rho`` below the
segment's tolerance cannot violate (its excess over the clipped chord is at most that), and only
the remaining pairs are evaluated, at every sample of the segment. Rows that do not
depend on the rotation (``rotation_free``, the workspace box) are linear along a segment and
never exceed the interpolation; other constraints are evaluated at every sample. The samples
and the worst sample of each violating segment are those of the full evaluation (a row left out
is below the tolerance at every sample of its segment, and a violating segment's worst sample
exceeds it). ``tests/test_dense_check.py`` checks both bounds on sampled segments and the whole
check against the plain one (every row at every sample).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import camera_points
from vsplan.constraints import Constraint, PointConstraint
from vsplan.linalg import row_max, row_min, row_norm
from vsplan.planning.problem import PlanningProblem
from vsplan.planning.result import samples_per_segment, segment_samples
from vsplan.planning.support import margin_change

__all__ = ["SEGMENT_TOL_PX", "segment_violations"]

Array = NDArray[np.float64]

#: A dense sample violates a row when it exceeds the allowed residual by the distance [m] that
#: moves the nearest point this many pixels in the image (Z_min / f_max of the sample).
SEGMENT_TOL_PX = 0.02


def segment_violations(
    problem: PlanningProblem,
    sig: Array,
    R_wp: Array,
    t_wp: Array,
    full: PlanningProblem | None = None,
    check: NDArray[np.bool_] | None = None,
) -> Array:
    """Progress of the worst dense sample of every segment that violates a row (sorted), for
    waypoints at progress ``sig`` (M,) with rotations ``R_wp`` (M, 3, 3) and centres ``t_wp``
    (M, 3) [m]; ``check`` (M - 1,): only the segments where it is true (default: all).

    ``full``: the problem with all the target's points, when ``problem`` keeps only its support
    points (:mod:`vsplan.planning.support`). Another point's residual never exceeds the largest of the
    kept ones, so it can only matter at a sample where that largest residual is more than the
    sample's excess (a row allowed a positive residual by its ends, as at the ends of the path),
    and only on a segment where some point's row can rise above its chord by the tolerance
    (:func:`_rise_of_any`); there the other points are checked too, with the same bounds."""
    if len(sig) < 2:
        return np.zeros(0)
    X_wp = camera_points(problem.points_w, R_wp, t_wp)  # (M, N, 3): the points from the waypoints
    Z = X_wp[..., 2]
    segments = _Segments.of(problem, sig, t_wp)
    dist = row_norm(X_wp)
    rho = np.maximum(dist[:-1], dist[1:])  # (J, N): the farthest each point is from a segment's ends
    reach, rise = segments.bounds(rho)
    lower = _tolerance_bound(problem, Z, reach, segments.depth_drop(rho))  # (J,)
    # the rows at the waypoints, and the (segment, point) pairs the bounds do not clear
    checks: list[tuple[int, Array, NDArray[np.bool_] | None]] = []
    need = np.zeros(len(sig) - 1, dtype=bool)  # the segments whose samples are needed
    top = np.full(len(sig) - 1, -np.inf)  # per segment, a bound of the cleared pairs' residuals
    for index, c_wp in enumerate(problem.constraints(sig)):
        if c_wp.rotation_free:
            continue
        if isinstance(c_wp, PointConstraint):
            own = c_wp.points_w is problem.points_w
            r_wp = c_wp.residual_camera(X_wp) if own else c_wp.residual(R_wp, t_wp)  # (M, m)
            bounds = (reach, rise) if own else segments.bounds(_farthest(t_wp, c_wp.points_w))
            per_point = _of_points(r_wp, c_wp.rows_per_point)  # (M, n): each point's largest row
            pairs, seg_top = _open_pairs(per_point[:-1], per_point[1:], bounds, lower)
            need |= pairs.any(axis=1)
            np.maximum(top, seg_top, out=top)
        else:  # every row at every sample
            r_wp, pairs = c_wp.residual(R_wp, t_wp), None
            need[:] = True
        checks.append((index, r_wp, pairs))
    if full is not None:
        j = np.flatnonzero((top > lower) & ~need)  # other points may matter there, unless they cannot rise
        if len(j):
            need[j] = _rise_of_any(full, segments, j, t_wp) > lower[j]
    if check is not None:
        need &= check
    if not need.any():
        return np.zeros(0)
    count = samples_per_segment(problem.camera.project_camera(X_wp)[0])  # (J,)
    samples = _Samples.of_segments(sig, t_wp, np.flatnonzero(need), count)
    seg = samples.seg
    excess = np.full(len(seg), -np.inf)  # before the tolerance
    largest = top[seg]  # the largest residual of a point row (or a bound of it)
    at_samples = problem.constraints(samples.s)
    for index, r_wp, pairs in checks:
        c_s = at_samples[index]
        if pairs is not None:
            i, e, res_top = _point_rows(problem, c_s, r_wp[:-1], r_wp[1:], pairs, samples)
            np.maximum.at(largest, i, res_top)
        else:
            i = np.arange(len(seg))
            res = c_s.residual(problem.rotation_path.rotation(samples.s), samples.t)
            e = (res - samples.allowed(i, r_wp[seg], r_wp[seg + 1])).max(axis=1, initial=-np.inf)
        np.maximum.at(excess, i, e)
    lower_seg, lower = lower, lower[seg]
    if full is not None and (suspect := np.flatnonzero((largest > excess) & (largest > lower))).size:
        excess[suspect] = np.maximum(
            excess[suspect], _every_point(full, sig, R_wp, t_wp, samples, suspect, segments, lower_seg)
        )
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
    def of_segments(cls, sig: Array, t_wp: Array, j: NDArray[np.intp], count: NDArray[np.intp]) -> _Samples:
        """The samples of segments ``j`` (increasing) of the waypoints at progress ``sig`` with
        centres ``t_wp``, ``count`` (J,) samples per segment
        (:func:`vsplan.planning.result.segment_samples`)."""
        return cls.along(sig, t_wp, *segment_samples(count, j))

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


@dataclass(frozen=True, eq=False)
class _Segments:
    """The segments between waypoints, for the bounds of the module docstring: per segment (J,)
    its length ``l`` [m], the angle ``theta`` it turns [rad], that angle plus the margins' total
    variation over the focal length (the first-order bound's), whether the rotation turns at a
    constant rate on it (no knot of the rotation path inside), and the margins' change ``mu``
    and largest distance from their chord ``nu`` over the segment, over the focal length."""

    length: Array
    theta: Array
    turn: Array
    smooth: NDArray[np.bool_]
    mu: Array
    nu: Array

    @classmethod
    def of(cls, problem: PlanningProblem, sig: Array, t_wp: Array) -> _Segments:
        """The segments between the waypoints at progress ``sig`` (M,) with centres ``t_wp`` (M, 3)."""
        sig_a, sig_b = sig[:-1], sig[1:]
        theta = problem.rotation_path.angle(sig_a, sig_b)
        knots = problem.rotation_path.knots
        k = np.searchsorted(knots, sig_a, side="right")  # the first knot after each start
        smooth = (k >= len(knots)) | (knots[np.minimum(k, len(knots) - 1)] >= sig_b)
        mu, nu = _margin_chord(problem, sig)
        return cls(
            row_norm(np.diff(t_wp, axis=0)), theta,
            theta + margin_change(problem, sig_a, sig_b), smooth, mu, nu,
        )  # fmt: skip

    def take(self, j: NDArray[np.intp]) -> _Segments:
        """Segments ``j``."""
        return _Segments(*(a[j] for a in (self.length, self.theta, self.turn, self.smooth, self.mu, self.nu)))

    def bounds(self, rho: Array) -> tuple[Array, Array]:
        """For points at most ``rho`` (J, N) [m] from the segments' ends (:func:`_farthest`;
        ``|X_c| <= rho`` all along, as the distance to a point is convex on a line): the
        first-order bound ``D`` (J, N) [m] of a row's change per unit of the segment, and
        :meth:`rise`."""
        return self.length[:, None] + rho * self.turn[:, None], self.rise(rho)

    def rise(self, rho: Array, j: NDArray[np.intp] | None = None) -> Array:
        """The second-order bound ``C / 8 + nu rho`` (J, N) [m] of a row's rise above its chord
        (infinite where the rotation's rate changes on the segment), as ``a rho + b``; with
        ``j``, of those segments only (``rho`` (len(j), N))."""
        a, b = self._rise_terms
        smooth = self.smooth
        if j is not None:
            a, b, smooth = a[j], b[j], smooth[j]
        return _where_smooth(smooth, a[:, None] * rho + b[:, None])

    def depth_drop(self, rho: Array) -> Array:
        """How far (J, N) [m] a depth can fall below the smaller of its two ends on the segment
        (the second-order bound with a fixed row, ``(theta^2 rho + 2 theta l) / 8``; infinite where
        the rate changes)."""
        th = self.theta
        return _where_smooth(self.smooth, (th * th / 8.0)[:, None] * rho + (th * self.length / 4.0)[:, None])

    @cached_property
    def _rise_terms(self) -> tuple[Array, Array]:
        """``C / 8 + nu rho = a rho + b`` per segment (J,), (J,): ``C`` of the module docstring is
        ``rho (theta^2 + 2 mu theta + 3 mu^2) + 2 l (theta + mu)``."""
        th, mu = self.theta, self.mu
        return (th * th + 2.0 * mu * th + 3.0 * mu * mu) / 8.0 + self.nu, self.length * (th + mu) / 4.0


def _where_smooth(smooth: NDArray[np.bool_], bound: Array) -> Array:
    """``bound`` (J, N), infinite on the segments that are not ``smooth`` (J,)."""
    return bound if smooth.all() else np.where(smooth[:, None], bound, np.inf)


def _margin_chord(problem: PlanningProblem, sig: Array) -> tuple[Array, Array]:
    """``mu`` and ``nu`` (J,) of the segments between progresses ``sig`` (M,): the margin
    profile's change over each segment and its largest distance from the chord there (at its
    knots inside: it is piecewise linear), over the focal length of the axis; zero without one."""
    J = len(sig) - 1
    profile = problem.margin_profile
    if profile is None:
        return np.zeros(J), np.zeros(J)
    f = np.array([np.hypot(problem.camera.fx, problem.camera.skew), problem.camera.fy])
    ends = profile.at(sig) / f  # (M, 2)
    change = np.abs(np.diff(ends, axis=0))
    mu = np.maximum(change[:, 0], change[:, 1])  # (a reduction over an axis of two costs 10x more)
    j = np.searchsorted(sig, profile.sigma, side="right") - 1  # the segment of each knot (sorted)
    inside = slice(np.searchsorted(j, 0), np.searchsorted(j, J))
    j, s = j[inside], profile.sigma[inside]
    nu = np.zeros(J)
    if len(j) == 0:
        return mu, nu
    lam = ((s - sig[j]) / (sig[j + 1] - sig[j]))[:, None]
    gap = np.abs(profile.extra[inside] / f - ((1.0 - lam) * ends[j] + lam * ends[j + 1]))
    gap = np.maximum(gap[:, 0], gap[:, 1])
    first = np.flatnonzero(np.diff(j, prepend=-1))  # where each segment's knots start
    nu[j[first]] = np.maximum.reduceat(gap, first)
    return mu, nu


def _open_pairs(
    largest_a: Array, largest_b: Array, bounds: tuple[Array, Array], lower: Array
) -> tuple[NDArray[np.bool_], Array]:
    """The (segment, point) pairs (J, n) of a point constraint that the bounds of the module
    docstring do not clear: from the largest residual of each point's rows at the ends of the J
    segments ``largest_a``, ``largest_b`` (J, n) (:func:`_of_points`), ``bounds`` of
    :meth:`_Segments.bounds` (J, n) and the tolerance's lower bound ``lower`` (J,) [m]; and per
    segment (J,) a bound of the residuals of the pairs only the second-order bound cleared (the
    others stay below zero)."""
    reach, rise = bounds
    near = largest_a + largest_b + reach >= 0.0
    cleared = near & (rise <= lower[:, None])
    ends = np.maximum(largest_a, largest_b)  # (J, n)
    return near & ~cleared, row_max(np.where(cleared, ends + rise, -np.inf), initial=-np.inf)


def _of_points(r: Array, q: int) -> Array:
    """The largest (J, n) of each point's ``q`` rows in ``r`` (J, q n), border-major (row ``b n + k``)."""
    n = r.shape[1] // q
    out = r[:, :n]
    for b in range(1, q):
        out = np.maximum(out, r[:, b * n : (b + 1) * n])
    return out


def _point_rows(
    problem: PlanningProblem,
    c_s: Constraint,
    r_a: Array,
    r_b: Array,
    pairs: NDArray[np.bool_],
    samples: _Samples,
) -> tuple[Array, Array, Array]:
    """Evaluate a point constraint (``c_s`` at the samples) on the (segment, point) ``pairs``
    (J, n) at every sample of the segment: its residuals at the ends of the J segments ``r_a``,
    ``r_b`` (J, q n). Returns the samples (P,) of the evaluated (sample, point) pairs, their
    excess (P,) over the point's rows, and their largest residual (P,)."""
    q, n = c_s.rows_per_point, len(c_s.points_w)
    i, k = _pairs(np.bincount(samples.seg, minlength=len(r_a)), pairs)
    X_c = problem.rotation_path.camera_points(samples.s[i], samples.t[i], c_s.points_w[k])
    res = c_s.at(i).residual_camera(X_c[:, None, :])  # (P, q)
    cols = np.arange(q) * n + k[:, None]  # the rows of point k
    j = samples.seg[i][:, None]
    excess = (res - samples.allowed(i, r_a[j, cols], r_b[j, cols])).max(axis=1, initial=-np.inf)
    return i, excess, res.max(axis=1, initial=-np.inf)


def _rise_of_any(problem: PlanningProblem, segments: _Segments, j: NDArray[np.intp], t_wp: Array) -> Array:
    """A bound (len(j),) [m] of how far any point row of any of ``problem``'s points rises above
    its chord on the segments ``j`` of the waypoints with centres ``t_wp`` (M, 3) [m]:
    :meth:`_Segments.rise`, which grows with the point's distance, at the largest distance of a
    hull vertex to the ends, the largest of any point's (a distance is convex)."""
    rho = row_max(_farthest(np.concatenate([t_wp[j], t_wp[j + 1]]), problem.points_w[problem.hull], len(j)))
    return segments.rise(rho[:, None], j)[:, 0]


def _every_point(
    problem: PlanningProblem,
    sig: Array,
    R_wp: Array,
    t_wp: Array,
    samples: _Samples,
    k: Array,
    segments: _Segments,
    lower: Array,
) -> Array:
    """The excess (before the tolerance) of ``samples`` ``k`` (increasing) over the rows of
    every point of ``problem``'s point constraints, or a bound of it below the tolerance
    (``segments`` and the tolerance's lower bound ``lower`` (J,) of the waypoints' segments).

    At a sample, a row's residual ``r_k`` and its chord ``c_k`` are affine in the point ``M_k``
    (``r = -g . (M_k - t)`` for the sample's normal ``g``), so the largest of ``r_k - c_k`` and
    of ``r_k`` over all points are those of vertices of the target's convex hull, and the excess
    ``min(r_k - c_k, r_k)`` of every point is at most the smaller of the two: the vertices are
    evaluated first, and the other points only at the samples where that bound does not clear
    them."""
    ends, local = np.unique(samples.seg[k], return_inverse=True)  # the segments, renumbered
    samples = samples.subset(k, local)
    hull = problem.hull
    if len(hull) < len(problem.points_w):
        vertices = problem.replaced(points_w=problem.points_w[hull])
        out = _excess(vertices, sig, R_wp, t_wp, samples, ends, bound=True)
        open_ = np.flatnonzero(out > lower[ends][samples.seg])
        if len(open_) == 0:
            return out
    else:  # every point a vertex: no bound to gain
        out, open_ = np.full(len(samples.s), -np.inf), np.arange(len(samples.s))
    rest = samples.subset(open_, samples.seg[open_])
    out[open_] = _excess(problem, sig, R_wp, t_wp, rest, ends, bound=False, segments=segments, lower=lower)
    return out


def _excess(
    problem: PlanningProblem,
    sig: Array,
    R_wp: Array,
    t_wp: Array,
    samples: _Samples,
    ends: NDArray[np.intp],
    *,
    bound: bool,
    segments: _Segments | None = None,
    lower: Array | None = None,
) -> Array:
    """Per sample (S,) of the waypoints' segments ``ends`` (``samples.seg`` numbers them in
    ``ends``), over the rows of ``problem``'s point constraints: the excess (before the
    tolerance), evaluated on the pairs the bounds of the module docstring do not clear (with
    ``segments`` and ``lower`` (J,)); or, with ``bound``, every point at every sample, the bound
    ``min(max_k (r_k - c_k), max_k r_k)`` per row of :func:`_every_point`."""
    w = np.concatenate([ends, ends + 1])
    J = len(ends)
    out = np.full(len(samples.s), -np.inf)
    R_s = problem.rotation_path.rotation(samples.s) if bound else None
    for c_wp, c_s in zip(problem.constraints(sig[w]), problem.constraints(samples.s), strict=True):
        if not isinstance(c_wp, PointConstraint):
            continue  # rows of the reduced problem already
        if bound:
            np.maximum(out, _vertex_bound(problem, c_wp, c_s, R_wp[w], t_wp[w], R_s, samples), out=out)
            continue
        r = c_wp.residual(R_wp[w], t_wp[w])
        bounds = segments.take(ends).bounds(_farthest(t_wp[w], c_wp.points_w, J))
        per_point = _of_points(r, c_wp.rows_per_point)
        pairs, _ = _open_pairs(per_point[:J], per_point[J:], bounds, lower[ends])
        i, e, _ = _point_rows(problem, c_s, r[:J], r[J:], pairs, samples)
        np.maximum.at(out, i, e)
    return out


def _vertex_bound(
    problem: PlanningProblem,
    c_wp: Constraint,
    c_s: Constraint,
    R_ends: Array,
    t_ends: Array,
    R_s: Array,
    samples: _Samples,
) -> Array:
    """The bound ``min(max_k (r_k - c_k), max_k r_k)`` (S,) of :func:`_every_point` over the rows
    of a point constraint (``c_wp`` at the segments' ends, poses ``R_ends``, ``t_ends`` (2 J, ...),
    first the starts; ``c_s`` at the samples, their rotations ``R_s``) and ``problem``'s
    points: a row of point ``M`` is ``g . (t - M) + c`` (``point_normals``), so its residual
    minus its chord is ``const - d . M`` with ``d = g - (1 - lam) g_a - lam g_b``, and either
    largest value over the points is one matrix product with them."""
    J, seg, lam = len(t_ends) // 2, samples.seg, samples.lam[:, None]
    g, c = c_s.point_normals(R_s)  # (S, q, 3), (S, q)
    g_e, c_e = c_wp.point_normals(R_ends)  # (2 J, q, 3), (2 J, q)
    off, off_e = np.einsum("sqi,si->sq", g, samples.t) + c, np.einsum("jqi,ji->jq", g_e, t_ends) + c_e
    g_a, g_b, off_a, off_b = g_e[:J][seg], g_e[J:][seg], off_e[:J][seg], off_e[J:][seg]
    S, q = off.shape

    def least(n: Array) -> Array:  # the least n . M over the points (S, q), one matrix product
        return (n.reshape(S * q, 3) @ problem.points_w.T).min(axis=1).reshape(S, q)

    d = g - (1.0 - lam[..., None]) * g_a - lam[..., None] * g_b
    over_chord = off - (1.0 - lam) * off_a - lam * off_b - least(d)  # (S, q)
    largest = off - least(g)
    return np.minimum(over_chord, largest).max(axis=1)


def _pairs(count: Array, near: NDArray[np.bool_]) -> tuple[Array, Array]:
    """The (sample, point) pairs (P,), (P,) to evaluate: every sample of a segment ``j`` (of
    ``count[j]`` samples, numbered segment by segment) with every point ``k`` where ``near[j, k]``
    (J, N)."""
    first = np.cumsum(count) - count
    j, k = np.nonzero(near)
    n = count[j]
    pair_first = np.repeat(first[j] - (np.cumsum(n) - n), n)
    return pair_first + np.arange(n.sum()), np.repeat(k, n)


def _farthest(t: Array, points_w: Array, J: int | None = None) -> Array:
    """The larger (J, N) [m] of the distances of ``points_w`` (N, 3) to the segments' start and
    end: of the consecutive centres ``t`` (J + 1, 3), or, with ``J``, the starts ``t[:J]`` and
    ends ``t[J:]``."""
    d = points_w.T[:, None, :] - t.T[:, :, None]  # (3, len(t), N): each coordinate contiguous
    dist = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])  # the sum and bits of numpy.linalg.norm
    return np.maximum(dist[:-1], dist[1:]) if J is None else np.maximum(dist[:J], dist[J:])


def _tolerance_bound(problem: PlanningProblem, Z: Array, reach: Array, drop: Array) -> Array:
    """A lower bound (J,) [m] of the tolerance on each segment, from the depths ``Z`` (M, N) [m]
    of the points at the waypoints: a depth changes by at most ``D`` per unit of the segment as
    well (it is minus a depth row), so it stays above ``(Z_a + Z_b - D) / 2``, and it falls by at
    most ``drop`` (J, N) [m] below the smaller end (:meth:`_Segments.depth_drop`)."""
    Z_a, Z_b = Z[:-1], Z[1:]
    Z_low = row_min(np.maximum((Z_a + Z_b - reach) / 2.0, np.minimum(Z_a, Z_b) - drop))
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
    return SEGMENT_TOL_PX * np.maximum(row_min(Z), 0.0) / max(cam.fx, cam.fy)
