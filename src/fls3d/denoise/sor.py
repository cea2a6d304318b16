"""Statistical outlier removal (Rusu et al. 2008), with the definition PCL and Open3D use, and a range-normalised
variant for a sensor that samples in angle.

For each point, d_i is the mean distance to its ``k`` nearest neighbours (the point itself excluded). A point is
an outlier when ``d_i > mean(d) + std_ratio * std(d)`` (population std over all points).

A beam-grid sonar such as the Water Linked 3D-15 samples its scene on a fixed angular grid (its range image is
256 x 64 pixels over 90 x 40 deg: 0.353 deg between columns, 0.635 deg between rows, as read from a real
recording through ``wlsonar``'s pixel-to-angle mapping), so the spacing between neighbouring returns grows
linearly with range: a surface at 5 m is sampled 2.5 times as coarsely as one at 2 m. One global threshold on
``d_i`` then judges far structure as outlying and near noise as inlying. :data:`SOR_SCALES` ``"range"`` divides
each ``d_i`` by the point's range from the sensor, to which the expected spacing is proportional, before the same
statistics; the keep mask is then the same for any angular step, so no sensor constant enters. The default
``"metric"`` is PCL's and Open3D's SOR unchanged.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.denoise.errors import DenoiseError

__all__ = [
    "SOR_SCALES",
    "SorScale",
    "mean_neighbour_distances",
    "sor_keep",
]

SorScale = Literal["metric", "range"]
SOR_SCALES: tuple[SorScale, ...] = ("metric", "range")
"""``metric``: PCL's / Open3D's SOR on distances in metres; ``range``: distances divided by the grid spacing
expected at each point's range (module docstring)."""


def mean_neighbour_distances(points: ArrayLike, k: int, *, workers: int = -1) -> NDArray[np.float64]:
    """``(N,)`` mean Euclidean distance (metres) from each point to its ``k`` nearest other points (KD-tree)."""
    array = _as_cloud(points)
    if k < 1:
        raise DenoiseError(f"k must be at least 1, got {k}")
    if array.shape[0] <= k:
        raise DenoiseError(f"SOR needs more than k={k} points, got {array.shape[0]}")
    # An unbalanced tree builds faster and answers the same exact k-NN queries (10 % faster on 100 k points).
    tree = cKDTree(array, balanced_tree=False)
    distances, _ = tree.query(array, k=k + 1, workers=workers)
    result: NDArray[np.float64] = distances[:, 1:].mean(axis=1)
    return result


def sor_keep(
    points: ArrayLike,
    *,
    k: int = 20,
    std_ratio: float = 2.0,
    scale: str = "metric",
    workers: int = -1,
) -> NDArray[np.bool_]:
    """Statistical outlier removal: which points to keep.

    Args:
        points: ``(N, 3)`` points in metres; with ``scale="range"`` in the sensor's own frame (origin at the
            sonar, any axes), since the range of each point from the origin sets its expected spacing.
        k: neighbours per point (PCL ``setMeanK``, Open3D ``nb_neighbors``).
        std_ratio: threshold in standard deviations (PCL ``setStddevMulThresh``, Open3D ``std_ratio``).
        scale: ``"metric"`` (PCL / Open3D) or ``"range"`` (range-normalised; module docstring).
        workers: threads for the KD-tree query (-1, the default: all cores; the result does not depend on it).

    Returns:
        ``(N,)`` bool, True for inliers, in input order. A cloud with at most ``k`` points is kept whole.
    """
    array = _as_cloud(points)
    if not np.isfinite(std_ratio):
        raise DenoiseError(f"std_ratio must be finite, got {std_ratio}")
    if scale not in SOR_SCALES:
        raise DenoiseError(f"SOR scale must be one of {', '.join(SOR_SCALES)}, got {scale!r}")
    if array.shape[0] <= k:
        return np.ones(array.shape[0], dtype=bool)
    distances = mean_neighbour_distances(array, k, workers=workers)
    if scale == "range":
        # The spacing is range x the angular step; a constant step scales mean and std alike, so range alone
        # decides. A point at the sensor itself has no expected spacing: 1 cm keeps the division finite.
        distances = distances / np.maximum(np.linalg.norm(array, axis=1), 0.01)
    threshold = distances.mean() + std_ratio * distances.std()
    keep: NDArray[np.bool_] = distances <= threshold
    return keep


def _as_cloud(points: ArrayLike) -> NDArray[np.float64]:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise DenoiseError(f"points must be an (N, 3) array in metres, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise DenoiseError("points must be finite (drop NaN and infinite points first)")
    return array
