"""The colour of each target point: its marker's in the simulator, its lines' in videos and
figures (so that a point is recognized everywhere by its colour)."""

from __future__ import annotations

import colorsys

import numpy as np
from numpy.typing import NDArray

__all__ = ["marker_colors"]


def marker_colors(n: int) -> NDArray[np.uint8]:
    """``n`` fully saturated colours of evenly spaced hues (red first), (n, 3) uint8 RGB."""
    rgb = [colorsys.hsv_to_rgb(k / n, 1.0, 1.0) for k in range(n)]
    return np.round(np.array(rgb) * 255.0).astype(np.uint8)
