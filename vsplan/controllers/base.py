"""The interface every controller implements, and what it is given.

A controller is built once per episode from a :class:`ControlSetup` (what is known before the
loop: the scenario, the controller's camera model, the taught desired features and pose) and
called once per control period with a :class:`ControlInput` (what was measured); it returns the
camera twist ``v`` (6,) [m/s, rad/s] in the camera frame (conventions of :mod:`vsplan.servo`),
which the loop saturates (``servo.max_linear_speed``, ``max_angular_speed``) and sends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.controllers.settings import BUFFER_PX
from vsplan.poses import Pose

__all__ = ["ControlInput", "ControlSetup", "Controller", "online_margins", "soft_rows", "visibility_rows"]

if TYPE_CHECKING:  # the scenario module reads the controllers' settings
    from vsplan.scenario import Scenario

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ControlSetup:
    """What a controller knows before the loop starts."""

    scenario: Scenario
    camera: Camera  # the controller's model (the scenario's, or off by servo.calibration_error)
    uv_star: Array  # (N, 2) [px]: the features detected in the desired image
    T_co_star: Pose  # the target's pose estimated in the desired image


@dataclass(frozen=True, eq=False)
class ControlInput:
    """What a controller is given every control period.

    ``uv`` (N, 2) [px] are the measured features (filtered by the observer for the controllers
    that use one), ``Z`` (N,) [m] their depths from the pose estimate ``T_co`` (with
    ``servo.depth_error``); ``uv_s``, ``duv_s`` [px/s] (``None``: at rest) and ``Z_s`` are the
    desired features now: the trajectory's for the plan-tracking controllers, ``uv_star`` for the
    others."""

    t: float
    uv: Array
    Z: Array
    T_co: Pose
    uv_s: Array
    duv_s: Array | None
    Z_s: Array


class Controller(Protocol):
    """One control law behind the loop's single call."""

    def velocity(self, inp: ControlInput) -> Array:
        """The twist (6,) [m/s, rad/s] for this period, before the loop's saturation."""
        ...

    def stats(self) -> dict[str, float | int]:
        """Figures of the episode for its summary (empty when there are none)."""
        ...


def visibility_rows(camera: Camera, margin_u_px: float, margin_v_px: float) -> tuple[Array, Array]:
    """The field of view as rows on pixels: ``A (4, 2)``, ``b (4,)`` with ``A uv <= b`` exactly
    when ``uv`` is at least the margins [px] inside the image (left, right, top, bottom)."""
    A = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    b = np.array([-margin_u_px, camera.width - margin_u_px, -margin_v_px, camera.height - margin_v_px])
    return A, b


def online_margins(setup: ControlSetup, margin_px: float | None) -> tuple[float, float]:
    """The margins [px] (u, v) an online controller keeps: ``margin_px`` if set, else the
    scenario's margins plus :data:`~vsplan.controllers.settings.BUFFER_PX` plus 3 sigma of the
    pixel noise."""
    if margin_px is not None:
        return margin_px, margin_px
    s = setup.scenario
    extra = BUFFER_PX + 3.0 * s.sensor.noise_px
    return s.constraints.margin_u_px + extra, s.constraints.margin_v_px + extra


def soft_rows(G: Array, h: Array) -> tuple[Array, Array]:
    """The rows ``G x <= h`` (k, n) made soft with one shared slack ``delta >= 0``: each row
    scaled to a unit normal and relaxed by ``delta``, ``G_i x / |G_i| - delta <= h_i / |G_i|``;
    returns ``G`` (k, n + 1) and ``h`` (k,). ``delta`` is then in the units of ``x`` (the least
    distance by which every row is moved), the rows are well scaled for the solver, and a
    linear cost ``rho delta`` (an exact penalty) leaves ``delta = 0`` whenever the hard rows
    can be met and ``rho`` exceeds the sum of their multipliers."""
    norms = np.maximum(np.linalg.norm(G, axis=1), 1e-12)
    return np.hstack([G / norms[:, None], -np.ones((len(G), 1))]), h / norms
