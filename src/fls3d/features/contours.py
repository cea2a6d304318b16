"""Contours of the FLS image and of the projected 3D-sonar cloud (paper III.B).

FLS image: grey -> threshold (``gamma * E_max`` or a percentile, :mod:`fls3d.features.mask`) -> binary mask ->
Suzuki border following (``cv2.findContours``) -> contours of at least the minimum area ``rho``.

Projected cloud: points rasterised into a binary image -> Gaussian blur (the paper's 5 x 5 kernel) -> Canny ->
morphological close -> ``cv2.findContours`` -> contours of at least the minimum area.

Every size that depends on the image scale (minimum areas, kernels, margins) is given in metres and converted
with :attr:`FanGeometry.pixels_per_metre`, so a fan of another size needs no retuning. The defaults reproduce
the authors' pixel sizes at :data:`REFERENCE_PIXELS_PER_METRE` (a 600-pixel fan of 6 m): a 5 x 5 blur, a 5 x 5
closing ellipse. The authors' fixed minimum area of 1000 px finds no block at all in such a fan (a 0.4 x 0.2 m
block top covers about 800 px there); we use 0.01 m^2 (100 px at that scale), about an eighth of a block face.

All work can be restricted to a :class:`Crop` of the fan (the calibration works on a box around the targets);
contour coordinates are always returned in full-image pixels ``(u, v)`` (column, row).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.features.errors import FeatureError
from fls3d.features.mask import MaskSettings, bright_mask
from fls3d.features.targets import TargetSettings, target_mask
from fls3d.geometry import FanGeometry

Detector = Literal["targets", "percentile"]

__all__ = [
    "REFERENCE_PIXELS_PER_METRE",
    "CloudContourExtractor",
    "CloudContourSettings",
    "CloudContours",
    "ContourSet",
    "Crop",
    "FlsContourSettings",
    "cloud_contours",
    "contours_of_mask",
    "fls_contours",
    "fls_mask",
    "odd_kernel_px",
    "rasterize_points",
    "splat_weighted",
]

REFERENCE_PIXELS_PER_METRE = 100.0
"""Scale at which the metre defaults equal the authors' pixel sizes (600 px for a 6 m display range)."""


def odd_kernel_px(size_m: float, fan: FanGeometry, *, minimum: int = 3) -> int:
    """An odd kernel size in pixels for a physical size of ``size_m`` metres in ``fan`` (at least ``minimum``)."""
    if not (math.isfinite(size_m) and size_m > 0):
        raise FeatureError(f"kernel size must be a positive number of metres, got {size_m}")
    pixels = max(minimum, round(size_m * fan.pixels_per_metre))
    return pixels if pixels % 2 == 1 else pixels + 1


@dataclass(frozen=True)
class Crop:
    """An axis-aligned box of image pixels: rows ``[row0, row0 + height)``, columns ``[col0, col0 + width)``."""

    row0: int
    col0: int
    height: int
    width: int

    def __post_init__(self) -> None:
        if self.row0 < 0 or self.col0 < 0 or self.height < 1 or self.width < 1:
            raise FeatureError(f"crop must have a non-negative origin and a positive size, got {self}")

    @classmethod
    def full(cls, fan: FanGeometry) -> Crop:
        """The whole image of ``fan``."""
        return cls(0, 0, fan.height, fan.w)

    @classmethod
    def around(cls, mask: NDArray[np.bool_], *, margin_px: int) -> Crop | None:
        """The bounding box of ``mask``'s True pixels grown by ``margin_px`` on every side, clipped to the image.

        Returns ``None`` when ``mask`` has no True pixel.
        """
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(mask.any(axis=0))
        height, width = mask.shape
        top = max(0, int(rows[0]) - margin_px)
        bottom = min(height, int(rows[-1]) + 1 + margin_px)
        left = max(0, int(cols[0]) - margin_px)
        right = min(width, int(cols[-1]) + 1 + margin_px)
        return cls(top, left, bottom - top, right - left)

    @property
    def slices(self) -> tuple[slice, slice]:
        """``(rows, cols)`` slices that cut this crop out of a full image."""
        return slice(self.row0, self.row0 + self.height), slice(self.col0, self.col0 + self.width)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in pixels."""
        return (self.height, self.width)

    def fits(self, shape: tuple[int, ...]) -> bool:
        """True when the crop lies inside an image of ``shape`` ``(H, W, ...)``."""
        return self.row0 + self.height <= shape[0] and self.col0 + self.width <= shape[1]


@dataclass(frozen=True)
class FlsContourSettings:
    """How the FLS contours are made.

    Attributes:
        mask: threshold settings of the ``"percentile"`` bright mask (paper: ``tau = gamma * E_max``, or a
            percentile of the in-fan intensities).
        min_area_m2: the paper's rho, minimum contour area in square metres (0.01 m^2 = 100 px in a 600 px fan
            of 6 m; the authors used 1000 px at their scale), used with ``detector="percentile"``.
        detector: ``"targets"`` (default: :func:`~fls3d.features.target_mask`, a background-relative detector
            whose sizes are in resolution cells) or ``"percentile"`` (the paper's global threshold; on real sonar
            it found a target on 0 of 99 images, docs/design/detector.md).
        targets: settings of the ``"targets"`` detector; the calibration drops patches under 10 % of the largest
            (``min_relative_area=0.1``) so that scattered clutter does not spread its crop over the whole fan.
            ``TargetSettings(range_step=2)`` or ``background_step=2`` make it faster, approximately (what they
            cost: docs/benchmarks.md, "Issue 8 speed, session 9").
    """

    mask: MaskSettings = field(default_factory=MaskSettings)
    min_area_m2: float = 0.01
    detector: Detector = "targets"
    targets: TargetSettings = field(default_factory=lambda: TargetSettings(min_relative_area=0.1))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_area_m2) and self.min_area_m2 >= 0):
            raise FeatureError(f"FLS contour min_area_m2 must be >= 0, got {self.min_area_m2}")
        if self.detector not in ("targets", "percentile"):
            raise FeatureError(f"FLS detector must be 'targets' or 'percentile', got {self.detector!r}")

    def min_area_px(self, fan: FanGeometry) -> float:
        """Minimum contour area in square pixels: ``min_area_m2`` for the percentile mask; the target detector
        has already dropped its small patches (in resolution cells), so only specks of a few pixels go."""
        if self.detector == "targets":
            return 4.0
        return self.min_area_m2 * fan.pixels_per_metre**2


@dataclass(frozen=True)
class CloudContourSettings:
    """How the contours of the projected cloud are made.

    Attributes:
        blur_m: Gaussian kernel size in metres (paper: 5 x 5 px; 0.05 m gives 5 px at 100 px/m).
        canny_low: lower Canny hysteresis threshold on the blurred 0-255 raster.
        canny_high: upper Canny threshold. One isolated point blurred by a 5 x 5 kernel peaks at about 40 and
            yields gradients of about 50, so the defaults keep single points.
        close_m: size of the elliptic closing kernel in metres (0.05 m = 5 px at 100 px/m) that fills the gaps
            between Canny edges of neighbouring points.
        min_area_m2: minimum contour area in square metres (same role as rho for the FLS).
    """

    blur_m: float = 0.05
    canny_low: float = 10.0
    canny_high: float = 30.0
    close_m: float = 0.05
    min_area_m2: float = 0.01

    def __post_init__(self) -> None:
        for name in ("blur_m", "close_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise FeatureError(f"cloud contour {name} must be a positive number of metres, got {value}")
        if not (0 <= self.canny_low <= self.canny_high):
            raise FeatureError(
                f"Canny thresholds must satisfy 0 <= low <= high, got low={self.canny_low}, high={self.canny_high}"
            )
        if not (math.isfinite(self.min_area_m2) and self.min_area_m2 >= 0):
            raise FeatureError(f"cloud contour min_area_m2 must be >= 0, got {self.min_area_m2}")


@dataclass(frozen=True)
class ContourSet:
    """Contours found in (a crop of) an image.

    Attributes:
        contours: one ``(K_i, 2)`` int32 array of boundary pixels ``(u, v)`` per contour, full-image coordinates.
        areas_px: ``(n,)`` float64 area of each contour in square pixels.
        points: ``(M, 2)`` float64, all boundary pixels of all contours stacked (``M = sum K_i``).
        filled: ``crop.shape`` bool mask, the contours filled (what IoU and coverage compare).
        crop: the box the contours were searched in.
    """

    contours: tuple[NDArray[np.int32], ...]
    areas_px: NDArray[np.float64]
    points: NDArray[np.float64]
    filled: NDArray[np.bool_]
    crop: Crop

    def __len__(self) -> int:
        return len(self.contours)

    @property
    def empty(self) -> bool:
        """True when no contour passed the minimum area."""
        return len(self.contours) == 0


def contours_of_mask(mask: NDArray[np.uint8], crop: Crop, *, min_area_px: float) -> ContourSet:
    """Outer contours (Suzuki-Abe, 8-connected) of a binary crop image, filtered by area, and their filling.

    Args:
        mask: ``crop.shape`` uint8 image, non-zero = foreground.
        crop: where ``mask`` lies in the full image (for the returned coordinates).
        min_area_px: contours enclosing less than this many square pixels are dropped.
    """
    found, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    kept: list[NDArray[np.int32]] = []
    areas: list[float] = []
    for contour in found:
        area = float(cv2.contourArea(contour))
        if area >= min_area_px and area > 0:
            kept.append(np.asarray(contour, dtype=np.int32))
            areas.append(area)
    filled = np.zeros(crop.shape, dtype=np.uint8)
    if kept:
        cv2.drawContours(filled, kept, -1, 1, thickness=cv2.FILLED)
    offset = np.array([crop.col0, crop.row0], dtype=np.int32)
    shifted = tuple(np.asarray(c.reshape(-1, 2) + offset, dtype=np.int32) for c in kept)
    points = np.concatenate(shifted).astype(np.float64) if shifted else np.zeros((0, 2), dtype=np.float64)
    return ContourSet(
        contours=shifted,
        areas_px=np.asarray(areas, dtype=np.float64),
        points=points,
        filled=filled.view(bool),
        crop=crop,
    )


def fls_contours(
    image: NDArray[np.generic],
    fan: FanGeometry,
    settings: FlsContourSettings | None = None,
    *,
    crop: Crop | None = None,
    mask: NDArray[np.bool_] | None = None,
) -> ContourSet:
    """Contours of the bright returns of an FLS image (paper III.B, the set C_{k,E}).

    Args:
        image: ``(H, W)`` uint8 fan image or ``(H, W, 3)`` BGR, of shape ``fan.shape``.
        fan: its fan geometry.
        settings: threshold and minimum-area settings (defaults: 99.5th percentile, 0.01 m^2).
        crop: restrict the contours to this box (default: the whole image).
        mask: a precomputed :func:`~fls3d.features.bright_mask` of ``image`` with the same mask settings, to
            avoid computing it twice.

    Returns:
        The contours in full-image pixel coordinates and their filled mask over ``crop``.
    """
    settings = settings or FlsContourSettings()
    if mask is None:
        mask = fls_mask(image, fan, settings)
    elif mask.shape != fan.shape:
        raise FeatureError(f"FLS mask has shape {mask.shape}, but the fan geometry says {fan.shape}")
    crop = crop or Crop.full(fan)
    if not crop.fits(fan.shape):
        raise FeatureError(f"crop {crop} does not fit in the fan image of shape {fan.shape}")
    window = np.ascontiguousarray(mask[crop.slices]).view(np.uint8)
    return contours_of_mask(window, crop, min_area_px=settings.min_area_px(fan))


def fls_mask(image: NDArray[np.generic], fan: FanGeometry, settings: FlsContourSettings) -> NDArray[np.bool_]:
    """The ``(H, W)`` bool FLS mask ``settings.detector`` makes of ``image`` (targets or percentile)."""
    if settings.detector == "targets":
        return target_mask(image, fan, settings.targets)
    return bright_mask(image, fan, settings.mask)


def rasterize_points(u: ArrayLike, v: ArrayLike, crop: Crop, *, subpixel: bool = False) -> NDArray[np.uint8]:
    """Raster of projected points over ``crop``, 0-255.

    Args:
        u, v: ``(N,)`` pixel coordinates (full image, continuous; pixel ``(i, j)`` covers ``[j, j+1) x [i, i+1)``).
        crop: the raster's box; points outside it are ignored.
        subpixel: ``False`` (the paper): 255 on every pixel hit by at least one point. ``True``: each point is
            splatted bilinearly onto the four pixels around it (weights summing to 255, saturating at 255), so
            the raster, and everything computed from it, moves smoothly with sub-pixel shifts of the points.
    """
    uu = np.asarray(u, dtype=np.float64).reshape(-1)
    vv = np.asarray(v, dtype=np.float64).reshape(-1)
    if uu.shape != vv.shape:
        raise FeatureError(f"u and v must have the same length, got {uu.size} and {vv.size}")
    if subpixel:
        return _splat(uu - crop.col0 - 0.5, vv - crop.row0 - 0.5, crop.shape)
    cols = np.floor(uu - crop.col0)
    rows = np.floor(vv - crop.row0)
    keep = (cols >= 0) & (cols < crop.width) & (rows >= 0) & (rows < crop.height)
    raster = np.zeros(crop.shape, dtype=np.uint8)
    raster[rows[keep].astype(np.intp), cols[keep].astype(np.intp)] = 255
    return raster


_BUFFERS = threading.local()


def _splat_buffer(size: int) -> NDArray[np.float64]:
    """A zeroed float64 buffer of ``size`` values for this thread (callers leave it zeroed).

    One buffer per thread, grown to the largest crop seen and handed out as a prefix view: crops differ in size
    from frame to frame, and a buffer per size would keep several crops' worth of memory in every worker.
    """
    buffer: NDArray[np.float64] | None = getattr(_BUFFERS, "buffer", None)
    if buffer is None or buffer.size < size:
        buffer = np.zeros(size, dtype=np.float64)
        _BUFFERS.buffer = buffer
    return buffer[:size]


def splat_weighted(
    cols: NDArray[np.float64], rows: NDArray[np.float64], weight: NDArray[np.float64], shape: tuple[int, int]
) -> NDArray[np.uint8]:
    """Bilinear splat of weighted points into a ``shape`` uint8 raster (a point of weight 1 puts 255 in all).

    Args:
        cols, rows: ``(N,)`` point positions in raster pixels, pixel ``(i, j)`` centred on ``(j, i)`` (so a point at
            ``(j + 0.5, i + 0.5)`` of the image lies at ``(j, i)`` here); points beyond one pixel outside are dropped.
        weight: ``(N,)`` non-negative point weights.
        shape: ``(height, width)`` of the raster.

    Values saturate at 255. The sums are those of ``np.bincount(index, weights=share, minlength=whole raster)``
    in the same order, taken at the touched pixels only, so the raster is bit-identical to that form
    (tests/features/test_contours.py) at a fraction of its cost on a sparse cloud.
    """
    return _splat(cols, rows, shape, weight)


def _splat(
    cols: NDArray[np.float64],
    rows: NDArray[np.float64],
    shape: tuple[int, int],
    point_weight: NDArray[np.float64] | None = None,
) -> NDArray[np.uint8]:
    height, width = shape
    keep = (cols >= -1) & (cols < width) & (rows >= -1) & (rows < height)
    cols, rows = cols[keep], rows[keep]
    col0 = np.floor(cols)
    row0 = np.floor(rows)
    fc, fr = cols - col0, rows - row0
    col0i = col0.astype(np.intp) + 1
    row0i = row0.astype(np.intp) + 1
    padded_width = width + 2
    flat = row0i * padded_width + col0i
    index = np.concatenate([flat, flat + 1, flat + padded_width, flat + padded_width + 1])
    weight = np.concatenate([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr])
    if point_weight is not None:
        weight = weight * np.tile(point_weight[keep], 4)
    size = (height + 2) * padded_width
    # The weights are summed into a reused zeroed buffer at the touched pixels only (about 1 % of a crop; a
    # bincount over the whole padded crop spent most of its time clearing it) and the buffer is cleared again
    # there. np.add.at adds in input order from 0, as bincount does, and the scaling and saturation are the same
    # float operations, so the raster is bit-identical to the whole-histogram form (tests/features/test_contours.py).
    total = _splat_buffer(size)
    try:
        np.add.at(total, index, weight)
        values = np.minimum(total[index] * 255.0, 255.0).astype(np.uint8)
    finally:
        total[index] = 0.0
    padded = np.zeros((height + 2) * padded_width, dtype=np.uint8)
    padded[index] = values
    raster: NDArray[np.uint8] = np.ascontiguousarray(padded.reshape(height + 2, padded_width)[1:-1, 1:-1])
    return raster


@dataclass(frozen=True)
class CloudContours:
    """Contours of a projected cloud with the intermediate images the losses reuse.

    Attributes:
        contours: the contours (C_{k,P}) and their filled mask over the crop.
        blurred: ``crop.shape`` uint8, the Gaussian-blurred raster (a point density; mutual information uses it).
    """

    contours: ContourSet
    blurred: NDArray[np.uint8]


class CloudContourExtractor:
    """The projected-cloud contour pipeline with its kernels resolved for one fan (build once, call often).

    Calling it with projected pixel coordinates runs raster -> blur -> Canny -> close -> contours on ``crop``.
    """

    def __init__(self, fan: FanGeometry, settings: CloudContourSettings | None = None) -> None:
        self.settings = settings or CloudContourSettings()
        blur = odd_kernel_px(self.settings.blur_m, fan)
        close = odd_kernel_px(self.settings.close_m, fan)
        self.blur_px = blur
        self.close_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close, close))
        self.min_area_px = self.settings.min_area_m2 * fan.pixels_per_metre**2

    def blur(self, raster: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The paper's Gaussian blur of a raster (its first step; also the point density mutual information uses)."""
        return np.asarray(cv2.GaussianBlur(raster, (self.blur_px, self.blur_px), 0), dtype=np.uint8)

    def blur_sampled(self, raster: NDArray[np.uint8], stride: int) -> NDArray[np.uint8]:
        """``blur(raster)[::stride, ::stride]``, computed at the sampled pixels only where that is exact.

        OpenCV's 8-bit Gaussian blur with a 5 x 5 kernel and sigma 0 is the fixed-point ``[1, 4, 6, 4, 1] / 16``
        filter in both directions with one rounding, and ``cv2.pyrDown`` is the same filter, rounding and
        (reflect-101) border evaluated at the even rows and columns only: bit-identical
        (tests/features/test_blur_sampled.py) at about half the cost, the mutual information's grid at the
        default fan (5 px kernel, stride 2). Other kernels and strides blur the whole raster and sample it.
        """
        if stride == 2 and self.blur_px == 5:
            return np.asarray(cv2.pyrDown(raster), dtype=np.uint8)
        return self.blur(raster)[::stride, ::stride]

    def from_raster(self, raster: NDArray[np.uint8], crop: Crop) -> CloudContours:
        """Run blur -> Canny -> close -> contours on a :func:`rasterize_points` raster of ``crop``."""
        blurred = self.blur(raster)
        edges = cv2.Canny(blurred, self.settings.canny_low, self.settings.canny_high)
        closed = np.asarray(cv2.morphologyEx(edges, cv2.MORPH_CLOSE, self.close_kernel), dtype=np.uint8)
        contours = contours_of_mask(closed, crop, min_area_px=self.min_area_px)
        return CloudContours(contours=contours, blurred=blurred)

    def __call__(self, u: ArrayLike, v: ArrayLike, crop: Crop) -> CloudContours:
        """Contours of the points ``(u, v)`` (full-image pixels) inside ``crop``."""
        return self.from_raster(rasterize_points(u, v, crop), crop)


def cloud_contours(
    u: ArrayLike,
    v: ArrayLike,
    fan: FanGeometry,
    settings: CloudContourSettings | None = None,
    *,
    crop: Crop | None = None,
) -> CloudContours:
    """Contours of a projected point cloud (paper III.B, the set C_{k,P}).

    Args:
        u, v: ``(N,)`` projected pixel coordinates (e.g. :func:`fls3d.geometry.project_points` ``.u``, ``.v``).
        fan: the fan they were projected into.
        settings: blur, Canny, closing and minimum-area settings (defaults: the authors' pixel sizes at 100 px/m).
        crop: restrict the work to this box (default: the whole image).

    Returns:
        The contours in full-image pixel coordinates, their filled mask and the blurred raster over ``crop``.
    """
    crop = crop or Crop.full(fan)
    if not crop.fits(fan.shape):
        raise FeatureError(f"crop {crop} does not fit in the fan image of shape {fan.shape}")
    return CloudContourExtractor(fan, settings)(u, v, crop)
