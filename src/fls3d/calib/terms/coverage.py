"""``coverage``: ``1 - |E & P| / |E|``, the share of the FLS targets not covered by the projected cloud."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.lossbase import LossInputs, LossSpec

__all__ = ["SPEC", "coverage_loss"]


def coverage_loss(fls_filled: NDArray[np.bool_], cloud_filled: NDArray[np.bool_], *, fls_area: int) -> float:
    """``1 - |E & P| / |E|``: the share of the FLS mask ``E`` not covered by the cloud mask ``P``."""
    if fls_area == 0:
        return 1.0
    return 1.0 - np.count_nonzero(fls_filled & cloud_filled) / fls_area


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    return coverage_loss(context.fls.filled, inputs.cloud.contours.filled, fls_area=context.fls_area_px)


SPEC = LossSpec(name="coverage", compute=_compute, unit="", description="share of the FLS targets left uncovered")
