"""Table I of the paper: agreement on hand-labelled frames (four block corners seen by both sonars).

For each :class:`~fls3d.data.CornerLabel` the four 3D corners are projected with the calibration
(:func:`fls3d.geometry.project_points`) and compared with the four corners labelled in the FLS image: Dice and
IoU of the two quadrilaterals, the symmetric boundary Chamfer distance and the mean corner (reprojection) error,
all in pixels of the FLS image. A label that points at a cloud or an FLS image the dataset does not have is not
evaluated but reported in :attr:`LabelledResult.skipped`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fls3d.data import CornerLabel
from fls3d.evaluate.errors import EvaluationError
from fls3d.evaluate.metrics import boundary_chamfer, polygon_overlap, reprojection_error
from fls3d.geometry import Calibration, FanGeometry, project_points

__all__ = ["LABELLED_METRICS", "LabelledFrame", "LabelledResult", "SkippedLabel", "check_labels", "evaluate_labelled"]

LABELLED_METRICS = ("dice", "iou", "chamfer_px", "reprojection_px")
"""Table I columns, in order (higher is better for the first two, lower for the others)."""


@dataclass(frozen=True)
class SkippedLabel:
    """A corner label that could not be evaluated.

    Attributes:
        number: position of the label in the label list.
        cloud_index: the cloud it names (``points_frame``).
        fls_index: the FLS image it names (``sonar_frame``).
        reason: why it was skipped, e.g. ``"cloud 12 does not exist (the dataset has 10 clouds)"``.
    """

    number: int
    cloud_index: int
    fls_index: int
    reason: str


@dataclass(frozen=True)
class LabelledFrame:
    """Table I metrics of one label.

    Attributes:
        cloud_index, fls_index: the frame the label belongs to.
        dice, iou: overlap of the projected and the labelled quadrilateral, in [0, 1].
        chamfer_px: symmetric mean distance between their boundaries, pixels.
        reprojection_px: mean distance between corresponding corners, pixels.
        projected_uv: ``(4, 2)`` the 3D corners projected with the calibration, pixels.
    """

    cloud_index: int
    fls_index: int
    dice: float
    iou: float
    chamfer_px: float
    reprojection_px: float
    projected_uv: np.ndarray

    def value(self, name: str) -> float:
        """The metric called ``name`` (one of :data:`LABELLED_METRICS`)."""
        return float(getattr(self, name))


@dataclass(frozen=True)
class LabelledResult:
    """Table I for one calibration.

    Attributes:
        frames: one entry per evaluated label, in label order.
        skipped: labels that point at data the dataset does not have.
    """

    frames: tuple[LabelledFrame, ...]
    skipped: tuple[SkippedLabel, ...]

    def mean(self, name: str) -> float:
        """Mean of metric ``name`` over the evaluated labels (NaN when there are none)."""
        if not self.frames:
            return math.nan
        return float(np.mean([frame.value(name) for frame in self.frames]))

    def means(self) -> dict[str, float]:
        """``{metric: mean}`` for every metric of :data:`LABELLED_METRICS`."""
        return {name: self.mean(name) for name in LABELLED_METRICS}


def check_labels(
    labels: Sequence[CornerLabel], *, n_clouds: int, n_pings: int
) -> tuple[list[tuple[int, CornerLabel]], list[SkippedLabel]]:
    """Split ``labels`` into ``(number, label)`` pairs that can be evaluated and the ones that cannot.

    A label is skipped when its cloud or FLS index lies outside ``[0, n_clouds)`` / ``[0, n_pings)`` or its
    corners are not 4 finite ``(u, v)`` pixels and 4 finite 3D points.
    """
    usable: list[tuple[int, CornerLabel]] = []
    skipped: list[SkippedLabel] = []
    for number, label in enumerate(labels):
        uv = np.asarray(label.fls_uv, dtype=np.float64)
        points = np.asarray(label.points, dtype=np.float64)
        reason = ""
        if not 0 <= label.cloud_index < n_clouds:
            reason = f"cloud {label.cloud_index} does not exist (the dataset has {n_clouds} clouds)"
        elif not 0 <= label.fls_index < n_pings:
            reason = f"FLS image {label.fls_index} does not exist (the dataset has {n_pings} FLS images)"
        elif uv.shape != (4, 2) or points.shape != (4, 3):
            reason = f"corners must be 4 x 2 pixels and 4 x 3 metres, got {uv.shape} and {points.shape}"
        elif not (np.isfinite(uv).all() and np.isfinite(points).all()):
            reason = "corners hold non-finite values"
        if reason:
            skipped.append(SkippedLabel(number, int(label.cloud_index), int(label.fls_index), reason))
        else:
            usable.append((number, label))
    return usable, skipped


def evaluate_labelled(
    labels: Sequence[CornerLabel],
    calibration: Calibration,
    fan: FanGeometry,
    *,
    n_clouds: int,
    n_pings: int,
    boundary_step_px: float = 0.1,
) -> LabelledResult:
    """Table I metrics of ``calibration`` on the corner labels.

    Args:
        labels: corner labels (polygon order; :attr:`fls3d.data.Dataset.corner_labels` or a labels file).
        calibration: theta to test.
        fan: the FLS fan geometry the pixel labels refer to.
        n_clouds, n_pings: sizes of the dataset's two streams, to detect labels that point nowhere.
        boundary_step_px: sampling step of the boundary Chamfer distance, pixels.

    Returns:
        Per-label metrics and the skipped labels (the caller reports them).
    """
    if n_clouds < 0 or n_pings < 0:
        raise EvaluationError(f"stream sizes must be >= 0, got {n_clouds} clouds and {n_pings} FLS images")
    usable, skipped = check_labels(labels, n_clouds=n_clouds, n_pings=n_pings)
    frames = []
    for _, label in usable:
        projection = project_points(np.asarray(label.points, dtype=np.float64), calibration, fan)
        projected = projection.uv
        labelled = np.asarray(label.fls_uv, dtype=np.float64)
        overlap = polygon_overlap(projected, labelled)
        frames.append(
            LabelledFrame(
                cloud_index=int(label.cloud_index),
                fls_index=int(label.fls_index),
                dice=overlap.dice,
                iou=overlap.iou,
                chamfer_px=boundary_chamfer(projected, labelled, step_px=boundary_step_px),
                reprojection_px=reprojection_error(projected, labelled),
                projected_uv=projected,
            )
        )
    return LabelledResult(frames=tuple(frames), skipped=tuple(skipped))
