"""Checks of a calibration run that run within the coarse stage's budget: the negative control, the setup
checks (mirrored image or the other cloud convention, a wrong display range, a wrong time offset) and the Table II
overlap at the result.

All of them reuse the coarse stage's machinery (:func:`~fls3d.calib.coarse.coarse_search` and its cheap score,
vectorised over thousands of thetas) on the coarse stage's own frames, so they cost about what the coarse stage
costs. Their outcomes are plain numbers; :mod:`fls3d.calib.verdict` turns them into a verdict with the thresholds
documented there.

* **Negative control.** The same clouds are paired with the pings of other coarse frames (a cyclic shift, the
  one whose clouds differ most from each frame's own) and the coarse stage is run again from the same start, so
  each pairing gets its own best theta. The ratio ``score(true pairing) / score(shuffled)`` is well below 1 when
  the images and the clouds show the same scene at the same time; close to 1 when they do not (different
  recordings, a wrong time base), because then no theta makes one pairing fit better than another. Whether the
  shuffle can show anything is measured on the clouds alone: when the scene hardly moves relative to the
  vehicle between the swapped frames (a slow drift over a few seconds, a hovering vehicle, static structure), every
  cloud looks alike and the control cannot tell, and says so (``informative`` is False). (It used to measure the
  FLS targets' motion instead; in the realistic world clutter moves the FLS target centre by 0.2-0.5 m between
  consecutive pings, so that figure called every run informative.)
* **Mirror.** The coarse stage on the images flipped left-right. In the paper's model (which drops z) a
  mirrored FLS image and a cloud in the other convention (FLU read as FRD: y and z negated) are the same
  mistake: flipping the cloud's y is flipping the image with d_y and psi negated. The cloud's z tells them
  apart: in FRD the floor and the targets lie below the 3D sonar (z > 0); a cloud whose points lie mostly at
  z < 0 is probably in FLU. Where the points lie mostly above the sonar the clouds with z negated alone are tried
  too (a driver reporting z up with FRD's x and y). Every alternative is compared with the run's own setup searched
  the same way on the same frames, and each comes with its target contrast at its own optimum
  (:func:`target_contrast`): a wrong alternative can score better without fitting (a cloud whose floor is left in
  blankets the fan), a right one covers the targets where they are and not beside them. The images flipped in
  range (:func:`range_flipped_image`: a driver that writes each beam's samples far to near) are one more
  alternative.
* **Check scale.** The target contrasts' d_y shifts are shares of :func:`check_scale_m`: the display range, or three
  times the targets' median range where that is shorter (a 20-30 m display with targets 2-5 m away).
* **Range scale.** The coarse stage with a wide ``s_r`` axis (0.5-2, coarser in d_y and psi): a wrong
  ``--range-max`` scales every range by ``true / stated``, which the normal window (``s_r`` +- 0.12) cannot reach.
  The display range that a scale implies is ``range_max / s_r``.
* **Azimuth scale.** The same with a wide ``s_alpha`` axis (0.45-2.25, steps of 0.1): a wrong ``--fls-hfov`` (the Oculus
  M750d's 130 deg low-frequency fan read as its 70 deg high-frequency one, or the other way) scales every azimuth
  by ``stated / true``; the field of view that a scale implies is ``hfov / s_alpha``.
* **Fan footprint.** Fan images (ROS ``Image`` topics, fan folders) come drawn; ``--fls-hfov`` only says which
  pixels belong to the fan. The azimuths that hold image content tell the drawn fan's aperture: content beyond
  the stated fan, or a stated fan whose outer beams are black in every ping, means the aperture given is wrong.
* **Time offset.** With a given (not estimated) offset, a short lag scan (:func:`estimate_time_offset` on a few
  frames) compares the given lag with the best one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.coarse import CoarseResult, cheap_score, coarse_search, refine_cheap
from fls3d.calib.context import FrameContext, FrameSkippedError, build_frame_context
from fls3d.calib.errors import CalibrationError
from fls3d.calib.losses import coverage_loss, evaluate, loss_inputs
from fls3d.calib.selection import select_points
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.start_pick import beside_fan_count
from fls3d.data import Dataset, Frame, spread_positions
from fls3d.features import WHOLE_TARGET_PERCENTILE
from fls3d.geometry import FanGeometry

__all__ = [
    "CONTRAST_SHIFTS",
    "REFERENCE_FAN_AREA_M2",
    "TARGET_SCALE_FACTOR",
    "WHOLE_TARGET_MIN_SHARE",
    "AzimuthCheck",
    "ControlResult",
    "FootprintCheck",
    "MirrorCheck",
    "OffsetCheck",
    "Overlap",
    "RangeCheck",
    "SetupChecks",
    "azimuth_check",
    "beyond_aperture_share",
    "check_scale_m",
    "cloud_distance",
    "cloud_units_hint",
    "fan_footprint",
    "mirror_check",
    "negative_control",
    "offset_check",
    "overlap_at",
    "range_check",
    "range_flipped_image",
    "run_setup_checks",
    "setup_check_settings",
    "target_contrast",
    "whole_target_percentile",
]


@dataclass(frozen=True)
class ControlResult:
    """The negative control (module docstring).

    Attributes:
        true_score: coarse score per frame with the true pairing.
        shuffled_score: coarse score per frame with each cloud paired with a ping far away in time.
        ratio: ``true_score / shuffled_score`` (lower: the true pairing fits better).
        motion_m: median scene motion between a frame's cloud and its partner's (:func:`negative_control`),
            metres; below ``min_motion_m`` the control cannot tell.
        informative: False when the pings are too alike for the control to say anything.
        n_frames: frames scored.
    """

    true_score: float
    shuffled_score: float
    ratio: float
    motion_m: float
    informative: bool
    n_frames: int


@dataclass(frozen=True)
class MirrorCheck:
    """The mirrored-image alternative.

    Attributes:
        score: coarse score per frame of the images flipped left-right.
        ratio: ``score / normal score`` (below 1: the mirrored image fits better).
        convention_score: coarse score per frame of the clouds in the other convention (y and z negated).
        convention_ratio: ``convention_score / normal score``.
        median_z_m: median z of the clouds' points (3D-sonar frame, metres; FRD puts the floor at z > 0).
        base_score: the normal score: the run's own setup searched the same way on the same frames (so that
            every ratio compares two optima of one search; NaN where not measured).
        contrast, convention_contrast, base_contrast: the target contrast (:func:`target_contrast`) of the
            mirrored image, of the other convention and of the run's own setup, each at its own optimum. A
            setup that is right covers the FLS targets far better at its optimum than beside it (8-15 measured);
            a wrong one that scores well only because its cloud covers everything (z negated: the floor is not
            removed and blankets the fan) or covers the bright parts anywhere scores 0.6-2.1 (docs/design.md,
            "Issue 11 verdict, session 6"). NaN where not measured.
        zflip_score, zflip_ratio, zflip_contrast: the same for the clouds with z negated alone (a driver that
            reports z up with x and y as FRD's); measured only when the points lie mostly above the sonar
            (``median_z_m < 0``), NaN otherwise.
        rangeflip_score, rangeflip_ratio, rangeflip_contrast: the same for the images flipped in range (what a
            driver that writes each beam's samples far to near draws: range r shows what lay at
            range_min + range_max - r); NaN where not measured.
    """

    score: float
    ratio: float
    convention_score: float
    convention_ratio: float
    median_z_m: float
    base_score: float = math.nan
    contrast: float = math.nan
    convention_contrast: float = math.nan
    base_contrast: float = math.nan
    zflip_score: float = math.nan
    zflip_ratio: float = math.nan
    zflip_contrast: float = math.nan
    rangeflip_score: float = math.nan
    rangeflip_ratio: float = math.nan
    rangeflip_contrast: float = math.nan


@dataclass(frozen=True)
class RangeCheck:
    """The wide range-scale search.

    Attributes:
        s_r: best range scale of the wide search.
        score: its coarse score per frame.
        ratio: ``score / normal score``.
        implied_range_m: the FLS display range that scale implies, ``range_max / s_r``.
        contrast: the target contrast (:func:`target_contrast`) at the wide search's optimum: a scale that only
            lays the cloud on the seabed band or clutter beyond near targets scores well without covering the
            targets where they are (docs/design.md, "Near targets and the range check"); NaN when not measured.
        own_contrast: the same at the run's coarse theta, on the same contexts; NaN when not measured.
    """

    s_r: float
    score: float
    ratio: float
    implied_range_m: float
    contrast: float = math.nan
    own_contrast: float = math.nan


@dataclass(frozen=True)
class AzimuthCheck:
    """The wide azimuth-scale search.

    Attributes:
        s_alpha: best azimuth scale of the wide search.
        score: its coarse score per frame.
        ratio: ``score / normal score``.
        implied_hfov: the FLS azimuth field of view that scale implies, ``hfov / s_alpha``, radians.
    """

    s_alpha: float
    score: float
    ratio: float
    implied_hfov: float


@dataclass(frozen=True)
class FootprintCheck:
    """The azimuth extent of the images' content against the stated fan.

    Attributes:
        implied_hfov: the azimuth span holding content (lit in most pings), radians.
        stated_hfov: the fan's ``hfov``, radians.
        n_pings: pings measured.
    """

    implied_hfov: float
    stated_hfov: float
    n_pings: int


@dataclass(frozen=True)
class OffsetCheck:
    """The short lag scan of a given time offset.

    Attributes:
        given_s: the offset the run uses.
        best_s: the best lag of the scan.
        given_score, best_score: cheap score per frame at the given and at the best lag (after a local refit).
        ratio: ``best_score / given_score`` (below 1: another lag fits better).
    """

    given_s: float
    best_s: float
    given_score: float
    best_score: float
    ratio: float


@dataclass(frozen=True)
class SetupChecks:
    """Everything :func:`run_setup_checks` measured (``None`` where a check could not run)."""

    control: ControlResult | None
    mirror: MirrorCheck | None
    range_scale: RangeCheck | None
    offset: OffsetCheck | None
    seconds: float
    azimuth_scale: AzimuthCheck | None = None
    footprint: FootprintCheck | None = None


@dataclass(frozen=True)
class Overlap:
    """Table II overlap at a theta, mean over frames (whole-target FLS mask, as ``fls3d evaluate``).

    Attributes:
        coverage: share of the filled FLS contours covered by the filled cloud contours.
        iou: intersection over union of the two.
        n_frames: frames scored.
        target_coverage: the same share with the run's own FLS target mask (the background-relative detector by
            default) instead of the whole-target percentile mask: the targets the calibration fitted. The
            percentile mask also takes in bright floor texture, which the point selection removes from the
            cloud, so no calibration can cover it (docs/design.md, "Issue 11 verdict, session 4"). NaN when
            not measured.
        contrast: the Table II coverage at the result over the best Table II coverage of the same frames at
            deliberately wrong thetas (:data:`CONTRAST_SHIFTS`: d_y moved a twelfth of the range, psi 8 deg, either
            way). A cloud that shows the imaged objects covers them far better where they are than beside them;
            one that shows other objects covers the bright parts of the image about as well anywhere (ratio near
            1). Unlike the coverage itself it does not depend on how much of the FLS mask a cloud can cover at
            all (floor texture, a turbid image). NaN when not measured.
        target_contrast: the same ratio for ``target_coverage``.
        scale_m: the length the wrong thetas' d_y shifts are shares of (:func:`check_scale_m`: the display range,
            or three times the targets' median range where that is shorter), metres; NaN when not measured.
        whole_percentile: the percentile of the whole-target mask the coverage was measured with
            (:func:`whole_target_percentile`); NaN when not measured.
    """

    coverage: float
    iou: float
    n_frames: int
    target_coverage: float = math.nan
    contrast: float = math.nan
    target_contrast: float = math.nan
    scale_m: float = math.nan
    whole_percentile: float = math.nan


CONTRAST_SHIFTS: tuple[tuple[float, float], ...] = (
    (1.0 / 12.0, 0.0),
    (-1.0 / 12.0, 0.0),
    (0.0, math.radians(8.0)),
    (0.0, -math.radians(8.0)),
)
"""The wrong thetas of :attr:`Overlap.contrast`: ``(d_y as a share of the check scale, psi in rad)`` added to the
result (0.5 m and 8 deg on a 6 m fan: well beyond a good run's error, within its targets' reach). The scale is
:func:`check_scale_m`: the display range, or three times the targets' range where that is shorter."""

TARGET_SCALE_FACTOR = 3.0
"""The verdict's shifts (:data:`CONTRAST_SHIFTS`, the lateral-slide check) are shares of the display range only up to
this many times the targets' median displayed range (:func:`check_scale_m`). The thresholds were measured on 6 m
fans whose targets lie at a median 2.2-5.0 m (clean blocks 2.2-2.5 m, realistic blocks 3.3-3.8 m, mixed 3.5-4.3 m,
walls 4.4-5.0 m: docs/design.md, "Verdicts on setups and mistakes, session 11"), where three times that is at
least the 6 m range, so there nothing changes; on a 20-30 m display with targets 2-5 m away the shifts stay at the
targets' scale instead of stepping over them."""

REFERENCE_FAN_AREA_M2 = 0.5 * 6.0**2 * math.radians(130.0)
"""Area of the default fan (6 m, 130 deg), square metres: the fan that
:data:`~fls3d.features.WHOLE_TARGET_PERCENTILE` (the top 1.5 % of its pixels: about four cinder blocks) was set on."""

WHOLE_TARGET_MIN_SHARE = 0.36
"""The whole-target mask's share of the fan shrinks with the fan's area (:func:`whole_target_percentile`) down to this
fraction of the default share at most: that of a 10 m, 130 deg fan, the largest on which good and broken runs were
both measured (good 0.38-0.41, clouds of another recording 0.15-0.16). On a 20 m fan the full scaling let clouds of
another recording cover 0.13-0.39 of the smaller mask (good runs 0.52-0.55): not measured enough to rely on."""


def check_scale_m(range_max_m: float, target_ranges_m: Sequence[float]) -> float:
    """The length, metres, that the verdict's d_y shifts are shares of: ``range_max_m``, or
    :data:`TARGET_SCALE_FACTOR` times the median of ``target_ranges_m`` (the frames' median displayed ranges of
    the FLS target pixels, :attr:`~fls3d.calib.context.FrameContext.target_range_m`) where that is shorter.

    Without a finite positive target range it is ``range_max_m``.
    """
    if not (math.isfinite(range_max_m) and range_max_m > 0):
        raise CalibrationError(f"check_scale_m: range_max_m must be a positive number of metres, got {range_max_m}")
    finite = [float(r) for r in target_ranges_m if math.isfinite(r) and r > 0]
    if not finite:
        return range_max_m
    return min(range_max_m, TARGET_SCALE_FACTOR * float(np.median(finite)))


def whole_target_percentile(fan: FanGeometry) -> float:
    """The whole-target mask's percentile for the verdict's Table II coverage on ``fan``.

    :data:`~fls3d.features.WHOLE_TARGET_PERCENTILE` keeps the brightest 1.5 % of the default fan's pixels, about the
    area four cinder blocks cover there. Objects have a size in metres, not a share of the fan: on a fan of a larger
    area (a 10 m display holds 2.8 times the default's square metres) the same objects are a smaller share of it,
    and the 1.5 % filled up with floor band and clutter that no calibration can cover (an exact calibration at 10 m
    scored 0.19 against the 0.2 line). So the share kept is 1.5 % of the default fan's area, in square metres, over
    this fan's area (99.46 at 10 m), but no less than :data:`WHOLE_TARGET_MIN_SHARE` of 1.5 % (the largest fan
    measured on both good and broken runs). On fans no larger than the default it is the percentile itself (a
    narrow fan holds a larger share of its objects, but also cuts them: no more is kept there).
    """
    area = 0.5 * fan.range_max**2 * fan.hfov
    share = (100.0 - WHOLE_TARGET_PERCENTILE) * min(1.0, max(WHOLE_TARGET_MIN_SHARE, REFERENCE_FAN_AREA_M2 / area))
    return 100.0 - share


_CHECK_POINTS = 100


def _contexts(
    pairs: Sequence[tuple[Frame, NDArray[np.generic]]], dataset: Dataset, settings: CalibrationSettings
) -> list[FrameContext | None]:
    built: list[FrameContext | None] = []
    for frame, image in pairs:
        try:
            built.append(
                build_frame_context(image, frame.cloud.points, dataset.fan, settings, index=frame.index, coarse=True)
            )
        except FrameSkippedError:
            built.append(None)
    return built


def _per_frame(result: CoarseResult) -> float:
    return result.score / max(1, result.n_frames)


_MOTION_POINTS = 400
_MOTION_CAP_M = 0.3


def cloud_distance(first: NDArray[np.float64], second: NDArray[np.float64], *, cap_m: float = _MOTION_CAP_M) -> float:
    """Symmetric mean nearest-neighbour distance between two ``(N, 2)`` horizontal point sets, metres, each
    distance capped at ``cap_m`` (a point with no partner counts ``cap_m``); ``cap_m`` when either set is empty."""
    if first.shape[0] == 0 or second.shape[0] == 0:
        return cap_m
    from scipy.spatial import cKDTree

    a, b = _thin(first), _thin(second)
    there = np.minimum(cKDTree(b).query(a)[0], cap_m).mean()
    back = np.minimum(cKDTree(a).query(b)[0], cap_m).mean()
    return float(0.5 * (there + back))


def _thin(points: NDArray[np.float64]) -> NDArray[np.float64]:
    if points.shape[0] <= _MOTION_POINTS:
        return points
    return points[np.linspace(0, points.shape[0] - 1, _MOTION_POINTS).round().astype(np.intp)]


def _neighbour_xy(dataset: Dataset, index: int, settings: CalibrationSettings) -> NDArray[np.float64] | None:
    """The selected horizontal points of the cloud recorded next to cloud ``index`` (its sampling and noise
    floor: the scene has hardly moved in one cloud period), ``None`` when the recording has a single cloud."""
    count = len(dataset.clouds)
    if count < 2:
        return None
    other = index + 1 if index + 1 < count else index - 1
    range_default = dataset.fan.range_max / settings.optimizer.scale_min
    try:
        selection = select_points(
            dataset.clouds[other].points,
            settings.selection,
            range_max_default=range_default,
            fls_half_aperture=dataset.fan.vfov / 2,
        )
    except CalibrationError:
        return None
    return np.asarray(selection.xy, dtype=np.float64)


_UNITS = ((1000.0, "millimetres"), (100.0, "centimetres"))


def cloud_units_hint(frames: Sequence[Frame], *, range_max_m: float, wanted: int = 5) -> str | None:
    """A sentence naming the likely unit of clouds that lie far beyond any sonar's range, ``None`` otherwise.

    Clouds written in millimetres (or centimetres) and read as metres put every point hundreds of metres away, so
    the point selection drops them all and no frame is usable; the generic "no usable frame" message then points
    at the FLS. The hint fires when the median horizontal range of ``wanted`` frames' points exceeds 10 times
    ``range_max_m`` (the FLS display range, metres) and a unit of :data:`_UNITS` brings it within 0.1-2 times it.
    """
    ranges = []
    for position in spread_positions(len(frames), wanted):
        points = np.asarray(frames[position].cloud.points, dtype=np.float64)
        if points.size:
            ranges.append(np.hypot(points[:, 0], points[:, 1]))
    if not ranges:
        return None
    median = float(np.median(np.concatenate(ranges)))
    if not (math.isfinite(median) and median > 10.0 * range_max_m):
        return None
    for factor, unit in _UNITS:
        if 0.1 * range_max_m <= median / factor <= 2.0 * range_max_m:
            return (
                f"the clouds' points lie at a median range of {median:.0f} m, far beyond the sonars' reach: are they "
                f"in {unit}? ({median / factor:.2f} m in metres; fls3d reads clouds in metres: convert them, or "
                "re-extract with the right unit)"
            )
    return (
        f"the clouds' points lie at a median range of {median:.0f} m, far beyond the sonars' reach: check the "
        "clouds' unit (fls3d reads metres)"
    )


def negative_control(
    dataset: Dataset,
    frames: Sequence[Frame],
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    normal: CoarseResult,
    settings: CalibrationSettings,
    *,
    min_motion_m: float = 0.03,
    true_result: CoarseResult | None = None,
) -> ControlResult | None:
    """Score the true pairing of ``frames`` against the same clouds paired with the pings of other frames: cloud
    ``k`` with the ping of frame ``(k + s) mod n``, for the shift ``s`` whose clouds differ most from their own.

    Both pairings are searched from ``start`` with the same (coarse) settings, so each gets its own best theta and
    the comparison is fair. Whether the shuffle can show anything is measured on the clouds alone, so that neither
    the FLS clutter nor a wrong calibration enters it: the scene motion of frame ``k`` is the distance
    (:func:`cloud_distance`) between its cloud and its partner's, less the distance between its cloud and the next
    cloud of the recording (the sampling and noise floor). In a scene that hardly moves relative to the vehicle
    (a slow drift over a few seconds: static structure, a hovering vehicle) every cloud looks alike, a shuffled
    pairing is nearly the true one, and the control cannot tell (``informative`` False).

    Args:
        dataset: the recording (for the fan and the neighbouring clouds).
        frames: the coarse stage's frames (with targets), in time order, at least 2.
        contexts: their contexts (true pairing).
        start: ``(4,)`` the run's start theta.
        normal: the run's coarse result on ``contexts`` (unused: both pairings are searched with ``settings``, so
            that they compare like with like).
        settings: calibration settings.
        min_motion_m: the median scene motion (metres, as above) below which the control is uninformative (0.02 in
            session 3; 0.03 since good slow-drift runs at turbidity 2 reached 0.018-0.021: docs/design.md, "Issue 11
            verdict, session 4").
        true_result: the true pairing's search on ``contexts`` with ``settings`` when the caller has it already
            (:func:`run_setup_checks` shares it with the mirror check); searched here otherwise.

    Returns:
        The control, or ``None`` with fewer than two usable frames.
    """
    if len(frames) < 2 or len(contexts) != len(frames):
        return None
    count = len(frames)
    xy = [np.column_stack([context.x, context.y]) for context in contexts]
    apart = np.zeros((count, count))
    for i in range(count):
        for j in range(i + 1, count):
            apart[i, j] = apart[j, i] = cloud_distance(xy[i], xy[j])
    # a cyclic shift keeps every ping in the shuffle once (one odd frame cannot become everyone's partner)
    shifts = range(1, count)
    best = max(shifts, key=lambda shift: float(np.median([apart[k, (k + shift) % count] for k in range(count)])))
    partner = [(k + best) % count for k in range(count)]
    excess = []
    for k, frame in enumerate(frames):
        neighbour = _neighbour_xy(dataset, frame.index, settings)
        floor = cloud_distance(xy[k], neighbour) if neighbour is not None else 0.0
        excess.append(apart[k, partner[k]] - floor)
    swapped = [(frame, frames[partner[k]].ping.image) for k, frame in enumerate(frames)]
    shuffled = _contexts(swapped, dataset, settings)
    usable = [context for context in shuffled if context is not None]
    if len(usable) < 2:
        return None
    shuffled_result = coarse_search(usable, start, settings.coarse, settings.optimizer)
    true_search = true_result
    if true_search is None:
        true_search = coarse_search(contexts, start, settings.coarse, settings.optimizer)
    motion = float(np.median(excess))
    true_score, shuffled_score = _per_frame(true_search), _per_frame(shuffled_result)
    return ControlResult(
        true_score=true_score,
        shuffled_score=shuffled_score,
        ratio=true_score / shuffled_score if shuffled_score > 0 else math.inf,
        motion_m=motion,
        informative=motion >= min_motion_m,
        n_frames=len(usable),
    )


def _base_score(contexts: Sequence[FrameContext], normal: CoarseResult, settings: CalibrationSettings) -> float:
    """The run's coarse theta scored per frame on ``contexts`` with the checks' own point count and the same terms
    as :func:`~fls3d.calib.coarse.coarse_search` (brightness and range profile), so that an alternative's search
    score and this one are the same objective: leaving the brightness term out made every ratio read ~1.3x too
    high, and no mirrored image or flipped cloud could fit "clearly better"."""
    if not contexts:
        return math.nan
    coarse = settings.coarse
    score = cheap_score(
        contexts,
        normal.theta[None, :],
        n_points=coarse.n_points,
        truncation_m=coarse.truncation_m,
        brightness_weight=coarse.brightness_weight,
        edge_weight=coarse.edge_weight,
        edge_points=coarse.edge_points,
    )
    return float(score[0]) / len(contexts)


def _covered(context: FrameContext, theta: NDArray[np.float64]) -> float:
    """Share of ``context``'s filled FLS mask covered by the filled cloud contours at ``theta``."""
    cloud = loss_inputs(context, theta).cloud.contours.filled
    return 1.0 - coverage_loss(context.fls.filled, cloud, fls_area=context.fls_area_px)


def target_contrast(
    contexts: Sequence[FrameContext], theta: NDArray[np.float64], *, scale_m: float | None = None
) -> float:
    """The mean share of the FLS mask covered at ``theta`` over its best at the wrong thetas of
    :data:`CONTRAST_SHIFTS` (d_y moved a twelfth of ``scale_m``, psi 8 deg, either way), on ``contexts``.

    ``scale_m`` (metres) defaults to the fan's display range; the verdict passes :func:`check_scale_m` of the run's
    own target contexts.

    The same figure as :attr:`Overlap.target_contrast`, on any contexts: the setup checks use it on their own
    (percentile-mask) contexts to tell an alternative setup that is right (the cloud covers the targets where
    they are, and not beside them) from one that only scores well. NaN without contexts.
    """
    if not contexts:
        return math.nan
    theta = np.asarray(theta, dtype=np.float64)
    scale = contexts[0].fan.range_max if scale_m is None else scale_m
    at = float(np.mean([_covered(context, theta) for context in contexts]))
    wrong = []
    for dy_share, dpsi in CONTRAST_SHIFTS:
        shifted = theta.copy()
        shifted[0] += dy_share * scale
        shifted[1] += dpsi
        wrong.append(float(np.mean([_covered(context, shifted) for context in contexts])))
    return _contrast(at, wrong)


def _alternative(
    dataset: Dataset,
    pairs: Sequence[tuple[Frame, NDArray[np.generic], NDArray[np.float32]]],
    start: NDArray[np.float64],
    base: float,
    settings: CalibrationSettings,
    *,
    scale_m: float | None = None,
) -> tuple[float, float, float] | None:
    """``(score per frame, score / base, target contrast at its optimum)`` of one alternative setup."""
    built = []
    for frame, image, points in pairs:
        try:
            built.append(build_frame_context(image, points, dataset.fan, settings, index=frame.index, coarse=True))
        except FrameSkippedError:
            continue
    if not built:
        return None
    result = coarse_search(built, start, settings.coarse, settings.optimizer)
    score = _per_frame(result)
    return score, (score / base if base > 0 else math.inf), target_contrast(built, result.theta, scale_m=scale_m)


@functools.lru_cache(maxsize=4)
def _range_flip_index(fan: FanGeometry) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """For each pixel of ``fan``, the ``(row, column)`` of the pixel at the same azimuth and the range mirrored about
    the middle of the displayed span (``range_min + range_max - r``, nearest pixel), and the fan mask."""
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    inside = fan.fan_mask
    u, v = fan.polar_to_pixel(np.where(inside, fan.range_min + fan.range_max - r, 0.0), np.where(inside, a, 0.0))
    column = np.clip(np.floor(u).astype(np.intp), 0, fan.w - 1)
    row = np.clip(np.floor(v).astype(np.intp), 0, fan.height - 1)
    return row, column, inside


def range_flipped_image(image: NDArray[np.generic], fan: FanGeometry) -> NDArray[np.generic]:
    """``(H, W)`` ``image`` (a fan image of ``fan``) flipped in range: the pixel at range r and azimuth a gets what
    the image shows at ``range_min + range_max - r`` and a; pixels outside the fan are 0."""
    row, column, inside = _range_flip_index(fan)
    flipped = np.where(inside, np.asarray(image)[row, column], 0).astype(image.dtype)
    return np.ascontiguousarray(flipped)


def mirror_check(
    dataset: Dataset,
    frames: Sequence[Frame],
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    normal: CoarseResult,
    settings: CalibrationSettings,
    *,
    scale_m: float | None = None,
) -> MirrorCheck | None:
    """The coarse stage on the images flipped left-right, on the images flipped in range, on the clouds in the
    other convention (y and z negated) and, when the points lie mostly above the sonar, on the clouds with z negated
    alone, each against ``normal``: the run's own setup searched with the same ``settings`` on ``contexts`` (the
    frames' own contexts), so that each ratio compares two optima of one search. Each setup's target contrast at
    its own optimum comes with it (:class:`MirrorCheck`; its d_y shifts are shares of ``scale_m``, metres, by
    default the display range)."""
    if not contexts:
        return None
    base = _per_frame(normal)
    flip = np.array([1.0, -1.0, -1.0], dtype=np.float32)
    image = _alternative(
        dataset,
        [(frame, np.ascontiguousarray(frame.ping.image[:, ::-1]), frame.cloud.points) for frame in frames],
        start,
        base,
        settings,
        scale_m=scale_m,
    )
    cloud = _alternative(
        dataset,
        [(frame, frame.ping.image, (frame.cloud.points * flip).astype(np.float32)) for frame in frames],
        start,
        base,
        settings,
        scale_m=scale_m,
    )
    ranges = _alternative(
        dataset,
        [(frame, range_flipped_image(frame.ping.image, dataset.fan), frame.cloud.points) for frame in frames],
        start,
        base,
        settings,
        scale_m=scale_m,
    )
    if image is None or cloud is None:
        return None
    z = np.concatenate([np.asarray(frame.cloud.points, dtype=np.float64)[:, 2] for frame in frames])
    median_z = float(np.median(z)) if z.size else math.nan
    zflip: tuple[float, float, float] | None = None
    if math.isfinite(median_z) and median_z < 0:
        up = np.array([1.0, 1.0, -1.0], dtype=np.float32)
        zflip = _alternative(
            dataset,
            [(frame, frame.ping.image, (frame.cloud.points * up).astype(np.float32)) for frame in frames],
            start,
            base,
            settings,
            scale_m=scale_m,
        )
    return MirrorCheck(
        score=image[0],
        ratio=image[1],
        convention_score=cloud[0],
        convention_ratio=cloud[1],
        median_z_m=median_z,
        base_score=base,
        contrast=image[2],
        convention_contrast=cloud[2],
        base_contrast=target_contrast(contexts, normal.theta, scale_m=scale_m),
        zflip_score=zflip[0] if zflip is not None else math.nan,
        zflip_ratio=zflip[1] if zflip is not None else math.nan,
        zflip_contrast=zflip[2] if zflip is not None else math.nan,
        rangeflip_score=ranges[0] if ranges is not None else math.nan,
        rangeflip_ratio=ranges[1] if ranges is not None else math.nan,
        rangeflip_contrast=ranges[2] if ranges is not None else math.nan,
    )


def _wide_scale_search(
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    normal: CoarseResult,
    settings: CalibrationSettings,
    *,
    axis: int,
    scale_range: tuple[float, float],
    step: float,
) -> tuple[NDArray[np.float64], float, float]:
    """The coarse stage with one scale axis (``axis`` 2: ``s_r``, 3: ``s_alpha``) widened to ``scale_range`` in
    steps of ``step``; returns the best theta, its score per frame and that score over the normal one."""
    low, high = scale_range
    half = 0.5 * (high - low)
    if axis == 2:
        coarse = dataclasses.replace(settings.coarse, s_r_half_range=half, s_r_step=step)
    else:
        coarse = dataclasses.replace(settings.coarse, s_alpha_half_range=half, s_alpha_step=step)
    optimizer = dataclasses.replace(
        settings.optimizer,
        scale_min=min(low, settings.optimizer.scale_min),
        scale_max=max(high, settings.optimizer.scale_max),
    )
    wide_start = np.array(start, dtype=np.float64)
    wide_start[axis] = 0.5 * (low + high)
    result = coarse_search(contexts, wide_start, coarse, optimizer)
    score = _per_frame(result)
    base = _base_score(contexts, normal, settings)
    return np.asarray(result.theta, dtype=np.float64), score, score / base if base > 0 else math.inf


def range_check(
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    normal: CoarseResult,
    settings: CalibrationSettings,
    *,
    s_r_range: tuple[float, float] = (0.5, 2.0),
    scale_m: float | None = None,
) -> RangeCheck | None:
    """The coarse stage with a wide ``s_r`` axis (``s_r_range``, steps of 0.05), with the target contrasts
    (:func:`target_contrast`, d_y shifts shares of ``scale_m``, metres; default the display range) at its optimum
    and at the run's coarse theta ``normal.theta``."""
    if not contexts:
        return None
    theta, score, ratio = _wide_scale_search(
        contexts, start, normal, settings, axis=2, scale_range=s_r_range, step=0.05
    )
    s_r = float(theta[2])
    return RangeCheck(
        s_r=s_r,
        score=score,
        ratio=ratio,
        implied_range_m=contexts[0].fan.range_max / s_r,
        contrast=target_contrast(contexts, theta, scale_m=scale_m),
        own_contrast=target_contrast(contexts, normal.theta, scale_m=scale_m),
    )


def azimuth_check(
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    normal: CoarseResult,
    settings: CalibrationSettings,
    *,
    s_alpha_range: tuple[float, float] = (0.45, 2.25),
) -> AzimuthCheck | None:
    """The coarse stage with a wide ``s_alpha`` axis (``s_alpha_range``, steps of 0.1, as the coarse stage's own)."""
    if not contexts:
        return None
    theta, score, ratio = _wide_scale_search(
        contexts, start, normal, settings, axis=3, scale_range=s_alpha_range, step=0.1
    )
    s_alpha = float(theta[3])
    return AzimuthCheck(s_alpha=s_alpha, score=score, ratio=ratio, implied_hfov=contexts[0].fan.hfov / s_alpha)


_FOOTPRINT_BIN = math.radians(1.0)
_FOOTPRINT_RANGE = (0.3, 0.95)


def fan_footprint(images: Sequence[NDArray[np.generic]], fan: FanGeometry) -> FootprintCheck | None:
    """The azimuth span of the images' content (non-zero pixels), to compare with the stated ``fan.hfov``.

    Pixels between 0.3 and 0.95 of the display range (clear of the near-field blanking and the far edge) are
    binned by azimuth in 1 deg bins over the whole image, inside the stated fan or not; a bin holds content
    when more than half its pixels are non-zero, over all ``images`` together. The span runs from the widest
    content bin on the port side to the widest on the starboard side (a drawn fan is black outside its aperture).

    Args:
        images: ``(H, W)`` uint8 (or ``(H, W, 3)``) fan images of shape ``fan.shape``.
        fan: the stated fan geometry.

    Returns:
        The footprint, or ``None`` without images or without any content bin.
    """
    usable = [np.asarray(image) for image in images if np.asarray(image).shape[:2] == fan.shape]
    if not usable:
        return None
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    low, high = _FOOTPRINT_RANGE
    keep = (r >= low * fan.range_max) & (r < high * fan.range_max)
    bins = np.floor(a[keep] / _FOOTPRINT_BIN).astype(np.intp)
    offset = int(bins.min())
    bins -= offset
    counts = np.bincount(bins)
    lit = np.zeros(counts.shape, dtype=np.float64)
    for image in usable:
        grey = image if image.ndim == 2 else image.max(axis=2)
        lit += np.bincount(bins, weights=(grey[keep] > 0).astype(np.float64), minlength=counts.size)
    share = lit / np.maximum(1, counts * len(usable))
    content = np.flatnonzero((share > 0.5) & (counts > 0))
    if content.size == 0:
        return None
    port = (content.min() + offset) * _FOOTPRINT_BIN
    starboard = (content.max() + offset + 1) * _FOOTPRINT_BIN
    return FootprintCheck(implied_hfov=float(starboard - port), stated_hfov=fan.hfov, n_pings=len(usable))


def offset_check(
    dataset: Dataset,
    theta: NDArray[np.float64],
    settings: CalibrationSettings,
    *,
    given_s: float,
    cloud_indices: Sequence[int],
    half_range_s: float = 2.0,
    step_s: float = 0.25,
) -> OffsetCheck | None:
    """A light lag scan around the given offset: ``given_s +- half_range_s`` in ``step_s`` steps, each lag's pairing of
    ``cloud_indices`` scored with the cheap score after one local refit of ``theta`` (one level of
    :func:`~fls3d.calib.coarse.refine_cheap`; see :mod:`fls3d.calib.timeoffset` for why the refit matters)."""
    if not cloud_indices or not dataset.pings:
        return None
    wanted = sorted({int(i) for i in cloud_indices})
    cache: dict[tuple[int, int], FrameContext | None] = {}
    lags = given_s + step_s * np.arange(-round(half_range_s / step_s), round(half_range_s / step_s) + 1)
    scores = []
    for lag in lags:
        contexts = []
        # only the wanted clouds' frames are built (a lazily read recording is never read whole per lag)
        paired = dataset.frames(time_offset_s=float(lag)).frames_of_clouds(wanted)
        for frame in paired:
            pair = (frame.index, frame.fls_index)
            if pair not in cache:
                cache[pair] = _contexts([(frame, frame.ping.image)], dataset, settings)[0]
            context = cache[pair]
            if context is not None:
                contexts.append(context)
        if not contexts:
            scores.append(math.inf)
            continue
        _, value, _ = refine_cheap(contexts, theta, settings.coarse, settings.optimizer, levels=(1.0,))
        scores.append(value / len(contexts))
    values = np.array(scores)
    if not np.isfinite(values).any():
        return None
    given_index = int(np.argmin(np.abs(lags - given_s)))
    best = int(np.argmin(values))
    given_score = float(values[given_index])
    return OffsetCheck(
        given_s=given_s,
        best_s=float(lags[best]),
        given_score=given_score,
        best_score=float(values[best]),
        ratio=float(values[best]) / given_score if math.isfinite(given_score) and given_score > 0 else 0.0,
    )


def setup_check_settings(settings: CalibrationSettings) -> CalibrationSettings:
    """The settings the setup checks build their contexts with: the run's, with the FLS percentile mask.

    The checks compare coarse scores of alternative setups, and their thresholds were measured with the percentile
    mask: on the clean simulator a good run's mirror and convention ratios were 4.4 with it and only 1.5 and 1.0
    with the background-relative target detector, whose mask keeps unlabelled structure that fits a mirrored
    image almost as well (a mirrored run scored 0.22 against 0.67; docs/design.md, "Verdicts").
    """
    fls = dataclasses.replace(settings.fls, detector="percentile")
    return dataclasses.replace(settings, fls=fls)


def run_setup_checks(
    dataset: Dataset,
    frames: Sequence[Frame],
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    coarse: CoarseResult,
    settings: CalibrationSettings,
    *,
    given_offset_s: float | None,
    scale_m: float | None = None,
) -> SetupChecks:
    """Run every check of the module docstring on the coarse stage's ``frames`` and ``contexts``.

    To stay near the coarse stage's cost the checks' searches use twice the grid steps in d_y and psi, refine
    one grid cell instead of ``n_candidates`` and use at most 100 points per frame. The run's own setup is searched
    the same way once, for the negative control's true pairing and as the base of the mirror, convention and
    z alternatives (all on the same frames: on half of them, as before session 6, a good realistic run's ratios
    scattered down to 1.15).

    Args:
        dataset: the recording.
        frames: the frames the coarse stage used (same order as ``contexts``), in time order.
        contexts: their contexts.
        start: ``(4,)`` the run's start theta.
        coarse: the run's coarse result on ``contexts``.
        settings: calibration settings.
        given_offset_s: the time offset when the user gave one (the lag scan runs), ``None`` when it was estimated.
        scale_m: the length the target contrasts' d_y shifts are shares of (:func:`check_scale_m` of the run's own
            target contexts), metres; ``None``: the display range.
    """
    import time

    began = time.perf_counter()
    light = dataclasses.replace(
        settings,
        coarse=dataclasses.replace(
            settings.coarse,
            n_candidates=1,
            n_points=min(settings.coarse.n_points, _CHECK_POINTS),
            dy_step_m=2 * settings.coarse.dy_step_m,
            psi_step=2 * settings.coarse.psi_step,
        ),
    )
    # the run's own setup searched as every alternative is: the control's true pairing and the mirror check's base
    own = coarse_search(contexts, start, light.coarse, light.optimizer) if contexts else None
    control = negative_control(dataset, frames, contexts, start, coarse, light, true_result=own)
    mirror = mirror_check(dataset, frames, contexts, start, own, light, scale_m=scale_m) if own is not None else None
    range_scale = range_check(contexts, start, coarse, light, scale_m=scale_m)
    azimuth_scale = azimuth_check(contexts, start, coarse, light)
    footprint = fan_footprint([frame.ping.image for frame in frames], dataset.fan)
    offset = None
    if given_offset_s is not None:
        offset = offset_check(
            dataset, coarse.theta, light, given_s=given_offset_s, cloud_indices=[frame.index for frame in frames]
        )
    return SetupChecks(
        control=control,
        mirror=mirror,
        range_scale=range_scale,
        offset=offset,
        seconds=time.perf_counter() - began,
        azimuth_scale=azimuth_scale,
        footprint=footprint,
    )


def overlap_at(
    dataset: Dataset,
    frames: Sequence[Frame],
    theta: NDArray[np.float64],
    settings: CalibrationSettings,
    *,
    scale_m: float | None = None,
) -> Overlap:
    """Mean Table II coverage and IoU of ``theta`` on ``frames``, with the whole-target FLS mask (the definition of
    :mod:`fls3d.evaluate.contours`, whose percentile is :data:`fls3d.features.WHOLE_TARGET_PERCENTILE`, kept to the
    same area in square metres on a fan larger than the default one: :func:`whole_target_percentile`).

    The contrasts' d_y shifts are shares of ``scale_m`` (metres; by default :func:`check_scale_m` of the frames'
    target contexts).
    """
    # Table II's definition (fls3d.evaluate.contours.evaluation_settings): the percentile mask, whatever detector
    # the run used, so that the thresholds measured on it keep their meaning; its share of the fan follows the
    # fan's area, so that it holds the same square metres as on the fan those thresholds were measured on.
    percentile = whole_target_percentile(dataset.fan)
    mask = dataclasses.replace(settings.fls.mask, percentile=percentile)
    whole = dataclasses.replace(settings, fls=dataclasses.replace(settings.fls, mask=mask, detector="percentile"))
    theta = np.asarray(theta, dtype=np.float64)
    target_contexts = [c for c in _contexts([(f, f.ping.image) for f in frames], dataset, settings) if c is not None]
    scale = (
        check_scale_m(dataset.fan.range_max, [context.target_range_m for context in target_contexts])
        if scale_m is None
        else scale_m
    )
    wrong = []
    for dy_share, dpsi in CONTRAST_SHIFTS:
        shifted = theta.copy()
        shifted[0] += dy_share * scale
        shifted[1] += dpsi
        wrong.append(shifted)
    whole_contexts = [c for c in _contexts([(f, f.ping.image) for f in frames], dataset, whole) if c is not None]
    if not whole_contexts:
        return Overlap(coverage=math.nan, iou=math.nan, n_frames=0, scale_m=scale, whole_percentile=percentile)
    coverage, iou = [], []
    for context in whole_contexts:
        losses = evaluate(context, theta).by_name()
        coverage.append(1.0 - float(losses["coverage"]))
        iou.append(1.0 - float(losses["iou"]))
    wrong_coverage = [
        float(np.mean([1.0 - float(evaluate(context, other).by_name()["coverage"]) for context in whole_contexts]))
        for other in wrong
    ]
    covered = _covered
    target = float(np.mean([covered(context, theta) for context in target_contexts])) if target_contexts else math.nan
    wrong_target = [
        float(np.mean([covered(context, other) for context in target_contexts])) for other in wrong if target_contexts
    ]
    mean_coverage = float(np.mean(coverage))
    return Overlap(
        coverage=mean_coverage,
        iou=float(np.mean(iou)),
        n_frames=len(coverage),
        target_coverage=target,
        contrast=_contrast(mean_coverage, wrong_coverage),
        target_contrast=_contrast(target, wrong_target),
        scale_m=scale,
        whole_percentile=percentile,
    )


# A wrong theta whose coverage is below this counts as this: a ratio over an empty overlap means nothing.
_CONTRAST_FLOOR = 0.01


def _contrast(at_result: float, at_wrong: Sequence[float]) -> float:
    if not at_wrong or not math.isfinite(at_result):
        return math.nan
    return at_result / max(max(at_wrong), _CONTRAST_FLOOR)


def beyond_aperture_share(frames: Sequence[Frame], fan: FanGeometry) -> float:
    """Share of ``frames``' finite cloud points, within the fan's display range, whose azimuth in the 3D sonar's
    own frame (``atan2(y, x)``, FRD) lies beyond the FLS's half aperture (0 to 1; NaN without points).

    It reads the two sensors' views, not a theta (:func:`fls3d.calib.start_pick.beside_fan_count`), so a yawed
    mount on a fan wider than the cloud never trips it: 0 on the default 130 deg fan, whose +-65 deg holds the
    3D-15's +-45 deg. A narrower fan (an M750d's 1.2 MHz 70 deg) cuts objects the cloud still shows, and the
    fit can squeeze the cloud into the fan (docs/design/calib.md, "Setups nobody tuned on, session 10").
    """
    beside = total = 0
    for frame in frames:
        points = np.asarray(frame.cloud.points, dtype=np.float64)
        counted = beside_fan_count(points[:, 0], points[:, 1], fan)
        beside, total = beside + counted[0], total + counted[1]
    return beside / total if total else math.nan
