"""A training-free block detector beside PointNet: find the floor, cluster what stands on it, keep block-sized clusters.

Why one at all: networks trained on synthetic clouds transfer badly to real sonar data (on multibeam data a
detector trained on synthetic clouds dropped from 98 % to 40 % mAP where template matching held 83 %; Rostock,
2025), so a geometric rule is reported next to the network.

Steps, all in the 3D sonar's frame (FRD, metres):

1. the floor: a seeded RANSAC plane whose normal lies within ``max_floor_tilt`` of the sensor's down axis; when
   many points lie well below that plane (it is the blocks' tops, or a ledge), the fit is repeated on those, so
   the floor is the lowest large plane. A cloud with too few floor points (an FLS-filtered cloud, for one) has
   no plane, and step 2 clusters every point;
2. everything more than ``floor_clearance`` above the floor is clustered by radius connectivity (KD-tree pairs
   within ``cluster_radius``, connected components);
3. a cluster is a block when it holds at least ``min_points`` points, its horizontal extent is at most
   ``max_extent`` and (with a floor) its top stands ``top_height`` above the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fls3d.segment.errors import SegmentError

__all__ = ["BaselineSettings", "FloorPlane", "as_points", "fit_floor", "segment_baseline"]


@dataclass(frozen=True)
class BaselineSettings:
    """Settings of :func:`segment_baseline` (metres, radians).

    Attributes:
        ransac_iterations: plane hypotheses per RANSAC fit.
        floor_tolerance: a point within this distance of the plane supports it.
        min_floor_fraction: a plane needs this share of the points to count as the floor.
        below_penalty: a RANSAC plane scores its supporting points minus this many per point lying more than
            three tolerances below it (the floor has nothing under it).
        max_floor_tilt: the floor's normal lies within this angle of the sensor's z (down) axis (the sonar is
            tilted down by some 10-30 deg in practice).
        floor_clearance: points lower than this above the floor are floor. 0.01 m, two sigmas of the realistic
            world's range noise on a smooth surface: at the 0.04 m used before session 11 the foot of every
            block (a fifth of a 0.19 m face) was floor, and on an FLS-filtered cloud, whose few floor patches
            tilt the fitted plane, more than that (``docs/design/segment.md``, "Session 11").
        cluster_radius: two points closer than this are in one cluster.
        min_points: smallest cluster that can be a block.
        max_extent: largest horizontal extent (longest side of the cluster's footprint) of a block cluster;
            two touching cinder blocks still pass.
        top_height: ``(min, max)`` height of a cluster's top (95th percentile) above the floor.
        seed: seeds RANSAC.
    """

    ransac_iterations: int = 200
    floor_tolerance: float = 0.03
    min_floor_fraction: float = 0.15
    below_penalty: float = 2.0
    max_floor_tilt: float = math.radians(45.0)
    floor_clearance: float = 0.01
    cluster_radius: float = 0.06
    min_points: int = 15
    max_extent: float = 1.0
    top_height: tuple[float, float] = (0.08, 0.45)
    seed: int = 0


@dataclass(frozen=True)
class FloorPlane:
    """The plane ``normal . p = offset`` with ``normal`` a unit vector pointing down (positive z component)."""

    normal: NDArray[np.float64]
    offset: float
    inliers: int

    def height(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(N,)`` height of each point above the plane, metres (negative below)."""
        result: NDArray[np.float64] = self.offset - points @ self.normal
        return result


def _ransac(points: NDArray[np.float64], settings: BaselineSettings, rng: np.random.Generator) -> FloorPlane | None:
    count = points.shape[0]
    if count < 3:
        return None
    samples = rng.integers(0, count, size=(settings.ransac_iterations, 3))
    a, b, c = points[samples[:, 0]], points[samples[:, 1]], points[samples[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    valid = norms > 1e-9
    normals = normals[valid] / norms[valid, None]
    a = a[valid]
    normals *= np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    level = normals[:, 2] >= math.cos(settings.max_floor_tilt)
    normals, a = normals[level], a[level]
    if normals.shape[0] == 0:
        return None
    offsets = np.einsum("ij,ij->i", normals, a)
    best, best_score = -1, -math.inf
    for i in range(normals.shape[0]):
        distance = points @ normals[i] - offsets[i]  # positive below the plane (the normal points down)
        support = int(np.count_nonzero(np.abs(distance) <= settings.floor_tolerance))
        # Nothing echoes from under the substrate: a plane with points well below it is not the floor.
        below = int(np.count_nonzero(distance > 3 * settings.floor_tolerance))
        score = support - settings.below_penalty * below
        if score > best_score:
            best, best_score = i, score
    inliers = np.abs(points @ normals[best] - offsets[best]) <= settings.floor_tolerance
    # Refine on the inliers by least squares (SVD of the centred inliers).
    support_points = points[inliers]
    centre = support_points.mean(axis=0)
    _, _, vt = np.linalg.svd(support_points - centre, full_matrices=False)
    normal = vt[-1] * (1.0 if vt[-1][2] >= 0 else -1.0)
    return FloorPlane(normal=normal, offset=float(normal @ centre), inliers=int(inliers.sum()))


def fit_floor(points: ArrayLike, settings: BaselineSettings | None = None) -> FloorPlane | None:
    """The floor plane of a cloud (module docstring, step 1), or ``None`` when the cloud shows none.

    Args:
        points: ``(N, 3)`` points in the 3D sonar's frame (FRD, metres).
        settings: the thresholds.
    """
    settings = settings or BaselineSettings()
    array = as_points(points)
    rng = np.random.default_rng(settings.seed)
    candidates = array
    plane = None
    for _ in range(3):
        found = _ransac(candidates, settings, rng)
        if found is None or found.inliers < settings.min_floor_fraction * array.shape[0]:
            break
        plane = found
        below = found.height(array) < -0.1
        if np.count_nonzero(below) < settings.min_floor_fraction * array.shape[0]:
            break
        candidates = array[below]
    return plane


def segment_baseline(points: ArrayLike, settings: BaselineSettings | None = None) -> NDArray[np.uint8]:
    """``(N,)`` uint8 labels of a cloud, 1 for points of block-sized clusters standing on the floor.

    Args:
        points: ``(N, 3)`` points in the 3D sonar's frame (FRD, metres); may be empty.
        settings: the thresholds (:class:`BaselineSettings`).
    """
    settings = settings or BaselineSettings()
    array = as_points(points)
    labels = np.zeros(array.shape[0], dtype=np.uint8)
    if array.shape[0] < settings.min_points:
        return labels
    plane = fit_floor(array, settings)
    if plane is not None:
        height = plane.height(array)
        candidates = np.flatnonzero(height > settings.floor_clearance)
        down = plane.normal
    else:
        height = None
        candidates = np.arange(array.shape[0])
        down = np.array([0.0, 0.0, 1.0])
    if candidates.size < settings.min_points:
        return labels
    subset = array[candidates]
    pairs = cKDTree(subset).query_pairs(settings.cluster_radius, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(subset.shape[0], subset.shape[0])
    )
    n_clusters, cluster = connected_components(graph, directed=False)
    sizes = np.bincount(cluster, minlength=n_clusters)
    # Two horizontal axes perpendicular to the floor normal, for the footprint of each cluster.
    axis_u = np.cross(down, [0.0, 1.0, 0.0])
    axis_u /= np.linalg.norm(axis_u)
    axis_v = np.cross(down, axis_u)
    flat = np.column_stack([subset @ axis_u, subset @ axis_v])
    for k in np.flatnonzero(sizes >= settings.min_points):
        member = cluster == k
        footprint = flat[member]
        centred = footprint - footprint.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        projected = centred @ vt.T
        extent = float((projected.max(axis=0) - projected.min(axis=0)).max())
        if extent > settings.max_extent:
            continue
        if height is not None:
            top = float(np.percentile(height[candidates[member]], 95))
            if not settings.top_height[0] <= top <= settings.top_height[1]:
                continue
        labels[candidates[member]] = 1
    return labels


def as_points(points: ArrayLike, dtype: type[np.floating[Any]] = np.float64) -> NDArray[Any]:
    """``points`` as a finite ``(N, 3)`` array of ``dtype`` (metres); raises :class:`SegmentError` otherwise.

    The one input check of the segmentation package's per-point functions."""
    array = np.asarray(points, dtype=dtype)
    if array.ndim != 2 or array.shape[1] != 3:
        raise SegmentError(f"points must be an (N, 3) array in metres, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise SegmentError("points must be finite (drop NaN and infinite points first)")
    return array
