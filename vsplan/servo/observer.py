"""A feature observer: detections filtered with the camera motion.

Each control period the features are predicted from the camera's twist over the previous one
(the twist sent, or the motion the rig sensed where it has sensors: an arm's encoders),
through the controller's own model (its camera and depths), and corrected by a fraction ``K``
of the detection (an alpha filter with the motion as input, as trackers do):

    s_pred = s_hat + (K_cam L v) dt,      s_hat <- s_pred + K (s_measured - s_pred)      [px]

Pixel noise of ``sigma`` then reaches the controller as ``sigma sqrt(K / (2 - K))`` (0.23 sigma
for ``K = 0.1``), and what the camera does with it (its feedback gain times the pseudo-inverse
of the interaction matrix, which can be large for a small or distant target) shrinks as much.
The price is a bias where the model is wrong: with a prediction off by ``f`` [px/s] (the true
image motion minus the model's, see :mod:`vsplan.planning.uncertainty`) the estimate trails the truth by
up to ``eps_k = (1 - K) (eps_{k-1} + |f| dt)`` (to first order: the model is taken at the
estimate, not the truth), ``(1 - K) / K |f| dt`` in steady state; the planner's margins account
for it. ``K = 1`` passes the detections through.

A detection farther than ``reset_px`` from the prediction (in any coordinate) is not noise but a
jump (the camera was pushed, a marker re-found elsewhere): the estimate restarts from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.servo.interaction import image_velocity

__all__ = ["FeatureObserver"]

Array = NDArray[np.float64]


@dataclass(eq=False)
class FeatureObserver:
    """The observer of the module docstring for ``camera`` (the controller's), gain ``K`` in
    (0, 1] and jump threshold ``reset_px`` [px]; it starts at the first detection it is given."""

    camera: Camera
    K: float
    reset_px: float  # no default: it must sit above the sensor's noise (vsplan_sim.episode: 2 px + 5 sigma)
    uv_hat: Array | None = field(default=None, init=False)

    def update(self, uv: Array, Z: Array, v: Array, dt: float) -> Array:
        """The features (N, 2) [px] after the detection ``uv`` (N, 2) [px], with the depths ``Z``
        (N,) [m] and the camera's twist ``v`` (6,) over the last period ``dt`` [s]."""
        uv = np.asarray(uv, dtype=float)
        if self.uv_hat is None or self.K >= 1.0:
            self.uv_hat = uv.copy()
            return self.uv_hat
        moved = image_velocity(
            self.camera, self.uv_hat[None], np.asarray(Z, float)[None], np.asarray(v)[None]
        )[0]
        predicted = self.uv_hat + moved * dt
        innovation = uv - predicted
        if np.abs(innovation).max() > self.reset_px:
            self.uv_hat = uv.copy()
        else:
            self.uv_hat = predicted + self.K * innovation
        return self.uv_hat
