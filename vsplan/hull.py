"""The vertices of a target's convex hull: the only points where a linear function of the
points takes its least (or largest) value (:mod:`vsplan.planning.support`,
:mod:`vsplan.planning.dense_check`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

__all__ = ["hull_vertices"]

Array = NDArray[np.float64]


def hull_vertices(M: Array) -> NDArray[np.int_]:
    """Indices of the vertices of the convex hull of the points ``M`` (N, 3) [m]: of the plane
    or the line they span when they are flat (a singular value of the centred points below
    1e-12 of the largest); all points when Qhull cannot build the hull."""
    centred = M - M.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    rank = int(np.count_nonzero(sv > 1e-12 * max(float(sv[0]), np.finfo(float).tiny)))
    if rank <= 1:  # a line (or one point): its two ends
        along = centred @ vt[0]
        return np.unique([int(np.argmin(along)), int(np.argmax(along))])
    try:
        return np.sort(ConvexHull(centred @ vt[:rank].T).vertices)
    except QhullError:
        return np.arange(len(M))
