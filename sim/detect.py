"""Detection of the target's markers in a rendered image, with OpenCV.

Each target point carries a sphere of its own hue (:func:`sim.scene.marker_colors`). A pixel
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
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vsplan.camera import Camera

__all__ = [
    "Detection",
    "MarkerDetector",
    "border_loss",
    "sphere_centre_uv",
    "sphere_image_bounds",
    "sphere_image_centre",
]

Array = NDArray[np.float64]

MIN_SATURATION = 128
MIN_VALUE = 48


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

    def __init__(self, marker_rgb: ArrayLike, min_area_px: int = 4) -> None:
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
        chroma = cv2.subtract(cv2.max(cv2.max(r, g), b), cv2.min(cv2.min(r, g), b))
        value = cv2.max(cv2.max(r, g), b)
        mask = ((chroma >= MIN_SATURATION // 2) & (value >= MIN_VALUE)).view(np.uint8)
        xy = cv2.findNonZero(mask)
        if xy is None:
            return mask, np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
        xy = xy.reshape(-1, 2)
        rgb = np.ascontiguousarray(image[xy[:, 1], xy[:, 0]]).reshape(-1, 1, 3)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
        saturated = hsv[:, 1] >= MIN_SATURATION
        return mask, xy, np.where(saturated, self._lut[hsv[:, 0]], 0)

    def detect(self, image: NDArray[np.uint8]) -> Detection:
        """Find every marker in ``image`` (H, W, 3) uint8 RGB."""
        height, width = image.shape[:2]
        mask, xy, label = self._marker_pixels(image)
        count, cc = cv2.connectedComponents(mask, connectivity=8)
        comp = cc[xy[:, 1], xy[:, 0]]
        area = np.bincount(comp, minlength=count)
        votes = np.bincount(comp * (self.n + 1) + label, minlength=count * (self.n + 1)).reshape(count, -1)[
            :, 1:
        ]
        sum_x = np.bincount(comp, weights=xy[:, 0], minlength=count)
        sum_y = np.bincount(comp, weights=xy[:, 1], minlength=count)
        on_border = (xy[:, 0] == 0) | (xy[:, 1] == 0) | (xy[:, 0] == width - 1) | (xy[:, 1] == height - 1)
        touches = np.bincount(comp[on_border], minlength=count) > 0

        blobs: dict[int, list[int]] = {}
        merged: dict[int, set[int]] = {}
        for c in np.flatnonzero((area >= self.min_area_px) & (votes.sum(axis=1) > 0)):
            k = int(np.argmax(votes[c]))
            blobs.setdefault(k, []).append(int(c))
            for j in np.flatnonzero(votes[c]):
                if j != k:
                    merged.setdefault(k, set()).add(int(j))
                    merged.setdefault(int(j), set()).add(k)
        uv = np.full((self.n, 2), np.nan)
        area_px = np.zeros(self.n)
        missing: list[str | None] = []
        for k in range(self.n):
            comps = blobs.get(k, [])
            reason = None
            if k in merged:
                reason = f"merged with point {min(merged[k])}"
            elif not comps:
                reason = "not found"
            elif len(comps) > 1:
                reason = f"split into {len(comps)} blobs (partly occluded)"
            elif touches[comps[0]]:
                reason = "clipped by the image border"
            else:
                c = comps[0]
                uv[k] = sum_x[c] / area[c], sum_y[c] / area[c]
                area_px[k] = area[c]
            missing.append(reason)
        return Detection(uv, area_px, tuple(missing))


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
