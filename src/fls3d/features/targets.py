"""The FLS target detector: what stands out of the local background of a fan image.

One public rule, :func:`target_mask`, serves calibration, denoising and evaluation. A global percentile fails on
real sonar (docs/design/detector.md): real objects are only about 1.7x their background, never saturate, and
only a fifth of their pixels beat the background's 99.5th percentile, while a bright seabed band and near-field
streaks hold most of the bright non-object pixels. So the detector works like a CFAR (constant false-alarm rate)
detector in the sensor's own polar grid (range bin x beam, where speckle has the same size everywhere):

1. The fan image is resampled to the polar grid (``fan.height`` range bins x ``fan.n_beams`` beams) and
   box-averaged over a few resolution cells, which shrinks speckle (std/mean 0.19 on real images) by the square
   root of the number of independent speckle grains averaged.
2. The background is estimated per range ring and azimuth sector: first as a separable product (the median of
   each beam over range times the median of each ring over azimuth, which captures the beam pattern's fall-off
   and the seabed band), then, censoring what stood out, as the median of each ring within each sector. With
   several pings (:func:`ping_background`), the ring x sector medians are pooled over the pings.
3. Each cell's contrast ``x = smoothed / background`` is scored against the robust spread of ``x`` in its ring
   (``z = (x - 1) / (1.4826 MAD)``). Cells above ``seed_sigma`` seed patches that grow over cells above
   ``grow_sigma`` (hysteresis), so a low-contrast object is kept whole once part of it clearly stands out.
4. Gaps at the speckle scale are closed, the nearest ``near_field_fraction`` of the range is cleared (streaks),
   and patches smaller than ``min_area_cells`` resolution cells or dimmer than ``min_contrast`` are dropped.
5. The polar mask is mapped back to the fan pixels.

An image where nothing stands out gives an empty mask. :func:`detect_targets` returns the mask with a
:class:`TargetReport`: the patches, the share of the largest, their contrast, and why the frame was kept or
refused.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from fls3d.features.errors import FeatureError
from fls3d.features.target_input import as_intensity, blank_border, mirror_fill
from fls3d.geometry import FanGeometry

__all__ = [
    "TargetBackground",
    "TargetPatch",
    "TargetReport",
    "TargetSettings",
    "detect_targets",
    "ping_background",
    "target_mask",
]

_MAD_TO_SIGMA = 1.4826
_MIN_SIGMA = 0.02  # floor of the robust spread of the contrast: a flat (synthetic) background is not noiseless
# A row whose dark-side background estimate lies more than this (natural log) below its median is covered by a
# structure (:func:`_uncovered_level`); on the blocks and mixed scenes' rings the two differ by less than 0.11
# at the 1st percentile (docs/design/detector.md).
_COVERED_LOG = 0.15
_Z10, _Z30, _Z50 = -1.2816, -0.5244, 0.0
_COVERED_SPREAD = 1.5


@dataclass(frozen=True)
class TargetSettings:
    """How :func:`target_mask` finds targets. Sizes are in resolution cells (range bins x beams) of the fan.

    A resolution cell is one displayed range bin (``range_max / height``) by one beam (``hfov / n_beams``), so
    the same settings work at any range scale and image size. docs/design/detector.md gives the figure behind
    every default.

    Attributes:
        smooth_cells: ``(range, beams)`` box averaged before thresholding; 3 x 3 cells average about 3 speckle
            grains (real speckle half-length 1.3 x 1.6 px), cutting speckle std/mean from 0.19 to about 0.11.
        ring_cells: range bins per ring of the sector background (the per-ring profile itself is per bin).
        n_sectors: azimuth sectors of the background; wider than a target so that none fills a sector.
        seed_sigma: robust standard deviations of contrast above the background that seed a patch.
        grow_sigma: robust standard deviations a cell needs to join a seeded patch.
        min_contrast: a patch's mean contrast (smoothed / background) must reach this; real objects average 1.7.
        close_cells: ``(range, beams)`` of the closing that joins a patch split by speckle.
        min_area_cells: patches with fewer resolution cells are dropped.
        near_field_fraction: the nearest share of the range (radial streaks on real sonar: the nearest 10 %)
            that is never a target.
        min_patch_share: a frame is refused when its largest patch holds less than this share of the mask and
            there are more than ``max_scattered_patches`` patches (scattered noise, not targets).
        max_scattered_patches: see ``min_patch_share``.
        min_relative_area: patches smaller than this share of the largest kept patch are dropped (0: none).
            The calibration uses 0.1 so that small scattered clutter does not stretch its crop over the fan.
        background: ``"band"`` (default): the ring profile is the median over each ring, which suppresses the
            seabed band (the same range in every beam) and anything else covering most of a ring.
            ``"structure"``: for a scene without a floor (a wall, pier or hull): the ring profile is the darkest
            sector's, the beam profile and the rings' spread are taken from the dark side of their
            distributions (:func:`_uncovered_level`), so a structure that fills most of the rings beyond its
            face stands out instead of becoming the background. The calibration switches to it when the 3D
            sonar's cloud has no floor (``fls3d.calib.build_frame_context``).
        range_step: range bins of the smoothed polar grid merged (averaged) into one cell of the background,
            threshold and patch stages, which then run on ``1 / range_step`` of the cells; the mask is mapped
            back to every fan pixel from the merged cells. 1 (default) works on every bin. The smoothing is
            done at full resolution first (3 bins already span two speckle grains in range, 1.3 px each), so
            merging 2 bins loses little; the range-sized settings (``ring_cells``, ``close_cells[0]``,
            ``min_area_cells``) stay in full-resolution bins and are converted. An approximation: the mask's
            edges move by up to ``range_step - 1`` bins in range (accuracy in docs/benchmarks.md, "Issue 8
            speed, session 9").
        background_step: with ``range_step`` 1, range bins merged for the background estimate alone (the
            medians, the dearest stage); the background is spread back over its bins and the contrast,
            threshold and patches run on every bin, so the mask keeps its full-resolution edges. 1 (default):
            no merging. Ignored when ``range_step`` > 1.
    """

    smooth_cells: tuple[int, int] = (3, 3)
    ring_cells: int = 5
    n_sectors: int = 4
    seed_sigma: float = 4.5
    grow_sigma: float = 2.5
    min_contrast: float = 1.4
    close_cells: tuple[int, int] = (3, 3)
    min_area_cells: int = 80
    near_field_fraction: float = 0.1
    min_patch_share: float = 0.1
    max_scattered_patches: int = 30
    min_relative_area: float = 0.0
    background: Literal["band", "structure"] = "band"
    range_step: int = 1
    background_step: int = 1

    def __post_init__(self) -> None:
        if self.background not in ("band", "structure"):
            raise FeatureError(f"target background must be 'band' or 'structure', got {self.background!r}")
        for name in ("smooth_cells", "close_cells"):
            value = getattr(self, name)
            if len(value) != 2 or not all(isinstance(v, int) and v >= 1 for v in value):
                raise FeatureError(f"target {name} must be two integers >= 1 (range, beams), got {value!r}")
        for name in (
            "ring_cells",
            "n_sectors",
            "min_area_cells",
            "max_scattered_patches",
            "range_step",
            "background_step",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise FeatureError(f"target {name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.seed_sigma) and math.isfinite(self.grow_sigma) and self.grow_sigma > 0):
            raise FeatureError(f"target grow_sigma must be a positive number, got {self.grow_sigma}")
        if not self.seed_sigma >= self.grow_sigma:
            raise FeatureError(f"target seed_sigma ({self.seed_sigma}) must be >= grow_sigma ({self.grow_sigma})")
        if not (math.isfinite(self.min_contrast) and self.min_contrast >= 1.0):
            raise FeatureError(f"target min_contrast must be >= 1, got {self.min_contrast}")
        if not 0.0 <= self.near_field_fraction < 1.0:
            raise FeatureError(f"target near_field_fraction must lie in [0, 1), got {self.near_field_fraction}")
        if not 0.0 <= self.min_relative_area <= 1.0:
            raise FeatureError(f"target min_relative_area must lie in [0, 1], got {self.min_relative_area}")
        if not 0.0 <= self.min_patch_share <= 1.0:
            raise FeatureError(f"target min_patch_share must lie in [0, 1], got {self.min_patch_share}")


@dataclass(frozen=True)
class TargetBackground:
    """A background pooled over several pings (see :func:`ping_background`).

    Attributes:
        profile: ``(n_bins, n_sectors)`` float64 background of each range bin in each sector, relative to the
            median of the smoothed image (so that a gain change between pings does not matter).
        n_pings: how many pings it was pooled from.
    """

    profile: NDArray[np.float64]
    n_pings: int


@dataclass(frozen=True)
class TargetPatch:
    """One kept patch of the target mask.

    Attributes:
        area_cells: resolution cells (polar range bins x beams).
        area_px: fan pixels.
        contrast: mean smoothed intensity over the background's, inside the patch.
        peak_sigma: highest contrast score (robust standard deviations above the background).
        range_m: median displayed range, metres.
        azimuth: median displayed azimuth, radians (starboard positive).
    """

    area_cells: int
    area_px: int
    contrast: float
    peak_sigma: float
    range_m: float
    azimuth: float


@dataclass(frozen=True)
class TargetReport:
    """Why :func:`detect_targets` kept or refused a frame.

    Attributes:
        kept: True when the mask is not empty and not scattered noise.
        reason: one line a person can read ("3 patches, largest 71 % of the mask, contrast 1.8").
        patches: the kept patches, largest first.
        largest_share: the largest patch's share of the mask area (0 when empty).
        contrast: area-weighted mean contrast of the kept patches (0 when empty).
        candidates: patches seeded before the area and contrast filters.
        background_grey: median grey level of the smoothed in-fan image.
        noise: median robust spread of the contrast over the rings (speckle after smoothing).
        mask_share: the mask's share of the fan's pixels.
    """

    kept: bool
    reason: str
    patches: tuple[TargetPatch, ...] = field(default_factory=tuple)
    largest_share: float = 0.0
    contrast: float = 0.0
    candidates: int = 0
    background_grey: float = 0.0
    noise: float = 0.0
    mask_share: float = 0.0

    @property
    def n_patches(self) -> int:
        """Number of kept patches."""
        return len(self.patches)


def target_mask(
    image: NDArray[np.generic],
    fan: FanGeometry,
    settings: TargetSettings | None = None,
    *,
    background: TargetBackground | None = None,
) -> NDArray[np.bool_]:
    """``(H, W)`` bool mask of the targets of an FLS image: what stands out of its local background.

    Args:
        image: ``(H, W)`` fan image of shape ``fan.shape``: apex at the bottom centre, range upwards, starboard
            to the right, zeros outside the fan. uint8 (or ``(H, W, 3)`` BGR uint8), or uint16 / float linear
            intensity (any scale, e.g. [0, 1]; not dB), which is scaled to grey levels with its in-fan maximum
            at 255 (``fls3d.features.target_input``). A black border drawn inside the fan's edges is found and
            never marked (its zeros would otherwise make the lit beams beside it stand out).
        fan: its fan geometry (range bins = ``fan.height``, beams = ``fan.n_beams`` set the resolution cell).
        settings: detector settings (defaults: :class:`TargetSettings`).
        background: optional background pooled over several pings of the same recording
            (:func:`ping_background`); without it each image is its own background.

    Returns:
        ``(H, W)`` bool, True on target pixels inside the fan; all False when nothing stands out. A refused
        frame (see :func:`detect_targets`) gives an empty mask.
    """
    mask, _ = detect_targets(image, fan, settings, background=background)
    return mask


def detect_targets(
    image: NDArray[np.generic],
    fan: FanGeometry,
    settings: TargetSettings | None = None,
    *,
    background: TargetBackground | None = None,
) -> tuple[NDArray[np.bool_], TargetReport]:
    """:func:`target_mask` and the :class:`TargetReport` saying why the frame was kept or refused.

    Arguments as :func:`target_mask`. A refused frame returns an all-False mask.
    """
    settings = settings or TargetSettings()
    if not isinstance(settings, TargetSettings):
        raise FeatureError(f"target settings must be TargetSettings, got {type(settings).__name__}")
    grey = as_intensity(image, fan)
    if grey.shape != fan.shape:
        raise FeatureError(f"FLS image has shape {grey.shape}, but the fan geometry says {fan.shape}")
    grids = _grids(fan, settings.range_step)
    cells = _in_cells(settings)
    smoothed, blank = _smoothed_input(grey, fan, grids, settings)
    level = _level(smoothed, grids.valid)
    empty = np.zeros(fan.shape, dtype=bool)
    if level <= 0:
        return empty, TargetReport(kept=False, reason="blank image: the fan holds no echo")
    if background is not None:
        if background.profile.shape != (fan.height, settings.n_sectors):
            raise FeatureError(
                f"ping background has shape {background.profile.shape}, expected ({fan.height}, "
                f"{settings.n_sectors}) for this fan and these settings"
            )
        expected = _expand_sectors(_merge_bins(background.profile, settings.range_step), fan.n_beams) * level
    else:
        expected = _estimate_background(smoothed, fan, settings, cells, level=level)
    contrast = smoothed / np.maximum(expected, 1e-6)
    sigma = _ring_sigma(contrast, cells)
    score = (contrast - 1.0) / sigma[:, None]
    score[~grids.valid] = 0.0
    if blank is not None:
        score[blank[1]] = 0.0
    polar, patches, candidates = _patches(score, contrast, grids, fan, cells)
    noise = float(np.median(sigma))
    if not patches:
        reason = (
            "refused: nothing stands out of the background"
            if candidates == 0
            else f"refused: {candidates} candidate patch(es), none of {settings.min_area_cells} cells "
            f"and contrast {settings.min_contrast:g}"
        )
        return empty, TargetReport(kept=False, reason=reason, candidates=candidates, background_grey=level, noise=noise)
    # one flat gather (np.take) instead of a two-index fancy lookup: the same cells, a quarter of the time
    mask = np.take(polar.reshape(-1), grids.fan_flat) & grids.fan_inside
    if blank is not None:
        mask &= ~blank[0]
    total = sum(patch.area_cells for patch in patches)
    largest_share = patches[0].area_cells / total
    mean_contrast = sum(patch.contrast * patch.area_cells for patch in patches) / total
    share = float(np.count_nonzero(mask)) / max(1, grids.fan_pixels)
    scattered = len(patches) > settings.max_scattered_patches and largest_share < settings.min_patch_share
    if scattered:
        reason = (
            f"refused: {len(patches)} scattered patches, the largest only {largest_share:.0%} of the mask "
            f"(contrast {mean_contrast:.2f})"
        )
    else:
        reason = (
            f"kept: {len(patches)} patch(es), largest {largest_share:.0%} of the mask, contrast {mean_contrast:.2f}, "
            f"{share:.1%} of the fan"
        )
    return empty if scattered else mask, TargetReport(
        kept=not scattered,
        reason=reason,
        patches=tuple(patches),
        largest_share=largest_share,
        contrast=mean_contrast,
        candidates=candidates,
        background_grey=level,
        noise=noise,
        mask_share=share,
    )


def ping_background(
    images: Iterable[NDArray[np.generic]], fan: FanGeometry, settings: TargetSettings | None = None
) -> TargetBackground:
    """Pool the ring x sector background of several pings of one recording.

    Each ping's background is estimated as in :func:`target_mask` (censoring what stands out), divided by the
    ping's median level, and the median over the pings is kept: a target that moves across the fan from ping to
    ping leaves it, while the static seabed band and the beam pattern stay. The background is per ring and
    sector, never per pixel, so a target that does not move (a still sonar) is not absorbed into it.

    Args:
        images: fan images of shape ``fan.shape`` (pixel types as :func:`target_mask`), at least one.
        fan: their fan geometry.
        settings: detector settings (the same as those the background will be used with).

    Returns:
        The pooled :class:`TargetBackground`.
    """
    settings = settings or TargetSettings()
    grids = _grids(fan, settings.range_step)
    cells = _in_cells(settings)
    profiles: list[NDArray[np.float64]] = []
    for number, image in enumerate(images):
        if np.asarray(image).shape[:2] != fan.shape:
            shape = np.asarray(image).shape
            raise FeatureError(f"FLS image {number} has shape {shape}, but the fan geometry says {fan.shape}")
        try:
            grey = as_intensity(image, fan)
        except FeatureError as error:
            raise FeatureError(f"FLS image {number}: {error}") from error
        smoothed, _ = _smoothed_input(grey, fan, grids, settings)
        level = _level(smoothed, grids.valid)
        if level <= 0:
            continue
        expected = _estimate_background(smoothed, fan, settings, cells, level=level)
        profiles.append(_sector_medians(expected / level, settings.n_sectors))
    if not profiles:
        raise FeatureError("a ping background needs at least one FLS image with echoes")
    profile = np.median(np.stack(profiles), axis=0)
    if settings.range_step > 1:  # the profile is per full-resolution bin: each merged cell's value for its bins
        profile = np.repeat(profile, settings.range_step, axis=0)[: fan.height]
    return TargetBackground(profile=profile, n_pings=len(profiles))


@dataclass(frozen=True)
class _Grids:
    polar_map_u: NDArray[np.float32]
    polar_map_v: NDArray[np.float32]
    valid: NDArray[np.bool_]
    range_m: NDArray[np.float64]
    azimuth: NDArray[np.float64]
    fan_rows: NDArray[np.intp]
    fan_cols: NDArray[np.intp]
    fan_flat: NDArray[np.intp]
    fan_inside: NDArray[np.bool_]
    fan_pixels: int
    pixels_per_cell: NDArray[np.float64]
    step: int = 1


@lru_cache(maxsize=8)
def _grids(fan: FanGeometry, step: int = 1) -> _Grids:
    """The polar grids of ``fan``: the resampling maps at full resolution (one bin a displayed pixel of range),
    everything else (``valid``, ``range_m``, the fan pixels' cells) on cells of ``step`` merged bins."""
    bins = fan.height
    bin_m = fan.range_max / bins
    range_m = (np.arange(bins, dtype=np.float64) + 0.5) * bin_m
    azimuth = fan.beam_azimuths()
    u, v = fan.polar_to_pixel(range_m[:, None], azimuth[None, :])
    cells = -(-bins // step)
    # a merged cell's range: the mean of its bins' (the last cell may hold fewer bins)
    cell_range = _merge_bins(range_m[:, None], step)[:, 0]
    valid = (cell_range >= fan.range_min)[:, None] & np.ones((1, fan.n_beams), dtype=bool)
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    fan_rows = np.clip(np.floor(r / bin_m), 0, bins - 1).astype(np.intp) // step
    beam_width = fan.hfov / fan.n_beams
    fan_cols = np.clip(np.floor((a + fan.half_fov) / beam_width), 0, fan.n_beams - 1).astype(np.intp)
    inside = fan.fan_mask
    # Fan pixels per polar cell, to report areas in pixels too (a cell near the apex covers a fraction of one).
    per_cell = np.zeros((cells, fan.n_beams))
    np.add.at(per_cell, (fan_rows[inside], fan_cols[inside]), 1.0)
    return _Grids(
        polar_map_u=(u - 0.5).astype(np.float32),
        polar_map_v=(v - 0.5).astype(np.float32),
        valid=valid,
        range_m=cell_range,
        azimuth=azimuth,
        fan_rows=fan_rows,
        fan_cols=fan_cols,
        fan_flat=fan_rows * fan.n_beams + fan_cols,
        fan_inside=inside,
        fan_pixels=int(np.count_nonzero(inside)),
        pixels_per_cell=per_cell,
        step=step,
    )


def _estimate_background(
    smoothed: NDArray[np.float64], fan: FanGeometry, settings: TargetSettings, cells: TargetSettings, *, level: float
) -> NDArray[np.float64]:
    """:func:`_background` of ``smoothed`` (on ``range_step`` merged bins, with ``cells`` its settings in them),
    estimated on ``background_step`` merged bins and repeated over them where only the background is merged."""
    step = settings.background_step if settings.range_step == 1 else 1
    if step == 1:
        return _background(smoothed, _grids(fan, settings.range_step), cells, level=level)
    merged = _in_cells(settings, step)
    coarse = _background(_merge_bins(smoothed, step), _grids(fan, step), merged, level=level)
    return np.repeat(coarse, step, axis=0)[: smoothed.shape[0]]


def _in_cells(settings: TargetSettings, step: int | None = None) -> TargetSettings:
    """``settings`` with its range-sized fields in cells of ``step`` (default ``range_step``) merged bins
    (itself at step 1)."""
    step = settings.range_step if step is None else step
    if step == 1:
        return settings
    return dataclasses.replace(
        settings,
        ring_cells=max(1, round(settings.ring_cells / step)),
        close_cells=(max(1, round(settings.close_cells[0] / step)), settings.close_cells[1]),
        min_area_cells=max(1, math.ceil(settings.min_area_cells / step)),
    )


def _merge_bins(values: NDArray[np.float64], step: int) -> NDArray[np.float64]:
    """``(ceil(n / step), m)`` means of each ``step`` consecutive rows of ``(n, m)`` values (the last cell the mean
    of the rows left); ``values`` itself when ``step`` is 1."""
    if step <= 1:
        return values
    bins = values.shape[0]
    whole = bins - bins % step
    merged = values[:whole].reshape(whole // step, step, values.shape[1]).mean(axis=1)
    if whole < bins:
        merged = np.concatenate([merged, values[whole:].mean(axis=0, keepdims=True)])
    return np.asarray(merged, dtype=np.float64)


def _smoothed_polar(
    grey: NDArray[np.uint8] | NDArray[np.float32], grids: _Grids, settings: TargetSettings
) -> NDArray[np.float64]:
    polar = cv2.remap(
        grey.astype(np.float32),
        grids.polar_map_u,
        grids.polar_map_v,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    rows, beams = settings.smooth_cells
    smoothed = cv2.blur(polar, (beams, rows), borderType=cv2.BORDER_REFLECT)
    return _merge_bins(np.asarray(smoothed, dtype=np.float64), grids.step)


def _smoothed_input(
    grey: NDArray[np.uint8] | NDArray[np.float32], fan: FanGeometry, grids: _Grids, settings: TargetSettings
) -> tuple[NDArray[np.float64], tuple[NDArray[np.bool_], NDArray[np.bool_]] | None]:
    """The smoothed polar image and, where the fan has a black border (``target_input.blank_border``), the border
    as ``(fan pixels, polar cells)``; without a border exactly :func:`_smoothed_polar`."""
    blank_px = blank_border(grey, fan, near_field_fraction=settings.near_field_fraction)
    if blank_px is None:
        return _smoothed_polar(grey, grids, settings), None
    maps = (grids.polar_map_u, grids.polar_map_v)
    polar = cv2.remap(grey.astype(np.float32), *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # every cell the border's zeros reach through the interpolation
    reach = cv2.remap(blank_px.astype(np.float32), *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    blank_cells = np.asarray(reach > 0, dtype=bool)
    filled = mirror_fill(np.asarray(polar, dtype=np.float32), blank_cells)
    rows, beams = settings.smooth_cells
    smoothed = cv2.blur(filled, (beams, rows), borderType=cv2.BORDER_REFLECT)
    merged_blank = _merge_bins(blank_cells.astype(np.float64), grids.step) > 0
    return _merge_bins(np.asarray(smoothed, dtype=np.float64), grids.step), (blank_px, merged_blank)


def _level(smoothed: NDArray[np.float64], valid: NDArray[np.bool_]) -> float:
    # Every other bin and beam: the box average has already correlated neighbours, and it halves the cost.
    return float(np.median(smoothed[::2, ::2][valid[::2, ::2]]))


def _background(
    smoothed: NDArray[np.float64], grids: _Grids, settings: TargetSettings, *, level: float
) -> NDArray[np.float64]:
    """Expected smoothed intensity of every polar cell: separable first pass, then censored ring x sector.

    ``level`` is :func:`_level` of ``smoothed`` (the caller has it already).
    """
    level = max(level, 1e-6)
    near = round(settings.near_field_fraction * smoothed.shape[0])
    # Beam profile over range (beam pattern fall-off; the near field's streaks left out), then ring profile
    # over azimuth (seabed band).
    # the median of each beam over range, on a contiguous copy of the transposed rows (the same values; a median
    # along the strided axis 0 is slower)
    structure = settings.background == "structure"
    by_beam = np.ascontiguousarray((smoothed[near::2] if near < smoothed.shape[0] else smoothed).T)
    beams = _uncovered_level(by_beam) if structure else _row_median(by_beam)
    beams = np.maximum(beams / max(float(np.median(beams)), 1e-6), 1e-3)
    ratio = smoothed / beams[None, :]
    if structure:
        # The darkest sector's level: a wall or hull seen at an angle lies at a different range in each sector
        # and fills most of the rings beyond its face, so the median over the ring is the wall itself; some
        # sector still shows each ring's background.
        rings = np.maximum(np.min(_sector_medians(ratio, settings.n_sectors), axis=1), 1e-6 * level)
    else:
        rings = np.maximum(_row_median(ratio), 1e-6 * level)
    contrast = ratio / rings[:, None]
    sigma = _ring_sigma(contrast, settings)
    # Censor what stands out (and its surroundings): those cells take the first-pass background before the
    # ring x sector medians, so a target cannot lift the background under itself.
    standing = ((contrast - 1.0) / sigma[:, None]) > settings.grow_sigma
    standing = cv2.dilate(standing.view(np.uint8), np.ones((max(1, round(5 / grids.step)) | 1, 5), np.uint8)).astype(
        bool
    )
    censored = np.where(standing, rings[:, None], ratio)
    sectors = _ring_smooth(_sector_medians(censored, settings.n_sectors), settings.ring_cells)
    return np.maximum(_expand_sectors(sectors, smoothed.shape[1]) * beams[None, :], 1e-6)


def _uncovered_level(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(n,)`` background level of each row of ``(n, m)`` positive values, robust to a bright structure covering
    up to about 70 % of the row.

    The median of a row is the background as long as a structure covers less than half of it. A wall or hull
    seen at an angle covers more than half of the rings beyond its face, and the whole of a sector's rings: its
    echo then becomes the median and is suppressed as if it were the seabed band. A structure only ever adds
    echo, so the dark side of the row still holds the background: its location is estimated from the 10th and
    30th percentiles of the log intensity (log speckle is close to symmetric), ``q30 + 0.524 (q30 - q10) /
    0.757`` for a normal distribution. That estimate replaces the median only where it lies clearly below it
    (``_COVERED_LOG``): an uncovered row, or the seabed band (which covers every beam of its rings alike, so its
    dark side is as bright as its median), keeps its median.
    """
    logs = np.log(np.maximum(values, 1e-6))
    q10, q30, q50 = np.percentile(logs, (10.0, 30.0, 50.0), axis=1)
    dark = q30 + (_Z50 - _Z30) * (q30 - q10) / (_Z30 - _Z10)
    level: NDArray[np.float64] = np.exp(np.where(dark < q50 - _COVERED_LOG, dark, q50))
    return level


def _row_median(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.median(values, axis=1)`` of a ``(n, m)`` finite array, to the bit, in about a quarter of its time.

    ``np.median`` along an axis partitions every row around both middle positions of an even row; one partition
    around the upper middle ``m // 2`` leaves the lower middle as the largest value before it, and the mean of
    the two is the same ``(a + b) / 2`` (tests/features/test_targets_speed.py). Rows hold no NaN here (the
    detector's ratios are of finite values over positive floors), so ``np.median``'s NaN rule does not arise.
    """
    width = values.shape[1]
    half = width // 2
    part = np.partition(values, half, axis=1)
    upper: NDArray[np.float64] = part[:, half]
    if width % 2:
        return upper
    median: NDArray[np.float64] = (np.max(part[:, :half], axis=1) + upper) / 2
    return median


def _sector_medians(values: NDArray[np.float64], n_sectors: int) -> NDArray[np.float64]:
    """``(n_bins, n_sectors)`` median of each range bin within each azimuth sector."""
    bins, beams = values.shape
    edges = np.linspace(0, beams, n_sectors + 1).round().astype(int)
    result = np.empty((bins, n_sectors))
    for sector in range(n_sectors):
        result[:, sector] = _row_median(values[:, edges[sector] : edges[sector + 1]])
    return result


def _ring_smooth(profile: NDArray[np.float64], ring_cells: int) -> NDArray[np.float64]:
    """Median of each sector's profile over ``ring_cells`` range bins (a ring), so a target does not bend it."""
    if ring_cells <= 1:
        return profile
    size = ring_cells | 1
    return np.asarray(median_filter(profile, size=(size, 1), mode="nearest"), dtype=np.float64)


def _expand_sectors(profile: NDArray[np.float64], n_beams: int) -> NDArray[np.float64]:
    """Linear interpolation of ``(n_bins, n_sectors)`` sector values to every beam (sector centres as knots)."""
    n_sectors = profile.shape[1]
    if n_sectors == 1:
        return np.repeat(profile, n_beams, axis=1)
    centres = (np.arange(n_sectors) + 0.5) * n_beams / n_sectors
    beam = np.arange(n_beams) + 0.5
    position = np.clip(np.interp(beam, centres, np.arange(n_sectors)), 0, n_sectors - 1)
    low = np.floor(position).astype(int)
    high = np.minimum(low + 1, n_sectors - 1)
    weight = position - low
    # the same products and sum as ``profile[:, low] * (1 - weight) + profile[:, high] * weight``, in place
    expanded: NDArray[np.float64] = np.take(profile, low, axis=1)
    expanded *= 1 - weight
    upper = np.take(profile, high, axis=1)
    upper *= weight
    expanded += upper
    return expanded


def _ring_sigma(contrast: NDArray[np.float64], settings: TargetSettings) -> NDArray[np.float64]:
    """Robust spread of the contrast in each ring (pooled over ``ring_cells`` bins), at least ``_MIN_SIGMA``."""
    deviation = contrast - 1.0
    np.abs(deviation, out=deviation)
    per_bin = _MAD_TO_SIGMA * _row_median(deviation)
    # A structure covering much of a ring inflates its MAD, and the structure's own score with it; the spread of
    # the ring's dark side (log 10th to 30th percentile) is untouched by it. Where the MAD exceeds that spread
    # by more than ``_COVERED_SPREAD`` (on the blocks and mixed scenes' realistic rings it never does), the
    # capped value is used.
    if settings.background == "structure":
        q10, q30 = np.percentile(np.log(np.maximum(contrast, 1e-6)), (10.0, 30.0), axis=1)
        per_bin = np.minimum(per_bin, _COVERED_SPREAD * (q30 - q10) / (_Z30 - _Z10))
    pooled = _ring_smooth(per_bin[:, None], settings.ring_cells)[:, 0]
    sigma: NDArray[np.float64] = np.maximum(pooled, _MIN_SIGMA)
    return sigma


def _patches(
    score: NDArray[np.float64],
    contrast: NDArray[np.float64],
    grids: _Grids,
    fan: FanGeometry,
    settings: TargetSettings,
) -> tuple[NDArray[np.bool_], list[TargetPatch], int]:
    near = round(settings.near_field_fraction * score.shape[0])
    grow = score > settings.grow_sigma
    grow[:near] = False
    seed = (score > settings.seed_sigma) & grow
    rows, beams = settings.close_cells
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (beams, rows)) if rows > 1 or beams > 1 else None
    grown: NDArray[np.uint8] = grow.view(np.uint8)
    if kernel is not None:
        grown = np.asarray(cv2.morphologyEx(grown, cv2.MORPH_CLOSE, kernel), dtype=np.uint8)
    grown[:near] = 0
    count, found, stats, _ = cv2.connectedComponentsWithStats(np.ascontiguousarray(grown), connectivity=8)
    labels: NDArray[np.int32] = np.asarray(found, dtype=np.int32)  # OpenCV's labels as they come (no int64 copy)
    if count <= 1:
        return np.zeros(score.shape, dtype=bool), [], 0
    seeded = np.zeros(count, dtype=bool)
    seeded[np.unique(labels[seed])] = True
    seeded[0] = False
    candidates = int(seeded.sum())
    areas = stats[:, cv2.CC_STAT_AREA]
    # each patch's contrast sum over its own cells only, in the same (row-major) order as over the whole grid, so
    # the same sums; the background's label 0 is left out (its sum is never read)
    flat = labels.reshape(-1)
    labelled = np.flatnonzero(flat)
    contrast_sum = np.bincount(flat[labelled], weights=contrast.reshape(-1)[labelled], minlength=count)
    mean_contrast = contrast_sum / np.maximum(areas, 1)
    kept = seeded & (areas >= settings.min_area_cells) & (mean_contrast >= settings.min_contrast)
    kept[0] = False
    if settings.min_relative_area > 0 and kept.any():
        kept &= areas >= settings.min_relative_area * areas[kept].max()
    polar = np.zeros(score.shape, dtype=bool)  # the kept patches' cells, drawn per patch in its box below
    patches: list[TargetPatch] = []
    for label in np.flatnonzero(kept):
        top, left = stats[label, cv2.CC_STAT_TOP], stats[label, cv2.CC_STAT_LEFT]
        box = (
            slice(top, top + stats[label, cv2.CC_STAT_HEIGHT]),
            slice(left, left + stats[label, cv2.CC_STAT_WIDTH]),
        )
        inside = labels[box] == label
        polar[box] |= inside
        local_rows, local_cols = np.nonzero(inside)
        where_rows, where_cols = local_rows + top, local_cols + left
        peak = float(score[box][inside].max())  # per kept patch, not np.maximum.at over every cell
        patches.append(
            TargetPatch(
                area_cells=int(areas[label]) * grids.step,
                area_px=round(float(grids.pixels_per_cell[where_rows, where_cols].sum())),
                contrast=float(mean_contrast[label]),
                peak_sigma=peak,
                # np.median's value to the bit (_row_median), without its per-call overhead (~60 us, 2 a patch)
                range_m=float(_row_median(grids.range_m[where_rows][None, :])[0]),
                azimuth=float(_row_median(grids.azimuth[where_cols][None, :])[0]),
            )
        )
    patches.sort(key=lambda patch: -patch.area_cells)
    return polar, patches, candidates
