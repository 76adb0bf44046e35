"""Feature tracking across frames: pose estimates, and bridging short losses.

Each frame, the tracker turns a detection into the features the controller uses and a pose
estimate ``T_co``:

- with at least 4 points detected, the pose is estimated from them (starting from the previous
  estimate moved by the last commanded twist), and a missing point's feature is the projection
  of the target model at that pose;
- with fewer (or a lost frame), or when pose estimation fails on the detected points (OpenCV
  finds no pose, or one with a point behind the camera), the previous estimate is moved by the
  last commanded twist, ``T_co <- exp(v dt)^-1 T_co``, and every feature is projected from it:
  the frame is bridged as a lost one.

A point missing for more than ``max_lost_frames`` consecutive frames ends the tracking: the
episode stops the camera and reports ``feature_lost``; pose estimation failing for more than
``max_lost_frames`` consecutive frames ends it with ``sensing_failed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.errors import SensingError
from vsplan.poses import Pose, after_camera_motion
from vsplan_sim.detect import Detection
from vsplan_sim.pose_estimation import estimate_pose

__all__ = ["FeatureTracker", "TrackedFeatures"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class TrackedFeatures:
    """Features ``uv`` (N, 2) [px] and pose ``T_co`` for one frame; ``bridged`` (N,) marks
    features that were predicted, not measured; ``lost`` says what was missing for too long, and
    ``status`` the episode's end it calls for (``feature_lost`` or ``sensing_failed``)."""

    uv: Array
    T_co: Pose
    bridged: NDArray[np.bool_]
    lost: str | None
    status: str | None = None


class FeatureTracker:
    """Tracks the target from frame to frame (see the module docstring)."""

    def __init__(
        self, camera: Camera, points_o: Array, marker_radius: float, T_co: Pose, max_lost_frames: int
    ) -> None:
        self.camera, self.points_o, self.marker_radius = camera, points_o, marker_radius
        self.T_co = T_co
        self.max_lost_frames = max_lost_frames
        self.missing_frames = np.zeros(len(points_o), dtype=int)
        self.failed_frames = 0  # consecutive frames in which pose estimation failed

    def update(self, detection: Detection, v_last: Array, dt: float) -> TrackedFeatures:
        """The features of this frame, given the camera's twist [m/s, rad/s] since the last one."""
        predicted = after_camera_motion(self.T_co, np.asarray(v_last, dtype=float) * dt)
        found = detection.found
        self.missing_frames = np.where(found, 0, self.missing_frames + 1)
        failure = None
        if found.sum() >= 4:
            try:
                self.T_co, uv_found = estimate_pose(
                    self.camera, self.points_o[found], detection.uv[found], self.marker_radius, predicted
                )
            except SensingError as e:  # bridged like a lost frame
                failure, found = str(e), np.zeros_like(found)
        if found.sum() < 4:
            self.T_co, uv_found = predicted, None
        self.failed_frames = self.failed_frames + 1 if failure else 0
        if uv_found is not None and found.all():
            uv = uv_found
        else:  # a missing point's feature is the target model projected at the pose estimate
            uv, _ = self.camera.project(self.points_o, self.T_co.inverse())
            if uv_found is not None:
                uv[found] = uv_found
        if self.failed_frames > self.max_lost_frames:
            lost = f"pose estimation failed for {self.failed_frames} frames ({failure})"
            return TrackedFeatures(uv, self.T_co, ~found, lost, "sensing_failed")
        worst = int(np.argmax(self.missing_frames))
        if self.missing_frames[worst] > self.max_lost_frames:
            reason = detection.missing[worst] or "not detected"
            lost = f"target point {worst} {reason} for {self.missing_frames[worst]} frames"
            return TrackedFeatures(uv, self.T_co, ~found, lost, "feature_lost")
        return TrackedFeatures(uv, self.T_co, ~found, None)
