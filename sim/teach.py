"""Teaching a view from an image, as a user with a real camera would.

A scenario's ``[initial]`` or ``[desired]`` may be ``image = "IMAGE.png"`` instead of a camera
pose (the path relative to the scenario file): the target's markers are detected in the image
(:class:`vsplan_sim.detect.MarkerDetector`, the colours the scene gives the points; an AprilTag's
corners by :class:`vsplan_sim.apriltag.TagDetector`) and the pose of
the target in the camera estimated from them with the scenario's camera
(:func:`vsplan_sim.pose_estimation.estimate_pose`, the global solvers, the markers' image bias undone),
so the camera pose is ``T_wc = T_wo T_co^-1``. An image that cannot be read, is not the
camera's size, or in which a target point is not found is an :class:`InputError` naming the
field and the file.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2

from vsplan import scenario as _scenario
from vsplan.errors import InputError, SensingError
from vsplan.poses import Pose
from vsplan.settings.records import Scenario, TaughtImage
from vsplan_sim.pose_estimation import estimate_pose
from vsplan_sim.scene import marker_colors
from vsplan_sim.sensors import target_detector

__all__ = ["load_scenario", "pose_from_image"]


def pose_from_image(view: TaughtImage) -> Pose:
    """The camera pose ``T_wc`` from which ``view``'s image was taken."""
    where = str(view.path)
    bgr = cv2.imread(where, cv2.IMREAD_COLOR) if view.path.is_file() else None
    if bgr is None:
        raise InputError(view.field, where, "a readable image file (PNG, JPEG)")
    height, width = bgr.shape[:2]
    cam = view.camera
    if (width, height) != (cam.width, cam.height):
        raise InputError(
            view.field,
            where,
            f"an image of the camera's {cam.width} x {cam.height} px, not {width} x {height}",
        )
    detector = target_detector(view.apriltag, marker_colors(len(view.points_o)))
    detection = detector.detect(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    for k, reason in enumerate(detection.missing):
        if reason is not None:
            raise InputError(
                view.field, where, f"an image in which every target point is found: point {k} {reason}"
            )
    try:
        T_co, _ = estimate_pose(cam, view.points_o, detection.uv, view.marker_radius_m)
    except SensingError as e:
        raise InputError(
            view.field, where, f"an image from which the target's pose can be estimated: {e}"
        ) from None
    return view.T_wo @ T_co.inverse()


def load_scenario(spec: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """:func:`vsplan.scenario.load_scenario`, teaching views given as images
    (:func:`pose_from_image`)."""
    return _scenario.load_scenario(spec, overrides, teach=pose_from_image)
