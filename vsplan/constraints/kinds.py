"""Constraint kinds: what the planner's problem is made of, each registered by name.

A kind describes itself with a :class:`ConstraintSpec` and registers it under the entry point
group ``vsplan.constraints`` (:mod:`vsplan.constraints.registry`); the built-ins
(``visibility``, ``depth``, ``workspace``) register the same way, in vsplan's
``pyproject.toml``. Its ``build`` turns a :class:`ConstraintRequest` (the camera, the target,
the ``[constraints]`` table, the margins the planner asks for, the kind's own settings) into a
:class:`~vsplan.constraints.Constraint`, or ``None`` where it has nothing to add (the workspace
without a box). Each planning problem asks every kind, in the registry's order, whenever it
writes its rows (:meth:`vsplan.planning.problem.PlanningProblem.constraints`): the per-waypoint
QP, the whole-path QP, the dense check and the joint-space path all see a plug-in's rows.

A plug-in kind with ``settings`` (a frozen dataclass, every field with a default) is configured
by the scenario's table of its name, and is part of a problem only when that table is given
(installing it changes no other scenario); one without settings is part of every problem.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.constraints.base import Constraint
from vsplan.settings.records import ConstraintSettings

__all__ = ["ConstraintRequest", "ConstraintSpec"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ConstraintRequest:
    """What a constraint kind is built from.

    ``camera``: the planner's camera model; ``points_w`` (N, 3) [m]: the target points in the
    world; ``constraints``: the scenario's ``[constraints]`` table; ``margin_u_px``,
    ``margin_v_px`` [px]: the image margins asked for (the hard margins, or the planning margins
    plus the uncertainty profile: numbers, or arrays of the shape of ``sigma``); ``sigma``: the
    progresses (...) along the path the constraint is for (its rows are then asked for rotations
    of batch shape (...)), ``None`` for any; ``planning``: the planning margins (else the hard
    ones); ``settings``: the kind's own settings (its scenario table), ``None`` for none."""

    camera: Camera
    points_w: Array
    constraints: ConstraintSettings
    margin_u_px: float | Array
    margin_v_px: float | Array
    sigma: Array | None
    planning: bool
    settings: Any = None


@dataclass(frozen=True)
class ConstraintSpec:
    """A constraint kind's description: ``build`` (request -> constraint or ``None``), one line
    of ``description``, and the frozen dataclass of its scenario table (``settings``, ``None``
    for none; a plug-in's table is named after it)."""

    build: Callable[[ConstraintRequest], Constraint | None]
    description: str
    settings: type | None = None
