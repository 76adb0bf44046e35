"""One QP layer on ProxSuite, shared by every QP of vsplan: the settings of a solve
(:mod:`vsplan.qp.settings`), one infeasibility test (the elastic problem,
:func:`vsplan.qp.dense.least_violation`), every answer verified by its KKT conditions before it is
returned, and on failure the retries each use states.

- :mod:`vsplan.qp.projection`: the visibility QP of eq. (12), a position projected onto
  ``G t <= h`` (warm-started along a plan), and the exact projections of many positions at once;
- :mod:`vsplan.qp.dense`: small dense QPs with equalities and a box (an arm's joint-space steps,
  the differential IK, ``cbf`` and ``vpc``);
- :mod:`vsplan.qp.sparse`: sparse QPs (the whole-path plan).
"""

from vsplan.qp.dense import DenseQP, QPData, kkt_error, least_violation
from vsplan.qp.projection import (
    KKT_TOL,
    VIOLATION_TOL,
    Projection,
    ProjectionQP,
    closest_violation,
    kkt_residuals,
    project_batch,
)
from vsplan.qp.settings import ProxSettings, configure, solved
from vsplan.qp.sparse import solve_sparse

__all__ = [
    "KKT_TOL",
    "VIOLATION_TOL",
    "DenseQP",
    "Projection",
    "ProjectionQP",
    "ProxSettings",
    "QPData",
    "closest_violation",
    "configure",
    "kkt_error",
    "kkt_residuals",
    "least_violation",
    "project_batch",
    "solve_sparse",
    "solved",
]
