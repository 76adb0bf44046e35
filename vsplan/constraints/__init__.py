"""Constraints on the camera position for a fixed rotation, each yielding rows ``G t <= h``."""

from vsplan.constraints.base import (
    Constraint,
    LinearRows,
    PointConstraint,
    normalized_rows,
    stack_residuals,
    stack_rows,
)
from vsplan.constraints.depth import DepthConstraint
from vsplan.constraints.visibility import VisibilityConstraint
from vsplan.constraints.workspace import WorkspaceConstraint

__all__ = [
    "Constraint",
    "DepthConstraint",
    "LinearRows",
    "PointConstraint",
    "VisibilityConstraint",
    "WorkspaceConstraint",
    "normalized_rows",
    "stack_residuals",
    "stack_rows",
]
