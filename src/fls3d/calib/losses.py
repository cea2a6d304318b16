"""The losses of one theta on one frame, computed together from one projection (paper III.C).

For a theta, the selected cloud points are projected once and rasterised on the frame's crop; every loss of
the registry (:mod:`fls3d.calib.registry`) then reads what it needs from the shared
:class:`~fls3d.calib.lossbase.LossInputs` (the cloud contour pipeline, blur -> Canny -> close -> contours, runs
once, and only when a loss asks for it). The paper's four:

* ``chamfer``: symmetric truncated Chamfer distance in metres between the contour points
  (:mod:`fls3d.calib.terms.chamfer`);
* ``mi``: minus the mutual information (nats) between the quantised FLS intensity and the quantised blurred
  cloud density (:mod:`fls3d.calib.terms.mi`);
* ``iou``: ``1 - IoU`` of the filled FLS and cloud contours;
* ``coverage``: ``1 - |E & P| / |E|``, the share of the FLS targets not covered by the cloud.

Lower is better for all. A theta that puts no cloud contour in the crop gets the worst value of each loss
(``2 t`` for Chamfer, 0 mutual information, 1 for the others), never a non-finite number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.calib.context import FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossInputs
from fls3d.calib.registry import LOSSES, loss_names, loss_spec
from fls3d.calib.terms.chamfer import chamfer_loss
from fls3d.calib.terms.coverage import coverage_loss
from fls3d.calib.terms.iou import iou_loss
from fls3d.calib.terms.mi import mutual_information
from fls3d.calib.visibility import frame_surface, visibility_weights
from fls3d.features import CloudContours, rasterize_points, splat_weighted
from fls3d.geometry import inside_fan, project_xy

if TYPE_CHECKING:
    from fls3d.calib.weights import LossWeights

__all__ = [
    "Evaluation",
    "as_theta",
    "chamfer_loss",
    "combined_loss",
    "coverage_loss",
    "evaluate",
    "iou_loss",
    "loss_inputs",
    "loss_vector",
    "mutual_information",
    "project_inside",
    "weighted_loss",
]


@dataclass(frozen=True)
class Evaluation:
    """Every registered loss of one theta on one frame and what they were computed from.

    Attributes:
        names: the losses' names (:func:`~fls3d.calib.registry.loss_names` at evaluation time).
        losses: ``(len(names),)`` float64 values in ``names`` order (chamfer m, -MI nats, 1-IoU, 1-coverage, ...).
        cloud: the cloud contours and blurred raster over the frame's crop.
        u, v: ``(n,)`` projected pixel coordinates of the selected points that land inside the fan.
    """

    names: tuple[str, ...]
    losses: NDArray[np.float64]
    cloud: CloudContours
    u: NDArray[np.float64]
    v: NDArray[np.float64]

    def by_name(self) -> dict[str, float]:
        """``{loss name: value}``."""
        return {name: float(value) for name, value in zip(self.names, self.losses, strict=True)}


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


def loss_inputs(context: FrameContext, theta: ArrayLike) -> LossInputs:
    """The shared, theta-dependent inputs of the losses (projection and raster; contours on demand)."""
    values = as_theta(theta)
    if values[2] <= 0 or values[3] <= 0:
        raise CalibrationError(f"theta scales must be positive, got s_r={values[2]}, s_alpha={values[3]}")
    visibility = context.settings.losses.visibility
    if visibility == "all" or (visibility == "floor" and context.selection.floor is not None):
        return _visible_inputs(context, values)
    u, v = project_inside(context, values)
    raster = rasterize_points(u, v, context.crop, subpixel=context.settings.losses.subpixel)
    return LossInputs(context, u, v, raster)


def _visible_inputs(context: FrameContext, theta: NDArray[np.float64]) -> LossInputs:
    """:func:`loss_inputs` with the cloud drawn as the FLS would hear it (``LossSettings.visibility``): every point
    splatted with its :func:`~fls3d.calib.visibility.visibility_weights` under ``theta``; ``u, v`` keep the points
    of non-zero weight."""
    losses = context.settings.losses
    samples = frame_surface(context, neighbours=losses.visibility_neighbours)
    weight = visibility_weights(
        samples,
        theta,
        exponent=losses.visibility_exponent,
        vfov=context.fan.vfov if losses.visibility_beam else None,
        area=losses.visibility_area,
        fls_height=losses.visibility_fls_height_m,
    )
    u, v, display_range, display_azimuth = project_xy(context.x, context.y, theta, context.fan)
    keep = inside_fan(u, v, display_range, display_azimuth, context.fan) & (weight > 0)
    u, v, weight = u[keep], v[keep], weight[keep]
    if losses.visibility_normalise and weight.size:
        weight = weight / float(np.mean(weight))
    crop = context.crop
    raster = splat_weighted(u - crop.col0 - 0.5, v - crop.row0 - 0.5, losses.visibility_gain * weight, crop.shape)
    return LossInputs(context, u, v, raster)


def evaluate(context: FrameContext, theta: ArrayLike) -> Evaluation:
    """Every registered loss of ``theta`` on the frame of ``context`` (see the module docstring).

    Args:
        context: the frame's :class:`FrameContext`.
        theta: ``[d_y m, psi rad, s_r, s_alpha]``.

    Returns:
        The loss vector (in registry order) and the intermediate contour data (for overlays).
    """
    inputs = loss_inputs(context, theta)
    names = loss_names()
    losses = np.array([LOSSES[name].compute(inputs) for name in names], dtype=np.float64)
    return Evaluation(names=names, losses=losses, cloud=inputs.cloud, u=inputs.u, v=inputs.v)


def weighted_loss(context: FrameContext, theta: ArrayLike, weights: LossWeights) -> float:
    """The combined loss ``sum_m w_m L_m / s_m`` of ``theta``, computing only the losses that carry weight.

    Which intermediate products are computed follows from the weighted losses alone: with mutual information
    the only weighted loss (the default) no contour is traced, and a loss of any name that carries weight is
    computed, whatever its position. The value equals :func:`combined_loss` of the full vector (up to losses of
    zero weight that would be non-finite). Non-finite results become ``settings.losses.penalty``.
    """
    inputs = loss_inputs(context, theta)
    value = 0.0
    for name, weight, scale in zip(weights.names, weights.weights, weights.scales, strict=True):
        if weight > 0:
            value += float(weight) * loss_spec(name).compute(inputs) / float(scale)
    return value if math.isfinite(value) else context.settings.losses.penalty


def loss_vector(context: FrameContext, theta: ArrayLike) -> NDArray[np.float64]:
    """The loss vector of ``theta`` in registry order (see :func:`evaluate`)."""
    return evaluate(context, theta).losses


def combined_loss(
    losses: NDArray[np.float64] | Sequence[float],
    weights: NDArray[np.float64],
    scales: NDArray[np.float64],
    *,
    penalty: float,
) -> float:
    """The weighted sum ``sum_m w_m L_m / s_m`` (paper III.D) of aligned arrays, ``penalty`` if non-finite.

    Args:
        losses: ``(M,)`` loss vector.
        weights: ``(M,)`` non-negative weights summing to 1, in the order of ``losses``.
        scales: ``(M,)`` positive robust spreads of the losses (so that no loss dominates by its units).
        penalty: the large finite value returned instead of NaN or infinity.
    """
    value = float(np.dot(weights, np.asarray(losses, dtype=np.float64) / scales))
    return value if math.isfinite(value) else penalty
