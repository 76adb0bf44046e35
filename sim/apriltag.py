"""AprilTag targets in the simulator: the tag's texture, and its detection with OpenCV.

The texture (:func:`tag_image`) is OpenCV's drawing of the tag (``cv2.aruco.generateImageMarker``,
the black square with its code) inside a white border of one cell, the layout of
:mod:`vsplan.target`; the scene puts it on the front face of a plate (:mod:`vsplan_sim.scene`).

:class:`TagDetector` finds it with ``cv2.aruco.ArucoDetector`` (the tag's dictionary) and refines
the corners to sub-pixel accuracy (:func:`refine_corners`). The four corners are the features,
in :mod:`vsplan.target`'s order (``cv2.aruco``'s: the printed tag's top-left, top-right,
bottom-right, bottom-left), in OpenCV's pixel convention (the centre of pixel (row i, column j) at
(j, i)). The tag is found whole or not at all: when it is not found (out of view, too small or
too oblique, partly hidden or clipped by the border) all four corners are reported missing with
the reason, never guessed; so is a tag seen twice (an id not unique in the image). In the loop
it is searched in a window around its predicted corners, and the whole image when that does
not decide (:class:`TagDetector`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from vsplan.errors import SensingError
from vsplan.target import AprilTag
from vsplan_sim.detect import Detection

__all__ = ["TagDetector", "quad_area", "refine_corners", "tag_image"]

Array = NDArray[np.float64]

#: ArUco's candidates closer than this fraction of their perimeter are taken for one (default
#: 0.05). A tag's square and its plate's outline are one cell apart (1/32 of the perimeter for
#: 36h11): with the default, 13 of 100 close views (tag 150-400 px wide) were not found.
MIN_MARKER_DISTANCE_RATE = 0.01


def _dictionary(tag: AprilTag) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, f"DICT_APRILTAG_{tag.family}"))


def tag_image(tag: AprilTag, texels_per_cell: int, black: int = 0, white: int = 255) -> NDArray[np.uint8]:
    """The tag on its plate, grey levels (C, C) uint8 with ``C = (cells + 2) texels_per_cell``:
    the black square of ``tag.cells`` cells in a white border of one cell, row 0 on top."""
    cell = int(texels_per_cell)
    square = cv2.aruco.generateImageMarker(_dictionary(tag), tag.id, tag.cells * cell, borderBits=1)
    image = np.full(((tag.cells + 2) * cell,) * 2, 255, dtype=np.uint8)
    image[cell:-cell, cell:-cell] = square
    return np.where(image > 127, white, black).astype(np.uint8)


#: The tracker's window around the tag's predicted corners reaches this many of its cells (the
#: white border cell, and room for the plate's outline) plus the predicted motion plus
#: :data:`WINDOW_PAD_PX` beyond them; a tag found closer than :data:`WINDOW_INNER_CELLS` cells to
#: a window edge inside the image is searched again in the whole image.
WINDOW_CELLS = 3.0
WINDOW_PAD_PX = 8.0
WINDOW_INNER_CELLS = 1.5


class TagDetector:
    """Detects ``tag`` (the one id of its family) in RGB images (see the module docstring).

    As a tracker (:meth:`detect_from`) it searches a window around where the last two frames
    put the corners (constant image velocity), and the whole image at the first frame, after a
    loss, and whenever the tag is not found in the window or comes near its edge."""

    def __init__(self, tag: AprilTag) -> None:
        self.tag = tag
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX  # refine_corners starts there
        params.minMarkerDistanceRate = MIN_MARKER_DISTANCE_RATE
        self._detector = cv2.aruco.ArucoDetector(_dictionary(tag), params)
        self.frames = self.full_searches = 0
        self.last: Detection | None = None
        self.before: Detection | None = None

    def detect(self, image: NDArray[np.uint8]) -> Detection:
        """The tag's corners in ``image`` (H, W, 3) uint8 RGB (or (H, W) grey)."""
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        try:
            corners, ids, _ = self._detector.detectMarkers(grey)
        except cv2.error as e:
            raise SensingError(f"OpenCV's ArUco detector failed: {e}") from None
        found = [] if ids is None else ids.ravel().tolist()
        mine = _distinct([c for c, i in zip(corners, found, strict=True) if i == self.tag.id])
        if len(mine) != 1:
            where = "not found" if not mine else f"seen {len(mine)} times"
            return self._missing(f"tag {self.tag.family} id {self.tag.id} {where}")
        uv = refine_corners(grey, mine[0], self.tag.cells)
        if uv is None:
            return self._missing(
                f"tag {self.tag.family} id {self.tag.id} found, but its edges could not be fitted"
            )
        return Detection(uv, np.full(4, quad_area(uv)), (None,) * 4)

    @staticmethod
    def _missing(reason: str) -> Detection:
        return Detection(np.full((4, 2), np.nan), np.zeros(4), (reason,) * 4)

    def detect_from(self, read: Callable, width: int, height: int) -> Detection:
        """The tag in an image ``width`` x ``height`` read through ``read(windows)`` (the sensors'
        interface, see :meth:`vsplan_sim.detect.TrackingDetector.detect_from`): in the tracker's window
        when it decides, else in the whole image."""
        self.frames += 1
        window = self.window(width, height)
        detection = None
        if window is not None:
            found = self.detect(read(window[None])[0])
            if found.all_found and self._clear(found.uv, window, width, height):
                detection = Detection(found.uv + window[:2], found.area_px, found.missing)
        if detection is None:
            detection = self.detect(read(None))
            self.full_searches += 1
        self.before, self.last = self.last, detection
        return detection

    def window(self, width: int, height: int) -> NDArray[np.int64] | None:
        """The window ``[x0, y0, x1, y1]`` around the tag's predicted corners, or ``None`` when
        the last frame did not find it."""
        last = self.last
        if last is None or not last.all_found:
            return None
        moving = self.before is not None and self.before.all_found
        motion = last.uv - self.before.uv if moving else np.zeros((4, 2))
        uv = last.uv + motion
        cell = np.sqrt(last.area_px[0]) / self.tag.cells
        reach = WINDOW_CELLS * cell + np.abs(motion).max() + WINDOW_PAD_PX
        lo = np.clip(np.floor(uv.min(axis=0) - reach), 0, [width, height])
        hi = np.clip(np.ceil(uv.max(axis=0) + reach) + 1, 0, [width, height])
        if np.any(hi - lo < 8):
            return None
        return np.array([lo[0], lo[1], hi[0], hi[1]], dtype=np.int64)

    def _clear(self, uv: Array, window: NDArray[np.int64], width: int, height: int) -> bool:
        """Whether the corners ``uv`` (window coordinates) keep :data:`WINDOW_INNER_CELLS` cells
        from every edge of ``window`` that is not the image's."""
        x0, y0, x1, y1 = window.tolist()
        room = WINDOW_INNER_CELLS * np.sqrt(quad_area(uv)) / self.tag.cells
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        return bool(
            (x0 == 0 or lo[0] >= room) and (y0 == 0 or lo[1] >= room)
            and (x1 == width or hi[0] <= x1 - x0 - 1 - room) and (y1 == height or hi[1] <= y1 - y0 - 1 - room)
        )  # fmt: skip


#: Edge refinement: along the middle EDGE_SPAN of each edge (away from the corners), EDGE_SAMPLES
#: profiles across it are sampled. A first, coarse pass takes the steepest rise within
#: COARSE_REACH_CELLS of a cell of the detected edge (ArUco's corners can be half a cell inside
#: the square: its candidate can be the inner outline of the thresholded edge); within a cell
#: of the edge it is the only rise outward (the black border cell inside, the white border cell
#: outside). The fine passes take the crossing of the mean level within FINE_REACH_CELLS, with
#: samples at most PROFILE_STEP_PX apart and the dark and light levels at LEVEL_CELLS of a cell
#: inside and outside.
EDGE_SPAN = (0.12, 0.88)
EDGE_SAMPLES = 24
COARSE_REACH_CELLS = 0.9
FINE_REACH_CELLS = 0.4
PROFILE_STEP_PX = 0.25
LEVEL_CELLS = (0.45, 0.6, 0.75)
FINE_PASSES = 2
#: The cell widths the reaches are counted in are capped [px] (a large tag's corners are
#: found closer than a cell, and profiles that reach less far leave the image less often).
COARSE_CELL_CAP_PX = 16.0
FINE_CELL_CAP_PX = 10.0
#: Least grey-level step [0-255] across an edge for a profile to count, and least profiles
#: that count for an edge's line (near the image border, the outer ones leave the image).
MIN_CONTRAST = 20.0
MIN_PROFILES = 6


def refine_corners(grey: NDArray[np.uint8], uv: Array, cells: int) -> Array | None:
    """The corners ``uv`` (4, 2) [px] of a dark square of ``cells`` cells on a light border,
    refined by fitting a line to each edge and intersecting neighbours: along the middle of
    each edge, the profile across it (bicubic samples of ``grey``) crosses the mean of the
    dark and light levels on either side at the edge, to a small fraction of a pixel; the line
    through those points (total least squares) is the edge (a coarse pass first finds the
    edges, see :data:`COARSE_REACH_CELLS`). ``None`` when an edge gives no line (too short, or
    fewer than :data:`MIN_PROFILES` of its profiles are inside the image and show contrast)."""
    uv = np.asarray(uv, dtype=float)
    for fine in (False,) + (True,) * FINE_PASSES:
        lines = _edge_lines(grey, uv, cells, fine)
        if lines is None:
            return None
        point, normal = lines
        prev = np.roll(np.arange(4), 1)  # corner k is on edges k - 1 and k
        N = np.stack([normal[prev], normal], axis=1)  # (4, 2, 2)
        if np.any(np.abs(np.linalg.det(N)) < 1e-3):
            return None
        c = (normal * point).sum(axis=1)
        uv = np.linalg.solve(N, np.stack([c[prev], c], axis=1)[..., None])[..., 0]
    return uv


def _edge_lines(grey: NDArray[np.uint8], uv: Array, cells: int, fine: bool) -> tuple[Array, Array] | None:
    """Each edge ``k`` (from corner ``k`` to ``k + 1``) of the square ``uv`` (4, 2) as a line: a
    point on it (4, 2) and its outward unit normal (4, 2); from the profiles' crossings
    (``fine``) or steepest rises."""
    edge = np.roll(uv, -1, axis=0) - uv
    length = np.hypot(edge[:, 0], edge[:, 1])
    if length.min() < 4.0:
        return None
    d = edge / length[:, None]
    n = np.column_stack([-d[:, 1], d[:, 0]])
    opposite = 0.5 * (np.roll(uv, -2, axis=0) + np.roll(uv, -3, axis=0)) - uv
    across = (n * opposite).sum(axis=1)  # the square's width across each edge [px], signed
    n = np.where(across[:, None] > 0.0, -n, n)  # outward: from the dark square to the light border
    cell = np.abs(across) / cells  # a cell's width across each edge [px]
    if cell.min() < 1.5:
        return None
    cell = np.minimum(cell, (FINE_CELL_CAP_PX if fine else COARSE_CELL_CAP_PX))
    reach = (FINE_REACH_CELLS if fine else COARSE_REACH_CELLS) * cell
    top = float(reach.max())
    steps = np.arange(-top, top + 1e-9, PROFILE_STEP_PX)
    profile_at = steps[None, :] * (reach / top)[:, None]  # (4, P) offsets [px], at most a step apart
    levels = np.asarray(LEVEL_CELLS)[None, :] * cell[:, None]  # (4, L)
    offsets = np.concatenate([profile_at, -levels, levels], axis=1)  # (4, P + 2L)
    along = np.linspace(*EDGE_SPAN, EDGE_SAMPLES)
    base = uv[:, None, :] + along[None, :, None] * edge[:, None, :]  # (4, S, 2)
    xy = base[:, :, None, :] + offsets[:, None, :, None] * n[:, None, None, :]  # (4, S, P + 2L, 2)
    h, w = grey.shape
    inside = ((xy >= 0.0) & (xy <= np.array([w - 1.0, h - 1.0]))).all(axis=(-2, -1))  # (4, S)
    maps = xy.reshape(4 * EDGE_SAMPLES, -1, 2).astype(np.float32)
    samples = cv2.remap(grey, maps[..., 0], maps[..., 1], cv2.INTER_CUBIC).astype(float)
    samples = samples.reshape(4, EDGE_SAMPLES, -1)
    P, L = profile_at.shape[1], len(LEVEL_CELLS)
    profiles = samples[..., :P]
    step = (profile_at[:, 1] - profile_at[:, 0])[:, None]  # (4, 1) [px]
    if fine:
        dark, light = samples[..., P : P + L].mean(axis=-1), samples[..., P + L :].mean(axis=-1)
        level = 0.5 * (dark + light)
        i = np.argmax(profiles >= level[..., None], axis=-1)  # the first sample at or above it
        ok = inside & (light - dark >= MIN_CONTRAST) & (i > 0)  # contrast, a crossing inside
        i = np.where(ok, i, 1)
        below = np.take_along_axis(profiles, (i - 1)[..., None], axis=-1)[..., 0]
        above = np.take_along_axis(profiles, i[..., None], axis=-1)[..., 0]
        f = (level - below) / np.where(ok, above - below, 1.0)
        offset = np.take_along_axis(profile_at, i - 1, axis=1) + f * step  # (4, S) [px]
    else:
        rise = np.diff(profiles, axis=-1)
        i = np.argmax(rise, axis=-1)
        ok = inside & (np.ptp(profiles, axis=-1) >= MIN_CONTRAST)
        offset = np.take_along_axis(profile_at, i, axis=1) + 0.5 * step
    weight = ok.astype(float)
    count = weight.sum(axis=1)
    if count.min() < MIN_PROFILES:
        return None
    points = base + offset[..., None] * n[:, None, :]
    mean = (weight[..., None] * points).sum(axis=1) / count[:, None]
    r = (points - mean[:, None, :]) * np.sqrt(weight)[..., None]
    _, vectors = np.linalg.eigh(np.einsum("ksi,ksj->kij", r, r))  # ascending: [:, :, 0] the normal
    normal = vectors[:, :, 0]
    normal = np.where((normal * n).sum(axis=1)[:, None] < 0.0, -normal, normal)
    return mean, normal


def _distinct(quads: list[NDArray]) -> list[Array]:
    """``quads`` (each (1, 4, 2) [px]) without those whose centre lies inside an earlier one's
    inscribed circle: ArUco can report one tag twice (its square's outer and inner outline)."""
    out: list[Array] = []
    for q in quads:
        q = q.reshape(4, 2).astype(float)
        centre = q.mean(axis=0)
        if not any(np.linalg.norm(centre - p.mean(axis=0)) < 0.5 * math.sqrt(quad_area(p)) for p in out):
            out.append(q)
    return out


def quad_area(uv: Array) -> float:
    """Area [px^2] of the quadrilateral ``uv`` (4, 2) (the shoelace formula)."""
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))
