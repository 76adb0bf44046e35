"""A planning problem: the camera, the target, the two poses and the constraints."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.constraints import (
    Constraint,
    DepthConstraint,
    VisibilityConstraint,
    WorkspaceConstraint,
)
from vsplan.poses import Pose
from vsplan.scenario import ConstraintSettings, Scenario
from vsplan.straight import StraightPath

__all__ = ["PlanningProblem"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """Everything the planner needs, in the world frame.

    ``extra_constraints`` plug further constraints (any :class:`~vsplan.constraints.Constraint`)
    into the QP next to visibility, depth and workspace.
    """

    camera: Camera
    points_w: Array  # (N, 3) [m]
    T_wc_initial: Pose
    T_wc_desired: Pose
    settings: ConstraintSettings
    step: float  # gamma of eq. (11)
    extra_constraints: tuple[Constraint, ...] = field(default=())

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        *,
        T_wc_initial: Pose | None = None,
        T_wc_desired: Pose | None = None,
    ) -> PlanningProblem:
        """The scenario's problem; the poses may be replaced (e.g. by estimates from images)."""
        return cls(
            camera=scenario.camera,
            points_w=scenario.target_points_world,
            T_wc_initial=T_wc_initial or scenario.T_wc_initial,
            T_wc_desired=T_wc_desired or scenario.T_wc_desired,
            settings=scenario.constraints,
            step=scenario.step,
        )

    @cached_property
    def straight(self) -> StraightPath:
        return StraightPath(self.T_wc_initial, self.T_wc_desired)

    def constraints(self, *, planning: bool = True) -> tuple[Constraint, ...]:
        """All constraints, with the planning margin (default) or the hard margin."""
        s = self.settings
        m_u, m_v = (
            (s.planning_margin_u_px, s.planning_margin_v_px) if planning else (s.margin_u_px, s.margin_v_px)
        )
        out: list[Constraint] = [
            VisibilityConstraint(self.camera, self.points_w, m_u, m_v),
            DepthConstraint(self.points_w, s.depth_min_m),
        ]
        if s.workspace_min is not None:
            out.append(WorkspaceConstraint(s.workspace_min, s.workspace_max))
        return (*out, *self.extra_constraints)
