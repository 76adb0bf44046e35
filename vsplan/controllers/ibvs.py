"""Image-based visual servoing: ``ibvs`` (to the taught features, as ViSP's ``vpServo``) and the
law with feed-forward that ``planned`` and ``straight`` use to track their trajectories.

``v = -lambda_ L+ (s - s_star(t)) + L_star+ ds_star/dt`` (:func:`vsplan.servo.ibvs_velocity`)
with ``L`` chosen by ``servo.interaction`` (:func:`interaction_kind`); without a moving target
(``duv_s`` is ``None``) there is no feed-forward term.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers.base import ControlInput, ControllerSpec, ControlSetup
from vsplan.servo import ibvs_velocity, interaction_matrix, point_interaction

__all__ = [
    "CLASSIC",
    "CLASSIC_INTERACTION",
    "DAMPING_PER_PX",
    "IBVS",
    "PLANNED",
    "STRAIGHT",
    "TRACKING_INTERACTION",
    "classic_twist",
    "ibvs_twist",
    "interaction_kind",
    "tracking_damping",
]

if TYPE_CHECKING:
    from vsplan.settings.records import ServoSettings

Array = NDArray[np.float64]


#: The trajectory-tracking law's feedback damping per px of stated pixel noise, where ``[servo]
#: feedback_damping`` is not set (:func:`tracking_damping`).
DAMPING_PER_PX = 0.1


#: The feedback's interaction matrix where ``[servo] interaction`` is not set: while a trajectory
#: is tracked, and for the classic law (see :func:`interaction_kind`).
TRACKING_INTERACTION = "desired"
CLASSIC_INTERACTION = "mean"


def interaction_kind(servo: ServoSettings, tracking: bool) -> str:
    """The interaction matrix of the feedback (:func:`vsplan.servo.interaction_matrix`): as
    ``[servo] interaction`` sets it, else ``desired`` while a trajectory is tracked and ``mean``
    for classic IBVS (to a fixed ``s_star``, as ViSP's ``vpServo::MEAN``).

    Tracking, ``L`` at ``s_star(t)`` with the plan's depths is the one the feed-forward term
    already uses: the plan's own, smooth, free of the pose estimate's error and of the pixel
    noise. Along a path where ``L`` is nearly singular (small planar targets: smallest singular
    value 0.001-0.002 in normalized units), the mean with the current features' ``L`` turned a
    tracking error of 4 px under a 5 % calibration error into a saturated twist and a detour of
    9-10 m (``random_varied_s1_015``, ``_075``, README "Scenarios not yours"); with ``L`` at the
    desired features both track the plan. There ``J L+`` (``J`` the real camera's matrix) has an
    eigenvalue of negative real part, so the feedback drives the error away, at 254 tracking steps
    of 859 with the mean and at 16 with the desired features' ``L``."""
    if servo.interaction is not None:
        return servo.interaction
    return TRACKING_INTERACTION if tracking else CLASSIC_INTERACTION


def tracking_damping(servo: ServoSettings, noise_px: float) -> float:
    """``mu`` of the trajectory-tracking law's damped feedback (``[servo] feedback_damping``):
    as set, or :data:`DAMPING_PER_PX` times the stated pixel noise ``[sensor] noise_px`` ``noise_px``
    [px] (none without noise). The damped least squares ``(L^T L + mu^2 I)^-1 L^T e`` is the ridge estimate
    of the correction from a noisy error: ``mu`` is the ratio of the error's noise (the observer
    leaves ``sigma sqrt(K / (2 - K))`` px, 0.23 px per px of noise at ``K = 0.1``, 2.3e-4 in
    normalized units at ``f = 1000`` px) to the correction's expected size (2.3e-3 for 0.1 per
    px): it grows with the noise, and the weak directions of ``L``, where the pseudo-inverse turns
    the noise into large twists, are corrected more slowly instead (README, "Under pixel noise")."""
    mu = servo.feedback_damping
    return DAMPING_PER_PX * noise_px if mu is None else mu


def ibvs_twist(servo: ServoSettings, cam: Camera, inp: ControlInput, damping: float = 0.0) -> Array:
    """The IBVS twist (6,) for ``inp``'s features toward ``uv_s`` moving at ``duv_s``; while a
    trajectory's desired features move (``duv_s`` given and not 0), the feedback damped by
    ``damping`` (``mu``, :func:`vsplan.servo.damped_times`); classic IBVS (no ``duv_s``) and the
    tracking law at the trajectory's end, where ``s_star`` holds still, are not: damping there
    corrects a weak direction's error so slowly that under an aspect-ratio calibration error
    (fx -5 %, fy +5 %) the camera stays 0.49 m from its goal until the step budget runs out
    (``random_varied_s0_013``, tested)."""
    xy, xy_s = cam.xy_from_uv(inp.uv), cam.xy_from_uv(inp.uv_s)
    L_s = point_interaction(xy_s, inp.Z_s)
    if inp.duv_s is None:
        return classic_twist(servo, xy, inp.Z, xy_s, inp.Z_s, L_s)
    L = interaction_matrix(interaction_kind(servo, True), xy, inp.Z, xy_s, inp.Z_s, L_s)
    ds = (cam.xy_from_uv(inp.uv_s + inp.duv_s) - xy_s).ravel()
    mu = damping if np.any(inp.duv_s) else 0.0  # at the trajectory's end s_star holds still
    return ibvs_velocity(xy.ravel(), xy_s.ravel(), L, servo.gain, ds, L_s, damping=mu)


def classic_twist(
    servo: ServoSettings, xy: Array, Z: Array, xy_star: Array, Z_star: Array, L_star: Array | None = None
) -> Array:
    """Classic IBVS's twist (6,) [m/s, rad/s], ``-lambda_ L+ (s - s_star)``, from the features
    ``xy`` (N, 2) (normalized) at depths ``Z`` (N,) [m] toward fixed ones ``xy_star`` at
    ``Z_star``, ``L`` as :func:`interaction_kind` chooses it (``L_star``: at the desired features,
    if already computed)."""
    L = interaction_matrix(interaction_kind(servo, False), xy, Z, xy_star, Z_star, L_star)
    return ibvs_velocity(xy.ravel(), xy_star.ravel(), L, servo.gain)


class IBVS:
    """IBVS toward the desired features of each period (see the module docstring)."""

    def __init__(self, setup: ControlSetup) -> None:
        self.servo, self.camera = setup.servo, setup.camera
        self.damping = tracking_damping(setup.servo, setup.noise_px)

    def velocity(self, inp: ControlInput) -> Array:
        return ibvs_twist(self.servo, self.camera, inp, self.damping)

    def stats(self) -> dict[str, float | int]:
        return {}


#: ``planned``, ``straight`` and ``ibvs`` (registered in vsplan's pyproject.toml).
PLANNED = ControllerSpec(IBVS, "visibility", True, "IBVS tracking the visibility plan (the paper)")
STRAIGHT = ControllerSpec(IBVS, "straight", True, "IBVS tracking the uncorrected straight line")
CLASSIC = ControllerSpec(IBVS, None, False, "classic IBVS to the desired features")
