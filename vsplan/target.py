"""AprilTag targets: a tag's features are the four outer corners of its black square.

Object frame: the tag lies in the plane ``z = 0`` facing ``+z`` (it is seen from ``z > 0``),
centred at the origin, with its top row (as printed) toward ``+y``. Its corners, in the order and
coordinates of OpenCV's ``SOLVEPNP_IPPE_SQUARE`` convention and of ``cv2.aruco``'s detections
(the printed tag's top-left, top-right, bottom-right, bottom-left)::

    (-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0)    # s = size_m

Layout (the standard AprilTag drawing): the black square of edge ``s`` is ``bits + 2`` cells
wide (a black border cell on each side of the ``bits x bits`` code), and a white border of one
cell surrounds it, so the plate that carries it is ``s (bits + 4) / (bits + 2)`` wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["TAG_FAMILIES", "AprilTag"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class _Family:
    bits: int  # the code is bits x bits cells
    count: int  # tags in the family: ids 0 .. count - 1


#: The AprilTag families OpenCV's ArUco module knows (``cv2.aruco.DICT_APRILTAG_<name>``).
TAG_FAMILIES: dict[str, _Family] = {
    "16h5": _Family(4, 30),
    "25h9": _Family(5, 35),
    "36h10": _Family(6, 2320),
    "36h11": _Family(6, 587),
}


@dataclass(frozen=True)
class AprilTag:
    """An AprilTag: its ``family`` (a key of :data:`TAG_FAMILIES`), ``id`` and the edge
    ``size_m`` [m] of its black square."""

    family: str
    id: int
    size_m: float

    @property
    def bits(self) -> int:
        return TAG_FAMILIES[self.family].bits

    @property
    def cells(self) -> int:
        """Cells across the black square (the code and its black border)."""
        return self.bits + 2

    @property
    def plate_size_m(self) -> float:
        """Edge of the white plate carrying the tag [m] (one white cell around the square)."""
        return self.size_m * (self.cells + 2) / self.cells

    def corners_o(self) -> Array:
        """The four corners (4, 3) [m] in the object frame, in the order of the module docstring."""
        h = 0.5 * self.size_m
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def as_dict(self) -> dict[str, object]:
        """The scenario file's inline table ``apriltag = {family, id, size_m}``."""
        return {"family": self.family, "id": self.id, "size_m": self.size_m}
