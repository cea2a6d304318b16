"""Geometric agreement metrics between what the FLS shows and what the calibrated 3D sonar predicts (pixels).

Table I compares two quadrilaterals per labelled frame: the block face labelled in the FLS image and the same
four 3D corners projected with the calibration. Overlap (:func:`polygon_overlap`) is exact for convex polygons
(``cv2.intersectConvexConvex``, the usual case of a labelled block face) and otherwise measured on a raster
supersampled 16 times per pixel axis. The boundary Chamfer distance (:func:`boundary_chamfer`) samples both
boundaries densely and measures exact point-to-segment distances. Table II's Hausdorff distance
(:func:`hausdorff_distance`) compares two contour point sets.

All coordinates are image pixels ``(u, v)`` (column, row) as in :mod:`fls3d.geometry.fan`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.evaluate.errors import EvaluationError

__all__ = [
    "PolygonOverlap",
    "boundary_chamfer",
    "hausdorff_distance",
    "polygon_overlap",
    "reprojection_error",
    "sample_boundary",
]

RASTER_SUPERSAMPLING = 16
"""Sub-pixels per pixel axis of the raster fallback of :func:`polygon_overlap` (non-convex polygons)."""


@dataclass(frozen=True)
class PolygonOverlap:
    """Overlap of two polygons.

    Attributes:
        area_first, area_second: areas in square pixels.
        intersection: area of their intersection, square pixels.
        exact: True when computed by exact convex clipping, False when on the supersampled raster.
    """

    area_first: float
    area_second: float
    intersection: float
    exact: bool

    @property
    def iou(self) -> float:
        """Intersection over union in [0, 1] (0 when both polygons are empty)."""
        union = self.area_first + self.area_second - self.intersection
        return self.intersection / union if union > 0 else 0.0

    @property
    def dice(self) -> float:
        """Dice score (F1) ``2 |A & B| / (|A| + |B|)`` in [0, 1] (0 when both polygons are empty)."""
        total = self.area_first + self.area_second
        return 2.0 * self.intersection / total if total > 0 else 0.0


def _polygon(points: ArrayLike, *, name: str) -> NDArray[np.float64]:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 3:
        raise EvaluationError(f"{name} must be an (n >= 3, 2) array of pixel corners (u, v), got shape {array.shape}")
    if not np.isfinite(array).all():
        raise EvaluationError(f"{name} has non-finite corners: {array.tolist()}")
    return array


def _point_set(points: ArrayLike, *, name: str) -> NDArray[np.float64]:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2:
        raise EvaluationError(f"{name} must be an (n, 2) array of pixels (u, v), got shape {array.shape}")
    if not np.isfinite(array).all():
        raise EvaluationError(f"{name} holds non-finite pixels")
    return array


def polygon_overlap(first: ArrayLike, second: ArrayLike) -> PolygonOverlap:
    """Areas and intersection of two polygons in pixels.

    Args:
        first, second: ``(n, 2)`` corners ``(u, v)`` in pixels, in polygon order (either orientation).

    Returns:
        The overlap; ``.dice`` and ``.iou`` give the scores. Exact when both polygons are convex, otherwise
        from a raster with :data:`RASTER_SUPERSAMPLING` sub-pixels per pixel axis (area error about the
        perimeter times 1/32 px).
    """
    a = _polygon(first, name="first polygon")
    b = _polygon(second, name="second polygon")
    # Working relative to a common origin keeps float32 (what OpenCV takes) exact to ~1e-5 px.
    origin = np.minimum(a.min(axis=0), b.min(axis=0))
    a32 = np.ascontiguousarray(a - origin, dtype=np.float32)
    b32 = np.ascontiguousarray(b - origin, dtype=np.float32)
    if cv2.isContourConvex(a32) and cv2.isContourConvex(b32):
        intersection, _ = cv2.intersectConvexConvex(a32, b32)
        return PolygonOverlap(
            area_first=abs(float(cv2.contourArea(a32))),
            area_second=abs(float(cv2.contourArea(b32))),
            intersection=max(0.0, float(intersection)),
            exact=True,
        )
    return _raster_overlap(a - origin, b - origin)


def _raster_overlap(a: NDArray[np.float64], b: NDArray[np.float64]) -> PolygonOverlap:
    scale = RASTER_SUPERSAMPLING
    top = np.maximum(a.max(axis=0), b.max(axis=0))
    width, height = (math.ceil(float(x) * scale) + 2 for x in top)
    shift = 4

    def fill(polygon: NDArray[np.float64]) -> NDArray[np.bool_]:
        canvas = np.zeros((height, width), dtype=np.uint8)
        # OpenCV puts pixel centres on integers, so a continuous coordinate x lands at x - 0.5.
        vertices = np.round((polygon * scale - 0.5) * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(canvas, [vertices], 1, lineType=cv2.LINE_8, shift=shift)
        return canvas.view(bool)

    mask_a, mask_b = fill(a), fill(b)
    cell = 1.0 / scale**2
    return PolygonOverlap(
        area_first=float(np.count_nonzero(mask_a)) * cell,
        area_second=float(np.count_nonzero(mask_b)) * cell,
        intersection=float(np.count_nonzero(mask_a & mask_b)) * cell,
        exact=False,
    )


def sample_boundary(polygon: ArrayLike, *, step_px: float = 0.1) -> NDArray[np.float64]:
    """Points along the closed boundary of ``polygon``, at most ``step_px`` apart, ``(m, 2)`` pixels.

    Every edge (including the closing one) is split into ``ceil(length / step_px)`` equal parts; each corner
    appears once.
    """
    corners = _polygon(polygon, name="polygon")
    if not (math.isfinite(step_px) and step_px > 0):
        raise EvaluationError(f"boundary step must be a positive number of pixels, got {step_px}")
    ends = np.roll(corners, -1, axis=0)
    pieces = []
    for start, end in zip(corners, ends, strict=True):
        count = max(1, math.ceil(float(np.hypot(*(end - start))) / step_px))
        fractions = np.arange(count, dtype=np.float64)[:, None] / count
        pieces.append(start + fractions * (end - start))
    return np.concatenate(pieces)


def _distance_to_boundary(points: NDArray[np.float64], polygon: NDArray[np.float64]) -> NDArray[np.float64]:
    starts = polygon[None, :, :]
    edges = np.roll(polygon, -1, axis=0)[None, :, :] - starts
    lengths2 = np.maximum((edges**2).sum(axis=2), 1e-300)
    relative = points[:, None, :] - starts
    along = np.clip((relative * edges).sum(axis=2) / lengths2, 0.0, 1.0)
    nearest = starts + along[:, :, None] * edges
    distances: NDArray[np.float64] = np.sqrt(((points[:, None, :] - nearest) ** 2).sum(axis=2)).min(axis=1)
    return distances


def boundary_chamfer(first: ArrayLike, second: ArrayLike, *, step_px: float = 0.1) -> float:
    """Symmetric mean distance in pixels between the boundaries of two polygons.

    Each boundary is sampled every ``step_px`` (:func:`sample_boundary`); for each sample the exact distance to
    the other polygon's boundary (nearest edge) is taken. The result is the mean of the two directed means,
    ``(mean_a d(a, B) + mean_b d(b, A)) / 2``: for two equal polygons shifted by ``s`` pixels perpendicular to
    two of their edges it is about ``s`` times the share of the boundary those edges make up.
    """
    a = _polygon(first, name="first polygon")
    b = _polygon(second, name="second polygon")
    to_b = _distance_to_boundary(sample_boundary(a, step_px=step_px), b).mean()
    to_a = _distance_to_boundary(sample_boundary(b, step_px=step_px), a).mean()
    return float(0.5 * (to_b + to_a))


def reprojection_error(projected: ArrayLike, labelled: ArrayLike) -> float:
    """Mean Euclidean distance in pixels between corresponding corners, ``(n, 2)`` each."""
    a = _point_set(projected, name="projected corners")
    b = _point_set(labelled, name="labelled corners")
    if a.shape != b.shape or a.shape[0] == 0:
        raise EvaluationError(f"corner sets must have the same non-empty shape, got {a.shape} and {b.shape}")
    return float(np.hypot(*(a - b).T).mean())


def hausdorff_distance(first: ArrayLike, second: ArrayLike) -> float:
    """Symmetric Hausdorff distance in pixels between two point sets ``(n, 2)`` and ``(m, 2)``.

    ``max(max_a min_b |a - b|, max_b min_a |a - b|)``; ``inf`` when exactly one set is empty, 0 when both are.
    """
    a = _point_set(first, name="first point set")
    b = _point_set(second, name="second point set")
    if a.shape[0] == 0 and b.shape[0] == 0:
        return 0.0
    if a.shape[0] == 0 or b.shape[0] == 0:
        return math.inf
    to_b, _ = cKDTree(b).query(a)
    to_a, _ = cKDTree(a).query(b)
    return float(max(np.max(to_b), np.max(to_a)))
