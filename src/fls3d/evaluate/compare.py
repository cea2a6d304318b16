"""Score one or more calibrations of a dataset on both of the paper's tables (and against the truth, if known).

:func:`compare_calibrations` builds the per-frame contexts once (they do not depend on theta) and scores every
calibration on the same frames and labels, so the rows of a table are directly comparable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fls3d.calib import CalibrationSettings
from fls3d.data import CornerLabel, Dataset, Frame
from fls3d.evaluate.contours import ContourResult, FrameContexts, evaluate_contours, stream_contours
from fls3d.evaluate.errors import EvaluationError
from fls3d.evaluate.labelled import LabelledResult, SkippedLabel, check_labels, evaluate_labelled
from fls3d.geometry import Calibration, FanGeometry, project_points

__all__ = ["CalibrationScores", "Comparison", "compare_calibrations", "parameter_errors"]


@dataclass(frozen=True)
class CalibrationScores:
    """Both tables' metrics of one calibration.

    Attributes:
        name: the row's name (e.g. the calibration file's stem, ``"manual"``, ``"auto"``).
        calibration: theta.
        labelled: Table I (per label).
        contours: Table II (per frame).
        parameter_errors: estimate minus truth when the dataset has a truth (see :func:`parameter_errors`).
    """

    name: str
    calibration: Calibration
    labelled: LabelledResult
    contours: ContourResult
    parameter_errors: dict[str, float] | None


@dataclass(frozen=True)
class Comparison:
    """The rows of both tables and what they rest on.

    Attributes:
        scores: one entry per calibration, in the order given.
        labels_total: corner labels offered.
        labels_skipped: labels that point at a cloud or image the dataset lacks (not evaluated).
        frames_total: paired frames considered for Table II.
        frames_skipped: ``{reason: count}`` of frames without a usable FLS target or cloud.
        time_offset_s: seconds added to the 3D-sonar stamps when pairing.
        truth: the true calibration, for simulated data.
    """

    scores: tuple[CalibrationScores, ...]
    labels_total: int
    labels_skipped: tuple[SkippedLabel, ...]
    frames_total: int
    frames_skipped: dict[str, int]
    time_offset_s: float
    truth: Calibration | None


def parameter_errors(
    calibration: Calibration,
    truth: Calibration,
    *,
    labels: Sequence[CornerLabel] = (),
    fan: FanGeometry | None = None,
) -> dict[str, float]:
    """Estimate minus truth, in the user's units.

    Returns:
        ``dy_m`` (metres), ``psi_deg`` (degrees), ``s_r`` and ``s_alpha`` (dimensionless differences) and, when
        ``labels`` and ``fan`` are given, ``corners_px``: the mean pixel distance between the labels' 3D corners
        projected with ``calibration`` and with ``truth`` (how much the parameter errors matter in the image).
    """
    difference = calibration.as_array() - truth.as_array()
    errors = {
        "dy_m": float(difference[0]),
        "psi_deg": math.degrees(float(difference[1])),
        "s_r": float(difference[2]),
        "s_alpha": float(difference[3]),
    }
    if labels and fan is not None:
        corners = np.concatenate([np.asarray(label.points, dtype=np.float64) for label in labels])
        estimated = project_points(corners, calibration, fan).uv
        true = project_points(corners, truth, fan).uv
        errors["corners_px"] = float(np.hypot(*(estimated - true).T).mean())
    return errors


def _named(
    calibrations: Mapping[str, Calibration] | Sequence[tuple[str, Calibration]],
) -> list[tuple[str, Calibration]]:
    items = list(calibrations.items()) if isinstance(calibrations, Mapping) else list(calibrations)
    if not items:
        raise EvaluationError("nothing to evaluate: give at least one calibration")
    names = [name for name, _ in items]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise EvaluationError(f"calibration names must be unique, got {', '.join(duplicates)} more than once")
    for name, calibration in items:
        if not isinstance(calibration, Calibration):
            raise EvaluationError(f"calibration {name!r} must be a Calibration, got {type(calibration).__name__}")
    return items


def compare_calibrations(
    dataset: Dataset,
    calibrations: Mapping[str, Calibration] | Sequence[tuple[str, Calibration]],
    *,
    labels: Sequence[CornerLabel] | None = None,
    frames: slice | None = None,
    time_offset_s: float = 0.0,
    max_gap_s: float | None = None,
    settings: CalibrationSettings | None = None,
    contexts: FrameContexts | None = None,
    paired: Sequence[Frame] | None = None,
    on_progress: Callable[[int, int], object] | None = None,
) -> Comparison:
    """Score calibrations on the labelled frames (Table I) and on all frames (Table II).

    Args:
        dataset: the recording (both sonars).
        calibrations: ``{name: theta}`` or ``[(name, theta), ...]``; rows keep this order.
        labels: corner labels to use (default: ``dataset.corner_labels``); labels pointing at a cloud or an FLS
            image the dataset lacks are skipped and listed in :attr:`Comparison.labels_skipped`.
        frames: a slice of the paired frames for Table II (default: all).
        time_offset_s: seconds added to the 3D-sonar stamps before pairing.
        max_gap_s: drop pairs whose stamps differ by more than this (default: keep all).
        settings: calibration settings whose contour and crop definitions the metrics use (default:
            :func:`~fls3d.evaluate.contours.evaluation_settings`, the FLS mask at the 98.5th percentile).
        contexts: frame contexts built before with :func:`build_contexts` (then ``frames``, ``time_offset_s`` and
            ``max_gap_s`` are not used for Table II).
        paired: the paired frames of Table II, instead of pairing with ``time_offset_s`` and ``max_gap_s`` (then
            ``frames`` slices them).
        on_progress: ``(done, total)`` while the frames are scored.

    Without ``contexts`` the frames are scored one at a time (:func:`stream_contours`): memory does not grow
    with the number of frames.

    Raises:
        EvaluationError: no calibration, duplicate names, or no frame and no label to evaluate on.
    """
    items = _named(calibrations)
    if not math.isfinite(time_offset_s):
        raise EvaluationError(f"time_offset_s must be finite, got {time_offset_s}")
    chosen_labels = list(dataset.corner_labels if labels is None else labels)
    if contexts is None:
        pairing = paired if paired is not None else dataset.frames(max_gap_s=max_gap_s, time_offset_s=time_offset_s)
        selected = pairing if frames is None else pairing[frames]
        streamed = stream_contours(dataset, selected, items, settings, on_progress=on_progress)
        contour_results = streamed.results
        frames_skipped, frames_total = streamed.skipped, streamed.n_frames
    else:
        contour_results = {name: evaluate_contours(contexts.contexts, calibration) for name, calibration in items}
        frames_skipped, frames_total = dict(contexts.skipped), contexts.n_frames
    n_clouds, n_pings = len(dataset.clouds), len(dataset.pings)
    usable, skipped = check_labels(chosen_labels, n_clouds=n_clouds, n_pings=n_pings)
    if not any(result.frames for result in contour_results.values()) and not usable:
        reasons = "; ".join(f"{reason} ({count})" for reason, count in frames_skipped.items()) or "no frame paired"
        raise EvaluationError(f"nothing to evaluate: no usable labelled frame and no usable frame ({reasons})")
    truth = dataset.truth.calibration if dataset.truth is not None else None
    scores = []
    for name, calibration in items:
        errors = None
        if truth is not None:
            errors = parameter_errors(calibration, truth, labels=[label for _, label in usable], fan=dataset.fan)
        scores.append(
            CalibrationScores(
                name=name,
                calibration=calibration,
                labelled=evaluate_labelled(chosen_labels, calibration, dataset.fan, n_clouds=n_clouds, n_pings=n_pings),
                contours=contour_results[name],
                parameter_errors=errors,
            )
        )
    return Comparison(
        scores=tuple(scores),
        labels_total=len(chosen_labels),
        labels_skipped=tuple(skipped),
        frames_total=frames_total,
        frames_skipped=frames_skipped,
        time_offset_s=float(time_offset_s),
        truth=truth,
    )
