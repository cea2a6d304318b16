"""Point-level scores of a denoising filter against per-point truth labels (simulated data).

The filter's job, as in the paper (III.E), is "object kept, clutter removed". With the truth labels of
:class:`~fls3d.data.PointLabel` the scores are:

* ``object_recall`` = kept OBJECT / all OBJECT points;
* ``clutter_removal`` = removed NOISE / all NOISE points, where NOISE = CLUTTER + WATER_COLUMN + OUTLIER (every
  point that is neither object nor seafloor, i.e. what the filter must remove);
* ``precision`` = kept OBJECT / all kept points (seafloor points kept count against it, as PointNet would
  have to reject them);
* ``seafloor_removal`` = removed SEAFLOOR / all SEAFLOOR points (the FLS mask holds the targets, not the
  floor, so the paper's filter removes the floor too);
* the kept fraction of every label class.

Counts add up over frames (:meth:`LabelCounts.__add__`), so the dataset scores are pooled over points, not
averaged over frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.data import PointLabel
from fls3d.evaluate.errors import EvaluationError

__all__ = ["NOISE_LABELS", "LabelCounts", "label_counts"]

NOISE_LABELS = (PointLabel.CLUTTER, PointLabel.WATER_COLUMN, PointLabel.OUTLIER)
"""Labels a denoising filter should remove: neither object nor seafloor."""

_N_LABELS = max(int(label) for label in PointLabel) + 1


def _ratio(numerator: int, denominator: int) -> float:
    return numerator / denominator if denominator > 0 else math.nan


@dataclass(frozen=True)
class LabelCounts:
    """Kept and total point counts per :class:`~fls3d.data.PointLabel` value.

    Attributes:
        kept: ``(L,)`` int64, kept points per label value (index = the label's integer value).
        total: ``(L,)`` int64, all points per label value.
    """

    kept: NDArray[np.int64]
    total: NDArray[np.int64]

    @classmethod
    def zeros(cls) -> LabelCounts:
        """No points at all (the neutral element of ``+``)."""
        return cls(kept=np.zeros(_N_LABELS, dtype=np.int64), total=np.zeros(_N_LABELS, dtype=np.int64))

    def __add__(self, other: LabelCounts) -> LabelCounts:
        return LabelCounts(kept=self.kept + other.kept, total=self.total + other.total)

    def _sum(self, counts: NDArray[np.int64], labels: tuple[PointLabel, ...]) -> int:
        return int(sum(int(counts[int(label)]) for label in labels))

    @property
    def object_recall(self) -> float:
        """Kept OBJECT / all OBJECT points (NaN without object points)."""
        return _ratio(self._sum(self.kept, (PointLabel.OBJECT,)), self._sum(self.total, (PointLabel.OBJECT,)))

    @property
    def clutter_removal(self) -> float:
        """Removed / all points labelled CLUTTER, WATER_COLUMN or OUTLIER (NaN without such points)."""
        total = self._sum(self.total, NOISE_LABELS)
        return _ratio(total - self._sum(self.kept, NOISE_LABELS), total)

    @property
    def seafloor_removal(self) -> float:
        """Removed / all SEAFLOOR points (NaN without seafloor points)."""
        total = self._sum(self.total, (PointLabel.SEAFLOOR,))
        return _ratio(total - self._sum(self.kept, (PointLabel.SEAFLOOR,)), total)

    @property
    def precision(self) -> float:
        """Kept OBJECT / all kept points (NaN when nothing is kept)."""
        return _ratio(self._sum(self.kept, (PointLabel.OBJECT,)), int(self.kept.sum()))

    def kept_fractions(self) -> dict[str, float]:
        """``{label name (lower case): kept / total}`` for every label class that has points."""
        return {
            label.name.lower(): int(self.kept[int(label)]) / int(self.total[int(label)])
            for label in PointLabel
            if self.total[int(label)] > 0
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible scores, fractions and raw counts (NaN written as ``None``)."""

        def finite(value: float) -> float | None:
            return value if math.isfinite(value) else None

        return {
            "object_recall": finite(self.object_recall),
            "clutter_removal": finite(self.clutter_removal),
            "precision": finite(self.precision),
            "seafloor_removal": finite(self.seafloor_removal),
            "kept_fraction": self.kept_fractions(),
            "counts": {
                label.name.lower(): {"kept": int(self.kept[int(label)]), "total": int(self.total[int(label)])}
                for label in PointLabel
                if self.total[int(label)] > 0
            },
        }


def label_counts(keep: ArrayLike, labels: ArrayLike) -> LabelCounts:
    """Count kept and total points per label.

    Args:
        keep: ``(N,)`` bool, True for the points a filter keeps.
        labels: ``(N,)`` integer :class:`~fls3d.data.PointLabel` values of the same points.
    """
    kept = np.asarray(keep)
    values = np.asarray(labels)
    if kept.dtype != np.bool_ or kept.ndim != 1:
        raise EvaluationError(f"keep must be a 1-D bool array, got {kept.dtype} with shape {kept.shape}")
    if values.shape != kept.shape or not np.issubdtype(values.dtype, np.integer):
        raise EvaluationError(
            f"labels must be integers of keep's shape {kept.shape}, got {values.dtype} {values.shape}"
        )
    if values.size and (values.min() < 0 or values.max() >= _N_LABELS):
        raise EvaluationError(
            f"labels must be PointLabel values in [0, {_N_LABELS}), got {values.min()}..{values.max()}"
        )
    index = values.astype(np.intp)
    return LabelCounts(
        kept=np.bincount(index[kept], minlength=_N_LABELS).astype(np.int64),
        total=np.bincount(index, minlength=_N_LABELS).astype(np.int64),
    )
