"""The paper's four losses (III.C) for one theta on one frame, computed together from one projection.

For a theta, the selected cloud points are projected once, rasterised on the frame's crop and run once through
the cloud contour pipeline (blur -> Canny -> close -> contours); the four losses then compare that with the
frame's precomputed FLS data:

* ``chamfer``: symmetric Chamfer distance in metres between the contour points,
  ``mean_a min(d(a, C_P), t) + mean_b min(d(b, C_E), t)``, capped at ``t`` (``chamfer_truncation_m``) so a
  stray clutter contour adds a bounded amount. The distances to the FLS contour come from its exact Euclidean
  distance map, built once per frame (a lookup per point: ~10 us against ~230 us for a KD-tree query of ~800
  points); the distances to the cloud contour from a KD-tree of the cloud contour points, queried with at most
  256 FLS contour points spread evenly over all contours. The FLS -> cloud
  half runs over *all* FLS targets jointly: aligning the cloud on a subset of the targets leaves the others far
  from any cloud contour, so the optimiser cannot lock onto a wrong object.
* ``mi``: minus the mutual information (nats) between the quantised FLS intensity and the quantised blurred
  cloud density on a strided grid of the crop, from a joint table built with ``np.bincount``.
* ``iou``: ``1 - IoU`` of the filled FLS and cloud contours.
* ``coverage``: ``1 - |E & P| / |E|``, the share of the FLS targets not covered by the cloud.

Lower is better for all four. A theta that puts no cloud contour in the crop gets the worst value of each
loss (``2 t`` for Chamfer, 0 mutual information, 1 for the others), never a non-finite number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.calib.context import FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.settings import LOSS_NAMES
from fls3d.features import CloudContours, rasterize_points
from fls3d.geometry import inside_fan, project_xy

__all__ = [
    "LOSS_NAMES",
    "Evaluation",
    "chamfer_loss",
    "combined_loss",
    "coverage_loss",
    "evaluate",
    "iou_loss",
    "loss_vector",
    "mutual_information",
    "project_inside",
    "weighted_loss",
]


@dataclass(frozen=True)
class Evaluation:
    """The four losses of one theta on one frame and what they were computed from.

    Attributes:
        losses: ``(4,)`` float64 in :data:`LOSS_NAMES` order (chamfer m, -MI nats, 1-IoU, 1-coverage).
        cloud: the cloud contours and blurred raster over the frame's crop.
        u, v: ``(n,)`` projected pixel coordinates of the selected points that land inside the fan.
    """

    losses: NDArray[np.float64]
    cloud: CloudContours
    u: NDArray[np.float64]
    v: NDArray[np.float64]


def as_theta(theta: ArrayLike) -> NDArray[np.float64]:
    """``theta`` as a finite float64 ``(4,)`` array ``[d_y m, psi rad, s_r, s_alpha]``, or :class:`CalibrationError`."""
    array = np.asarray(theta, dtype=np.float64).reshape(-1)
    if array.shape != (4,) or not np.isfinite(array).all():
        raise CalibrationError(f"theta must be 4 finite numbers (dy m, psi rad, s_r, s_alpha), got {theta!r}")
    return array


def project_inside(
    context: FrameContext, theta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project the frame's selected points with ``theta``; keep those inside the fan; return ``(u, v)`` pixels."""
    u, v, display_range, display_azimuth = project_xy(context.x, context.y, theta, context.fan)
    inside = inside_fan(u, v, display_range, display_azimuth, context.fan)
    return u[inside], v[inside]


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


def mutual_information(first: NDArray[np.intp], second: NDArray[np.intp], bins: int) -> float:
    """Mutual information in nats of two equally long ``(P,)`` arrays of levels in ``[0, bins)``.

    The joint table is ``np.bincount(first * bins + second)``: one pass, no ``histogram2d``.
    """
    if first.shape != second.shape:
        raise CalibrationError(f"mutual information needs equally long inputs, got {first.shape} and {second.shape}")
    if first.size and (min(first.min(), second.min()) < 0 or max(first.max(), second.max()) >= bins):
        raise CalibrationError(f"mutual information levels must lie in [0, {bins})")
    return _joint_information(first.astype(np.intp) * bins + second.astype(np.intp), bins)


def _joint_information(joint_index: NDArray[np.intp], bins: int) -> float:
    count = joint_index.size
    if count == 0:
        return 0.0
    joint = np.bincount(joint_index, minlength=bins * bins).reshape(bins, bins) / count
    first_marginal = joint.sum(axis=1)
    second_marginal = joint.sum(axis=0)
    rows, cols = np.nonzero(joint)
    p = joint[rows, cols]
    return float(np.sum(p * np.log(p / (first_marginal[rows] * second_marginal[cols]))))


def iou_loss(fls_filled: NDArray[np.bool_], cloud_filled: NDArray[np.bool_]) -> float:
    """``1 - |E & P| / |E | P|`` of two filled masks of one shape (1 when both are empty)."""
    union = np.count_nonzero(fls_filled | cloud_filled)
    if union == 0:
        return 1.0
    return 1.0 - np.count_nonzero(fls_filled & cloud_filled) / union


def coverage_loss(fls_filled: NDArray[np.bool_], cloud_filled: NDArray[np.bool_], *, fls_area: int) -> float:
    """``1 - |E & P| / |E|``: the share of the FLS mask ``E`` not covered by the cloud mask ``P``."""
    if fls_area == 0:
        return 1.0
    return 1.0 - np.count_nonzero(fls_filled & cloud_filled) / fls_area


def evaluate(context: FrameContext, theta: ArrayLike) -> Evaluation:
    """All four losses of ``theta`` on the frame of ``context`` (see the module docstring).

    Args:
        context: the frame's :class:`FrameContext`.
        theta: ``[d_y m, psi rad, s_r, s_alpha]``.

    Returns:
        The loss vector and the intermediate contour data (for overlays).
    """
    values = as_theta(theta)
    if values[2] <= 0 or values[3] <= 0:
        raise CalibrationError(f"theta scales must be positive, got s_r={values[2]}, s_alpha={values[3]}")
    u, v = project_inside(context, values)
    crop = context.crop
    settings = context.settings.losses
    cloud = context.extractor.from_raster(rasterize_points(u, v, crop, subpixel=settings.subpixel), crop)
    ppm = context.fan.pixels_per_metre
    truncation_px = settings.chamfer_truncation_m * ppm
    chamfer_px = chamfer_loss(
        context.fls_distance,
        context.fls_query_points,
        cloud.contours.points,
        origin=(crop.col0, crop.row0),
        truncation_px=truncation_px,
    )
    information = _information_of_density(context, cloud.blurred)
    fls_filled = context.fls.filled
    cloud_filled = cloud.contours.filled
    losses = np.array(
        [
            chamfer_px / ppm,
            -information,
            iou_loss(fls_filled, cloud_filled),
            coverage_loss(fls_filled, cloud_filled, fls_area=context.fls_area_px),
        ]
    )
    return Evaluation(losses=losses, cloud=cloud, u=u, v=v)


def _information_of_density(context: FrameContext, blurred: NDArray[np.uint8]) -> float:
    density = context.mi_levels[blurred.reshape(-1)[context.mi_flat]]
    return _joint_information(context.mi_fls + density, context.settings.losses.mi_bins)


def weighted_loss(
    context: FrameContext, theta: ArrayLike, weights: NDArray[np.float64], scales: NDArray[np.float64]
) -> float:
    """The combined loss of ``theta`` (:func:`combined_loss` of :func:`loss_vector`), computing only what it needs.

    When only mutual information carries weight (the default) the cloud contours (Canny, closing, contour
    tracing) and the Chamfer, IoU and coverage terms are skipped: the projection, raster, blur and the joint
    histogram are a quarter of a full evaluation. The value is identical to the full computation.
    """
    penalty = context.settings.losses.penalty
    if weights[0] > 0 or weights[2] > 0 or weights[3] > 0:
        return combined_loss(loss_vector(context, theta), weights, scales, penalty=penalty)
    values = as_theta(theta)
    if values[2] <= 0 or values[3] <= 0:
        raise CalibrationError(f"theta scales must be positive, got s_r={values[2]}, s_alpha={values[3]}")
    u, v = project_inside(context, values)
    raster = rasterize_points(u, v, context.crop, subpixel=context.settings.losses.subpixel)
    information = _information_of_density(context, context.extractor.blur(raster))
    value = float(weights[1] * -information / scales[1])
    return value if math.isfinite(value) else penalty


def loss_vector(context: FrameContext, theta: ArrayLike) -> NDArray[np.float64]:
    """The ``(4,)`` loss vector of ``theta`` (see :func:`evaluate`)."""
    return evaluate(context, theta).losses


def combined_loss(
    losses: NDArray[np.float64], weights: NDArray[np.float64], scales: NDArray[np.float64], *, penalty: float
) -> float:
    """The weighted sum ``sum_m w_m L_m / s_m`` (paper III.D), with ``penalty`` for any non-finite result.

    Args:
        losses: ``(4,)`` loss vector.
        weights: ``(4,)`` non-negative weights summing to 1.
        scales: ``(4,)`` positive robust spreads of the losses (so that no loss dominates by its units).
        penalty: the large finite value returned instead of NaN or infinity.
    """
    value = float(np.dot(weights, losses / scales))
    return value if math.isfinite(value) else penalty
