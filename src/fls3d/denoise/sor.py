"""Statistical outlier removal (Rusu et al. 2008), with the definition PCL and Open3D use.

For each point, d_i is the mean distance to its ``k`` nearest neighbours (the point itself excluded). A point is
an outlier when ``d_i > mean(d) + std_ratio * std(d)`` (population std over all points).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.denoise.errors import DenoiseError

__all__ = ["mean_neighbour_distances", "sor_keep"]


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


def sor_keep(points: ArrayLike, *, k: int = 20, std_ratio: float = 2.0, workers: int = -1) -> NDArray[np.bool_]:
    """Statistical outlier removal: which points to keep.

    Args:
        points: ``(N, 3)`` points in metres (any frame).
        k: neighbours per point (PCL ``setMeanK``, Open3D ``nb_neighbors``).
        std_ratio: threshold in standard deviations (PCL ``setStddevMulThresh``, Open3D ``std_ratio``).
        workers: threads for the KD-tree query (-1, the default: all cores; the result does not depend on it).

    Returns:
        ``(N,)`` bool, True for inliers, in input order. A cloud with at most ``k`` points is kept whole.
    """
    array = _as_cloud(points)
    if not np.isfinite(std_ratio):
        raise DenoiseError(f"std_ratio must be finite, got {std_ratio}")
    if array.shape[0] <= k:
        return np.ones(array.shape[0], dtype=bool)
    distances = mean_neighbour_distances(array, k, workers=workers)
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
