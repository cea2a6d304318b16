"""The bright mask of an FLS image (paper III.B): grey image -> threshold -> binary mask -> small blobs removed.

Two thresholds are offered: the paper's ``tau = gamma * E_max`` and a percentile of the intensities inside the
fan (default 99.5), which adapts to gain changes and is robust to one saturated pixel. Sizes are given in square
metres and converted with the fan's pixels per metre, so the same settings work for any image size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.features.errors import FeatureError
from fls3d.geometry import FanGeometry

__all__ = ["WHOLE_TARGET_PERCENTILE", "MaskSettings", "as_grey", "bright_mask", "threshold_value"]

WHOLE_TARGET_PERCENTILE = 98.5
"""A percentile whose mask covers whole blocks, not only their saturated faces (denoising and Table II use it).

Four cinder blocks cover about 1.5 % of the default fan, so the 99.5th percentile (the calibration's default,
which only sets its crop and contour losses) keeps just their brightest faces: 0.64 of the object points fall
inside it, 0.92 inside the 98.5th percentile (docs/design/sim.md, ``benchmarks/bench_denoise.py``)."""

ThresholdMethod = Literal["percentile", "gamma"]


@dataclass(frozen=True)
class MaskSettings:
    """How the bright mask is made.

    Attributes:
        method: ``"percentile"`` (threshold at a percentile of the in-fan intensities) or ``"gamma"`` (the
            paper's ``gamma * E_max``).
        percentile: percentile in [0, 100] for ``method="percentile"``.
        gamma: fraction of the maximum in (0, 1] for ``method="gamma"``.
        min_area_m2: blobs smaller than this (square metres of fan, converted with the fan's pixels per metre)
            are dropped; the paper's rho. 0 keeps everything.
        range_crop: optional ``(min, max)`` displayed range in metres outside which the mask is cleared.
    """

    method: ThresholdMethod = "percentile"
    percentile: float = 99.5
    gamma: float = 0.5
    min_area_m2: float = 0.01
    range_crop: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.method not in ("percentile", "gamma"):
            raise FeatureError(f"mask method must be 'percentile' or 'gamma', got {self.method!r}")
        if not 0.0 <= self.percentile <= 100.0:
            raise FeatureError(f"mask percentile must lie in [0, 100], got {self.percentile}")
        if not 0.0 < self.gamma <= 1.0:
            raise FeatureError(f"mask gamma must lie in (0, 1], got {self.gamma}")
        if not self.min_area_m2 >= 0.0:
            raise FeatureError(f"mask min_area_m2 must be >= 0, got {self.min_area_m2}")

    def min_area_px(self, fan: FanGeometry) -> float:
        """``min_area_m2`` in square pixels of ``fan``."""
        return self.min_area_m2 * fan.pixels_per_metre**2


def as_grey(image: NDArray[np.generic], *, name: str = "FLS image") -> NDArray[np.uint8]:
    """Return an ``(H, W)`` uint8 grey image from ``(H, W)`` grey or ``(H, W, 3)`` BGR uint8 input."""
    array: NDArray[np.generic] = np.asarray(image)
    if array.dtype != np.uint8:
        raise FeatureError(f"{name} must be uint8, got {array.dtype}")
    if array.ndim == 3 and array.shape[2] == 3:
        grey = cv2.cvtColor(np.ascontiguousarray(array.view(np.uint8)), cv2.COLOR_BGR2GRAY)
        return np.asarray(grey, dtype=np.uint8)
    if array.ndim != 2:
        raise FeatureError(f"{name} must be (H, W) grey or (H, W, 3) BGR, got shape {array.shape}")
    return array.view(np.uint8)


def threshold_value(grey: NDArray[np.uint8], fan: FanGeometry, settings: MaskSettings) -> float:
    """The intensity threshold tau for ``grey`` (values strictly above it are bright)."""
    # One histogram of the in-fan pixels (no copy of them): the maximum and any percentile follow from it exactly
    # (np.percentile's linear interpolation between the order statistics), ~5x faster on a 600 px fan.
    histogram = cv2.calcHist([np.ascontiguousarray(grey)], [0], fan.fan_mask.view(np.uint8), [256], [0, 256])
    counts = np.cumsum(histogram.reshape(-1).astype(np.int64))
    total = int(counts[-1])
    if total == 0:
        return 255.0
    if settings.method == "gamma":
        return float(settings.gamma * float(np.searchsorted(counts, total)))
    rank = settings.percentile / 100.0 * (total - 1)
    low, high = math.floor(rank), math.ceil(rank)
    value_low = int(np.searchsorted(counts, low + 1))
    value_high = int(np.searchsorted(counts, high + 1))
    if value_low == value_high:
        return float(value_low)
    return value_low + (value_high - value_low) * (rank - low)


def bright_mask(
    image: NDArray[np.generic], fan: FanGeometry, settings: MaskSettings | None = None
) -> NDArray[np.bool_]:
    """Binary mask of the bright returns of an FLS image.

    Args:
        image: ``(H, W)`` uint8 fan image, or ``(H, W, 3)`` BGR; must match ``fan.shape``.
        fan: the image's fan geometry (for the in-fan pixels, the range crop and pixel areas).
        settings: threshold and size settings (defaults: 99.5th percentile, blobs of at least 0.01 m^2).

    Returns:
        ``(H, W)`` bool mask: pixels inside the fan brighter than the threshold (at 255 when the threshold is
        255, i.e. the image saturates), in blobs (8-connected) of at
        least ``settings.min_area_m2``.
    """
    settings = settings or MaskSettings()
    grey = as_grey(image)
    if grey.shape != fan.shape:
        raise FeatureError(f"FLS image has shape {grey.shape}, but the fan geometry says {fan.shape}")
    tau = threshold_value(grey, fan, settings)
    # A saturated image has more than the top 0.5 % of its pixels at 255, so the percentile is 255 itself and
    # "> tau" would keep nothing: keep the saturated pixels then.
    mask = ((grey > tau) if tau < 255 else (grey >= 255)) & fan.fan_mask
    if settings.range_crop is not None:
        mask &= _range_band(fan, settings.range_crop)
    min_area = settings.min_area_px(fan)
    if min_area > 1 and mask.any():
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        big = stats[:, cv2.CC_STAT_AREA] >= min_area
        big[0] = False
        mask = big[labels]
    return mask


def _range_band(fan: FanGeometry, range_crop: tuple[float, float]) -> NDArray[np.bool_]:
    low, high = range_crop
    if not low < high:
        raise FeatureError(f"range_crop must be (min, max) metres with min < max, got {range_crop}")
    v, u = np.mgrid[0 : fan.height, 0 : fan.w]
    r, _ = fan.pixel_to_polar(u + 0.5, v + 0.5)
    band: NDArray[np.bool_] = (r >= low) & (r <= high)
    return band
