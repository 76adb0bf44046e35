"""Workspace: the camera centre inside an axis-aligned box of the world, ``lower <= t <= upper``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints.base import Constraint, LinearRows
from vsplan.constraints.kinds import ConstraintRequest, ConstraintSpec

__all__ = ["KIND", "WorkspaceConstraint"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class WorkspaceConstraint(Constraint):
    """Box ``lower <= t <= upper`` [m] (3,) for the camera centre; independent of the rotation."""

    lower: Array
    upper: Array
    group: str = "workspace"
    #: The rows do not depend on the rotation: along a straight segment a residual is linear.
    rotation_free: ClassVar[bool] = True

    def rows(self, R_wc: Array) -> LinearRows:
        G = np.vstack([np.eye(3), -np.eye(3)])
        h = np.concatenate([np.asarray(self.upper, float), -np.asarray(self.lower, float)])
        batch = np.shape(R_wc)[:-2]
        return LinearRows(np.broadcast_to(G, (*batch, 6, 3)), np.broadcast_to(h, (*batch, 6)))


def _workspace(request: ConstraintRequest) -> WorkspaceConstraint | None:
    s = request.constraints
    return None if s.workspace_min is None else WorkspaceConstraint(s.workspace_min, s.workspace_max)


#: The built-in kind ``workspace``: ``[constraints] workspace_min``/``workspace_max``, where given.
KIND = ConstraintSpec(_workspace, "the camera centre inside the workspace box, where one is given")
