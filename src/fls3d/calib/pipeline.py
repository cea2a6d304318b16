"""Dataset-level calibration driver (pure: no file I/O; the CLI reads, writes and resumes).

Stages:

1. pair the clouds with the FLS pings (``time_offset`` seconds, or 0 first for ``"auto"``) and apply ``frames``;
2. build the contexts of a few frames with targets, spread evenly over the recording;
3. coarse global stage on them from the start (:func:`~fls3d.calib.coarse.coarse_search`);
4. loss weights around the coarse theta (:func:`~fls3d.calib.weights.estimate_weights`);
5. for ``"auto"``: scan lags (:func:`~fls3d.calib.timeoffset.estimate_time_offset`), re-pair, redo 2-4;
6. per-frame bounded Powell from the coarse theta, in parallel (:mod:`fls3d.calib.parallel`), reusing the
   ``known_results`` of an interrupted run that carry the same run key;
7. robust consolidation (:func:`~fls3d.calib.consolidate.consolidate`);
8. joint refinement from the median on frames spread over the recording
   (:func:`~fls3d.calib.optimize.refine_jointly`); the interval spans the median's and its own;
9. held-out check: frames scored at the start and at the median of the *other* folds' estimates (the joint
   refinement is fitted on frames that may be held out, so it is judged by its own loss, ``joint``); a warning
   when the result does not score better than the start.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent import futures as concurrent_futures
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.checks import (
    Overlap,
    SetupChecks,
    beyond_aperture_share,
    check_scale_m,
    cloud_units_hint,
    overlap_at,
    run_setup_checks,
    setup_check_settings,
)
from fls3d.calib.coarse import CoarseResult, coarse_search, theta_bounds
from fls3d.calib.consolidate import Consolidated, consolidate
from fls3d.calib.context import FrameContext, FrameSkippedError, build_frame_context, shows_structure
from fls3d.calib.errors import CalibrationError
from fls3d.calib.optimize import JointEstimate, frame_objective, refine_jointly
from fls3d.calib.parallel import (
    FrameJob,
    FrameResult,
    ScoreJob,
    run_frame_job,
    run_parallel,
    score_frame_job,
    start_workers,
)
from fls3d.calib.selection import face_plane_distance
from fls3d.calib.settings import PARAMETER_NAMES, CalibrationSettings
from fls3d.calib.start_pick import pick_start
from fls3d.calib.timeoffset import TimeOffsetResult, estimate_time_offset, lag_uncertainty, target_speed
from fls3d.calib.trend import frame_trend
from fls3d.calib.verdict import SLIDE_NEAR_SHARE, Verdict, judge
from fls3d.calib.weights import LossWeights, estimate_weights
from fls3d.data import Dataset, Frame, FrameSequence, spread_positions
from fls3d.geometry import Calibration, FanGeometry

__all__ = [
    "CalibrationResult",
    "FrameRecord",
    "ProgressCallback",
    "calibrate_dataset",
    "contexts_units",
    "frame_key",
    "run_key",
]

_OFFSET_UNCERTAINTY_S = 0.1
"""An estimated time offset whose 95 % uncertainty exceeds this (or twice the scan's resolution) is not applied."""
_OVERLAP_FRAMES = 8
"""Accepted frames the Table II overlap of the verdict is measured on."""

_T = TypeVar("_T")

ProgressCallback = Callable[[str, int, int], None]
"""``(stage, done, total)``, called as the calibration advances."""


@dataclass(frozen=True)
class FrameRecord:
    """A frame's result and whether the consolidation used it.

    Attributes:
        result: the per-frame result.
        accepted: True when the estimate entered the median.
        reason: why it was not (skipped or outlier); empty when accepted.
    """

    result: FrameResult
    accepted: bool
    reason: str


@dataclass(frozen=True)
class CalibrationResult:
    """A consolidated calibration with its uncertainty and provenance.

    Attributes:
        calibration: the consolidated theta.
        start: the start (identity or the user's guess).
        spread: ``(4,)`` robust standard deviation of the accepted per-frame estimates (m, rad, -, -).
        interval95: ``(4, 2)`` 95 % interval of theta (see :mod:`fls3d.calib.consolidate`; m, rad, -, -).
        frames: one record per frame considered, in frame order.
        frames_total: frames considered (after the ``frames`` selection).
        time_offset_s: the time offset used (given or estimated), seconds.
        time_offset: the scan, when the offset was estimated.
        coarse: the coarse stage's outcome.
        weights: the loss weights used.
        loss_start: mean weighted loss of the start on the held-out frames.
        loss_final: mean weighted loss on the held-out frames of the per-fold medians (cross-fitted; the joint
            refinement is not cross-fitted, its own before/after loss is in ``joint``).
        n_held_out: frames in the held-out comparison.
        warnings: things the user should know (the result not better than the start, few inliers, ...).
        settings: the settings used.
        key: the run key the per-frame results carry (resume only reuses results with the same key).
        joint: the joint refinement's outcome (``None`` when switched off).
        verdict: pass / warn / fail with the reasons (:mod:`fls3d.calib.verdict`).
        checks: the setup checks and negative control (:mod:`fls3d.calib.checks`; ``None`` when switched off).
        overlap: Table II coverage and IoU at the result.
        frames_reused: per-frame results taken from ``known_results`` instead of recomputed.
    """

    calibration: Calibration
    start: Calibration
    spread: NDArray[np.float64]
    interval95: NDArray[np.float64]
    frames: tuple[FrameRecord, ...]
    frames_total: int
    time_offset_s: float
    time_offset: TimeOffsetResult | None
    coarse: CoarseResult
    weights: LossWeights
    loss_start: float
    loss_final: float
    n_held_out: int
    warnings: tuple[str, ...]
    settings: CalibrationSettings
    key: str
    joint: JointEstimate | None = None
    verdict: Verdict | None = None
    checks: SetupChecks | None = None
    overlap: Overlap | None = None
    frames_reused: int = 0

    @property
    def frames_used(self) -> int:
        """Frames whose estimate entered the median."""
        return sum(record.accepted for record in self.frames)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``calibration.json`` (without the version, which the writer adds)."""
        names = ("dy", "psi", "radius_scale", "az_scale")
        theta = self.calibration.as_array()
        return {
            "params": dict(zip(names, map(float, theta), strict=True)),
            "spread": dict(zip(names, map(float, self.spread), strict=True)),
            "interval95": {
                name: [float(low), float(high)] for name, (low, high) in zip(names, self.interval95, strict=True)
            },
            "frames_used": self.frames_used,
            "frames_total": self.frames_total,
            "time_offset_s": self.time_offset_s,
            "time_offset_scan": None
            if self.time_offset is None
            else {
                "offset_s": self.time_offset.offset_s,
                "resolution_s": self.time_offset.resolution_s,
                "at_edge": self.time_offset.at_edge,
                "widenings": self.time_offset.widenings,
                "n_frames": self.time_offset.n_frames,
                "uncertainty_s": _finite_or_none(self.time_offset.uncertainty_s),
            },
            "start": dict(zip(names, map(float, self.start.as_array()), strict=True)),
            "coarse": {
                "params": dict(zip(names, map(float, self.coarse.theta), strict=True)),
                "score": self.coarse.score,
                "start_score": self.coarse.start_score,
                "n_grid": self.coarse.n_grid,
                "n_frames": self.coarse.n_frames,
            },
            "joint_refinement": None
            if self.joint is None
            else {
                "n_frames": self.joint.n_frames,
                "n_evaluations": self.joint.n_evaluations,
                "loss_start": _finite_or_none(self.joint.loss_start),
                "loss": _finite_or_none(self.joint.loss),
            },
            "loss_start": _finite_or_none(self.loss_start),
            "loss_final": _finite_or_none(self.loss_final),
            "n_held_out": self.n_held_out,
            "weights": self.weights.to_dict(),
            "warnings": list(self.warnings),
            "settings": self.settings.to_dict(),
            "key": self.key,
            "frames_reused": self.frames_reused,
            "checks": None if self.checks is None else _checks_dict(self.checks),
            "verdict": None if self.verdict is None else self.verdict.to_dict(),
        }


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _checks_dict(checks: SetupChecks) -> dict[str, Any]:
    def plain(item: Any) -> Any:
        if item is None:
            return None
        return {
            name: (_finite_or_none(value) if isinstance(value, float) else value)
            for name, value in dataclasses.asdict(item).items()
        }

    return {
        "negative_control": plain(checks.control),
        "mirror": plain(checks.mirror),
        "range_scale": plain(checks.range_scale),
        "azimuth_scale": plain(checks.azimuth_scale),
        "fan_footprint": plain(checks.footprint),
        "time_offset": plain(checks.offset),
        "seconds": checks.seconds,
    }


def run_key(
    settings: CalibrationSettings,
    start: NDArray[np.float64],
    coarse: NDArray[np.float64],
    weights: LossWeights,
    time_offset_s: float,
) -> str:
    """A short hash of everything a per-frame result depends on besides its frame."""
    payload = json.dumps(
        {
            "settings": settings.to_dict(),
            "start": [float(x) for x in start],
            "coarse": [float(x) for x in coarse],
            "weights": weights.to_dict(),
            "time_offset_s": float(time_offset_s),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def frame_key(run: str, frame: Frame) -> str:
    """The key of one frame's result: the run key and a digest of the frame's own data (its FLS image and cloud,
    bytes and shapes), so a resumed run recomputes exactly the frames whose data changed."""
    digest = hashlib.sha256(run.encode())
    for array in (np.ascontiguousarray(frame.ping.image), np.ascontiguousarray(frame.cloud.points)):
        digest.update(str((array.dtype.str, array.shape)).encode())
        digest.update(array.tobytes())
    digest.update(str(frame.fls_index).encode())
    return digest.hexdigest()[:16]


def _joint_interval(interval: NDArray[np.float64], shift: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 95 % interval after the joint refinement moved the estimate by ``shift`` from the frames' median.

    The union of the median's interval and the same interval moved with the estimate: the two estimators read
    the same frames, so how far they disagree is a measured share of the error that the frames' spread does not
    show (a bias common to every frame moves the joint optimum and the median differently); shifting the
    interval alone left the truth outside it whenever the median had been the closer one.
    """
    moved = interval + shift[:, None]
    return np.stack([np.minimum(interval[:, 0], moved[:, 0]), np.maximum(interval[:, 1], moved[:, 1])], axis=1)


def _valley_interval(interval: NDArray[np.float64], shift: NDArray[np.float64]) -> NDArray[np.float64]:
    """The interval of :func:`_joint_interval` extended by ``shift`` beyond the joint estimate as well, so that
    it reaches as far on the far side of the estimate as the frames' median lies on the near side.

    On a wall or hull the objective is a long shallow valley along the structure (a slide in d_y that psi, s_r and
    s_alpha take up); the per-frame estimates stop along it, their median lies several centimetres up the valley,
    and the joint optimum of the mean loss moves back down it, but on the random wall seeds it still ended
    1.7-3 cm off the truth, beyond itself as seen from the median (docs/design/calib.md, "Walls and hulls,
    session 5"). How far the two estimators disagree is the measured length of the valley's uncertain stretch;
    the error of the joint estimate can be as large in either direction, not only towards the median.
    """
    return _joint_interval(interval, shift)


_VALLEY_STEPS = 13
"""Points of the joint loss sampled along the wall's valley (:func:`_valley_search`)."""
_VALLEY_SPAN = 2.0
"""They reach this many robust spreads of the frames' estimates either side of the joint estimate."""
_VALLEY_MIN_PX = 2.0
"""The sampled stretch reaches at least this far either side, pixel units (frames that agree closely)."""


def _valley_search(
    mean_loss: Callable[[NDArray[np.float64]], float],
    theta: NDArray[np.float64],
    estimates: NDArray[np.float64],
    units: NDArray[np.float64],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> tuple[NDArray[np.float64], float]:
    """The minimum of a parabola fitted to the joint loss along the wall's valley, through ``theta``.

    On a wall or hull the frames' estimates scatter along one direction (a slide along the structure that psi,
    s_r and s_alpha take up) and the mean loss along it is flat and rugged at the 0.1 px scale (the MI's
    quantisation): Powell stops at the first dip near its start. On the random wall seeds the joint refinement,
    started at the frames' median several centimetres up the valley, ended 1.0-1.6 cm farther from the truth
    than the joint optimum found from the truth itself (docs/design/calib.md, "Walls and hulls, session 6"). A
    least-squares parabola over a stretch of the valley averages the ruggedness out: the direction is the first
    principal axis of the accepted estimates (``estimates``: ``(n, 4)``) in pixel units (``units``: ``(4,)``,
    :func:`contexts_units`), the stretch ``_VALLEY_SPAN`` robust spreads along it either side of ``theta`` (at
    least ``_VALLEY_MIN_PX``). The vertex is kept inside the stretch; a parabola that opens downwards gives the
    best sampled point. ``mean_loss``: theta -> the mean weighted loss of the joint refinement's frames;
    ``bounds``: the problem's ``(lower, upper)``.

    Returns:
        ``(theta, mean loss there)``; ``theta`` itself and NaN with fewer than 3 estimates or a sampled loss
        that is not finite.
    """
    if estimates.shape[0] < 3:
        return theta, math.nan
    lower, upper = bounds
    offsets = (estimates - np.median(estimates, axis=0)) / units
    _, _, axes = np.linalg.svd(offsets, full_matrices=False)
    axis = axes[0]
    along = offsets @ axis
    spread = 1.4826 * float(np.median(np.abs(along - np.median(along))))
    reach = max(_VALLEY_SPAN * spread, _VALLEY_MIN_PX)
    steps = np.linspace(-reach, reach, _VALLEY_STEPS)
    return _parabola_along(mean_loss, theta, units * axis, steps, (lower, upper), downward="best sample")


def _parabola_along(
    mean_loss: Callable[[NDArray[np.float64]], float],
    theta: NDArray[np.float64],
    direction: NDArray[np.float64],
    steps: NDArray[np.float64],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64]],
    *,
    downward: str,
) -> tuple[NDArray[np.float64], float]:
    """``theta`` moved along ``direction`` (``(4,)``, theta units per step unit) to the vertex of the least-squares
    parabola of ``mean_loss`` sampled at ``theta + direction * steps`` (``steps`` symmetric, increasing; each
    sample clipped to ``bounds``); the vertex is kept within the steps' reach. Where the parabola opens
    downwards: ``downward="best sample"`` takes the best sampled step, ``"stay"`` keeps ``theta`` (NaN loss).

    Returns:
        ``(theta, mean loss there)``; ``theta`` and NaN where a sampled loss is not finite.
    """
    lower, upper = bounds
    reach = float(steps[-1])
    losses = np.array([mean_loss(np.clip(theta + direction * step, lower, upper)) for step in steps])
    if not np.isfinite(losses).all():
        return theta, math.nan
    curvature, slope, _ = np.polyfit(steps, losses, 2)
    if curvature > 0:
        best = float(np.clip(-slope / (2.0 * curvature), -reach, reach))
    elif downward == "best sample":
        best = float(steps[int(np.argmin(losses))])
    else:
        return theta, math.nan
    moved: NDArray[np.float64] = np.clip(theta + direction * best, lower, upper)
    return moved, mean_loss(moved)


_PSI_POLISH_STEPS = 9
"""Values of psi at which :func:`_psi_polish` samples the joint loss."""


def _psi_polish(
    mean_loss: Callable[[NDArray[np.float64]], float],
    theta: NDArray[np.float64],
    half_span: float,
    bounds: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> tuple[NDArray[np.float64], float]:
    """Move psi alone to the vertex of the least-squares parabola of the joint loss over ``psi +- half_span`` (rad).

    Near its optimum the mean loss of the joint refinement's frames is flat to a part in a thousand and rugged at
    the 0.1 px scale (the MI's quantisation); Powell stops on the first ripple, so where it stops on the plateau
    depends on its start (the blocks default case, docs/design/calib.md "Issue 10 floor scenes, session 6"). The
    parabola through ``_PSI_POLISH_STEPS`` samples averages the ripples out. The vertex is kept inside the span;
    ``theta`` is kept where the parabola opens downwards.

    Returns:
        ``(theta, mean loss there)``; ``theta`` and NaN where nothing moved (a downward parabola, a sampled loss
        that is not finite).
    """
    steps = np.linspace(-half_span, half_span, _PSI_POLISH_STEPS)
    return _parabola_along(mean_loss, theta, np.array([0.0, 1.0, 0.0, 0.0]), steps, bounds, downward="stay")


def _image_formation_interval(
    contexts: Sequence[FrameContext],
    theta: NDArray[np.float64],
    interval: NDArray[np.float64],
    weights: LossWeights,
    settings: CalibrationSettings,
) -> NDArray[np.float64]:
    """``interval`` widened by how far the joint optimum moves under the other image-formation model.

    The pulse's ringing tail is a property of the sensor the recording does not reveal (the mutual information
    cannot fit it, docs/design/calib.md), and it moves the optimum of the objective the same way on every frame,
    so no spread over frames shows it. The joint optimum is therefore also found with the other model (``mi_psf``,
    the cloud drawn with the tail of ``LossSettings.psf_tail_power``, when the objective is ``mi``; ``mi`` when it
    is ``mi_psf``), from ``theta``, and the interval becomes the union of itself and itself moved by that
    difference: a measured sensitivity to the unknown tail, not a factor.
    """
    check = settings.psf_check
    if check.n_frames == 0 or not contexts:
        return interval
    weighted = {name for name, weight in zip(weights.names, weights.weights, strict=True) if weight > 0}
    other = "mi" if "mi_psf" in weighted else "mi_psf"
    alternative = LossWeights((other,), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    chosen = [contexts[i] for i in spread_positions(len(contexts), check.n_frames)]
    moved = refine_jointly(chosen, theta, alternative, check, settings.optimizer).theta
    return _joint_interval(interval, moved - theta)


def _bridge(
    contexts: Sequence[FrameContext],
    coarse_theta: NDArray[np.float64],
    weights: LossWeights,
    settings: CalibrationSettings,
) -> NDArray[np.float64]:
    """The per-frame start: a joint search of the weighted loss on the coarse stage's frames from its theta.

    The cheap score's optimum is not the objective's: in the realistic world (the seabed band and clutter in the
    FLS mask, echo tails behind the targets) it lay 6-15 cm, 1-4 deg and 1-3 % off the truth, outside the
    per-frame search box (``OptimizerSettings.box_px``), so every frame ended on the box's edge. The joint loss
    of a few frames is smooth enough for a wide box (``settings.bridge``; docs/design/calib.md).
    """
    if settings.bridge.n_frames == 0 or not contexts:
        return coarse_theta
    chosen = [contexts[i] for i in spread_positions(len(contexts), settings.bridge.n_frames)]
    return refine_jointly(chosen, coarse_theta, weights, settings.bridge, settings.optimizer).theta


def _probe_contexts(
    frames: Sequence[Frame],
    dataset: Dataset,
    settings: CalibrationSettings,
    wanted: int,
    *,
    coarse: bool = False,
    all_usable: bool = False,
) -> tuple[list[FrameContext], Counter[str]]:
    """Contexts of up to ``wanted`` frames with targets, spread over ``frames``; falls back to every frame.

    ``coarse`` also builds the coarse stage's maps (see :class:`~fls3d.calib.context.CoarseMaps`).
    ``all_usable``: every frame is known to give a context with ``settings`` (the per-frame stage built one from
    the same image, cloud and settings), so only the frames the spread would keep are built; should one fail
    after all, the full search below runs and the choice is the same as without the flag.
    """
    if all_usable:
        kept = _usable_positions(len(frames), wanted)
        try:
            return [
                build_frame_context(
                    frames[p].ping.image,
                    frames[p].cloud.points,
                    dataset.fan,
                    settings,
                    index=frames[p].index,
                    coarse=coarse,
                )
                for p in kept
            ], Counter()
        except FrameSkippedError:
            pass
    contexts: list[FrameContext] = []
    built: list[Frame] = []  # the contexts' frames (at most three times the frames kept; not read twice)
    reasons: Counter[str] = Counter()
    tried: set[int] = set()
    for positions in (spread_positions(len(frames), 3 * wanted), list(range(len(frames)))):
        for position in positions:
            if position in tried:
                continue
            tried.add(position)
            frame = frames[position]
            try:
                # without the coarse maps: up to three times the frames kept are built, and the maps (about half
                # a context's cost) are added to the kept ones below
                contexts.append(
                    build_frame_context(frame.ping.image, frame.cloud.points, dataset.fan, settings, index=frame.index)
                )
                built.append(frame)
            except FrameSkippedError as skipped:
                reasons[str(skipped)] += 1
            if len(contexts) >= 3 * wanted or (contexts and len(tried) >= 3 * wanted and len(contexts) >= wanted):
                break
        if contexts:
            break
    if len(contexts) > wanted:
        kept = spread_positions(len(contexts), wanted)
        contexts, built = [contexts[i] for i in kept], [built[i] for i in kept]
    if coarse:
        # the same context (looked up in this process's recent contexts, or built again: it is a deterministic
        # function of the frame and the settings) with the coarse maps
        contexts = [
            build_frame_context(
                frame.ping.image, frame.cloud.points, dataset.fan, settings, index=frame.index, coarse=True
            )
            for frame in built
        ]
    return contexts, reasons


def _no_target_error(frames: Sequence[Frame], reasons: Counter[str], range_max_m: float) -> CalibrationError:
    summary = "; ".join(f"{reason} ({count} frames)" for reason, count in reasons.most_common(3))
    units = cloud_units_hint(frames, range_max_m=range_max_m)
    if units is not None:
        return CalibrationError(f"no usable frame among {len(frames)}: {units}")
    return CalibrationError(
        f"no usable frame among {len(frames)}: {summary or 'no frame'}. Check the FLS threshold settings, the "
        "display range (--range-max) and that the targets are in view"
    )


def _slice_text(selection: slice | None) -> str:
    if selection is None:
        return ":"
    parts = ["" if value is None else str(value) for value in (selection.start, selection.stop, selection.step)]
    return ":".join(parts[:2] if selection.step is None else parts)


def _select(frames: FrameSequence, selection: slice | None) -> FrameSequence:
    return frames if selection is None else frames[selection]


def calibrate_dataset(
    dataset: Dataset,
    *,
    settings: CalibrationSettings | None = None,
    start: Calibration | None = None,
    time_offset: float | Literal["auto"] = 0.0,
    frames: slice | None = None,
    n_jobs: int = 1,
    scheduler: str | None = None,
    known_results: Iterable[FrameResult] = (),
    on_result: Callable[[FrameResult], None] | None = None,
    on_progress: ProgressCallback | None = None,
    checks: bool = True,
) -> CalibrationResult:
    """Calibrate the FLS against the 3D sonar over a dataset (see the module docstring for the stages).

    Args:
        dataset: both sonars' streams and the FLS fan geometry.
        settings: all calibration settings (defaults: :class:`CalibrationSettings`).
        start: the start theta (default: identity).
        time_offset: seconds added to the 3D-sonar stamps before pairing, or ``"auto"`` to estimate it.
        frames: a slice of the paired frames to use (positions in cloud order).
        n_jobs: local worker processes for the per-frame stage.
        scheduler: a Dask scheduler address instead of local workers (optional ``cluster`` extra).
        known_results: per-frame results of an earlier, interrupted run; those whose key (:func:`frame_key`: the
            run key and a digest of the frame's image and cloud) matches are reused instead of recomputed.
        on_result: called with every new per-frame result, as soon as it is ready (to persist it).
        on_progress: called as ``(stage, done, total)``.
        checks: run the setup checks and the negative control (about the coarse stage's cost again); the
            verdict then rests on the remaining checks only.

    Raises:
        CalibrationError: no FLS pings or clouds, no frame with a target, invalid options.
    """
    settings = settings or CalibrationSettings()
    start_calibration = start or Calibration.identity()
    start_theta = start_calibration.as_array()
    progress = on_progress or (lambda stage, done, total: None)
    if not dataset.pings:
        raise CalibrationError("the dataset has no FLS images: calibration needs both sonars")
    if not dataset.clouds:
        raise CalibrationError("the dataset has no 3D-sonar clouds")
    lower, upper = theta_bounds(settings.optimizer)
    if np.any(start_theta < lower) or np.any(start_theta > upper):
        raise CalibrationError(
            f"the start (--init) d_y {start_theta[0]:g} m, psi {math.degrees(start_theta[1]):g} deg, s_r "
            f"{start_theta[2]:g}, s_alpha {start_theta[3]:g} lies outside the search bounds (|d_y| <= {upper[0]:g} m, "
            f"|psi| <= {math.degrees(upper[1]):.0f} deg, scales in [{lower[2]:g}, {upper[2]:g}])"
        )
    if not (time_offset == "auto" or (isinstance(time_offset, int | float) and math.isfinite(time_offset))):
        raise CalibrationError(f"time_offset must be a number of seconds or 'auto', got {time_offset!r}")
    warnings: list[str] = []
    offset = 0.0 if time_offset == "auto" else float(time_offset)
    wanted = max(settings.coarse.n_frames, settings.weights.n_frames)

    def prepare(
        lag: float,
        *,
        after_coarse: Callable[[FrameSequence, list[FrameContext], CoarseResult], None] | None = None,
    ) -> tuple[FrameSequence, list[FrameContext], CoarseResult, LossWeights, NDArray[np.float64]]:
        paired = dataset.frames(time_offset_s=lag)
        selected = _select(paired, frames)
        if not selected:
            raise CalibrationError(
                f"the frame selection (--frames) {_slice_text(frames)} leaves no frame of the {len(paired)} paired "
                "frames (START:STOP:STEP counts paired frames from 0; negative numbers count from the end; STOP must "
                "exceed START for a positive step)"
            )
        progress("coarse", 0, 1)
        contexts, reasons = _probe_contexts(selected, dataset, settings, wanted, coarse=True)
        if not contexts:
            raise _no_target_error(selected, reasons, dataset.fan.range_max)
        coarse = coarse_search(contexts[: settings.coarse.n_frames], start_theta, settings.coarse, settings.optimizer)
        coarse = pick_start(
            contexts[: settings.coarse.n_frames], contexts, coarse, start=start_theta, settings=settings
        )
        contexts = [context.without_coarse() for context in contexts]  # the maps live only during the stage
        progress("coarse", 1, 1)
        if after_coarse is not None:
            after_coarse(selected, contexts, coarse)
        weights = estimate_weights(
            [contexts[i] for i in spread_positions(len(contexts), settings.weights.n_frames)],
            coarse.theta,
            settings.weights,
        )
        return selected, contexts, coarse, weights, _bridge(contexts, coarse.theta, weights, settings)

    given_offset = offset
    concurrent = n_jobs > 1 or scheduler is not None
    # the local pool starts beside the coarse stage, not at the per-frame stage's first job
    workers_ready = start_workers(n_jobs=n_jobs, scheduler=scheduler)
    # The setup checks read only the coarse stage's result and frames: with more than one job they run in a thread
    # of this process from the end of the coarse search, beside the weights, the bridge and the per-frame stage
    # (whose work is in the workers), instead of after it. Not with an estimated time offset, where the time
    # offset and then the per-frame stage's spread may still send the run back to another pairing.
    early_checks: Callable[[], SetupChecks] | None = None

    def start_checks(selected: FrameSequence, contexts: list[FrameContext], coarse: CoarseResult) -> None:
        nonlocal early_checks
        progress("setup checks", 0, 1)
        early_checks = _started(
            functools.partial(
                _setup_checks, dataset, selected, contexts, coarse, start_theta, settings, given_offset_s=offset
            )
        )

    selected, contexts, coarse, weights, centre = prepare(
        offset, after_coarse=start_checks if checks and concurrent and time_offset != "auto" else None
    )
    offset_result: TimeOffsetResult | None = None
    if time_offset == "auto":
        progress("time offset", 0, 1)
        positions = spread_positions(len(selected), settings.time_offset.n_frames)
        offset_result = estimate_time_offset(
            dataset, centre, settings, cloud_indices=[selected[p].index for p in positions]
        )
        progress("time offset", 1, 1)
        if offset_result.at_edge:
            warnings.append(
                f"the time-offset scan's best lag {offset_result.offset_s:+.3f} s lies on the edge of the widest scan "
                f"(+-{offset_result.lags_s.max() - offset_result.offset_s:.2f} s); the true offset may be larger"
            )
        offset = offset_result.offset_s
        if offset != given_offset:
            selected, contexts, coarse, weights, centre = prepare(offset)
    if weights.fallback:
        warnings.append("no loss grew away from the coarse theta: equal weights were used")
    _warn_coarse_edge(coarse, start_theta, settings, warnings)

    # Results of an earlier run, by cloud index: a frame is reused when its key (the run's key and a digest of its
    # own ping and cloud) is unchanged, so a cloud edited in place is recomputed.
    known = {result.index: result for result in known_results}

    def solve(
        lag: float,
        selected: FrameSequence,
        coarse: CoarseResult,
        weights: LossWeights,
        centre: NDArray[np.float64],
    ) -> tuple[str, list[FrameResult], list[FrameResult], Consolidated, int]:
        key = run_key(settings, start_theta, coarse.theta, weights, lag)
        results: dict[int, FrameResult] = {}
        total = len(selected)

        def jobs() -> Iterator[FrameJob]:
            # A frame's ping and cloud are read only here, when its turn comes (the workers pull the jobs), so a
            # long recording is never in memory whole; its key digests the data read once for the job.
            for frame in selected:
                this_key = frame_key(key, frame)
                previous = known.get(frame.index)
                if previous is not None and previous.fls_index == frame.fls_index and previous.key == this_key:
                    results[frame.index] = previous
                    progress("frames", len(results), total)
                    continue
                yield FrameJob(
                    index=frame.index,
                    fls_index=frame.fls_index,
                    image=frame.ping.image,
                    points=frame.cloud.points,
                    fan=dataset.fan,
                    settings=settings,
                    start=centre,
                    weights=weights,
                    key=this_key,
                )

        progress("frames", 0, total)
        fresh = 0
        for result in run_parallel(run_frame_job, jobs(), n_jobs=n_jobs, scheduler=scheduler):
            results[result.index] = result
            fresh += 1
            if on_result is not None:
                on_result(result)
            progress("frames", len(results), total)
        ordered = [results[cloud] for cloud in selected.cloud_index.tolist()]
        ok = [result for result in ordered if result.status == "ok" and result.theta is not None]
        if not ok:
            raise _no_target_error(selected, Counter(result.reason for result in ordered), dataset.fan.range_max)
        units = contexts_units(contexts)
        consolidated = consolidate(np.array([result.theta for result in ok]), settings.consolidation, units=units)
        return key, ordered, ok, consolidated, len(ordered) - fresh

    workers_ready()
    key, ordered, ok, consolidated, n_reused = solve(offset, selected, coarse, weights, centre)
    if offset_result is not None:
        cloud_stamps = dataset.cloud_stamps_ns
        stamps = [int(cloud_stamps[context.index]) for context in contexts]
        order = np.argsort(stamps, kind="stable")
        speed = target_speed([contexts[i] for i in order], [stamps[i] for i in order])
        # never below the scan's coarse step: on a lively run the motion-based figure said +-0.01 s where the
        # estimate was 0.05 s off (docs/benchmarks.md, "Time offset (issue 11)")
        uncertainty = max(lag_uncertainty(speed, float(consolidated.spread[0])), settings.time_offset.step_s)
        offset_result = dataclasses.replace(offset_result, uncertainty_s=uncertainty)
        limit = max(_OFFSET_UNCERTAINTY_S, 2 * offset_result.resolution_s)
        if uncertainty > limit and offset != given_offset:
            warnings.append(
                f"the time offset {offset:+.3f} s is determined to about +-{uncertainty:.2f} s only (the targets "
                f"move through the FLS image at {100 * speed:.1f} cm/s), more than the +-{limit:.2f} s it needs to "
                f"be trusted: it was NOT applied, the offset {given_offset:+.3f} s was kept. Record while the "
                "vehicle moves (turns or sways) to pin it down"
            )
            offset = given_offset
            selected, contexts, coarse, weights, centre = prepare(offset)
            key, ordered, ok, consolidated, n_reused = solve(offset, selected, coarse, weights, centre)
        elif uncertainty > limit:
            warnings.append(
                f"the targets move through the FLS image at only {100 * speed:.1f} cm/s, so the time offset "
                f"{offset:+.3f} s is determined to about +-{uncertainty:.2f} s only; record while the vehicle "
                "moves (turns or sways) to pin it down"
            )
    total = len(selected)
    inlier_of = {result.index: bool(flag) for result, flag in zip(ok, consolidated.inliers, strict=True)}
    reason_of = {result.index: reason for result, reason in zip(ok, consolidated.reasons, strict=True)}
    records = tuple(
        FrameRecord(
            result=result,
            accepted=inlier_of.get(result.index, False),
            reason=result.reason if result.status != "ok" else reason_of.get(result.index, ""),
        )
        for result in ordered
    )
    if consolidated.n_inliers < 5:
        warnings.append(f"only {consolidated.n_inliers} frames entered the median: the spread and interval are rough")
    refine_contexts: list[FrameContext] = []
    refine_job: _RefineJob | None = None
    accepted_estimates = np.array([result.theta for result in ok], dtype=np.float64)[consolidated.inliers]
    if settings.refine.n_frames > 0:
        # the refinement's frames are read here, in the main thread (the checks' thread may still read others: a
        # lazy stream reads under its lock)
        accepted = selected.where([inlier_of.get(cloud, False) for cloud in selected.cloud_index.tolist()])
        if concurrent:
            # the refinement goes to a worker process beside the checks and the held-out check (this process): in
            # a second thread the two shared one interpreter lock (docs/design/calib.md, "Issue 8 speed, session 6")
            refine_job = _refine_job(accepted, dataset, settings, weights, consolidated, accepted_estimates)
        else:
            refine_contexts, _ = _probe_contexts(accepted, dataset, settings, settings.refine.n_frames, all_usable=True)

    def setup_checks() -> SetupChecks:
        if early_checks is not None:  # started beside the per-frame stage, on the same inputs
            return early_checks()
        return _setup_checks(
            dataset,
            selected,
            contexts,
            coarse,
            start_theta,
            settings,
            given_offset_s=None if time_offset == "auto" else offset,
        )

    def held_out(consolidated: Consolidated, *, jobs: int, cluster: str | None) -> tuple[float, float, int, float]:
        return _held_out(
            dataset,
            selected,
            ok,
            consolidated,
            start_theta,
            weights,
            settings,
            n_jobs=jobs,
            scheduler=cluster,
            progress=progress,
            scale_m=check_scale(),
        )

    def check_scale() -> float:
        # the verdict's shifts follow the targets' range as the run's own coarse contexts show it
        return check_scale_m(dataset.fan.range_max, [context.target_range_m for context in contexts])

    def overlap_frames() -> list[Frame]:
        # the accepted frames (the joint refinement does not change which), spread over the recording
        accepted_frames = selected.where([inlier_of.get(cloud, False) for cloud in selected.cloud_index.tolist()])
        return [accepted_frames[i] for i in spread_positions(len(accepted_frames), _OVERLAP_FRAMES)]

    setup: SetupChecks | None = None
    joint: JointEstimate | None = None
    held: tuple[float, float, int, float] | None = None
    if refine_job is not None:
        if checks and early_checks is None:
            progress("setup checks", 0, 1)
        progress("joint refinement", 0, 1)
        with _in_worker(refine_job, n_jobs=n_jobs, scheduler=scheduler) as refined:
            if checks:
                setup = setup_checks()
                progress("setup checks", 1, 1)
            if not _held_out_needs_result(len(ok), consolidated.inliers, settings):
                # beside the refinement, in this process: the held-out frames are scored at the other folds'
                # medians, which the refinement does not move (it moves the result and its interval only)
                held = held_out(consolidated, jobs=1, cluster=None)
            if not refined.done():
                # the verdict's overlap builds its frames' contexts again at the result; built here first, at the
                # consolidated median, they are this process's recent contexts when it comes (the same contexts:
                # they do not depend on theta), and the figure computed here is dropped
                overlap_at(dataset, overlap_frames(), consolidated.theta, settings, scale_m=check_scale())
            outcome = refined.result()
        if outcome is None:  # a frame failed in the worker after all: the in-process path, which searches on
            refine_contexts, _ = _probe_contexts(accepted, dataset, settings, settings.refine.n_frames, all_usable=True)
            outcome = _refine(refine_contexts, consolidated, accepted_estimates, weights, settings)
        joint, consolidated = outcome
        progress("joint refinement", 1, 1)
    else:
        with _beside(setup_checks if checks else None, concurrent=concurrent) as pending:
            if checks and early_checks is None:
                progress("setup checks", 0, 1)
            if settings.refine.n_frames > 0:
                progress("joint refinement", 0, 1)
                joint, consolidated = _refine(refine_contexts, consolidated, accepted_estimates, weights, settings)
                progress("joint refinement", 1, 1)
            if checks:
                setup = pending()
                progress("setup checks", 1, 1)

    if held is None:
        held = held_out(consolidated, jobs=n_jobs, cluster=scheduler)
    loss_start, loss_final, n_held, slide_ratio = held
    if math.isfinite(loss_start) and math.isfinite(loss_final) and loss_final >= loss_start:
        warnings.append(
            f"on {n_held} held-out frames the result does not score better than the start "
            f"(loss {loss_final:.4g} vs {loss_start:.4g}): the start may already be right, or the data may not "
            "constrain theta"
        )
    progress("verdict", 0, 1)
    verdict_frames = overlap_frames()
    overlap = overlap_at(dataset, verdict_frames, consolidated.theta, settings, scale_m=check_scale())
    # the accepted frames' estimates against their pings' time: a pairing that drifts shows as a trend
    inlier_results = [result for result in ok if inlier_of.get(result.index, False)]
    trend = frame_trend(
        accepted_estimates,
        np.asarray(dataset.fls_stamps_ns, dtype=np.int64)[[result.fls_index for result in inlier_results]],
        consolidated.interval95,
    )
    convention = dataset.provenance.get("cloud_convention")
    if isinstance(convention, dict):  # the bag readers record {"frame": "FRD" | "FLU", "reason": ..., "other": ...}
        convention = convention.get("frame")
    convention = convention.lower() if isinstance(convention, str) else None
    verdict = judge(
        theta=consolidated.theta,
        lower=lower,
        upper=upper,
        overlap=overlap,
        frames_used=consolidated.n_inliers,
        frames_estimated=len(ok),
        loss_start=loss_start,
        loss_final=loss_final,
        start_is_identity=start is None or bool(np.allclose(start_theta, Calibration.identity().as_array())),
        checks=setup,
        range_max_m=dataset.fan.range_max,
        hfov=dataset.fan.hfov,
        cloud_convention=convention,
        slide_ratio=slide_ratio,
        trend=trend,
        beyond_aperture=beyond_aperture_share(verdict_frames, dataset.fan),
    )
    progress("verdict", 1, 1)
    return CalibrationResult(
        calibration=Calibration.from_array(consolidated.theta),
        start=start_calibration,
        spread=consolidated.spread,
        interval95=consolidated.interval95,
        frames=records,
        frames_total=total,
        time_offset_s=offset,
        time_offset=offset_result,
        coarse=coarse,
        weights=weights,
        loss_start=loss_start,
        loss_final=loss_final,
        n_held_out=n_held,
        warnings=tuple(warnings),
        settings=settings,
        key=key,
        joint=joint,
        verdict=verdict,
        checks=setup,
        overlap=overlap,
        frames_reused=n_reused,
    )


def _face_only(context: FrameContext, band_m: float) -> FrameContext:
    """``context`` without the selected points more than ``band_m`` in front of the cloud's face plane
    (``RefineSettings.structure_face_only``); unchanged where the selection has no z or no face plane."""
    selection = context.selection
    if selection.z is None:
        return context
    distance = face_plane_distance(np.column_stack([context.x, context.y, selection.z]))
    if distance is None:
        return context
    keep = distance >= -band_m
    return dataclasses.replace(
        context,
        x=np.ascontiguousarray(context.x[keep]),
        y=np.ascontiguousarray(context.y[keep]),
        selection=dataclasses.replace(selection, xy=selection.xy[keep], z=selection.z[keep]),
    )


def _refine(
    contexts: Sequence[FrameContext],
    consolidated: Consolidated,
    estimates: NDArray[np.float64],
    weights: LossWeights,
    settings: CalibrationSettings,
) -> tuple[JointEstimate, Consolidated]:
    """The joint refinement from the consolidated median and the interval it leaves (stage 8); on a wall, the
    valley search along the accepted frames' ``(K, 4)`` estimates follows it, elsewhere the polish along psi
    (``RefineSettings.psi_polish_px``)."""
    on_structure = bool(contexts) and all(shows_structure(context) for context in contexts)
    if on_structure and settings.refine.structure_face_only:
        contexts = [_face_only(context, settings.selection.face_band_m) for context in contexts]
    joint = refine_jointly(contexts, consolidated.theta, weights, settings.refine, settings.optimizer)
    if on_structure:
        joint = _restarted(contexts, joint, weights, settings)
    shift = joint.theta - consolidated.theta
    interval = _joint_interval(consolidated.interval95, shift)

    def joint_mean_loss(theta: NDArray[np.float64]) -> float:
        return float(np.mean([frame_objective(context, theta, weights) for context in contexts]))

    if on_structure:
        interval = _valley_interval(interval, shift)
        valley, valley_loss = _valley_search(
            joint_mean_loss,
            joint.theta,
            estimates,
            contexts_units(contexts),
            theta_bounds(settings.optimizer),
        )
        if math.isfinite(valley_loss):
            interval = _joint_interval(interval, valley - joint.theta)
            joint = dataclasses.replace(joint, theta=valley, loss=valley_loss)
    # Not on the wall path: psi alone crosses the wall's valley there, and its conditional minimum at a d_y that
    # lies centimetres up the valley was no better a psi (11 of 20 random wall seeds worse, 7 better).
    if settings.refine.psi_polish_px > 0 and contexts and not on_structure:
        polished, polished_loss = _psi_polish(
            joint_mean_loss,
            joint.theta,
            settings.refine.psi_polish_px * float(contexts_units(contexts)[1]),
            theta_bounds(settings.optimizer),
        )
        if math.isfinite(polished_loss):
            interval = _joint_interval(interval, polished - joint.theta)
            joint = dataclasses.replace(joint, theta=polished, loss=polished_loss)
    interval = _image_formation_interval(contexts, joint.theta, interval, weights, settings)
    return joint, dataclasses.replace(consolidated, theta=joint.theta, interval95=interval)


def _restarted(
    contexts: Sequence[FrameContext], joint: JointEstimate, weights: LossWeights, settings: CalibrationSettings
) -> JointEstimate:
    """``joint`` searched on by up to ``RefineSettings.structure_restarts`` more Powell runs, each from where the
    previous one stopped, while each lowers the joint loss; the evaluations add up.

    On a wall's rugged valley scipy's Powell ends when one sweep of line searches gains next to nothing (its
    ``ftol``), though a sweep along fresh directions still descends: on the random wall seed 106 the first search
    stopped at s_alpha -1.93 % off the truth (relative), two more reached -1.40 % and -0.42 %, each with a lower
    joint loss (docs/design/calib.md, "Issue 10 wall, session 10"). A restart that gains nothing ends the loop.
    """
    evaluations = joint.n_evaluations
    for _ in range(settings.refine.structure_restarts):
        again = refine_jointly(contexts, joint.theta, weights, settings.refine, settings.optimizer)
        evaluations += again.n_evaluations
        if not again.loss < joint.loss:
            break
        joint = dataclasses.replace(joint, theta=again.theta, loss=again.loss)
    return dataclasses.replace(joint, n_evaluations=evaluations)


def _usable_positions(count: int, wanted: int) -> list[int]:
    """The positions :func:`_probe_contexts` builds when every frame is known to give a context."""
    probed = spread_positions(count, 3 * wanted)
    return [probed[i] for i in spread_positions(len(probed), wanted)]


@dataclass(frozen=True)
class _RefineJob:
    """The joint refinement as a job for a worker process: the frames' images and clouds, not their contexts
    (a context is larger than its image and is rebuilt in the worker exactly as here)."""

    images: tuple[NDArray[np.uint8], ...]
    points: tuple[NDArray[np.floating[Any]], ...]
    indices: tuple[int, ...]
    fan: FanGeometry
    settings: CalibrationSettings
    weights: LossWeights
    consolidated: Consolidated
    estimates: NDArray[np.float64]


def _refine_job(
    accepted: FrameSequence,
    dataset: Dataset,
    settings: CalibrationSettings,
    weights: LossWeights,
    consolidated: Consolidated,
    estimates: NDArray[np.float64],
) -> _RefineJob:
    frames = [accepted[p] for p in _usable_positions(len(accepted), settings.refine.n_frames)]
    return _RefineJob(
        images=tuple(frame.ping.image for frame in frames),
        points=tuple(frame.cloud.points for frame in frames),
        indices=tuple(frame.index for frame in frames),
        fan=dataset.fan,
        settings=settings,
        weights=weights,
        consolidated=consolidated,
        estimates=estimates,
    )


def _run_refine_job(job: _RefineJob) -> tuple[JointEstimate, Consolidated] | None:
    """:func:`_refine` on the job's frames; ``None`` when one of them gives no context (the caller then searches
    the recording for usable frames, as :func:`_probe_contexts` does)."""
    try:
        contexts = [
            build_frame_context(image, points, job.fan, job.settings, index=index)
            for image, points, index in zip(job.images, job.points, job.indices, strict=True)
        ]
    except FrameSkippedError:
        return None
    return _refine(contexts, job.consolidated, job.estimates, job.weights, job.settings)


@contextlib.contextmanager
def _in_worker(
    job: _RefineJob, *, n_jobs: int, scheduler: str | None
) -> Iterator[concurrent_futures.Future[tuple[JointEstimate, Consolidated] | None]]:
    """Run ``job`` on one of the run's workers (the local pool or the Dask cluster) while the block runs here;
    hand its future. A thread only waits for the worker, so it holds the interpreter lock for next to nothing."""

    def remote() -> tuple[JointEstimate, Consolidated] | None:
        return next(iter(run_parallel(_run_refine_job, iter([job]), n_jobs=max(2, n_jobs), scheduler=scheduler)))

    with concurrent_futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="fls3d-refine") as pool:
        yield pool.submit(remote)


@contextlib.contextmanager
def _beside(work: Callable[[], SetupChecks] | None, *, concurrent: bool) -> Iterator[Callable[[], SetupChecks]]:
    """Run ``work`` (the setup checks) beside the block (in a thread when ``concurrent``), then hand its result.

    The setup checks and the joint refinement are independent (the checks read the coarse stage's result, the
    refinement the consolidated estimates) and each used one core while the other idled: with more than one job
    the checks run in a second thread during the refinement. Both are numpy and OpenCV work that releases the
    interpreter lock for most of its time; each computes exactly what it computes alone (no shared mutable state
    but thread-local buffers and caches keyed by their inputs), so the results do not change. With one job, the
    checks run after the block, on the one core (so the refinement now runs before them; the figures are the same).
    """
    if work is None:
        yield _no_checks
        return
    if not concurrent:
        yield work
        return
    with concurrent_futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="fls3d-checks") as pool:
        future = pool.submit(work)
        yield future.result


def _setup_checks(
    dataset: Dataset,
    selected: FrameSequence,
    contexts: Sequence[FrameContext],
    coarse: CoarseResult,
    start: NDArray[np.float64],
    settings: CalibrationSettings,
    *,
    given_offset_s: float | None,
) -> SetupChecks:
    """The setup checks on the coarse stage's frames (``contexts[: settings.coarse.n_frames]``) and result."""
    # Only the coarse stage's frames are read again (a lazily read recording is never held whole); the checks
    # rerun the coarse machinery, whose maps were dropped after the stage, so they are rebuilt here.
    position_in_selected = {cloud: i for i, cloud in enumerate(selected.cloud_index.tolist())}
    coarse_frames = [selected[position_in_selected[context.index]] for context in contexts[: settings.coarse.n_frames]]
    frame_of = {frame.index: frame for frame in coarse_frames}
    checks_settings = setup_check_settings(settings)
    coarse_contexts, _ = _probe_contexts(coarse_frames, dataset, checks_settings, len(coarse_frames), coarse=True)
    return run_setup_checks(
        dataset,
        [frame_of[context.index] for context in coarse_contexts],
        coarse_contexts,
        start,
        coarse,
        checks_settings,
        given_offset_s=given_offset_s,
        # the run's own target contexts say where the targets are (the checks' percentile masks take in the floor)
        scale_m=check_scale_m(dataset.fan.range_max, [context.target_range_m for context in contexts]),
    )


def _started(work: Callable[[], _T]) -> Callable[[], _T]:
    """Start ``work`` in a thread now; the returned function waits for its result (and raises its error).

    The thread is a daemon: should the run fail or be interrupted before the result is asked for, the process
    exits without waiting for the work (an executor's thread would be joined at exit, seconds after Ctrl-C).
    """
    future: concurrent_futures.Future[_T] = concurrent_futures.Future()

    def run() -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(work())
        except BaseException as error:  # the error is raised again where the result is asked for
            future.set_exception(error)

    threading.Thread(target=run, name="fls3d-beside", daemon=True).start()
    return future.result


def _no_checks() -> SetupChecks:
    raise AssertionError("no setup checks were asked for")


def contexts_units(contexts: Sequence[FrameContext]) -> NDArray[np.float64]:
    """Median pixel units of ``contexts`` (``(4,)``; see :meth:`FrameContext.pixel_units`)."""
    units: NDArray[np.float64] = np.median(np.array([context.pixel_units() for context in contexts]), axis=0)
    return units


def _warn_coarse_edge(
    coarse: CoarseResult, start: NDArray[np.float64], settings: CalibrationSettings, warnings: list[str]
) -> None:
    half = np.array(
        [
            settings.coarse.dy_half_range_m,
            settings.coarse.psi_half_range,
            settings.coarse.s_r_half_range,
            settings.coarse.s_alpha_half_range,
        ]
    )
    lower, upper = theta_bounds(settings.optimizer)
    near = (np.abs(coarse.theta - start) >= 0.95 * half) & (half > 0)
    near |= (coarse.theta <= lower + 1e-9) | (coarse.theta >= upper - 1e-9)
    for name, flag in zip(PARAMETER_NAMES, near, strict=True):
        if flag:
            warnings.append(
                f"the coarse stage's {name} lies on the edge of its search range: the start may be too far off "
                "(give a better --init)"
            )


def _slide_shifts(scale_m: float) -> list[NDArray[np.float64]]:
    """The d_y shifts of the lateral-slide check: the two near ones first, then the far ones whose median is the
    objective's level away from the minimum; in shares of ``scale_m`` (:func:`~fls3d.calib.checks.check_scale_m`:
    the FLS range, or three times the targets' range where that is shorter), so the check means the same at any
    range."""
    near = SLIDE_NEAR_SHARE * scale_m
    offsets = (-near, near, *(-k * near for k in _SLIDE_LEVEL_STEPS), *(k * near for k in _SLIDE_LEVEL_STEPS))
    return [np.array([offset, 0.0, 0.0, 0.0]) for offset in offsets]


# The far shifts, in multiples of the near one (0.5-1.5 m on a 6 m fan).
_SLIDE_LEVEL_STEPS = (2, 3, 4, 5, 6)


def _held_out_folds(n_estimates: int, settings: CalibrationSettings) -> tuple[list[int], NDArray[np.intp]]:
    """The held-out check's frames (positions among the ``n_estimates`` estimated frames) and each estimated
    frame's fold (``-1`` for the frames not held out)."""
    chosen = spread_positions(n_estimates, settings.consolidation.held_out_frames)
    fold_of = np.full(n_estimates, -1, dtype=np.intp)
    for rank, position in enumerate(chosen):
        fold_of[position] = rank % settings.consolidation.folds
    return chosen, fold_of


def _held_out_needs_result(n_estimates: int, inliers: NDArray[np.bool_], settings: CalibrationSettings) -> bool:
    """True when a held-out frame has no accepted frame in the other folds, so that :func:`_held_out` scores it
    at the result itself (which the joint refinement moves) instead of at the other folds' median."""
    chosen, fold_of = _held_out_folds(n_estimates, settings)
    return any(not bool((inliers & (fold_of != fold_of[position])).any()) for position in chosen)


def _held_out(
    dataset: Dataset,
    selected: FrameSequence,
    ok: Sequence[FrameResult],
    consolidated: Consolidated,
    start: NDArray[np.float64],
    weights: LossWeights,
    settings: CalibrationSettings,
    *,
    n_jobs: int,
    scheduler: str | None,
    progress: ProgressCallback,
    scale_m: float | None = None,
) -> tuple[float, float, int, float]:
    """Mean held-out loss of the start and of the result, the frames scored, and the lateral-slide ratio.

    ``scale_m`` (metres) is a second length the slide's shifts are shares of (:func:`_slide_shifts`), beside the
    display range, where it is shorter (``check_scale_m``: three times the targets' range); the ratio reported is
    then the worse (larger) of the two, so that a shorter scale can add a slide the display range's shifts step
    over but never hide one they show (clouds of another recording on a 20 m fan: 0.72 at the display range's
    shift, 0.42 at the targets'; docs/design.md, "Lead's review of session 11").

    The slide ratio is the share of the objective's depth (its level with d_y moved 2-6 times the
    near shift, minus its value at the result) that it keeps with d_y moved the near shift either way
    (:data:`~fls3d.calib.verdict.SLIDE_NEAR_SHARE` of the range; the side that keeps more counts):
    near 0 for a sharp minimum, near 1 where sliding sideways costs nothing (``fls3d.calib.verdict``).
    """
    position_of = {int(cloud): position for position, cloud in enumerate(selected.cloud_index)}
    chosen, fold_of = _held_out_folds(len(ok), settings)
    scales = [dataset.fan.range_max]
    if scale_m is not None and scale_m < dataset.fan.range_max:
        scales.append(scale_m)
    slide_shifts = [shift for scale in scales for shift in _slide_shifts(scale)]
    estimates = np.array([result.theta for result in ok])
    jobs = []
    for position in chosen:
        others = consolidated.inliers & (fold_of != fold_of[position])
        theta = np.median(estimates[others], axis=0) if others.any() else consolidated.theta
        frame = selected[position_of[ok[position].index]]
        jobs.append(
            ScoreJob(
                index=frame.index,
                image=frame.ping.image,
                points=frame.cloud.points,
                fan=dataset.fan,
                settings=settings,
                weights=weights,
                thetas=np.stack([start, theta, *(theta + shift for shift in slide_shifts)]),
            )
        )
    starts, finals, slides = [], [], []
    progress("held-out check", 0, len(jobs))
    for done, scored in enumerate(run_parallel(score_frame_job, jobs, n_jobs=n_jobs, scheduler=scheduler), 1):
        if scored.losses is not None:
            starts.append(scored.losses[0])
            finals.append(scored.losses[1])
            slides.append(scored.losses[2:])
        progress("held-out check", done, len(jobs))
    if not starts:
        return math.nan, math.nan, 0, math.nan
    final = float(np.mean(finals))
    slide = worst_slide_ratio(final, np.mean(np.asarray(slides, dtype=np.float64), axis=0), n_scales=len(scales))
    return float(np.mean(starts)), final, len(starts), slide


def worst_slide_ratio(final: float, slid: NDArray[np.float64], *, n_scales: int) -> float:
    """The lateral-slide ratio: the worst (largest) over ``n_scales`` scales of one scale's ratio.

    Args:
        final: the mean held-out loss at the result.
        slid: ``(n_scales * S,)`` mean losses at the result moved by each scale's :func:`_slide_shifts` (S of
            them), the scales one after the other.
        n_scales: how many scales ``slid`` holds.

    Returns:
        The largest finite ratio; a scale's ratio is NaN (not counted) where its far shifts are no higher than the
        result; NaN when no scale has a finite one.
    """
    ratios = []
    for losses in np.split(np.asarray(slid, dtype=np.float64), n_scales):
        level = float(np.median(losses[2:]))
        depth = level - final
        if depth > 0:
            ratios.append(float((level - np.min(losses[:2])) / depth))
    return max(ratios) if ratios else math.nan
