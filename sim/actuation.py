"""Actuation faults: a delay of whole control steps and Gaussian noise on the applied twist."""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.settings.records import FaultSettings

__all__ = ["Actuator"]

Array = NDArray[np.float64]


class Actuator:
    """Turns commanded twists into applied ones: ``actuation_delay_steps`` steps late (zero
    before the first command arrives), plus seeded noise (``actuation_noise_*``): the
    ``[faults]`` table's."""

    def __init__(self, faults: FaultSettings) -> None:
        self._queue: deque[Array] = deque([np.zeros(6)] * faults.actuation_delay_steps)
        self._sigma = np.array([faults.actuation_noise_linear] * 3 + [faults.actuation_noise_angular] * 3)
        self._rng = np.random.default_rng(faults.seed)

    def apply(self, command: ArrayLike) -> tuple[Array, Array]:
        """``(sent, applied)``: the command that leaves the queue now (what the controller knows
        it sent) and the twist the camera really gets (with noise)."""
        self._queue.append(np.asarray(command, dtype=float))
        sent = self._queue.popleft()
        if not self._sigma.any():
            return sent, sent
        return sent, sent + self._rng.normal(size=6) * self._sigma
