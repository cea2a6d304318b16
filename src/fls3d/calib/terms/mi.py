"""``mi``: minus the mutual information (nats) of the FLS intensity and the projected cloud's density.

Both are quantised (``mi_bins`` levels) on a strided grid of the crop; the joint table is
``np.bincount(first * bins + second)``: one pass, no ``histogram2d`` (~1.5 ms against ~50 ms on a full frame).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossInputs, LossSpec

__all__ = ["SPEC", "joint_information", "mutual_information"]


def mutual_information(first: NDArray[np.intp], second: NDArray[np.intp], bins: int) -> float:
    """Mutual information in nats of two equally long ``(P,)`` arrays of levels in ``[0, bins)``."""
    if first.shape != second.shape:
        raise CalibrationError(f"mutual information needs equally long inputs, got {first.shape} and {second.shape}")
    if first.size and (min(first.min(), second.min()) < 0 or max(first.max(), second.max()) >= bins):
        raise CalibrationError(f"mutual information levels must lie in [0, {bins})")
    return joint_information(first.astype(np.intp) * bins + second.astype(np.intp), bins)


def joint_information(joint_index: NDArray[np.intp], bins: int) -> float:
    """Mutual information in nats of the pairs ``(i // bins, i % bins)`` of ``(P,)`` joint indices ``i``."""
    count = joint_index.size
    if count == 0:
        return 0.0
    joint = np.bincount(joint_index, minlength=bins * bins).reshape(bins, bins) / count
    first_marginal = joint.sum(axis=1)
    second_marginal = joint.sum(axis=0)
    rows, cols = np.nonzero(joint)
    p = joint[rows, cols]
    return float(np.sum(p * np.log(p / (first_marginal[rows] * second_marginal[cols]))))


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    density = context.mi_levels[inputs.blurred.reshape(-1)[context.mi_flat]]
    return -joint_information(context.mi_fls + density, context.settings.losses.mi_bins)


SPEC = LossSpec(
    name="mi", compute=_compute, unit="nats", description="minus the mutual information of FLS and cloud density"
)
