"""Image and cloud statistics that compare a world with real sonar data (issue 10's two tables).

The same functions measure the simulator in ``tests/sim/test_sim_realism.py``, in
``benchmarks/realism_simulate.py`` and on the real Water Linked recording, so the figures in
``docs/design/sim.md`` and the test bands come from one code path. Definitions (pixels are fan-image pixels,
grey levels 0-255; "background" is the fan minus the object mask):

FLS (:func:`fls_statistics`, per image, then :func:`combine_fls` over images):
    ``object_ratio`` mean object grey / mean background grey; ``object_saturated`` share of object pixels at 255;
    ``object_above_p995`` share of object pixels above the background's 99.5th percentile; ``quantiles`` grey
    levels at 5 / 50 / 95 / 99.5 % of the fan; ``zero_share`` share of fan pixels at 0; ``speckle_contrast``
    median of the 7 x 7 local std / mean over background pixels whose window is background only;
    ``correlation_px`` (range, azimuth) lag at which the background's autocorrelation (after removing the
    21 x 21 local mean) falls to 0.5, measured
    vertically and horizontally in the central +-30 deg sector (where range runs along the image's columns),
    and ``correlation_tail`` its mean value at 4-6 px lags (beyond the grain: a long-tailed texture keeps it
    above ~0.05, plain speckle near 0);
    ``profile_peak_ratio`` peak / median of the background's mean grey per range ring (5-ring smoothing,
    rings beyond the nearest 10 %), ``band_share`` share of the bright non-object pixels (above the fan's
    99.5th percentile) that lie in the rings brighter than the profile's median + half its peak's excess;
    ``edge_centre_ratio`` background mean grey in the outer tenths of the azimuth span / in its central fifth
    (range 20-90 %); ``streak_contrast`` 95th percentile / median of the mean grey per azimuth bin (64 bins)
    in the nearest 10 % of range, divided by the same at 40-50 % of range (> 1 when the near field has radial
    streaks); ``shadow_ratios`` per object patch (8-connected component of the object mask, >= 20 px): mean
    background grey of the pixels behind it (same azimuth span, from its far edge over its range extent, at
    least 10 px) / the background's mean grey of the same rings; ``object_share`` object pixels / fan pixels;
    ``p995_largest`` and ``p995_patches`` the largest 8-connected patch (px) and the number of patches of the
    fan's 99.5th-percentile mask.

3D sonar (:func:`cloud_statistics` over a sequence of clouds, as range images on the sensor's pixel grid):
    ``surface_noise_m`` robust std of the range second difference along rows, divided by sqrt(6), over triples
    whose second difference is below 10 cm (smooth surfaces); ``range_step_m`` the most common non-zero range
    difference (0.2-3 mm, 10 um bins) between horizontal neighbours; ``neighbour_jump`` share of valid
    horizontal neighbour pairs differing by more than 0.5 m; ``frame_jump`` / ``frame_jump_smooth`` share of
    pixels valid in consecutive clouds whose range changes by more than 0.3 m (all / those whose 3 x 3
    neighbourhood in the earlier cloud is valid and within 5 cm of them); ``isolated`` share of valid pixels
    more than 0.3 m off the median of their valid 5 x 5 neighbours (the pixel itself left out),
    ``isolated_far`` share of those beyond 75 % of the cloud's 99th-percentile range.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from fls3d.data import Cloud, Sonar3DInfo
from fls3d.geometry import FanGeometry
from fls3d.sim.errors import SimulationError
from fls3d.sim.sonar3d import point_pixels

__all__ = [
    "CloudStatistics",
    "FlsStatistics",
    "cloud_statistics",
    "combine_fls",
    "fls_statistics",
    "range_images",
]


@dataclass(frozen=True)
class FlsStatistics:
    """FLS image statistics (see the module docstring for each definition)."""

    object_ratio: float
    object_saturated: float
    object_above_p995: float
    quantiles: tuple[float, float, float, float]
    zero_share: float
    speckle_contrast: float
    correlation_px: tuple[float, float]
    correlation_tail: float
    profile_peak_ratio: float
    band_share: float
    edge_centre_ratio: float
    streak_contrast: float
    shadow_ratios: tuple[float, ...]
    object_share: float
    p995_largest: float
    p995_patches: float

    @property
    def shadow_median(self) -> float:
        """Median shadow ratio over the object patches (NaN without any)."""
        return float(np.median(self.shadow_ratios)) if self.shadow_ratios else float("nan")

    @property
    def shadow_below_06(self) -> float:
        """Share of object patches whose shadow ratio is below 0.6 (NaN without any)."""
        return float(np.mean(np.asarray(self.shadow_ratios) < 0.6)) if self.shadow_ratios else float("nan")


@dataclass(frozen=True)
class CloudStatistics:
    """3D-sonar statistics (see the module docstring for each definition)."""

    surface_noise_m: float
    range_step_m: float
    neighbour_jump: float
    frame_jump: float
    frame_jump_smooth: float
    isolated: float
    isolated_far: float


def _check_image(image: NDArray[np.uint8], fan: FanGeometry, mask: NDArray[np.bool_] | None) -> None:
    if image.shape != fan.shape or image.dtype != np.uint8:
        raise SimulationError(f"image must be a {fan.shape} uint8 fan image, got {image.shape} {image.dtype}")
    if mask is not None and mask.shape != fan.shape:
        raise SimulationError(f"object mask must be {fan.shape}, got {mask.shape}")


def fls_statistics(
    image: NDArray[np.uint8], fan: FanGeometry, object_mask: NDArray[np.bool_] | None = None
) -> FlsStatistics:
    """Statistics of one fan image (``(H, W)`` uint8) with its object mask (``(H, W)`` bool; ``None``: none)."""
    _check_image(image, fan, object_mask)
    inside = fan.fan_mask
    objects = np.zeros(fan.shape, dtype=bool) if object_mask is None else (object_mask & inside)
    background = inside & ~objects
    grey = image.astype(np.float64)
    fan_values = grey[inside]
    bg_values = grey[background]
    obj_values = grey[objects]
    bg_p995 = float(np.percentile(bg_values, 99.5))
    bg_mean = float(bg_values.mean())
    v, u = np.mgrid[0 : fan.height, 0 : fan.w]
    range_m, azimuth = fan.pixel_to_polar(u + 0.5, v + 0.5)
    ring = np.clip((range_m / fan.range_max * fan.height).astype(np.intp), 0, fan.height - 1)
    profile = _ring_profile(grey, background, ring, fan.height)

    fan_p995 = float(np.percentile(fan_values, 99.5))
    bright = inside & (grey > fan_p995)
    labels, count = ndimage.label(bright, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.reshape(-1))[1:] if count else np.zeros(1)

    near = ring < 0.1 * fan.height
    valid_rings = np.arange(fan.height) >= 0.1 * fan.height
    usable = valid_rings & np.isfinite(profile)
    peak = float(np.nanmax(profile[usable]))
    median = float(np.nanmedian(profile[usable]))
    band_rings = usable & (profile > median + 0.5 * (peak - median))
    bright_bg = bright & ~objects
    band_share = float(band_rings[ring[bright_bg]].mean()) if np.any(bright_bg) else float("nan")

    half = fan.half_fov
    mid_range = (range_m > 0.2 * fan.range_max) & (range_m < 0.9 * fan.range_max) & background
    edge = mid_range & (np.abs(azimuth) > 0.8 * half)
    centre = mid_range & (np.abs(azimuth) < 0.2 * half)
    mid_ring = (ring >= 0.4 * fan.height) & (ring < 0.5 * fan.height)
    return FlsStatistics(
        object_ratio=float(obj_values.mean() / bg_mean) if obj_values.size else float("nan"),
        object_saturated=float(np.mean(obj_values >= 255)) if obj_values.size else float("nan"),
        object_above_p995=float(np.mean(obj_values > bg_p995)) if obj_values.size else float("nan"),
        quantiles=tuple(float(q) for q in np.percentile(fan_values, [5, 50, 95, 99.5])),  # type: ignore[arg-type]
        zero_share=float(np.mean(fan_values == 0)),
        speckle_contrast=_speckle_contrast(grey, background),
        correlation_px=_correlation(grey, background & (np.abs(azimuth) < np.radians(30.0)) & ~near),
        correlation_tail=_correlation_tail(grey, background & (np.abs(azimuth) < np.radians(30.0)) & ~near),
        profile_peak_ratio=peak / median,
        band_share=band_share,
        edge_centre_ratio=float(grey[edge].mean() / grey[centre].mean()),
        streak_contrast=_azimuth_contrast(grey, near & inside & (ring > 2), azimuth, half)
        / _azimuth_contrast(grey, mid_ring & background, azimuth, half),
        shadow_ratios=_shadow_ratios(grey, objects, background, ring, azimuth, profile, fan),
        object_share=float(objects.sum() / inside.sum()),
        p995_largest=float(sizes.max()) if count else 0.0,
        p995_patches=float(count),
    )


def combine_fls(stats: Sequence[FlsStatistics]) -> FlsStatistics:
    """Average the per-image statistics (means of each figure; the shadow ratios are pooled)."""
    if not stats:
        raise SimulationError("combine_fls needs at least one FlsStatistics")

    def mean(name: str) -> float:
        return float(np.nanmean([getattr(s, name) for s in stats]))

    return FlsStatistics(
        object_ratio=mean("object_ratio"),
        object_saturated=mean("object_saturated"),
        object_above_p995=mean("object_above_p995"),
        quantiles=tuple(float(q) for q in np.mean([s.quantiles for s in stats], axis=0)),  # type: ignore[arg-type]
        zero_share=mean("zero_share"),
        speckle_contrast=mean("speckle_contrast"),
        correlation_px=tuple(float(c) for c in np.mean([s.correlation_px for s in stats], axis=0)),  # type: ignore[arg-type]
        correlation_tail=mean("correlation_tail"),
        profile_peak_ratio=mean("profile_peak_ratio"),
        band_share=mean("band_share"),
        edge_centre_ratio=mean("edge_centre_ratio"),
        streak_contrast=mean("streak_contrast"),
        shadow_ratios=tuple(r for s in stats for r in s.shadow_ratios),
        object_share=mean("object_share"),
        p995_largest=mean("p995_largest"),
        p995_patches=mean("p995_patches"),
    )


def _ring_profile(
    grey: NDArray[np.float64], where: NDArray[np.bool_], ring: NDArray[np.intp], n_rings: int
) -> NDArray[np.float64]:
    sums = np.bincount(ring[where], weights=grey[where], minlength=n_rings)
    counts = np.bincount(ring[where], minlength=n_rings).astype(np.float64)
    kernel = np.ones(5)
    smooth_sums = np.convolve(sums, kernel, mode="same")
    smooth_counts = np.convolve(counts, kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        profile: NDArray[np.float64] = np.where(smooth_counts > 20, smooth_sums / smooth_counts, np.nan)
    return profile


def _speckle_contrast(grey: NDArray[np.float64], background: NDArray[np.bool_]) -> float:
    image = grey.astype(np.float32)
    mean = cv2.boxFilter(image, -1, (7, 7), normalize=True, borderType=cv2.BORDER_CONSTANT)
    square = cv2.boxFilter(image * image, -1, (7, 7), normalize=True, borderType=cv2.BORDER_CONSTANT)
    full = cv2.erode(background.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    full &= mean > 1.0
    std = np.sqrt(np.maximum(square - mean * mean, 0.0))
    return float(np.median(std[full] / mean[full])) if np.any(full) else float("nan")


def _acf(grey: NDArray[np.float64], where: NDArray[np.bool_], max_lag: int) -> tuple[NDArray[np.float64], ...]:
    """Normalised autocorrelation of ``grey`` over ``where`` along rows (vertical lags) and columns, after
    removing the 21 x 21 local mean (the range profile and the objects' surroundings are not speckle)."""
    weight = where.astype(np.float64)
    local_sum = cv2.boxFilter((grey * weight).astype(np.float32), -1, (21, 21), normalize=False)
    local_count = cv2.boxFilter(weight.astype(np.float32), -1, (21, 21), normalize=False)
    local_mean = local_sum / np.maximum(local_count, 1.0)
    values = np.where(where, grey - local_mean, 0.0)
    variance = float(np.sum(values * values) / max(weight.sum(), 1.0))
    result = []
    for axis in (0, 1):
        acf = np.ones(max_lag + 1)
        for lag in range(1, max_lag + 1):
            a = np.take(values, np.arange(values.shape[axis] - lag), axis=axis)
            b = np.take(values, np.arange(lag, values.shape[axis]), axis=axis)
            wa = np.take(weight, np.arange(values.shape[axis] - lag), axis=axis)
            wb = np.take(weight, np.arange(lag, values.shape[axis]), axis=axis)
            pairs = float(np.sum(wa * wb))
            acf[lag] = float(np.sum(a * b)) / max(pairs, 1.0) / max(variance, 1e-12)
        result.append(acf)
    return tuple(result)


def _half_length(acf: NDArray[np.float64]) -> float:
    below = np.flatnonzero(acf < 0.5)
    if below.size == 0:
        return float(acf.size)
    k = int(below[0])
    return float(k - 1 + (acf[k - 1] - 0.5) / (acf[k - 1] - acf[k]))


def _correlation(grey: NDArray[np.float64], where: NDArray[np.bool_]) -> tuple[float, float]:
    vertical, horizontal = _acf(grey, where, 6)
    return _half_length(vertical), _half_length(horizontal)


def _correlation_tail(grey: NDArray[np.float64], where: NDArray[np.bool_]) -> float:
    vertical, horizontal = _acf(grey, where, 6)
    return float(np.mean(np.concatenate([vertical[4:7], horizontal[4:7]])))


def _azimuth_contrast(
    grey: NDArray[np.float64], where: NDArray[np.bool_], azimuth: NDArray[np.float64], half: float
) -> float:
    bins = np.clip(((azimuth[where] + half) / (2 * half) * 64).astype(np.intp), 0, 63)
    sums = np.bincount(bins, weights=grey[where], minlength=64)
    counts = np.bincount(bins, minlength=64)
    profile = sums[counts > 0] / counts[counts > 0]
    if profile.size == 0 or np.median(profile) <= 0:
        return float("nan")
    return float(np.percentile(profile, 95) / np.median(profile))


def _shadow_ratios(
    grey: NDArray[np.float64],
    objects: NDArray[np.bool_],
    background: NDArray[np.bool_],
    ring: NDArray[np.intp],
    azimuth: NDArray[np.float64],
    profile: NDArray[np.float64],
    fan: FanGeometry,
) -> tuple[float, ...]:
    labels, _ = ndimage.label(objects, structure=np.ones((3, 3)))
    ratios = []
    for index, box in enumerate(ndimage.find_objects(labels), start=1):
        if box is None:
            continue
        patch = labels[box] == index
        if patch.sum() < 20:
            continue
        rings = ring[box][patch]
        angles = azimuth[box][patch]
        near, far = int(rings.min()), int(rings.max())
        length = max(far - near, 10)
        behind = (
            background & (ring > far) & (ring <= far + length) & (azimuth >= angles.min()) & (azimuth <= angles.max())
        )
        if behind.sum() < 10:
            continue
        expected = profile[ring[behind]]
        ok = np.isfinite(expected) & (expected > 0)
        if ok.sum() < 10:
            continue
        ratios.append(float(grey[behind][ok].mean() / expected[ok].mean()))
    return tuple(ratios)


# --- 3D sonar -------------------------------------------------------------------------------------------


def range_images(clouds: Sequence[Cloud], info: Sonar3DInfo) -> NDArray[np.float64]:
    """``(T, height, width)`` range images (NaN where a pixel has no point; the nearest point wins)."""
    images = np.full((len(clouds), info.height, info.width), np.nan)
    for t, cloud in enumerate(clouds):
        points = np.asarray(cloud.points, dtype=np.float64)
        if points.size == 0:
            continue
        rows, cols, inside = point_pixels(points, info)
        distance = np.linalg.norm(points, axis=1)
        order = np.argsort(-distance[inside])  # nearest written last, so it wins
        image = images[t]
        image[rows[inside][order], cols[inside][order]] = distance[inside][order]
    return images


def _nan_median_5x5(image: NDArray[np.float64]) -> NDArray[np.float64]:
    """Median of the valid (finite) values of each pixel's 5 x 5 neighbours (the pixel itself left out)."""
    padded = np.pad(image, 2, constant_values=np.nan)
    height, width = image.shape
    stack = np.stack([padded[r : r + height, c : c + width] for r in range(5) for c in range(5) if (r, c) != (2, 2)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods give NaN, as intended
        median: NDArray[np.float64] = np.nanmedian(stack, axis=0)
    return median


def cloud_statistics(clouds: Sequence[Cloud], info: Sonar3DInfo) -> CloudStatistics:
    """Statistics of a sequence of clouds (at least two, in acquisition order) on the sensor's pixel grid."""
    if len(clouds) < 2:
        raise SimulationError(f"cloud statistics need at least 2 clouds, got {len(clouds)}")
    images = range_images(clouds, info)

    left, centre, right = images[:, :, :-2], images[:, :, 1:-1], images[:, :, 2:]
    second = left - 2 * centre + right
    second = second[np.isfinite(second)]
    smooth = second[np.abs(second) < 0.1]
    mad = float(np.median(np.abs(smooth - np.median(smooth)))) if smooth.size else float("nan")
    noise = 1.4826 * mad / np.sqrt(6.0)

    a, b = images[:, :, :-1], images[:, :, 1:]
    pairs = np.isfinite(a) & np.isfinite(b)
    small = np.abs(a - b)[pairs]
    counts, edges = np.histogram(small, bins=280, range=(0.0002, 0.003))
    step = float(0.5 * (edges[np.argmax(counts)] + edges[np.argmax(counts) + 1])) if counts.sum() else float("nan")

    neighbour = float(np.mean(np.abs(a - b)[pairs] > 0.5))

    before, after = images[:-1], images[1:]
    both = np.isfinite(before) & np.isfinite(after)
    jump = np.abs(after - before)
    frame_jump = float(np.mean(jump[both] > 0.3))
    interior = np.zeros_like(both)
    for t in range(before.shape[0]):
        padded = np.pad(before[t], 1, constant_values=np.nan)
        ok = np.ones(before[t].shape, dtype=bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                shifted = padded[1 + dr : 1 + dr + before.shape[1], 1 + dc : 1 + dc + before.shape[2]]
                ok &= np.isfinite(shifted) & (np.abs(shifted - before[t]) < 0.05)
        interior[t] = ok
    smooth_pairs = both & interior
    frame_jump_smooth = float(np.mean(jump[smooth_pairs] > 0.3)) if np.any(smooth_pairs) else float("nan")

    isolated_count = 0
    far_count = 0
    total = 0
    for t in range(images.shape[0]):
        image = images[t]
        median = _nan_median_5x5(image)
        ok = np.isfinite(image) & np.isfinite(median)
        off = ok & (np.abs(image - median) > 0.3)
        total += int(ok.sum())
        isolated_count += int(off.sum())
        if np.any(ok):
            limit = 0.75 * float(np.percentile(image[ok], 99))
            far_count += int(np.sum(off & (image > limit)))
    return CloudStatistics(
        surface_noise_m=float(noise),
        range_step_m=step,
        neighbour_jump=neighbour,
        frame_jump=frame_jump,
        frame_jump_smooth=frame_jump_smooth,
        isolated=isolated_count / max(total, 1),
        isolated_far=far_count / max(isolated_count, 1),
    )
