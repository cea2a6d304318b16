"""``chamfer``: the symmetric truncated Chamfer distance between FLS and cloud contours, metres (paper III.C).

``mean_a min(d(a, C_P), t) + mean_b min(d(b, C_E), t)``, capped at ``t`` (``chamfer_truncation_m``) so a stray
clutter contour adds a bounded amount. The distances to the FLS contour come from a KD-tree of all FLS contour
points, built once per frame on first use (:attr:`FrameContext.fls_tree`; the exact Euclidean distance map of the
crop it replaced cost ~10 ms a frame in the realistic world, where the crop spans most of the fan, and gives the
same distances to float32 rounding); the distances to the cloud contour from a KD-tree of the cloud contour
points, queried with at most 256 FLS contour points spread evenly over all contours. The FLS -> cloud half runs
over *all* FLS targets jointly: aligning the cloud on a subset of the targets leaves the others far from any
cloud contour.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fls3d.calib.lossbase import LossInputs, LossSpec

__all__ = ["SPEC", "chamfer_loss", "chamfer_loss_tree"]


def chamfer_loss(
    fls_distance: NDArray[np.float32],
    fls_points: NDArray[np.float64],
    cloud_points: NDArray[np.float64],
    *,
    origin: tuple[int, int],
    truncation_px: float,
) -> float:
    """Symmetric truncated Chamfer distance in pixels between FLS and cloud contour points.

    Args:
        fls_distance: ``(h, w)`` distance map of a crop to the FLS contour, pixels.
        fls_points: ``(q, 2)`` FLS contour points ``(u, v)`` (full-image pixels).
        cloud_points: ``(n, 2)`` integer-valued cloud contour points ``(u, v)`` inside the crop.
        origin: ``(col0, row0)`` of the crop in the full image.
        truncation_px: cap of every nearest-neighbour distance.

    Returns:
        ``mean min(d_cloud->FLS, t) + mean min(d_FLS->cloud, t)``; ``2 t`` when either set is empty.
    """
    if cloud_points.shape[0] == 0 or fls_points.shape[0] == 0:
        return 2.0 * truncation_px
    cols = cloud_points[:, 0].astype(np.intp) - origin[0]
    rows = cloud_points[:, 1].astype(np.intp) - origin[1]
    to_fls = np.minimum(fls_distance[rows, cols], truncation_px).mean()
    to_cloud, _ = cKDTree(cloud_points).query(fls_points, distance_upper_bound=truncation_px)
    return float(to_fls + np.minimum(to_cloud, truncation_px).mean())


def chamfer_loss_tree(
    fls_tree: cKDTree,
    fls_points: NDArray[np.float64],
    cloud_points: NDArray[np.float64],
    *,
    truncation_px: float,
) -> float:
    """:func:`chamfer_loss` with the cloud -> FLS distances from a KD-tree of all FLS contour points.

    The distance map of :func:`chamfer_loss` holds the exact Euclidean distance from each pixel to the nearest
    FLS contour pixel (in float32); the tree query gives the same distance in float64, so the two agree to float32
    rounding (tests/calib/test_speed_paths.py) without a distance transform of the crop for every frame.
    """
    if cloud_points.shape[0] == 0 or fls_points.shape[0] == 0:
        return 2.0 * truncation_px
    to_fls, _ = fls_tree.query(cloud_points, distance_upper_bound=truncation_px)
    to_cloud, _ = cKDTree(cloud_points).query(fls_points, distance_upper_bound=truncation_px)
    return float(np.minimum(to_fls, truncation_px).mean() + np.minimum(to_cloud, truncation_px).mean())


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    ppm = context.fan.pixels_per_metre
    chamfer_px = chamfer_loss_tree(
        context.fls_tree,
        context.fls_query_points,
        inputs.cloud.contours.points,
        truncation_px=context.settings.losses.chamfer_truncation_m * ppm,
    )
    return chamfer_px / ppm


SPEC = LossSpec(
    name="chamfer", compute=_compute, unit="m", description="symmetric truncated Chamfer distance of the contours"
)
