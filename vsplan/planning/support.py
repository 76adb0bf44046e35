"""The points that can bind: of many target points, those that decide every row along the path.

For a fixed camera rotation, all visibility rows of one border share the world normal
``g_b = R_wc alpha_b / |alpha_b|`` and differ only in their offset ``g_b . M_k``; the depth rows share
``r3`` (the optical axis) and differ in ``r3 . M_k``. The largest residual of a border (and the
nearest depth) at *any* camera position is therefore that of the point with the least offset,
the support point of the target in the direction ``g_b``. Along the path the directions turn
with the rotation (``problem.rotation_path``: ``theta_0`` per unit of progress on the geodesic)
and with margins that vary along the path (``|d alpha| / |alpha|``, at most the margin's change
over the focal length). Over an arc of directions within ``phi`` of its middle direction ``g_0``
(the larger of the turns and margin changes of its two halves), a point ``k`` can be a support
point only if ``g_0 . (M_k - M_v) <= phi |M_k - M_v|`` for the support point ``v`` at ``g_0``
(``g . (M_k - M_v)`` changes by at most ``phi |M_k - M_v|``; from the middle, ``phi`` is half
the arc's turn). :func:`support_points` keeps the points that pass this test on ``ARCS`` arcs
covering the path, for the five directions: every row's largest residual, and the nearest depth,
are those of a kept point, at every pose of the path, exactly (up to rounding). The test runs on
the vertices of the target's convex hull only (of its plane or line when it is flat): a linear
function's least value over the points is a vertex's, so the other points never decide a row;
for 256 random points in a box, about a fifth are vertices. The planner then works with the kept
points only (:mod:`vsplan.planning.planner`, :mod:`vsplan.planning.dense_check`), whatever the
number of points of the target: 4 to 256 points cost it about the same.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vsplan.linalg import row_norm
from vsplan.planning.problem import PlanningProblem

__all__ = ["ARCS", "margin_change", "support_points"]

Array = NDArray[np.float64]

#: Arcs the path's directions are cut into for :func:`support_points`.
ARCS = 64
_EDGES = np.linspace(0.0, 1.0, ARCS + 1)
_EDGES.setflags(write=False)
_MIDDLES = (_EDGES[:-1] + _EDGES[1:]) / 2.0
_MIDDLES.setflags(write=False)
#: Targets of at most this many points are kept whole (nothing to gain).
SMALL_TARGET = 8


def support_points(problem: PlanningProblem) -> NDArray[np.int_]:
    """Indices (sorted) of the points of ``problem`` that can be a support point of a border or
    of the depth along the path (see the module docstring)."""
    n = len(problem.points_w)
    if n <= SMALL_TARGET:
        return np.arange(n)
    hull = problem.hull
    M = problem.points_w[hull]
    start, middle, end = _EDGES[:-1], _MIDDLES, _EDGES[1:]
    R = problem.rotation_path.rotation(middle)  # (K, 3, 3)
    visibility = problem.constraints(middle)[0]
    a = visibility.alphas()
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    directions = np.concatenate([a @ np.swapaxes(R, -1, -2), R[:, None, :, 2]], axis=1)  # (K, 5, 3)
    path = problem.rotation_path
    turn = np.maximum(path.angle(start, middle), path.angle(middle, end))  # (K,): from the middle
    change = np.maximum(margin_change(problem, start, middle), margin_change(problem, middle, end))
    phi = np.concatenate([np.repeat((turn + change)[:, None], 4, axis=1), turn[:, None]], axis=1).reshape(-1)
    offset = directions.reshape(-1, 3) @ M.T  # (5 K, N)
    v = np.argmin(offset, axis=1)
    least = offset[np.arange(len(v)), v]  # (a reduction along the short rows costs 3x more)
    eps = 1e-12 * (1.0 + row_norm(M).max())  # rounding: |offset| <= |M_k|
    dist = problem.hull_distances[v]  # (5 K, N): |M_k - M_v|
    dist *= phi[:, None]
    dist += (least + eps)[:, None]
    return hull[(offset <= dist).any(axis=0)]


def margin_change(problem: PlanningProblem, sig_a: Array, sig_b: Array) -> Array:
    """The largest change (J,) of a border's unit vector ``alpha / |alpha|`` between progresses
    ``sig_a`` and ``sig_b`` (J,) that the margin profile causes: the total variation of the
    margins there over the focal length (``|d alpha| / |alpha|``, ``|alpha| >= f``); zero
    without a profile."""
    profile = problem.margin_profile
    if profile is None:
        return np.zeros(len(sig_a))
    tv = profile.variation
    change = np.abs(tv.at(sig_b) - tv.at(sig_a)) / np.array([problem.camera.fx, problem.camera.fy])
    return np.maximum(change[:, 0], change[:, 1])
