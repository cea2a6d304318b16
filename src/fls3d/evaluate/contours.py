"""Table II of the paper: agreement of the FLS contours and the projected-cloud contours over many frames.

The definitions are the calibration's own (:mod:`fls3d.calib.losses`), so an evaluation scores exactly what the
calibration optimised: per frame, :func:`fls3d.calib.build_frame_context` finds the FLS targets, their contours
and the crop around them (theta-independent, so every calibration is scored on the same crop), and
:func:`fls3d.calib.evaluate` projects the selected cloud points, draws their contours and computes the losses.
From them:

* ``coverage`` = ``|E & P| / |E|``, the share of the filled FLS contours covered by the filled cloud contours;
* ``iou`` = ``|E & P| / |E | P|``;
* ``mi``: mutual information in nats between the quantised FLS intensity and the blurred cloud density;
* ``hausdorff_px``: the symmetric Hausdorff distance of the *matched* contours (:func:`matched_hausdorff`):
  every FLS contour (a target) is matched with the cloud contour that overlaps it most (or, when none
  overlaps, the nearest one), and the Hausdorff distances of the pairs are averaged over the targets. Cloud
  contours that match no target (clutter) do not enter: a single stray contour would otherwise set the
  maximum of every frame, whatever the calibration. A frame where the calibration puts no cloud contour in
  the crop scores the crop's diagonal, the largest distance possible there, instead of infinity;
* ``chamfer_px``: the calibration's truncated symmetric Chamfer loss, in pixels (extra column).

Frames without an FLS target (or with too few cloud points) are skipped, with the reason.

One setting differs from the calibration's defaults (:func:`evaluation_settings`): the FLS bright mask is
thresholded at the 98.5th percentile (:data:`EVALUATION_PERCENTILE`) instead of 99.5. The 99.5 mask holds only
the saturated sonar-facing faces of the blocks while the cloud contour outlines the whole block, so a shape
metric compares a face with a block: on the simulator the matched Hausdorff distance then *prefers* a
calibration with a 3 % too small range scale (18.0 px against 19.1 px for the truth, seed 0). With the 98.5
mask (the visible blocks, the same threshold the denoising filter uses) the truth and the automatic
calibration score 12.6 px and the tape-measured one 14.1-16.3 px on three seeds; coverage and IoU then also
come out near the paper's Table II (0.67 / 0.53 against its 0.64 / 0.50).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fls3d.calib import CalibrationSettings, FrameContext, FrameSkippedError, build_frame_context, evaluate
from fls3d.data import Dataset, Frame
from fls3d.evaluate.errors import EvaluationError
from fls3d.evaluate.metrics import hausdorff_distance
from fls3d.features import WHOLE_TARGET_PERCENTILE, ContourSet
from fls3d.geometry import Calibration

__all__ = [
    "CONTOUR_METRICS",
    "EVALUATION_PERCENTILE",
    "ContourFrame",
    "ContourResult",
    "FrameContexts",
    "StreamedContours",
    "build_contexts",
    "evaluate_contours",
    "evaluation_settings",
    "matched_hausdorff",
    "score_context",
    "stream_contours",
]

CONTOUR_METRICS = ("coverage", "iou", "mi", "hausdorff_px")
"""Table II columns, in order (higher is better for the first three, lower for the Hausdorff distance)."""

EVALUATION_PERCENTILE = WHOLE_TARGET_PERCENTILE
"""FLS bright-mask percentile of the evaluation contexts (module docstring)."""


def evaluation_settings(percentile: float = EVALUATION_PERCENTILE) -> CalibrationSettings:
    """The calibration's default settings with the FLS mask thresholded at ``percentile`` (module docstring)."""
    if not 0.0 <= percentile <= 100.0:
        raise EvaluationError(f"mask percentile must lie in [0, 100], got {percentile}")
    defaults = CalibrationSettings()
    mask = dataclasses.replace(defaults.fls.mask, percentile=percentile)
    # Table II stays on the percentile mask: with the target detector's mask (which also keeps unlabelled bright
    # structure) the Hausdorff distance at the true calibration came out worse than at a tape-measured one on the
    # clean simulator (43.6 px against 39.1 px, tests/evaluate/test_evaluate_tables.py), docs/design/detector.md.
    fls = dataclasses.replace(defaults.fls, mask=mask, detector="percentile")
    return dataclasses.replace(defaults, fls=fls)


@dataclass(frozen=True)
class FrameContexts:
    """The per-frame calibration contexts an evaluation runs on.

    Attributes:
        contexts: one context per usable frame, in frame order.
        frames: the paired frames they were built from (same order).
        skipped: ``{reason: count}`` of the frames that could not be used.
        n_frames: frames considered.
    """

    contexts: tuple[FrameContext, ...]
    frames: tuple[Frame, ...]
    skipped: dict[str, int]
    n_frames: int


def _frame_contexts(
    dataset: Dataset,
    frames: Sequence[Frame],
    settings: CalibrationSettings,
    reasons: Counter[str],
    on_progress: Callable[[int, int], object] | None,
) -> Iterator[tuple[Frame, FrameContext]]:
    """Each frame with a target and its context, one at a time; skipped frames are counted in ``reasons``."""
    for done, frame in enumerate(frames, 1):
        try:
            context = build_frame_context(
                frame.ping.image, frame.cloud.points, dataset.fan, settings, index=frame.index
            )
        except FrameSkippedError as skipped:
            reasons[str(skipped)] += 1
        else:
            yield frame, context
        if on_progress is not None:
            on_progress(done, len(frames))


def build_contexts(
    dataset: Dataset,
    frames: Sequence[Frame],
    settings: CalibrationSettings | None = None,
    *,
    on_progress: Callable[[int, int], object] | None = None,
) -> FrameContexts:
    """Build the calibration's frame context of every frame that has an FLS target.

    Args:
        dataset: the dataset (for the fan geometry).
        frames: the paired frames to use (:meth:`fls3d.data.Dataset.frames`, possibly sliced).
        settings: the calibration settings whose contour, crop and selection definitions are used (default:
            :func:`evaluation_settings`).
        on_progress: called with ``(done, total)`` after each frame.
    """
    settings = settings or evaluation_settings()
    contexts: list[FrameContext] = []
    used: list[Frame] = []
    reasons: Counter[str] = Counter()
    for frame, context in _frame_contexts(dataset, frames, settings, reasons, on_progress):
        contexts.append(context)
        used.append(frame)
    return FrameContexts(contexts=tuple(contexts), frames=tuple(used), skipped=dict(reasons), n_frames=len(frames))


@dataclass(frozen=True)
class ContourFrame:
    """Table II metrics of one frame (see the module docstring).

    Attributes:
        index: the frame's index (its cloud's index in the dataset).
        coverage, iou: fractions in [0, 1].
        mi: mutual information, nats.
        hausdorff_px, chamfer_px: pixels.
        n_cloud_contours: cloud contours found in the crop.
    """

    index: int
    coverage: float
    iou: float
    mi: float
    hausdorff_px: float
    chamfer_px: float
    n_cloud_contours: int

    def value(self, name: str) -> float:
        """The metric called ``name``."""
        return float(getattr(self, name))


@dataclass(frozen=True)
class ContourResult:
    """Table II for one calibration: the per-frame metrics."""

    frames: tuple[ContourFrame, ...]

    def mean(self, name: str) -> float:
        """Mean of metric ``name`` over the frames (NaN when there are none)."""
        if not self.frames:
            return math.nan
        return float(np.mean([frame.value(name) for frame in self.frames]))

    def means(self) -> dict[str, float]:
        """``{metric: mean}`` for :data:`CONTOUR_METRICS` and ``chamfer_px``."""
        return {name: self.mean(name) for name in (*CONTOUR_METRICS, "chamfer_px")}


def _filled(contour: NDArray[np.int32], crop_origin: tuple[int, int], shape: tuple[int, int]) -> NDArray[np.bool_]:
    canvas = np.zeros(shape, dtype=np.uint8)
    local = (contour - np.array(crop_origin, dtype=np.int32)).reshape(-1, 1, 2)
    cv2.drawContours(canvas, [local], -1, 1, thickness=cv2.FILLED)
    return canvas.view(bool)


def matched_hausdorff(fls: ContourSet, cloud: ContourSet) -> float:
    """Mean over the FLS contours of the Hausdorff distance (pixels) to their matched cloud contour.

    Each FLS contour is matched with the cloud contour whose filling overlaps its filling most; when none
    overlaps, with the cloud contour holding the point nearest to it. Both sets must come from the same crop.

    Returns:
        The mean distance in pixels; NaN without FLS contours, ``inf`` without cloud contours.
    """
    if fls.crop != cloud.crop:
        raise EvaluationError(f"contour sets of different crops: {fls.crop} and {cloud.crop}")
    if fls.empty:
        return math.nan
    if cloud.empty:
        return math.inf
    origin = (fls.crop.col0, fls.crop.row0)
    cloud_fills = [_filled(contour, origin, cloud.crop.shape) for contour in cloud.contours]
    trees = [cKDTree(contour.astype(np.float64)) for contour in cloud.contours]
    distances = []
    for contour in fls.contours:
        target = _filled(contour, origin, fls.crop.shape)
        overlaps = [int(np.count_nonzero(target & fill)) for fill in cloud_fills]
        if max(overlaps) > 0:
            match = int(np.argmax(overlaps))
        else:
            points = contour.astype(np.float64)
            match = int(np.argmin([tree.query(points)[0].min() for tree in trees]))
        distances.append(hausdorff_distance(contour.astype(np.float64), cloud.contours[match].astype(np.float64)))
    return float(np.mean(distances))


def score_context(context: FrameContext, calibration: Calibration) -> ContourFrame:
    """Table II metrics of ``calibration`` on one frame context."""
    result = evaluate(context, calibration.as_array())
    named = result.by_name()
    chamfer_m, negative_mi, iou_loss, coverage_loss = (named[name] for name in ("chamfer", "mi", "iou", "coverage"))
    hausdorff = matched_hausdorff(context.fls, result.cloud.contours)
    if not math.isfinite(hausdorff):
        hausdorff = math.hypot(context.crop.height, context.crop.width)
    return ContourFrame(
        index=context.index,
        coverage=1.0 - coverage_loss,
        iou=1.0 - iou_loss,
        mi=-negative_mi,
        hausdorff_px=hausdorff,
        chamfer_px=chamfer_m * context.fan.pixels_per_metre,
        n_cloud_contours=len(result.cloud.contours),
    )


def evaluate_contours(contexts: Sequence[FrameContext], calibration: Calibration) -> ContourResult:
    """Table II metrics of ``calibration`` on every context (see :func:`build_contexts`)."""
    if not all(isinstance(context, FrameContext) for context in contexts):
        raise EvaluationError("evaluate_contours needs FrameContext objects (see build_contexts)")
    return ContourResult(frames=tuple(score_context(context, calibration) for context in contexts))


@dataclass(frozen=True)
class StreamedContours:
    """Table II of several calibrations, scored frame by frame (:func:`stream_contours`).

    Attributes:
        results: ``{calibration name: ContourResult}`` in the order given.
        skipped: ``{reason: count}`` of the frames that could not be used.
        n_frames: frames considered.
    """

    results: dict[str, ContourResult]
    skipped: dict[str, int]
    n_frames: int


def stream_contours(
    dataset: Dataset,
    frames: Sequence[Frame],
    calibrations: Sequence[tuple[str, Calibration]],
    settings: CalibrationSettings | None = None,
    *,
    on_progress: Callable[[int, int], object] | None = None,
) -> StreamedContours:
    """Table II of every calibration, one frame at a time: each frame's context is built, scored and dropped.

    Memory is that of one frame whatever the number of frames (with a lazily read dataset, see
    :func:`fls3d.io.read_native`); the metrics equal :func:`evaluate_contours` on :func:`build_contexts`.

    Args:
        dataset: the dataset (for the fan geometry).
        frames: the paired frames to use.
        calibrations: ``[(name, calibration), ...]``.
        settings: the contour, crop and selection definitions (default: :func:`evaluation_settings`).
        on_progress: called with ``(done, total)`` after each frame.
    """
    settings = settings or evaluation_settings()
    scored: dict[str, list[ContourFrame]] = {name: [] for name, _ in calibrations}
    reasons: Counter[str] = Counter()
    for _, context in _frame_contexts(dataset, frames, settings, reasons, on_progress):
        for name, calibration in calibrations:
            scored[name].append(score_context(context, calibration))
    return StreamedContours(
        results={name: ContourResult(frames=tuple(values)) for name, values in scored.items()},
        skipped=dict(reasons),
        n_frames=len(frames),
    )
