"""The planner's output: waypoints on the straight and the planned path, and figures of both.

A path is a sequence of waypoints at increasing progress ``sigma`` in [0, 1] (see
:mod:`vsplan.planning.straight`). Between two waypoints the camera centre moves on the segment joining
them and the rotation follows the path's rotation ``R(sigma)``: the geodesic of the straight
path, whose rotations the paper's planner keeps, moving only camera centres (eq. 12), or, with
``[planner] rotation = "adapt"``, the rotation the planner turned (``problem.rotation_path``,
:mod:`vsplan.rotation_path`). The straight path always keeps the geodesic. The same
interpolation serves the dense visibility check, the figures below and the closed loop.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.constraints import stack_rows
from vsplan.linalg import interp_columns, row_max, row_norm
from vsplan.planning.problem import PlanningProblem
from vsplan.poses import Pose
from vsplan.rotation_path import RotationPath

__all__ = [
    "Plan", "Waypoint", "dense_samples", "max_turn_deg", "path_length", "plan_to_dict", "samples_of_image",
    "samples_per_segment", "segment_samples", "summary",
]  # fmt: skip

Array = NDArray[np.float64]

#: Dense checks sample each segment so that image points move at most this much per sample [px].
PX_PER_SAMPLE = 0.25
MIN_SAMPLES_PER_SEGMENT = 4


@dataclass(frozen=True, eq=False)
class Waypoint:
    """One waypoint: ``straight`` is the pose of eq. (11) at ``sigma``, ``planned`` the pose kept.

    ``corrected``: the straight pose violated a constraint and ``planned`` is its projection
    (eq. 12). ``inserted``: added between two waypoints of eq. (11) by the dense check.
    """

    index: int
    sigma: float
    straight: Pose
    planned: Pose
    corrected: bool
    inserted: bool


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned path and the figures of its computation.

    The waypoints as arrays: progress ``sigmas`` (M,), planned camera rotations ``rotations``
    (M, 3, 3) (those of the straight path are the geodesic's, :attr:`straight_rotations`),
    centres on the straight path and on the planned one (M, 3) [m], and which were ``corrected``
    (M,) by the QP or ``inserted`` (M,) by the dense check; :attr:`waypoints` gives them as
    :class:`Waypoint` records. With an arm (``problem.mount``) and joint-aware planning,
    ``configurations`` (M, n) holds the arm's joints at each waypoint; ``joint_space``: the
    path was planned in the joints, its rotation theirs (:mod:`vsplan.planning.joint_path`).
    ``qp_solve_us``: the time of each QP solve [us] (a waypoint projected in a batch counts its
    share of the batch's time; a whole-path QP, its own); ``plan_time_ms``: the whole plan's.
    ``margin_excess_px``: with margins from stated uncertainties
    (:func:`vsplan.planning.uncertainty.plan_with_uncertainty`), the most by which the margins derived
    from this plan exceed those it was planned with [px], 0 when they do not; above
    ``vsplan.planning.uncertainty.SETTLED_PX`` the rounds ended unsettled. ``None`` without such margins.
    ``min_separation_px``: the least gap between two markers' images along the path [px], and
    ``separation_short_px`` how far a pair's falls short of what it must keep (0 when every pair
    keeps it; :mod:`vsplan.planning.separation`); ``None`` where the planner does not keep them apart.
    ``time_scale`` (0, 1]: the ``limits`` time law tracks this plan with its speed limits times
    ``time_scale`` and its acceleration limits times its square (the same path, slower), where
    the margins for the uncertainties at full speed had no solution
    (:func:`vsplan.planning.uncertainty.plan_with_uncertainty`); 1 elsewhere.
    """

    problem: PlanningProblem
    sigmas: Array
    rotations: Array
    straight_positions: Array
    planned_positions: Array
    corrected: NDArray[np.bool_]
    inserted: NDArray[np.bool_]
    qp_solve_us: tuple[float, ...]
    plan_time_ms: float
    configurations: Array | None = None  # (M, n) [rad]: the arm's joints at each waypoint
    joint_space: bool = False  # planned in the arm's joint space (vsplan.planning.joint_path)
    margin_excess_px: float | None = None  # [px]: its own margins over those kept (see above)
    min_separation_px: float | None = None  # [px]: the least gap between two markers' images
    separation_short_px: float | None = None  # [px]: how far a pair's gap falls short (see above)
    time_scale: float = 1.0  # the "limits" time law slowed by this (see above)
    #: Plans made for it (1 without stated uncertainties; with them, the first and each round
    #: with margins, vsplan.planning.uncertainty) and the time [ms] of each stage of those rounds:
    #: "plans" (the planner), "bounds" (the tracking bound that makes each round's margins).
    plans: int = 1
    stage_ms: Mapping[str, float] = field(default_factory=dict)

    @cached_property
    def straight_rotations(self) -> Array:
        """The rotations (M, 3, 3) of the straight path's waypoints: the geodesic's."""
        if self.problem.adapted_rotation is None:
            return self.rotations
        return self.problem.straight.rotation(self.sigmas)

    @cached_property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """The waypoints as records (the poses share the plan's read-only arrays)."""
        R, R_s = self.rotations, self.straight_rotations
        t_s, t_p = self.straight_positions, self.planned_positions
        return tuple(
            Waypoint(i, float(self.sigmas[i]), Pose(R_s[i], t_s[i]), Pose(R[i], t_p[i]),
                     bool(self.corrected[i]), bool(self.inserted[i]))
            for i in range(len(self.sigmas))
        )  # fmt: skip

    def positions(self, planned: bool = True) -> Array:
        """Camera centres (M, 3) [m] of the planned (or straight) waypoints."""
        return self.planned_positions if planned else self.straight_positions

    def poses(self, sigma: ArrayLike, planned: bool = True) -> tuple[Array, Array]:
        """Camera rotations (..., 3, 3) and centres (..., 3) on the path at progress ``sigma``."""
        return path_poses(self.rotation_path(planned), self.sigmas, self.positions(planned), sigma)

    def rotation_path(self, planned: bool = True) -> RotationPath:
        """The rotation along the planned path (or the straight path's geodesic)."""
        return self.problem.rotation_path if planned else self.problem.straight

    def pose(self, sigma: float, planned: bool = True) -> Pose:
        R, t = self.poses(sigma, planned)
        return Pose(R, t)


def path_poses(
    rotation: RotationPath, sigmas: Array, positions: Array, sigma: ArrayLike
) -> tuple[Array, Array]:
    """Poses at progress ``sigma`` on the path through ``positions`` (M, 3) at ``sigmas`` (M,)
    with the rotation ``rotation`` (a problem's ``rotation_path``)."""
    sigma = np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0)
    t = interp_columns(sigma, sigmas, positions)
    return rotation.rotation(sigma), t


def dense_samples(
    problem: PlanningProblem, sigmas: Array, positions: Array, rotation: RotationPath | None = None
) -> tuple[Array, Array]:
    """Sample points strictly inside each segment: segment index (S,) and fraction ``lam`` (S,).

    A segment gets enough samples that no image point moves more than ``PX_PER_SAMPLE`` between
    two of them (at least ``MIN_SAMPLES_PER_SEGMENT``).
    """
    if len(sigmas) < 2:
        return np.zeros(0, dtype=int), np.zeros(0)
    R, t = path_poses(rotation or problem.rotation_path, sigmas, positions, sigmas)
    uv, _ = problem.camera.project_batch(problem.points_w, R, t)
    return samples_of_image(uv)


def samples_per_segment(uv: Array) -> NDArray[np.intp]:
    """How many samples (M - 1,) :func:`dense_samples` puts in each segment, for the image ``uv``
    (M, N, 2) [px] of the points at the waypoints."""
    motion = np.nan_to_num(row_max(row_norm(np.diff(uv, axis=0))), nan=1e3, posinf=1e3)
    return np.clip(np.ceil(motion / PX_PER_SAMPLE), MIN_SAMPLES_PER_SEGMENT, 10_000).astype(int)


def samples_of_image(uv: Array) -> tuple[Array, Array]:
    """:func:`dense_samples` for the image ``uv`` (M, N, 2) [px] of the points at the waypoints."""
    count = samples_per_segment(uv)
    return segment_samples(count, np.arange(len(count)))


def segment_samples(count: NDArray[np.intp], j: NDArray[np.intp]) -> tuple[Array, Array]:
    """The samples of segments ``j`` (increasing), ``count[j]`` each, strictly inside and evenly
    spaced: segment index (S,) and fraction ``lam`` (S,), numbered segment by segment."""
    n = count[j]
    seg = np.repeat(j, n)
    lam = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n) + 1) / np.repeat(n + 1, n)
    return seg, lam


def path_min_margin(
    problem: PlanningProblem, sigmas: Array, positions: Array, rotation: RotationPath | None = None
) -> float:
    """Least margin [px] of any point on the path: at the waypoints and densely between them
    (the rotation: ``problem.rotation_path`` unless given)."""
    rotation = rotation or problem.rotation_path
    seg, lam = dense_samples(problem, sigmas, positions, rotation)
    s = np.concatenate([sigmas, sigmas[seg] + lam * (sigmas[seg + 1] - sigmas[seg])])
    R, t = path_poses(rotation, sigmas, positions, s)
    return float(problem.camera.margins_batch(problem.points_w, R, t).min())


def path_length(positions: Array) -> float:
    """Length [m] of the polyline through ``positions`` (M, 3)."""
    return float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())


#: Segments shorter than this [m] are left out of the turning angle (a camera turning on the
#: spot has segments of nothing but rounding).
TURN_MIN_SEGMENT_M = 1e-6


def max_turn_deg(positions: Array) -> float:
    """The largest angle [deg] between consecutive segments of the polyline ``positions`` (M, 3)
    (0 for a straight line; segments shorter than :data:`TURN_MIN_SEGMENT_M` left out)."""
    d = np.diff(positions, axis=0)
    length = np.linalg.norm(d, axis=1)
    u = d[length > TURN_MIN_SEGMENT_M] / length[length > TURN_MIN_SEGMENT_M, None]
    if len(u) < 2:
        return 0.0
    return float(np.degrees(np.arccos(np.clip((u[1:] * u[:-1]).sum(axis=1), -1.0, 1.0))).max())


def summary(plan: Plan) -> dict:
    """The figures of a plan, as printed by ``vsplan plan --json``."""
    sig = plan.sigmas
    straight, planned = plan.positions(planned=False), plan.positions()
    us = np.array(plan.qp_solve_us) if plan.qp_solve_us else np.zeros(0)
    return {
        "waypoints": len(plan.sigmas),
        "corrected": int(plan.corrected.sum()),
        "inserted": int(plan.inserted.sum()),
        "min_margin_px": {
            "straight": path_min_margin(plan.problem, sig, straight, plan.rotation_path(planned=False)),
            "planned": path_min_margin(plan.problem, sig, planned),
        },
        "margin_px": plan.problem.settings.margin_px,
        "planning_margin_px": plan.problem.settings.planning_margin_px,
        "uncertainty_margin_px": _largest_extra(plan),
        "uncertainty_excess_px": plan.margin_excess_px,
        "separation_px": plan.problem.settings.separation_px,
        "min_separation_px": plan.min_separation_px,
        "separation_short_px": plan.separation_short_px,
        "path_length_m": {"straight": path_length(straight), "planned": path_length(planned)},
        "max_turn_deg": {"straight": max_turn_deg(straight), "planned": max_turn_deg(planned)},
        "method": plan.problem.method,
        "rotation": plan.problem.rotation,
        "turned_deg": _turned_deg(plan),
        "qp_solves": len(us),
        "qp_solve_us": {
            "median": float(np.median(us)) if len(us) else None,
            "max": float(us.max()) if len(us) else None,
        },
        "min_joint_margin_rad": _joint_margin(plan),
        "joint_space": plan.joint_space,
        "time_scale": plan.time_scale,
        "plan_time_ms": plan.plan_time_ms,
        "plans": plan.plans,
        "stage_ms": dict(plan.stage_ms),
    }


def _turned_deg(plan: Plan) -> float:
    """The largest angle [deg] between a planned waypoint's rotation and the geodesic's there."""
    if plan.problem.adapted_rotation is None:
        return 0.0
    R = np.swapaxes(plan.straight_rotations, -1, -2) @ plan.rotations
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).max())


def _joint_margin(plan: Plan) -> float | None:
    """The least distance of a planned joint to its limit [rad], or ``None`` without configurations."""
    mount = plan.problem.mount
    if mount is None or plan.configurations is None:
        return None
    return float(mount.arm.limit_margin(plan.configurations).min())


def _largest_extra(plan: Plan) -> dict | None:
    """The largest margins [px] added along the path for the stated uncertainties, or ``None``."""
    profile = plan.problem.margin_profile
    if profile is None:
        return None
    u, v = profile.largest
    return {"u": float(u), "v": float(v)}


#: The constraints of eq. (12-16) (visibility with the waypoint's margins, depth); the plan file
#: declares every other row a corrected waypoint was projected with.
PAPER_GROUPS = ("visibility", "depth")


def projection_rows(plan: Plan) -> dict[int, dict]:
    """For each corrected waypoint of ``plan`` (by index): the margins [px] its visibility rows
    kept (``margins_px``: the planning margins plus the uncertainty margins at its progress) and
    every row beyond eq. (12-16) it was projected with (``rows``: a list of ``{"group", "G" (k,
    3), "h" (k,)}``, ``G t <= h`` in the camera centre ``t`` [m], world frame: the workspace box,
    the markers' separation rows linearized about earlier plans, any extra constraint), so that
    an independent QP reproduces its centre as the projection of the straight one (``method =
    "waypoint"``; with ``"path"`` the centre keeps these rows, but is the whole-path QP's optimum)."""
    index = np.flatnonzero(plan.corrected)
    if len(index) == 0:
        return {}
    sig, R = plan.sigmas[index], plan.rotations[index]
    out: dict[int, dict] = {int(i): {"rows": []} for i in index}
    for c in plan.problem.constraints(sig):
        if c.group == "visibility":
            m_u, m_v = np.broadcast_to(c.margin_u, sig.shape), np.broadcast_to(c.margin_v, sig.shape)
            for k, i in enumerate(index):
                out[int(i)]["margins_px"] = {"u": float(m_u[k]), "v": float(m_v[k])}
        elif c.group not in PAPER_GROUPS:
            rows = stack_rows([c], R)  # one row set per waypoint: (K, k, 3), (K, k)
            G, h = rows.G.tolist(), rows.h.tolist()
            for k, i in enumerate(index):
                out[int(i)]["rows"].append({"group": c.group, "G": G[k], "h": h[k]})
    return out


def plan_to_dict(plan: Plan) -> dict:
    """The plan file written by ``vsplan plan --out``: camera, target, margins and waypoints."""
    s = plan.problem.settings
    out = {
        "camera": plan.problem.camera.to_dict(),
        "target_points_world": plan.problem.points_w.tolist(),
        "margin_px": s.margin_px,
        "margin_u_px": s.margin_u_px,
        "margin_v_px": s.margin_v_px,
        "planning_margin_px": s.planning_margin_px,
        "uncertainty_margin_px": _largest_extra(plan),
        "depth_min_m": s.depth_min_m,
    }
    if s.workspace_min is not None:
        out["workspace"] = {"min": s.workspace_min.tolist(), "max": s.workspace_max.tolist()}
    out["step"] = plan.problem.step
    out["rotation"] = plan.problem.rotation
    turned = plan.problem.adapted_rotation
    if turned is not None:  # the path's rotation: geodesic between these keys (vsplan.rotation_path)
        out["rotation_keys"] = [
            {"sigma": float(s_k), "rotvec": Pose(R_k, np.zeros(3)).rotvec.tolist()}
            for s_k, R_k in zip(turned.sigma, turned.R, strict=True)
        ]
    mount = plan.problem.mount
    if mount is not None:
        out["robot"] = {
            "model": mount.arm.name,
            "joint_names": list(mount.arm.joint_names),
            "q_min": mount.arm.q_min.tolist(),
            "q_max": mount.arm.q_max.tolist(),
            "joint_margin_rad": mount.joint_margin_rad,
            "base": mount.T_wb.to_dict(),
            "hand_eye": mount.T_fc.to_dict(),
        }
    q = plan.configurations
    projected = projection_rows(plan)
    out["waypoints"] = [
        {
            "index": w.index,
            "sigma": w.sigma,
            "straight": w.straight.to_dict(),
            "planned": w.planned.to_dict(),
            "corrected": w.corrected,
            "inserted": w.inserted,
            **({"q": q[w.index].tolist()} if q is not None else {}),
            **projected.get(w.index, {}),
        }
        for w in plan.waypoints
    ]
    out["summary"] = summary(plan)
    return out
