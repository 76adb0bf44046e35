"""The episode log written by ``vsplan run --log``: the summary, the scene, and every step.

Camera poses are ``T_wc`` in the world, ``{"position", "rotvec"}`` as in plan files; features
are pixels ``[u, v]`` (OpenCV convention), ``null`` for a point that was not detected.
"""

from __future__ import annotations

import numpy as np

from vsplan.scenario import arm_mount
from vsplan_sim.metrics import summary
from vsplan_sim.records import EpisodeResult

__all__ = ["episode_to_dict"]


def _pairs(uv: np.ndarray) -> list[list[float] | None]:
    return [p.tolist() if np.all(np.isfinite(p)) else None for p in np.asarray(uv)]


def _robot(result: EpisodeResult) -> dict | None:
    """The arm of an arm episode: its model, joint names and limits [rad]; ``None`` for the free camera."""
    mount = arm_mount(result.scenario.robot)
    if mount is None:
        return None
    arm = mount.arm
    return {
        "model": arm.name,
        "joint_names": list(arm.joint_names),
        "q_min": arm.q_min.tolist(),
        "q_max": arm.q_max.tolist(),
        "joint_margin_rad": mount.joint_margin_rad,
    }


def episode_to_dict(result: EpisodeResult, *, complete: bool = True) -> dict:
    """Summary, camera, target, margins, the final desired features and the steps."""
    s = result.scenario
    return {
        **summary(result),
        "complete": complete,
        "camera": s.camera.to_dict(),
        "target_points_world": s.target_points_world.tolist(),
        "margin_px": s.constraints.margin_px,
        "uv_star": result.uv_star.tolist(),
        "robot": _robot(result),
        "steps": [
            {
                "t": r.t,
                "camera": r.T_wc.to_dict(),
                "uv_detected": _pairs(r.uv_detected),
                "uv_true": r.uv_true.tolist(),
                "uv_desired": r.uv_desired.tolist(),
                "velocity": r.velocity.tolist(),
                "bridged": r.bridged.tolist(),
                **({"q": r.q.tolist()} if r.q is not None else {}),
            }
            for r in result.steps
        ],
    }
