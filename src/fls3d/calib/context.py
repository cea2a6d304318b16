"""The per-frame context: everything about one (FLS image, cloud) pair that does not depend on theta.

Built once per frame, it holds the FLS mask, its contours and KD-tree, the crop around the targets, the
quantised FLS intensities for mutual information, the selected cloud points, the distance map of the cheap
coarse score and the pixel units of the optimiser. Every loss evaluation then only projects the points, runs
the cloud contour pipeline once on the crop and compares (:mod:`fls3d.calib.losses`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pickle
import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from typing import Generic, TypeVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.calib.errors import CalibrationError
from fls3d.calib.selection import SelectedCloud, select_points
from fls3d.calib.settings import CalibrationSettings
from fls3d.features import (
    CloudContourExtractor,
    ContourSet,
    Crop,
    TargetBackground,
    TargetSettings,
    as_grey,
    bright_mask,
    detect_targets,
    fls_contours,
)
from fls3d.features.errors import FeatureError
from fls3d.geometry import FanGeometry

__all__ = [
    "CoarseMaps",
    "FrameContext",
    "FrameSkippedError",
    "build_frame_context",
    "clear_context_cache",
    "reuse_contexts",
    "shows_structure",
]

_MIN_POINTS = 10
_MAX_QUERY_POINTS = 256
_MIN_AZIMUTH_LEVER = 0.15
_SPAN_BIN_DEG = 1.0
_SPAN_MIN_POINTS = 5
# Share of the fan's azimuth (bins of at least _SPAN_MIN_POINTS points) a floor-free cloud must fill to count as a
# structure: the simulated wall fills 0.69 (the 3D-15 sees 90 of the fan's 130 degrees), the floor-free toy
# blocks of tests/calib 0.22-0.26.
_STRUCTURE_SPAN = 0.4


class FrameSkippedError(CalibrationError):
    """A frame that cannot be used (no FLS target, too few cloud points); the message is the reason."""


@dataclass(frozen=True)
class CoarseMaps:
    """The coarse stage's maps of one frame (:mod:`fls3d.calib.coarse`), on the box around the FLS targets.

    The cheap score caps every distance at the truncation distance ``t`` and credits a target only within
    ``t`` of it, so nothing farther than ``t`` from the mask matters: the maps cover the mask's bounding box
    grown by ``t`` plus two pixels (the bilinear lookup's neighbour and a rounding pixel), and a point outside
    that box scores exactly as it would on a full-image map. At the default fan that is a few hundred kB instead
    of the 5 MB of two full-image maps, and only the frames of the coarse stage and the time-offset scan have it.

    Attributes:
        crop: the box of the maps (full-image pixels).
        distance_to_mask: ``crop.shape`` float32 distance in pixels from every pixel to the FLS mask (0 inside).
        nearest_target: ``crop.shape`` int32, for every pixel the index of the nearest FLS target (connected blob
            of the mask), in ``[0, n_targets)``.
        n_targets: number of FLS targets (blobs) in the whole image.
        target_centroids: ``(n_targets, 2)`` float64 centroid ``(u, v)`` of each FLS target, full-image pixels.
        brightness: ``fan.shape`` uint8 brightness credit (255 = 1) of every pixel of the whole fan: the fan-wide
            rank of the smoothed FLS grey, ``max(0, 2 rank - 1)^2`` (the median pixel 0, the brightest 1); ``None``
            for maps built by hand. It does not depend on the detector's mask, so it holds bright structure the detector
            took for background (a wall spanning the fan reads as a seabed band).
    """

    crop: Crop
    distance_to_mask: NDArray[np.float32]
    nearest_target: NDArray[np.int32]
    n_targets: int
    target_centroids: NDArray[np.float64]
    brightness: NDArray[np.uint8] | None = None


@dataclass(frozen=True)
class FrameContext:
    """Theta-independent data of one frame (see the module docstring).

    Attributes:
        index: the frame's index (the cloud's index in the dataset).
        fan: the FLS fan geometry.
        settings: the calibration settings it was built with.
        crop: the box around the FLS targets where the losses are computed.
        fls: the FLS contours (C_{k,E}) over ``crop``, full-image pixel coordinates.
        fls_query_points: ``(q,)`` FLS contour points (at most ``_MAX_QUERY_POINTS``, spread evenly over all
            contours) whose nearest cloud contour point is looked up in each evaluation.
        fls_area_px: filled FLS area in the crop, square pixels.
        mi_flat: ``(P,)`` flat crop indices of the mutual-information grid (strided, inside the fan).
        mi_fls: ``(P,)`` quantised FLS intensity on that grid times ``mi_bins`` (the row of the joint table).
        mi_levels: ``(256,)`` lookup table from a blurred raster value to its mutual-information level.
        x, y: ``(N,)`` selected cloud points (horizontal, 3D-sonar frame, metres).
        selection: counts of the point selection.
        extractor: the projected-cloud contour pipeline for this fan.
        target_range_m: median displayed range of the FLS target pixels, metres.
        target_azimuth_rms: RMS displayed azimuth of the target pixels, radians (at least 0.15).
        target_centre: ``(x, y)`` centre of the target pixels in the FLS display frame, metres.
        target_spread_m: RMS distance of the target pixels from that centre, metres (at least 0.1).
        target_azimuth_spread: RMS azimuth of the target pixels about their mean azimuth, radians (>= 0.1).
        coarse: the coarse stage's maps, only when built with ``coarse=True`` (``None`` otherwise).
        fls_image: ``crop.shape`` uint8 grey FLS image on the crop (the leading-edge loss reads its rising
            edges); ``None`` only for contexts built by hand.
    """

    index: int
    fan: FanGeometry
    settings: CalibrationSettings
    crop: Crop
    fls: ContourSet
    fls_query_points: NDArray[np.float64]
    fls_area_px: int
    mi_flat: NDArray[np.intp]
    mi_fls: NDArray[np.intp]
    mi_levels: NDArray[np.intp]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    selection: SelectedCloud
    extractor: CloudContourExtractor
    target_range_m: float
    target_azimuth_rms: float
    target_centre: tuple[float, float]
    target_spread_m: float
    target_azimuth_spread: float
    coarse: CoarseMaps | None = None
    fls_image: NDArray[np.uint8] | None = None

    @cached_property
    def fls_distance(self) -> NDArray[np.float32]:
        """``crop.shape`` float32 exact Euclidean distance in pixels from every crop pixel to the nearest FLS
        contour pixel, built on first use (overlays and diagnostics; the Chamfer loss queries :attr:`fls_tree`,
        which gives the same distances without the ~10 ms transform of a realistic crop per frame)."""
        contour_image = np.full(self.crop.shape, 255, dtype=np.uint8)
        local = self.fls.points.astype(np.intp) - np.array([self.crop.col0, self.crop.row0])
        contour_image[local[:, 1], local[:, 0]] = 0
        distance = cv2.distanceTransform(contour_image, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return np.asarray(distance, dtype=np.float32)

    @cached_property
    def fls_tree(self) -> cKDTree:
        """KD-tree of all FLS contour points ``(u, v)`` (full-image pixels), built on first use."""
        return cKDTree(self.fls.points)

    def without_coarse(self) -> FrameContext:
        """This context without the coarse stage's maps (what the per-frame losses need)."""
        return dataclasses.replace(self, coarse=None)

    def pixel_units(self) -> NDArray[np.float64]:
        """``(4,)`` change of each theta component that moves the targets by about one pixel.

        ``[1/ppm m, 1/(ppm R) rad, 1/(ppm R), 1/(ppm R A)]`` with ``ppm`` the fan's pixels per metre, ``R`` the
        median target range and ``A`` the RMS target azimuth.
        """
        ppm = self.fan.pixels_per_metre
        lever = ppm * self.target_range_m
        return np.array([1.0 / ppm, 1.0 / lever, 1.0 / lever, 1.0 / (lever * self.target_azimuth_rms)])

    def search_basis(self) -> NDArray[np.float64]:
        """``(4, 4)`` matrix ``B``: the optimiser searches ``theta = start + B z`` with decorrelated ``z``.

        A yaw about the 3D sonar moves targets ``R`` metres ahead sideways by ``R psi``, which a change of
        ``d_y`` undoes almost exactly: in ``(d_y, psi)`` the loss has a long narrow valley that coordinate-wise
        searches (Powell's first sweep, the weight perturbations) cross instead of following. ``z`` instead is:
        ``z0`` a sideways shift (1 px), ``z1`` a rotation about the centre of the targets (1 px at the targets'
        spread from it), ``z2`` a range scaling (1 px at the median target range), ``z3`` an azimuth scaling
        about the targets' mean bearing (1 px at their azimuth spread). Each column moves the target centre by
        at most about a pixel's fraction, except the one that is meant to.
        """
        ppm = self.fan.pixels_per_metre
        x_c, _ = self.target_centre
        rotation = 1.0 / (ppm * self.target_spread_m)
        scale = 1.0 / (ppm * self.target_range_m)
        bearing = math.atan2(self.target_centre[1], self.target_centre[0])
        azimuth = 1.0 / (ppm * self.target_range_m * self.target_azimuth_spread)
        basis = np.zeros((4, 4))
        basis[0, 0] = 1.0 / ppm
        basis[:, 1] = [-x_c * rotation, rotation, 0.0, 0.0]
        basis[2, 2] = scale
        basis[:, 3] = [bearing * azimuth * x_c, -bearing * azimuth, 0.0, azimuth]
        return basis


def build_frame_context(
    image: NDArray[np.generic],
    points: ArrayLike,
    fan: FanGeometry,
    settings: CalibrationSettings,
    *,
    index: int = 0,
    coarse: bool = False,
    background: TargetBackground | None = None,
    reuse: bool = True,
    keep: bool = True,
) -> FrameContext:
    """Build the :class:`FrameContext` of one frame (or hand back the one built before from the same inputs).

    Args:
        image: ``(H, W)`` uint8 FLS fan image (or ``(H, W, 3)`` BGR) of shape ``fan.shape``.
        points: ``(N, 3)`` 3D-sonar points (FRD, metres).
        fan: the FLS fan geometry.
        settings: calibration settings.
        index: the frame's index, kept for reporting.
        coarse: also build the coarse stage's :class:`CoarseMaps` (the coarse stage and the time-offset scan).
        background: a ping background of the recording for the target detector
            (:func:`fls3d.features.ping_background`); ``None`` estimates it from this image alone.
        reuse: look the inputs up in the recent contexts of this process first. One calibration builds the
            same frame's context up to five times (coarse stage, weights, setup checks, joint refinement,
            held-out frames; docs/design.md, "Issue 8 speed, session 7"); the context is a deterministic
            function of its inputs, so the kept one is the context a new build would give (a refused frame's
            reason too), and a hit costs the inputs' digest (about 1 ms) instead of the build (~30 ms).
        keep: remember this context for later calls (at most ``_CACHE_ENTRIES``, least recently used first
            out). The per-frame stage looks up without keeping (each of its frames is built once there, and
            keeping them would push out the few frames the later stages come back to).

    Raises:
        FrameSkippedError: the FLS detector refused the frame (its report is the message), no FLS contour
            passes the minimum area, or too few cloud points remain after selection.
        CalibrationError: malformed image or points.
    """
    caching = _REUSE[0] and (reuse or keep)
    image_key = _array_digest(np.asarray(image)) if caching else None
    key = _inputs_key(image_key, points, fan, settings, index, background) if image_key is not None else None
    built = _CACHE.get(key) if reuse and key is not None else None
    if built is None:
        try:
            context, mask_crop = _build(
                image, points, fan, settings, index=index, background=background, image_key=image_key
            )
            built = _Built(context, mask_crop, None)
        except FrameSkippedError as skipped:
            built = _Built(None, None, str(skipped))
        if keep and key is not None:
            _CACHE.put(key, built)
    if built.context is None or built.mask_crop is None:
        raise FrameSkippedError(built.skipped or "frame skipped")
    if not coarse:
        return built.context
    context = built.context
    crop = context.crop
    # the coarse maps from the detector's mask (zero outside the crop, which is the mask's box grown by the
    # margin) and the same target pixels, in the same order, as a fresh build would take them
    mask = np.zeros(fan.shape, dtype=bool)
    mask[crop.slices] = built.mask_crop
    target_rows, target_cols = np.nonzero(built.mask_crop)
    target_rows += crop.row0
    target_cols += crop.col0
    maps = _coarse_maps(mask, target_rows, target_cols, settings, fan.pixels_per_metre, grey=as_grey(image), fan=fan)
    return dataclasses.replace(context, coarse=maps)


_REUSE = [True]


def reuse_contexts(enabled: bool) -> None:
    """Switch the reuse of contexts and detector masks in this process on or off (off: every call builds, and
    nothing is kept; a worker process of the per-frame stage, which builds every frame once, turns it off)."""
    _REUSE[0] = enabled
    if not enabled:
        clear_context_cache()


def clear_context_cache() -> None:
    """Forget the contexts and detector masks :func:`build_frame_context` keeps (tests, or to give the memory
    back at once)."""
    _CACHE.clear()
    _MASKS.clear()


# Recent contexts of this process: a context holds a few MB at the default fan (crop-sized images and the MI
# grid), so 16 of them hold a few tens of MB; the stages that come back to frames come back to a few (the coarse
# stage's 6-18, the refinement's 6, the checks' coarse frames).
_CACHE_ENTRIES = 16


@dataclass(frozen=True)
class _Built:
    context: FrameContext | None
    mask_crop: NDArray[np.bool_] | None
    skipped: str | None


_Value = TypeVar("_Value")


class _Lru(Generic[_Value]):
    """A small thread-safe LRU keyed by digests (the contexts' and the detector masks' caches)."""

    def __init__(self, entries: int) -> None:
        self._entries = entries
        self._items: OrderedDict[bytes, _Value] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: bytes) -> _Value | None:
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
            return found

    def put(self, key: bytes, value: _Value) -> None:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self._entries:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()


_CACHE: _Lru[_Built] = _Lru(_CACHE_ENTRIES)


def _array_digest(array: NDArray[np.generic]) -> bytes:
    """SHA-1 of an array's shape, dtype and bytes (a cache key, not a security measure: ~0.4 ms a 600 px fan)."""
    digest = hashlib.sha1(usedforsecurity=False)
    digest.update(f"{array.shape}{array.dtype.str}".encode())
    digest.update(np.ascontiguousarray(array).data)
    return digest.digest()


def _inputs_key(
    image_key: bytes,
    points: ArrayLike,
    fan: FanGeometry,
    settings: CalibrationSettings,
    index: int,
    background: TargetBackground | None,
) -> bytes | None:
    """A digest of everything a context depends on (``None``: inputs it cannot digest, not cached).

    The image by ``image_key`` (:func:`_array_digest`), the points by theirs; the fan, the settings and the index
    by their pickles (frozen dataclasses of numbers, strings and tuples: equal settings pickle to the same bytes).
    """
    try:
        parts = [image_key, _array_digest(np.asarray(points)), _background_digest(background)]
        parts.append(pickle.dumps((_fan_fields(fan), settings, int(index)), protocol=pickle.HIGHEST_PROTOCOL))
    except (TypeError, ValueError, pickle.PicklingError):
        return None
    return hashlib.sha1(b"".join(parts), usedforsecurity=False).digest()


def _fan_fields(fan: FanGeometry) -> tuple[object, ...]:
    """The fan's defining fields: pickling the fan itself would also pickle the masks it caches on first use
    (``FanGeometry.fan_mask``), so the same fan would give another key once any code had asked for its mask."""
    return tuple(getattr(fan, field.name) for field in dataclasses.fields(fan))


def _background_digest(background: TargetBackground | None) -> bytes:
    if background is None:
        return b"no background"
    return _array_digest(background.profile) + str(background.n_pings).encode()


# The detector's masks of recent images: a calibration runs the detector on the same image with other clouds (the
# setup checks' shifted pairings) and other settings of the rest of the context; its mask depends on the image,
# the detector settings and the background alone. A mask is kept as its bounding box (a few hundred kB at most).
_DETECTOR_ENTRIES = 64


# a detector result: ``(box, mask on the box)``, or the refusal reason
_MASKS: _Lru[tuple[Crop | None, NDArray[np.bool_] | None, str | None]] = _Lru(_DETECTOR_ENTRIES)


def _detect(
    grey: NDArray[np.uint8],
    fan: FanGeometry,
    targets: TargetSettings,
    background: TargetBackground | None,
    image_key: bytes | None,
) -> tuple[NDArray[np.bool_], str | None]:
    """:func:`~fls3d.features.detect_targets`' mask and, for a refused frame, its reason (``None`` when kept),
    from :data:`_MASKS` when this image (``image_key``, the digest of the image ``grey`` was made of; ``None``:
    no reuse) was seen with these settings: the same mask to the bit."""
    if image_key is None:
        mask, report = detect_targets(grey, fan, targets, background=background)
        return mask, None if report.kept else report.reason
    key = hashlib.sha1(
        image_key
        + _background_digest(background)
        + pickle.dumps((_fan_fields(fan), targets), protocol=pickle.HIGHEST_PROTOCOL),
        usedforsecurity=False,
    ).digest()
    found = _MASKS.get(key)
    if found is None:
        mask, report = detect_targets(grey, fan, targets, background=background)
        box = Crop.around(mask, margin_px=0)
        found = (
            box,
            None if box is None else np.ascontiguousarray(mask[box.slices]),
            None if report.kept else report.reason,
        )
        _MASKS.put(key, found)
        return mask, found[2]
    box, inside, reason = found
    mask = np.zeros(fan.shape, dtype=bool)
    if box is not None and inside is not None:
        mask[box.slices] = inside
    return mask, reason


def _build(
    image: NDArray[np.generic],
    points: ArrayLike,
    fan: FanGeometry,
    settings: CalibrationSettings,
    *,
    index: int,
    background: TargetBackground | None,
    image_key: bytes | None,
) -> tuple[FrameContext, NDArray[np.bool_]]:
    """A new context (without coarse maps) and the detector's mask on its crop (see :func:`build_frame_context`)."""
    range_default = fan.range_max / settings.optimizer.scale_min
    selection = select_points(
        points, settings.selection, range_max_default=range_default, fls_half_aperture=fan.vfov / 2
    )
    try:
        grey = as_grey(image)
        if grey.shape != fan.shape:
            raise CalibrationError(f"frame {index}: FLS image has shape {grey.shape}, the fan says {fan.shape}")
        if settings.fls.detector == "targets":
            mask, reason = _detect(grey, fan, _detector_settings(settings, selection, fan), background, image_key)
            if reason is not None:
                raise FrameSkippedError(f"no FLS target (detector {reason})")
        else:
            mask = bright_mask(grey, fan, settings.fls.mask)
    except FeatureError as error:
        raise CalibrationError(f"frame {index}: {error}") from error
    if settings.fls.detector == "percentile" and settings.fls.min_area_m2 > 0:
        # The contours of every target, traced on the mask's bounding box only (nothing lies outside it).
        box = Crop.around(mask, margin_px=1)
        if box is not None:
            whole = fls_contours(grey, fan, settings.fls, crop=box, mask=mask)
            mask = np.zeros_like(mask)
            mask[box.slices] = whole.filled
    ppm = fan.pixels_per_metre
    crop = Crop.around(mask, margin_px=math.ceil(settings.losses.crop_margin_m * ppm))
    if crop is None:
        raise FrameSkippedError("no FLS target above the minimum area")
    fls = fls_contours(grey, fan, settings.fls, crop=crop, mask=mask)
    if fls.empty:
        raise FrameSkippedError("no FLS target above the minimum area")

    if selection.xy.shape[0] < _MIN_POINTS:
        raise FrameSkippedError(
            f"only {selection.xy.shape[0]} cloud points left after selection "
            f"(of {selection.n_input}: {selection.n_range} out of range, {selection.n_floor} on the floor, "
            f"{selection.n_aperture} outside the FLS's vertical aperture, {selection.n_isolated} isolated)"
        )

    stride = settings.losses.mi_stride
    rows = np.arange(0, crop.height, stride)
    cols = np.arange(0, crop.width, stride)
    grid_rows, grid_cols = np.meshgrid(rows, cols, indexing="ij")
    in_fan = fan.fan_mask[crop.slices][grid_rows, grid_cols]
    mi_flat = (grid_rows[in_fan] * crop.width + grid_cols[in_fan]).astype(np.intp)
    bins = settings.losses.mi_bins
    levels = (np.arange(256, dtype=np.intp) * bins) // 256
    mi_fls = levels[np.ascontiguousarray(grey[crop.slices]).reshape(-1)[mi_flat]] * bins

    query_order = np.unique(np.linspace(0, fls.points.shape[0] - 1, _MAX_QUERY_POINTS).round().astype(np.intp))

    # every target pixel lies in the crop (the mask's box grown by the margin): found there, in the same
    # row-major order as over the whole fan, so the statistics below are the same to the bit
    target_rows, target_cols = np.nonzero(mask[crop.slices])
    target_rows += crop.row0
    target_cols += crop.col0
    target_range, target_azimuth = fan.pixel_to_polar(target_cols + 0.5, target_rows + 0.5)
    target_x = target_range * np.cos(target_azimuth)
    target_y = target_range * np.sin(target_azimuth)
    centre = (float(np.mean(target_x)), float(np.mean(target_y)))
    spread = float(np.sqrt(np.mean((target_x - centre[0]) ** 2 + (target_y - centre[1]) ** 2)))
    azimuth_spread = float(np.sqrt(np.mean((target_azimuth - np.mean(target_azimuth)) ** 2)))

    context = FrameContext(
        index=index,
        fan=fan,
        settings=settings,
        crop=crop,
        fls=fls,
        fls_query_points=fls.points[query_order],
        fls_area_px=int(np.count_nonzero(fls.filled)),
        mi_flat=mi_flat,
        mi_fls=mi_fls,
        mi_levels=levels,
        x=np.ascontiguousarray(selection.xy[:, 0]),
        y=np.ascontiguousarray(selection.xy[:, 1]),
        selection=selection,
        extractor=CloudContourExtractor(fan, settings.cloud_contours),
        target_range_m=float(np.median(target_range)),
        target_azimuth_rms=max(_MIN_AZIMUTH_LEVER, float(np.sqrt(np.mean(target_azimuth**2)))),
        target_centre=centre,
        target_spread_m=max(0.1, spread),
        target_azimuth_spread=max(0.1, azimuth_spread),
        fls_image=np.ascontiguousarray(grey[crop.slices]),
    )
    return context, np.ascontiguousarray(mask[crop.slices])


def shows_structure(context: FrameContext) -> bool:
    """True when the frame was calibrated on the wall / hull path: the detector used the structure background
    because the 3D sonar sees no floor and its points span the view (:func:`_detector_settings`)."""
    return _detector_settings(context.settings, context.selection, context.fan).background == "structure"


def _detector_settings(settings: CalibrationSettings, selection: SelectedCloud, fan: FanGeometry) -> TargetSettings:
    """The FLS detector's settings for a frame: the structure background where the 3D sonar sees no floor and
    its points fill at least ``_STRUCTURE_SPAN`` of the fan's azimuth (1-degree bins of 5 points or more).

    Without a floor in the 3D view (a wall, pier or ship hull) there is no seabed band to suppress, and the
    structure's echo fills most of the rings beyond its face, which the default background takes for a band
    (``TargetSettings.background``, docs/design/calib.md "Walls and hulls"). The floor test is the point
    selection's own, so the detector and the selection agree about the scene.
    """
    targets = settings.fls.targets
    if targets.background != "band" or settings.selection.floor != "auto":
        return targets
    if selection.floor is not None or selection.xy.shape[0] < _MIN_POINTS:
        return targets
    # A structure spans the view: compact objects with no floor in view (blocks hanging in the 3D sonar's
    # view, a toy scene) keep the default background.
    azimuth = np.arctan2(selection.xy[:, 1], selection.xy[:, 0])
    _, counts = np.unique(np.floor(np.degrees(azimuth) / _SPAN_BIN_DEG), return_counts=True)
    occupied = np.count_nonzero(counts >= _SPAN_MIN_POINTS) * _SPAN_BIN_DEG
    if occupied < _STRUCTURE_SPAN * math.degrees(fan.hfov):
        return targets
    return dataclasses.replace(targets, background="structure")


def _coarse_maps(
    mask: NDArray[np.bool_],
    target_rows: NDArray[np.intp],
    target_cols: NDArray[np.intp],
    settings: CalibrationSettings,
    ppm: float,
    *,
    grey: NDArray[np.uint8],
    fan: FanGeometry,
) -> CoarseMaps:
    box = Crop.around(mask, margin_px=math.ceil(settings.coarse.truncation_m * ppm) + 2)
    assert box is not None  # the caller found targets in this mask
    sigma = max(0.5, settings.coarse.brightness_blur_m * ppm)
    smooth = np.asarray(cv2.GaussianBlur(grey, (0, 0), sigmaX=sigma), dtype=np.uint8)
    counts_grey = np.bincount(smooth[fan.fan_mask], minlength=256).astype(np.float64)
    rank = (np.cumsum(counts_grey) - 0.5 * counts_grey) / max(1.0, counts_grey.sum())  # mid-rank of each grey level
    credit = (np.maximum(0.0, 2.0 * rank - 1.0) ** 2).astype(np.float32)
    # the whole fan, not the mask's box: the bright structure the mask missed is what this map is for. The credit
    # of a pixel depends on its grey level alone, so it is rounded once per level (the same float32 operations as
    # per pixel: a bit-identical map, tests/calib/test_speed_paths.py) and looked up.
    brightness = np.rint(255.0 * credit).astype(np.uint8)[smooth]
    brightness[~fan.fan_mask] = 0
    outside = np.where(mask[box.slices], 0, 255).astype(np.uint8)
    distance, labels = cv2.distanceTransformWithLabels(outside, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_CCOMP)
    n_targets = int(labels.max())
    owner = labels[target_rows - box.row0, target_cols - box.col0] - 1
    n_blobs = max(1, n_targets)
    counts = np.maximum(np.bincount(owner, minlength=n_blobs), 1)
    centroids = np.column_stack(
        [
            np.bincount(owner, weights=target_cols + 0.5, minlength=n_blobs) / counts,
            np.bincount(owner, weights=target_rows + 0.5, minlength=n_blobs) / counts,
        ]
    )
    return CoarseMaps(
        crop=box,
        distance_to_mask=np.asarray(distance, dtype=np.float32),
        nearest_target=np.asarray(labels - 1, dtype=np.int32),
        n_targets=n_blobs,
        target_centroids=centroids,
        brightness=brightness,
    )
