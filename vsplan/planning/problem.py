"""A planning problem: the camera, the target, the two poses and the constraints."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera
from vsplan.constraints import Constraint
from vsplan.constraints.kinds import ConstraintRequest
from vsplan.constraints.registry import active_kinds
from vsplan.constraints.separation import Separation
from vsplan.hull import hull_vertices
from vsplan.planning.straight import StraightPath
from vsplan.poses import Pose
from vsplan.robot.ik import within_reach
from vsplan.robot.mount import ArmMount
from vsplan.rotation_path import KeyedRotation, RotationPath
from vsplan.scenario import arm_mount
from vsplan.settings.margins import MarginProfile, Margins
from vsplan.settings.records import DEFAULT_SMOOTHING, ConstraintSettings, Scenario

__all__ = ["MarginProfile", "PlanningProblem"]

Array = NDArray[np.float64]


#: The cached properties of :class:`PlanningProblem` and the fields they are computed from.
_DERIVED_FROM = {
    "hull": ("points_w",),
    "hull_distances": ("points_w",),
    "straight": ("T_wc_initial", "T_wc_desired"),
    "margins": ("settings", "margin_profile"),
}


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """Everything the planner needs, in the world frame.

    ``extra_constraints`` plug further constraints (any :class:`~vsplan.constraints.Constraint`)
    into the QP next to visibility, depth and workspace. ``margin_profile`` adds margins that
    vary along the path to the planning margins (:mod:`vsplan.planning.uncertainty` derives them).
    ``mount``: an arm carrying the camera, starting at the configuration ``q_initial``; with
    ``plan_joints`` the plan keeps its joints inside their range (:mod:`vsplan.planning.joints`).
    ``rotation = "adapt"`` lets the planner turn the camera where the geodesic rotation has no
    feasible position (:mod:`vsplan.planning.adapt`); the plan's problem then holds the turned rotation
    (``adapted_rotation``), which :attr:`rotation_path` gives to everything that follows the path.
    """

    camera: Camera
    points_w: Array  # (N, 3) [m]
    T_wc_initial: Pose
    T_wc_desired: Pose
    settings: ConstraintSettings
    step: float  # gamma of eq. (11)
    extra_constraints: tuple[Constraint, ...] = field(default=())
    margin_profile: MarginProfile | None = None
    mount: ArmMount | None = None
    q_initial: Array | None = None
    plan_joints: bool = True
    method: str = "waypoint"  # [planner] method: "waypoint" (the paper) or "path" (vsplan.planning.path_qp)
    smoothing: float = DEFAULT_SMOOTHING  # [planner] smoothing: the whole-path QP's length [progress]
    rotation: str = (
        "geodesic"  # [planner] rotation: "geodesic" (the paper) or "adapt" (vsplan.planning.adapt)
    )
    adapted_rotation: KeyedRotation | None = None  # the rotation the planner turned (vsplan.planning.adapt)
    #: The arm's joint-space path of an earlier plan of this problem (its progress (M,) and
    #: configurations (M, n)): the planner starts there (vsplan.planning.joint_path).
    joint_seed: tuple[Array, Array] | None = None
    #: The radius of the markers about the points [m] (0: point features); the rows that keep
    #: pairs of their images apart, linearized about earlier plans (vsplan.planning.separation), and
    #: whether the planner keeps them apart (False once no path did).
    marker_radius_m: float = 0.0
    separation: tuple[Separation, ...] = ()
    separate: bool = True
    #: The plug-in constraint kinds' scenario tables (name -> settings): each such kind is part
    #: of the problem (vsplan.constraints.kinds).
    constraint_tables: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        *,
        T_wc_initial: Pose | None = None,
        T_wc_desired: Pose | None = None,
        q_initial: Array | None = None,
    ) -> PlanningProblem:
        """The scenario's problem; the poses may be replaced (e.g. by estimates from images),
        and an arm's initial configuration (e.g. by where its joints are now).

        With an arm and a replaced ``T_wc_initial``, the arm's base is moved so that its
        initial configuration puts the camera there (:meth:`vsplan.robot.ArmMount.anchored`):
        the joints and the kinematics are known exactly, the camera's pose relative to the
        target only as well as it was estimated, and the plan starts where the arm stands. A
        replaced ``T_wc_desired`` that the arm cannot reach (an estimate a little beyond its
        reach, where the true pose is not) becomes the nearest pose it reaches
        (:func:`vsplan.robot.ik.within_reach`): the closed loop servoes to the desired image,
        not to the estimate."""
        mount, q0 = arm_mount(scenario.robot), scenario.robot.q_initial if q_initial is None else q_initial
        if mount is not None and T_wc_initial is not None:
            mount = mount.anchored(q0, T_wc_initial)
        if mount is not None and T_wc_desired is not None and scenario.robot.plan_joints:
            T_wc_desired = within_reach(mount, q0, T_wc_desired)
        return cls(
            camera=scenario.camera,
            points_w=scenario.target_points_world,
            T_wc_initial=T_wc_initial or scenario.T_wc_initial,
            T_wc_desired=T_wc_desired or scenario.T_wc_desired,
            settings=scenario.constraints,
            step=scenario.step,
            mount=mount,
            q_initial=q0,
            plan_joints=scenario.robot.plan_joints,
            method=scenario.planner_method,
            smoothing=scenario.smoothing,
            rotation=scenario.planner_rotation,
            marker_radius_m=scenario.marker_radius_m,
            constraint_tables=scenario.constraint_settings,
        )

    def replaced(self, **changes: object) -> PlanningProblem:
        """``dataclasses.replace(self, **changes)``, keeping the derived values already computed
        (``hull``, ``straight``) that do not depend on the fields changed (each plan of the
        margins' rounds, and the planner's problem of the support points, would otherwise
        compute them again)."""
        out = replace(self, **changes)
        for name, fields in _DERIVED_FROM.items():
            if name in self.__dict__ and changes.keys().isdisjoint(fields):
                out.__dict__[name] = self.__dict__[name]  # where cached_property stores it
        return out

    @cached_property
    def hull(self) -> NDArray[np.int_]:
        """Indices (sorted) of the target points on their convex hull (:func:`vsplan.hull.hull_vertices`)."""
        return hull_vertices(self.points_w)

    @cached_property
    def hull_distances(self) -> Array:
        """The distances (H, H) [m] between the hull's vertices (``hull``'s order), for
        :func:`vsplan.planning.support.support_points`."""
        M = self.points_w[self.hull]
        return np.sqrt(sum((M[:, None, i] - M[None, :, i]) ** 2 for i in range(3)))

    @cached_property
    def straight(self) -> StraightPath:
        return StraightPath(self.T_wc_initial, self.T_wc_desired)

    @cached_property
    def margins(self) -> Margins:
        """The image margins the planner keeps (:mod:`vsplan.settings.margins`): the settings'
        hard and planning margins, with ``margin_profile`` along the path."""
        return Margins.of(self.settings).with_profile(self.margin_profile)

    @property
    def rotation_path(self) -> RotationPath:
        """The camera's rotation along the planned path: the straight path's geodesic, or the
        rotation the planner turned where the geodesic had no feasible position."""
        return self.adapted_rotation if self.adapted_rotation is not None else self.straight

    def constraints(self, sigma: ArrayLike | None = None, *, planning: bool = True) -> tuple[Constraint, ...]:
        """All constraints, with the planning margin (default) or the hard margin.

        With ``sigma`` (...), the constraints at those progresses of the path: the planning
        margins plus ``margin_profile`` there, to be given rotations of batch shape (...)."""
        sig = None if sigma is None else np.asarray(sigma, dtype=float)
        m_u, m_v = self.margins.at(sig, planning=planning)
        out = []
        for kind, own in active_kinds(self.constraint_tables):
            request = ConstraintRequest(
                self.camera, self.points_w, self.settings, m_u, m_v, sig, planning, own
            )
            if (constraint := kind.build(request)) is not None:
                out.append(constraint)
        if sig is not None:  # the markers' separation, linearized about earlier plans
            out.extend(sep.constraint(self.camera, self.marker_radius_m, sig) for sep in self.separation)
        return (*out, *self.extra_constraints)
