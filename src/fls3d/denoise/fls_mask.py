"""The paper's FLS-mask filter (III.E): keep the 3D points whose calibrated projection lands on a bright pixel.

The lookup is one vectorised projection plus one fancy-index into the (optionally dilated) mask; there is no
per-point Python loop.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.denoise.errors import DenoiseError
from fls3d.geometry import Calibration, FanGeometry, project_xy

__all__ = ["dilate_mask", "fls_mask_keep"]


def dilate_mask(mask: NDArray[np.bool_], margin_px: float) -> NDArray[np.bool_]:
    """``mask`` grown by ``margin_px`` pixels (a disc), the tolerance of the FLS-mask filter."""
    if margin_px < 0 or not np.isfinite(margin_px):
        raise DenoiseError(f"margin must be a non-negative number of pixels, got {margin_px}")
    radius = round(margin_px)
    if radius == 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return np.asarray(cv2.dilate(mask.view(np.uint8), kernel), dtype=bool)


def fls_mask_keep(
    points: ArrayLike,
    mask: NDArray[np.bool_],
    fan: FanGeometry,
    calibration: Calibration,
    *,
    margin_px: float = 0.0,
    range_crop: tuple[float, float] | None = None,
) -> NDArray[np.bool_]:
    """Which 3D-sonar points to keep: those projecting inside the FLS bright mask.

    Args:
        points: ``(N, 3)`` points in the 3D-sonar frame (FRD, metres); float32 or float64.
        mask: ``(H, W)`` bool bright mask of the paired FLS image (see :func:`fls3d.features.bright_mask`),
            ``fan.shape``.
        fan: the FLS fan geometry.
        calibration: theta, mapping the 3D sonar into the fan.
        margin_px: tolerance in pixels: the mask is dilated by this radius first.
        range_crop: optional ``(min, max)`` displayed range in metres (the FLS working range); points outside
            are dropped.

    Returns:
        ``(N,)`` bool, True for points to keep, in input order. Non-finite points are never kept.
    """
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] < 2:
        raise DenoiseError(f"points must be an (N, 3) array in metres, got shape {array.shape}")
    if mask.shape != fan.shape or mask.dtype != np.bool_:
        raise DenoiseError(f"mask must be a bool array of the fan's shape {fan.shape}, got {mask.shape} {mask.dtype}")
    grown = dilate_mask(mask, margin_px)
    # float32 halves the memory traffic and doubles the SIMD width of the transcendental functions; its
    # 1e-7 relative error is far below a pixel for any sonar range.
    x = np.ascontiguousarray(array[:, 0], dtype=np.float32)
    y = np.ascontiguousarray(array[:, 1], dtype=np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        u, v, display_range, _ = project_xy(x, y, calibration.as_array(), fan)
        valid = (u >= 0) & (u < fan.w) & (v >= 0) & (v < fan.height)
        if range_crop is not None:
            low, high = range_crop
            if not low < high:
                raise DenoiseError(f"range_crop must be (min, max) metres with min < max, got {range_crop}")
            valid &= (display_range >= low) & (display_range <= high)
    keep = np.zeros(array.shape[0], dtype=bool)
    index = np.flatnonzero(valid)
    # u, v >= 0 here, so truncation is the floor.
    keep[index] = grown[v[index].astype(np.intp), u[index].astype(np.intp)]
    return keep
