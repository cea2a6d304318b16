"""Per-point scores of a binary segmentation (block vs everything else), numpy only.

Dice = 2 TP / (2 TP + FP + FN) and IoU = TP / (TP + FP + FN) of the block class; both are NaN when neither the
truth nor the prediction holds a block point (nothing to score). Confusion matrices add up over clouds, so
dataset scores are pooled over points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.segment.errors import SegmentError

__all__ = ["BinaryScores", "binary_scores"]


@dataclass(frozen=True)
class BinaryScores:
    """Confusion counts of the block class; ``matrix`` is ``[[TN, FP], [FN, TP]]`` (rows truth, columns predicted)."""

    tp: int
    fp: int
    fn: int
    tn: int

    def __add__(self, other: BinaryScores) -> BinaryScores:
        return BinaryScores(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    @classmethod
    def zeros(cls) -> BinaryScores:
        """No points."""
        return cls(0, 0, 0, 0)

    @property
    def dice(self) -> float:
        """Dice (F1) of the block class, NaN with no block point in truth or prediction."""
        denominator = 2 * self.tp + self.fp + self.fn
        return 2 * self.tp / denominator if denominator else math.nan

    @property
    def iou(self) -> float:
        """Intersection over union of the block class, NaN with no block point in truth or prediction."""
        denominator = self.tp + self.fp + self.fn
        return self.tp / denominator if denominator else math.nan

    @property
    def matrix(self) -> NDArray[np.int64]:
        """``[[TN, FP], [FN, TP]]``."""
        return np.array([[self.tn, self.fp], [self.fn, self.tp]], dtype=np.int64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible counts and scores (None for NaN)."""
        dice, iou = self.dice, self.iou
        return {
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "tn": self.tn,
            "dice": None if math.isnan(dice) else dice,
            "iou": None if math.isnan(iou) else iou,
        }


def binary_scores(predicted: ArrayLike, truth: ArrayLike) -> BinaryScores:
    """Confusion counts of ``(N,)`` predicted vs ``(N,)`` true labels (non-zero = block).

    Raises:
        SegmentError: when the shapes differ or are not 1-D.
    """
    p = np.asarray(predicted)
    t = np.asarray(truth)
    if p.ndim != 1 or p.shape != t.shape:
        raise SegmentError(f"predicted and true labels must be (N,) arrays of one length, got {p.shape} and {t.shape}")
    p = p != 0
    t = t != 0
    tp = int(np.count_nonzero(p & t))
    fp = int(np.count_nonzero(p & ~t))
    fn = int(np.count_nonzero(~p & t))
    return BinaryScores(tp=tp, fp=fp, fn=fn, tn=int(p.size) - tp - fp - fn)
