"""The error of a waypoint with no feasible camera position, naming the constraint groups at fault."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from vsplan.constraints import Constraint, stack_rows
from vsplan.errors import InfeasibleError
from vsplan.qp import KKT_TOL, closest_violation

__all__ = ["conflicting_groups", "infeasible_waypoint"]

Array = NDArray[np.float64]

#: What the user can change, for the geodesic rotation (the paper's) and for a turned one.
HINT = "widen the workspace box, lower the margins or change the poses"
GEODESIC_HINT = f'{HINT}, or let the planner turn the camera ([planner] rotation = "adapt")'


def infeasible_waypoint(
    constraints: tuple[Constraint, ...],
    R: Array,
    label: str,
    index: int | None,
    count: int,
    sigma: float,
    *,
    hint: str = HINT,
    rotation: str = "",
) -> InfeasibleError:
    """The error for a waypoint (``label``, ``index`` of ``count``, at progress ``sigma``) with no
    feasible position for the rotation ``R`` (3, 3); ``rotation`` says which rotation it was."""
    groups = conflicting_groups(constraints, R)
    where = f"{label} of {count}" if index is not None else label
    return InfeasibleError(
        f"no feasible camera position at {where} (progress {sigma:.3f}){rotation}: the "
        f"{' and '.join(groups)} constraints cannot hold together; {hint}",
        waypoint=index,
        groups=groups,
    )


def conflicting_groups(constraints: tuple[Constraint, ...], R: Array) -> tuple[str, ...]:
    """The smallest set of constraint groups (one, then two, ...) with no feasible position."""
    by_group: dict[str, list[Constraint]] = {}
    for c in constraints:
        by_group.setdefault(c.group, []).append(c)
    names = list(by_group)
    for k in range(1, len(names) + 1):
        for combo in itertools.combinations(names, k):
            rows = stack_rows([c for g in combo for c in by_group[g]], R, binding=True)
            if closest_violation(rows) > KKT_TOL:
                return combo
    return tuple(names)
