"""Detection of the target's markers in a rendered image, with OpenCV.

Each target point carries a sphere of its own hue (:func:`vsplan_sim.scene.marker_colors`). A pixel
belongs to marker k when it is saturated (HSV saturation >= 128 of 255, value >= 48) and its
hue is nearest to marker k's (within half the spacing of the hues, at most 40 degrees). Each
connected blob (8-connectivity, at least
``min_area_px`` pixels) is assigned the marker most of its pixels belong to. A marker is reported
missing, never guessed, when it has no blob (out of view, hidden), more than one (partly
occluded), shares its blob with another marker (merged), or its blob touches the image border
(clipped). Its position is the centroid of its blob, sub-pixel, in OpenCV's pixel convention
(the centre of pixel (row i, column j) at (j, i)).

The border rule, shared with the projection sensor (:func:`border_loss`): a marker is clipped when
its image reaches the centre of a pixel of the first or last row or column, and not found when
it covers no pixel centre of the image. For the detector this is what the pixels show; for the
projection sensor it is computed from the exact image of the sphere (:func:`sphere_image_bounds`).

The centroid of a sphere's image is the centre of an ellipse, which is not the projection of
the sphere's centre: with the centre at ``(X, Y, Z)`` in the camera and radius ``r``, the
ellipse's centre is at ``(X, Y) Z / (Z^2 - r^2)`` in normalized coordinates
(:func:`sphere_image_centre`); :func:`sphere_centre_uv` undoes it given the depth.

Threads: OpenCV runs its functions on a pool of one thread per core. On the loop's windows (a
few hundred pixels) waking the pool costs more than it gives (``connectedComponents`` 6.0 us
against 2.3 us on one thread, in one run; the detection of a control step of ``paper`` 0.35
against 0.28 ms), so the loop's sensor runs OpenCV on one thread (:func:`opencv_one_thread`)
unless the user set ``OPENCV_FOR_THREADS_NUM``; the results are the same.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera

__all__ = [
    "Detection",
    "MarkerDetector",
    "TrackingDetector",
    "border_loss",
    "ellipse_area_px",
    "opencv_one_thread",
    "sphere_centre_uv",
    "sphere_image_bounds",
    "sphere_image_centre",
    "window_pixels",
]

Array = NDArray[np.float64]

MIN_SATURATION = 128
MIN_VALUE = 48
#: Least pixel count of a marker's blob (:class:`MarkerDetector`'s default ``min_area_px``).
MIN_AREA_PX = 4


def opencv_one_thread() -> None:
    """Run OpenCV's functions in the calling thread, unless ``OPENCV_FOR_THREADS_NUM`` is set
    (the module docstring says why); for the whole process."""
    if "OPENCV_FOR_THREADS_NUM" not in os.environ:
        cv2.setNumThreads(1)


@dataclass(frozen=True, eq=False)
class Detection:
    """Detected markers: ``uv`` (N, 2) [px] (NaN where missing), ``area_px`` (N,), and for each
    missing marker the reason (``None`` for a found one)."""

    uv: Array
    area_px: Array
    missing: tuple[str | None, ...]

    @property
    def found(self) -> NDArray[np.bool_]:
        return np.array([m is None for m in self.missing])

    @property
    def all_found(self) -> bool:
        return all(m is None for m in self.missing)


class MarkerDetector:
    """Detects markers of the colours ``marker_rgb`` (N, 3) uint8 in RGB images."""

    def __init__(self, marker_rgb: ArrayLike, min_area_px: int = MIN_AREA_PX) -> None:
        rgb = np.asarray(marker_rgb, dtype=np.uint8).reshape(1, -1, 3)
        hues = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0, :, 0].astype(int)  # 0..179
        self.n = len(hues)
        spacing = 180.0 / self.n
        lut = np.zeros(256, dtype=np.int64)  # hue -> marker index + 1, 0 = none
        for h in range(180):
            d = np.abs(h - hues)
            d = np.minimum(d, 180 - d)
            k = int(np.argmin(d))
            if d[k] < min(0.5 * spacing, 20.0):
                lut[h] = k + 1
        self._lut = lut
        self.min_area_px = min_area_px

    def _marker_pixels(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], Array, Array]:
        """The mask of saturated pixels (H, W), and their coordinates (M, 2) [x, y] and labels
        (M,) (marker index + 1, 0 for a hue that is no marker's)."""
        r, g, b = cv2.split(image)
        value = cv2.max(cv2.max(r, g), b)
        chroma = cv2.subtract(value, cv2.min(cv2.min(r, g), b))
        mask = ((chroma >= MIN_SATURATION // 2) & (value >= MIN_VALUE)).view(np.uint8)
        xy = cv2.findNonZero(mask)
        if xy is None:
            return mask, np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
        xy = xy.reshape(-1, 2)
        rgb = np.ascontiguousarray(image[xy[:, 1], xy[:, 0]]).reshape(-1, 1, 3)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
        saturated = hsv[:, 1] >= MIN_SATURATION
        return mask, xy, np.where(saturated, self._lut[hsv[:, 0]], 0)

    def _blobs(
        self,
        mask: NDArray[np.uint8],
        xy: Array,
        label: Array,
        x: Array,
        y: Array,
        size: tuple[int, int] | None,
    ) -> _Blobs:
        """The connected blobs of the :meth:`_marker_pixels` ``mask``, ``xy``, ``label`` of an
        image whose pixels ``xy`` are pixels ``(x, y)`` (M,) of an image ``size = (width,
        height)`` (``None``: no pixel can be on its border)."""
        count, cc = cv2.connectedComponents(mask, connectivity=8)
        comp = cc[xy[:, 1], xy[:, 0]]
        votes = np.bincount(comp * (self.n + 1) + label, minlength=count * (self.n + 1))
        if size is None:
            touches = np.zeros(count, dtype=bool)
        else:
            on_border = (x == 0) | (y == 0) | (x == size[0] - 1) | (y == size[1] - 1)
            touches = np.bincount(comp[on_border], minlength=count) > 0
        return _Blobs(
            np.bincount(comp, minlength=count),
            votes.reshape(count, -1)[:, 1:],
            np.bincount(comp, weights=x, minlength=count),
            np.bincount(comp, weights=y, minlength=count),
            touches,
        )

    def detect(self, image: NDArray[np.uint8]) -> Detection:
        """Find every marker in ``image`` (H, W, 3) uint8 RGB."""
        height, width = image.shape[:2]
        mask, xy, label = self._marker_pixels(image)
        return self._assign(self._blobs(mask, xy, label, xy[:, 0], xy[:, 1], (width, height)))

    def detect_in(
        self, crops: list[NDArray[np.uint8]], windows: NDArray[np.int64], width: int, height: int
    ) -> Detection | None:
        """:meth:`detect` on the pixels ``crops`` of ``windows`` (K, 4) ``[x0, y0, x1, y1]``
        (disjoint, ``x1``, ``y1`` excluded) of an image ``width`` x ``height`` only: the same
        answer as on the whole image when every marker's pixels are in the windows. ``None`` when
        a saturated pixel lies on an edge of a window inside the image (a blob may go on
        outside: the windows do not decide), or a window is empty. The windows are searched at
        once, side by side in one mosaic with a black column between neighbours; what depends
        on the window a pixel is in comes from tables over the mosaic's columns (numpy's cost
        per call, not per pixel, is most of this on windows of a few hundred pixels)."""
        boxes = np.asarray(windows).tolist()
        if any(x1 <= x0 or y1 <= y0 for x0, y0, x1, y1 in boxes):
            return None
        columns = [x1 - x0 + 1 for x0, _, x1, _ in boxes]  # each window and the black column after it
        mosaic = np.zeros((max(y1 - y0 for _, y0, _, y1 in boxes), sum(columns) - 1, 3), dtype=np.uint8)
        start, offsets, edges = 0, [], []
        for (x0, y0, x1, y1), crop, n in zip(boxes, crops, columns, strict=True):
            mosaic[: y1 - y0, start : start + n - 1] = crop
            # the window's x and y offsets, its bottom and top rows where they are inner edges
            offsets.append([x0 - start, y0, y1 - y0 - 1 if y1 < height else -1, 0 if y0 > 0 else -1])
            edges += [start] * (x0 > 0) + [start + n - 2] * (x1 < width)  # its inner left, right columns
            start += n
        mask, xy, label = self._marker_pixels(mosaic)
        col, row = xy[:, 0], xy[:, 1]
        edge = np.zeros(start, dtype=bool)
        edge[edges] = True
        dx, dy, bottom, top = np.repeat(offsets, columns, axis=0)[col].T  # per pixel, of its window
        if (edge[col] | (row == bottom) | (row == top)).any():
            return None
        at_border = any(x0 == 0 or y0 == 0 or x1 == width or y1 == height for x0, y0, x1, y1 in boxes)
        return self._assign(
            self._blobs(mask, xy, label, col + dx, row + dy, (width, height) if at_border else None)
        )

    def _assign(self, blobs: _Blobs) -> Detection:
        """Each marker's blob, or why it has none (the rules of the module docstring)."""
        valid = np.flatnonzero((blobs.area >= self.min_area_px) & (blobs.votes.sum(axis=1) > 0))
        votes = blobs.votes[valid]
        owner = votes.argmax(axis=1)
        if (
            len(valid) == self.n
            and np.array_equal(np.sort(owner), np.arange(self.n))
            and np.count_nonzero(votes) == self.n
            and not blobs.touches[valid].any()
        ):  # the usual frame: one whole blob of one hue per marker
            c = valid[np.argsort(owner)]
            uv = np.column_stack([blobs.sum_x[c], blobs.sum_y[c]]) / blobs.area[c, None]
            return Detection(uv, blobs.area[c].astype(float), (None,) * self.n)
        return self._assign_each(blobs, valid, owner)

    def _assign_each(self, blobs: _Blobs, valid: Array, owner: Array) -> Detection:
        """:meth:`_assign` marker by marker, when some marker is missing, merged, split or clipped."""
        area = blobs.area
        found: dict[int, list[int]] = {}
        merged: dict[int, set[int]] = {}
        for c, k in zip(valid.tolist(), owner.tolist(), strict=True):
            found.setdefault(k, []).append(c)
            for j in np.flatnonzero(blobs.votes[c]).tolist():
                if j != k:
                    merged.setdefault(k, set()).add(j)
                    merged.setdefault(j, set()).add(k)
        uv = np.full((self.n, 2), np.nan)
        area_px = np.zeros(self.n)
        missing: list[str | None] = []
        for k in range(self.n):
            comps = found.get(k, [])
            reason = None
            if k in merged:
                reason = f"merged with point {min(merged[k])}"
            elif not comps:
                reason = "not found"
            elif len(comps) > 1:
                reason = f"split into {len(comps)} blobs (partly occluded)"
            elif blobs.touches[comps[0]]:
                reason = "clipped by the image border"
            else:
                c = comps[0]
                uv[k] = blobs.sum_x[c] / area[c], blobs.sum_y[c] / area[c]
                area_px[k] = area[c]
            missing.append(reason)
        return Detection(uv, area_px, tuple(missing))


@dataclass(frozen=True, eq=False)
class _Blobs:
    """Connected blobs: pixel count (C,), votes (C, n) of each marker's hue, sums of the pixels'
    x and y (C,) [px], and whether a blob touches the image border (C,)."""

    area: Array
    votes: NDArray[np.int64]
    sum_x: Array
    sum_y: Array
    touches: NDArray[np.bool_]


#: Regions of interest: a window around a marker's predicted blob extends this many blob radii
#: [px] plus the frame's predicted motion plus :data:`WINDOW_PAD_PX` from its predicted centre.
WINDOW_RADII = 1.5
WINDOW_PAD_PX = 4.0
#: A blob found in its window with less than this fraction of its last area may have lost a
#: part outside the windows (a marker partly hidden, split): the whole image decides.
MIN_AREA_KEPT = 0.7


class TrackingDetector:
    """:class:`MarkerDetector` in regions of interest around where each marker is predicted
    from the last two frames (constant image velocity), as trackers do; the whole image is
    searched at the first frame and whenever a window does not decide: a marker not found in
    the windows (missing, merged, split, clipped), a blob reaching a window's edge inside the
    image, or one that shrank below :data:`MIN_AREA_KEPT` of its last area. A window that
    decides gives exactly the whole image's answer (its blobs are whole, and every marker's
    blob is in one), so the loss rules and the accuracy are those of :meth:`MarkerDetector.detect`;
    ``tests/test_detect.py`` compares the two frame by frame along episodes."""

    def __init__(self, detector: MarkerDetector) -> None:
        self.detector = detector
        self.last: Detection | None = None
        self.before: Detection | None = None
        self.frames = self.full_searches = 0

    def detect(self, image: NDArray[np.uint8]) -> Detection:
        """The markers in ``image`` (H, W, 3) uint8 RGB."""
        return self.detect_from(
            lambda windows: image if windows is None else window_pixels(image, windows),
            image.shape[1],
            image.shape[0],
        )

    def detect_from(self, read: Callable, width: int, height: int) -> Detection:
        """The markers in an image ``width`` x ``height`` read through ``read(windows)``: the
        pixels of ``windows`` (K, 4) as one array each, or (``None``) the whole image (a
        renderer's :meth:`~vsplan_sim.render.SceneRenderer.read`, which reads the windows only)."""
        self.frames += 1
        windows = self.windows(width, height)
        detection = (
            None if windows is None else self.detector.detect_in(read(windows), windows, width, height)
        )
        if not self._decides(detection):
            detection = self.detector.detect(read(None))
            self.full_searches += 1
        self.before, self.last = self.last, detection
        return detection

    def _decides(self, detection: Detection | None) -> bool:
        """Whether the windows' answer stands (see the class docstring)."""
        if detection is None or not detection.all_found:
            return False
        return bool(np.all(detection.area_px >= MIN_AREA_KEPT * self.last.area_px))

    def windows(self, width: int, height: int) -> NDArray[np.int64] | None:
        """Disjoint windows ``[x0, y0, x1, y1]`` (K, 4) covering each marker's predicted blob, or
        ``None`` when a marker was not found in the last frame."""
        last = self.last
        if last is None or not last.all_found:
            return None
        moving = self.before is not None and self.before.all_found
        before = self.before.uv.tolist() if moving else last.uv.tolist()
        boxes = []
        for (u, v), (u_, v_), area in zip(last.uv.tolist(), before, last.area_px.tolist(), strict=True):
            du, dv = u - u_, v - v_
            half = WINDOW_RADII * math.sqrt(area / math.pi) + math.hypot(du, dv) + WINDOW_PAD_PX
            cu, cv = u + du, v + dv
            boxes.append([
                min(max(round(cu - half), 0), width), min(max(round(cv - half), 0), height),
                min(max(round(cu + half + 1.0), 0), width), min(max(round(cv + half + 1.0), 0), height),
            ])  # fmt: skip
        return np.array(_disjoint(boxes), dtype=np.int64)


def window_pixels(image: NDArray[np.uint8], windows: NDArray[np.int64]) -> list[NDArray[np.uint8]]:
    """The pixels of each window ``[x0, y0, x1, y1]`` of ``image``."""
    return [image[y0:y1, x0:x1] for x0, y0, x1, y1 in windows]


def _disjoint(boxes: list[list[int]]) -> list[list[int]]:
    """``boxes`` ``[x0, y0, x1, y1]`` with every pair that overlaps or touches replaced by its
    bounding box, until none do."""
    boxes = [list(b) for b in boxes]
    i = 0
    while i < len(boxes):
        a = boxes[i]
        for j in range(i + 1, len(boxes)):
            b = boxes[j]
            if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                del boxes[j]
                i = -1  # start again: the grown box may now touch an earlier one
                break
        i += 1
    return boxes


def sphere_image_centre(camera: Camera, X_c: ArrayLike, radius: float) -> Array:
    """Pixel (N, 2) of the centre of the image (an ellipse) of spheres centred at ``X_c`` (N, 3)
    [m, camera frame] of radius ``radius`` [m]."""
    X_c = np.asarray(X_c, dtype=float)
    Z = X_c[:, 2:3]
    return camera.uv_from_xy(X_c[:, :2] * Z / (Z * Z - radius * radius))


def sphere_centre_uv(camera: Camera, uv: ArrayLike, Z: ArrayLike, radius: float) -> Array:
    """The projection of the sphere centres (N, 2) [px] from their image centres ``uv`` and depths
    ``Z`` (N,) [m]: the inverse of :func:`sphere_image_centre`."""
    Z = np.asarray(Z, dtype=float)[:, None]
    return camera.uv_from_xy(camera.xy_from_uv(uv) * (1.0 - (radius / Z) ** 2))


def sphere_image_bounds(camera: Camera, X_c: ArrayLike, radius: float) -> Array:
    """Bounding box ``[u_min, u_max, v_min, v_max]`` (N, 4) [px] of the images of spheres centred at
    ``X_c`` (N, 3) [m, camera frame] of radius ``radius`` [m]; NaN where a sphere is not wholly in
    front of the camera (``Z <= radius``).

    The planes through the camera centre tangent to a sphere with centre ``C`` have normals ``n``
    with ``(n . C)^2 = r^2 |n|^2``, so the image lines ``l`` tangent to its image (an ellipse)
    satisfy ``l^T D l = 0`` with the dual conic ``D = K (C C^T - r^2 I) K^T``. A vertical tangent
    ``u = u0`` is ``l = [1, 0, -u0]``: ``D00 - 2 u0 D02 + u0^2 D22 = 0``; likewise for ``v``.
    """
    X_c = np.asarray(X_c, dtype=float).reshape(-1, 3)
    K = camera.K
    D = K @ (X_c[:, :, None] * X_c[:, None, :] - radius**2 * np.eye(3)) @ K.T  # (N, 3, 3)
    out = np.full((len(X_c), 4), np.nan)
    ok = X_c[:, 2] > radius
    d22 = D[ok, 2, 2]
    for axis in (0, 1):
        b, c = D[ok, axis, 2], D[ok, axis, axis]
        root = np.sqrt(np.maximum(b * b - c * d22, 0.0))
        out[ok, 2 * axis] = (b - root) / d22
        out[ok, 2 * axis + 1] = (b + root) / d22
    return out


def ellipse_area_px(bounds: ArrayLike) -> Array:
    """The area (N,) [px] of the axis-aligned ellipses inscribed in ``bounds`` (N, 4) (see
    :func:`sphere_image_bounds`): about what a sphere's blob covers (a tilted ellipse less)."""
    u0, u1, v0, v1 = np.asarray(bounds, dtype=float).reshape(-1, 4).T
    return np.pi / 4.0 * (u1 - u0) * (v1 - v0)


def border_loss(bounds: ArrayLike, width: int, height: int) -> list[str | None]:
    """Why each marker with image ``bounds`` (N, 4) (see :func:`sphere_image_bounds`) is lost by the
    border rule of the module docstring, or ``None`` for a marker wholly inside the image."""
    out: list[str | None] = []
    for u0, u1, v0, v1 in np.asarray(bounds, dtype=float):
        if np.isnan(u0):
            out.append("behind the camera")
        elif u1 < 0.0 or v1 < 0.0 or u0 > width - 1 or v0 > height - 1:
            out.append("not found")
        elif u0 <= 0.0 or v0 <= 0.0 or u1 >= width - 1 or v1 >= height - 1:
            out.append("clipped by the image border")
        else:
            out.append(None)
    return out
