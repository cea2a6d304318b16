"""``iou``: ``1 - IoU`` of the filled FLS and projected-cloud contours (paper III.C)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.lossbase import LossInputs, LossSpec

__all__ = ["SPEC", "iou_loss"]


def iou_loss(fls_filled: NDArray[np.bool_], cloud_filled: NDArray[np.bool_]) -> float:
    """``1 - |E & P| / |E | P|`` of two filled masks of one shape (1 when both are empty)."""
    union = np.count_nonzero(fls_filled | cloud_filled)
    if union == 0:
        return 1.0
    return 1.0 - np.count_nonzero(fls_filled & cloud_filled) / union


def _compute(inputs: LossInputs) -> float:
    return iou_loss(inputs.context.fls.filled, inputs.cloud.contours.filled)


SPEC = LossSpec(name="iou", compute=_compute, unit="", description="1 - IoU of the filled contours")
