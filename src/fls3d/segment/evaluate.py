"""The paper's Table III protocol: segment the raw, SOR-filtered and FLS-filtered cloud of each frame and score it.

For each frame the three inputs are (all through :func:`fls3d.denoise.denoise_frame`, so a change of the denoise
pipeline's filter flows through here):

* ``raw``: the cloud cropped to the FLS working range (``working_range``, default 0-6 m displayed range);
* ``sor``: that crop after statistical outlier removal;
* ``fls``: that crop after the paper's FLS filter (the calibrated projection must land on the FLS mask).

Each segmenter (PointNet, the training-free baseline, any callable ``points -> labels``) labels each input, and
the block class is scored per point against the truth labels:

* ``scores`` (the paper's protocol): over the points of that input only, so what a filter removed is not
  counted;
* ``end_to_end``: over the raw crop, every point a filter removed counted as "not block", so a filter that
  throws away blocks pays for it.

Counts are pooled over the frames; ``frame_dice`` keeps each frame's Dice for the spread.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.denoise import DenoiseSettings, denoise_frame
from fls3d.geometry import Calibration, FanGeometry
from fls3d.segment.errors import SegmentError
from fls3d.segment.metrics import BinaryScores, binary_scores

__all__ = [
    "INPUTS",
    "SOR_RANGE",
    "FrameInputs",
    "FrameSegmentation",
    "PerInputSegmenter",
    "SegmentationTable",
    "Segmenter",
    "evaluate_frames",
    "frame_inputs",
]

INPUTS = ("raw", "sor", "fls")
"""The three inputs of Table III, in the paper's order."""
SOR_RANGE = "sor_range"
"""The optional fourth input: the raw crop after the range-normalised SOR (:func:`fls3d.denoise.sor_keep` with
``scale="range"``, the same k and std ratio as ``sor``): the 3D-15 samples in angle, so its point spacing grows
with range and a global SOR threshold judges far structure as outlying and near noise as inlying."""

Segmenter = Callable[[NDArray[np.float32]], NDArray[np.uint8]]
"""``(N, 3)`` sensor-frame points -> ``(N,)`` labels (1 block)."""
PerInputSegmenter = Mapping[str, Segmenter]
"""One segmenter per input name (``raw``, ``sor``, ``sor_range``, ``fls``): e.g. one network with a decision
threshold chosen for each input's class balance. It must hold every input it is evaluated on."""


@dataclass(frozen=True)
class FrameInputs:
    """Which points of a frame's cloud each input holds: ``keep[name]`` is ``(N,)`` bool over the cloud."""

    keep: dict[str, NDArray[np.bool_]]


def frame_inputs(
    points: NDArray[np.float32],
    image: NDArray[np.generic] | None,
    *,
    fan: FanGeometry,
    calibration: Calibration,
    working_range: tuple[float, float] = (0.0, 6.0),
    fls_settings: DenoiseSettings | None = None,
    sor_settings: DenoiseSettings | None = None,
    range_sor: bool = False,
) -> FrameInputs:
    """The raw crop, SOR and FLS keep masks of one frame (module docstring).

    Args:
        points: ``(N, 3)`` cloud in the 3D sonar's frame (FRD, metres).
        image: the paired ``(H, W)`` FLS image; ``None`` leaves the ``fls`` input out.
        fan: FLS fan geometry.
        calibration: theta of the 3D sonar into the fan.
        working_range: displayed range ``(min, max)`` in metres of the crop.
        fls_settings, sor_settings: the filters (defaults: :class:`DenoiseSettings` with method ``fls`` and
            ``sor``); their ``working_range`` is replaced by ``working_range``.
        range_sor: also give the input :data:`SOR_RANGE` (``sor_settings`` with ``sor_scale="range"``).
    """
    import dataclasses

    sor = dataclasses.replace(sor_settings or DenoiseSettings(method="sor"), working_range=working_range)
    result = denoise_frame(points, image=None, fan=fan, calibration=calibration, settings=sor)
    keep = {"raw": result.in_range, "sor": result.keep}
    if range_sor:
        ranged = dataclasses.replace(sor, sor_scale="range")
        keep[SOR_RANGE] = denoise_frame(points, image=None, fan=fan, calibration=calibration, settings=ranged).keep
    if image is not None:
        fls = dataclasses.replace(fls_settings or DenoiseSettings(method="fls"), working_range=working_range)
        keep["fls"] = denoise_frame(points, image=image, fan=fan, calibration=calibration, settings=fls).keep
    return FrameInputs(keep=keep)


@dataclass(frozen=True)
class FrameSegmentation:
    """One frame's inputs and predictions: ``predicted[segmenter][input]`` is ``(N,)`` uint8 over the cloud
    (0 for points the input does not hold)."""

    index: int
    points: NDArray[np.float32]
    truth: NDArray[np.uint8]
    inputs: FrameInputs
    predicted: dict[str, dict[str, NDArray[np.uint8]]]


@dataclass
class SegmentationTable:
    """Pooled scores: ``scores[segmenter][input]`` (paper protocol) and ``end_to_end[segmenter][input]``."""

    scores: dict[str, dict[str, BinaryScores]] = field(default_factory=dict)
    end_to_end: dict[str, dict[str, BinaryScores]] = field(default_factory=dict)
    frame_dice: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    frames: int = 0
    kept_fraction: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible table (NaN as None)."""

        def spread(values: list[float]) -> dict[str, float | None]:
            finite = [v for v in values if not math.isnan(v)]
            if not finite:
                return {"median": None, "p10": None, "p90": None}
            p10, median, p90 = np.percentile(finite, [10, 50, 90])
            return {"median": float(median), "p10": float(p10), "p90": float(p90)}

        return {
            "frames": self.frames,
            "kept_fraction": self.kept_fraction,
            "scores": {s: {i: v.to_dict() for i, v in row.items()} for s, row in self.scores.items()},
            "end_to_end": {s: {i: v.to_dict() for i, v in row.items()} for s, row in self.end_to_end.items()},
            "frame_dice": {s: {i: spread(v) for i, v in row.items()} for s, row in self.frame_dice.items()},
        }


def evaluate_frames(
    frames: Iterable[tuple[int, NDArray[np.float32], NDArray[np.uint8], NDArray[np.generic] | None]],
    segmenters: Mapping[str, Segmenter | PerInputSegmenter],
    *,
    fan: FanGeometry,
    calibration: Calibration,
    working_range: tuple[float, float] = (0.0, 6.0),
    fls_settings: DenoiseSettings | None = None,
    sor_settings: DenoiseSettings | None = None,
    range_sor: bool = False,
    keep_frames: int = 0,
    on_frame: Callable[[int], None] | None = None,
) -> tuple[SegmentationTable, list[FrameSegmentation]]:
    """Score every segmenter on the three inputs of every frame.

    Args:
        frames: ``(index, points, truth, image)``: the cloud ``(N, 3)`` (FRD, metres), its ``(N,)`` truth
            labels (non-zero = block), and the paired FLS image (``None`` for a cloud without one).
        segmenters: name -> callable labelling a cloud, or a :data:`PerInputSegmenter` (input name -> callable)
            for a segmenter that labels each input its own way.
        fan, calibration, working_range, fls_settings, sor_settings, range_sor: as :func:`frame_inputs`.
        keep_frames: return the segmentations of the first this-many frames (for the pictures).
        on_frame: called after each frame with the number of frames done.

    Returns:
        The pooled table and the kept frames' segmentations.
    """
    if not segmenters:
        raise SegmentError("evaluate_frames needs at least one segmenter")
    table = SegmentationTable()
    for name in segmenters:
        table.scores[name] = {}
        table.end_to_end[name] = {}
        table.frame_dice[name] = {}
    kept: list[FrameSegmentation] = []
    kept_points: dict[str, int] = {}
    raw_points = 0
    for done, (index, points, truth, image) in enumerate(frames, start=1):
        cloud = np.asarray(points, dtype=np.float32)
        labels = (np.asarray(truth) != 0).astype(np.uint8)
        if labels.shape != (cloud.shape[0],):
            raise SegmentError(f"frame {index}: {labels.shape[0]} labels for {cloud.shape[0]} points")
        inputs = frame_inputs(
            cloud,
            image,
            fan=fan,
            calibration=calibration,
            working_range=working_range,
            fls_settings=fls_settings,
            sor_settings=sor_settings,
            range_sor=range_sor,
        )
        raw = inputs.keep["raw"]
        raw_points += int(raw.sum())
        predicted: dict[str, dict[str, NDArray[np.uint8]]] = {}
        for name, entry in segmenters.items():
            predicted[name] = {}
            for input_name, keep in inputs.keep.items():
                if isinstance(entry, Mapping):
                    if input_name not in entry:
                        raise SegmentError(f"segmenter {name!r} has no member for the input {input_name!r}")
                    segmenter = entry[input_name]
                else:
                    segmenter = entry
                kept_points[input_name] = kept_points.get(input_name, 0) + int(keep.sum())
                full = np.zeros(cloud.shape[0], dtype=np.uint8)
                subset = np.flatnonzero(keep)
                if subset.size:
                    labelled = np.asarray(segmenter(cloud[subset]))
                    if labelled.shape != (subset.size,):
                        raise SegmentError(f"segmenter {name!r} returned {labelled.shape} labels for {subset.size}")
                    full[subset] = labelled != 0
                predicted[name][input_name] = full
                own = binary_scores(full[subset], labels[subset])
                table.scores[name][input_name] = table.scores[name].get(input_name, BinaryScores.zeros()) + own
                whole = binary_scores(full[raw], labels[raw])
                table.end_to_end[name][input_name] = (
                    table.end_to_end[name].get(input_name, BinaryScores.zeros()) + whole
                )
                table.frame_dice[name].setdefault(input_name, []).append(own.dice)
        if len(kept) < keep_frames:
            kept.append(FrameSegmentation(index, cloud, labels, inputs, predicted))
        table.frames = done
        if on_frame is not None:
            on_frame(done)
    if table.frames == 0:
        raise SegmentError("no frame to evaluate")
    n_segmenters = len(segmenters)
    table.kept_fraction = {
        name: count / n_segmenters / raw_points if raw_points else math.nan for name, count in kept_points.items()
    }
    return table, kept
