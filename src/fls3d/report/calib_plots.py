"""The per-frame estimates of a calibration as a picture (PNG bytes; overlays: :mod:`fls3d.report.overlay`).

It returns encoded PNG bytes; the caller writes them (through :mod:`fls3d.io.atomic`). matplotlib
is imported inside the functions with the Agg backend, so importing this module stays cheap.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["estimates_png"]


def estimates_png(
    frame_indices: ArrayLike,
    estimates: ArrayLike,
    accepted: ArrayLike,
    *,
    median: ArrayLike,
    interval95: ArrayLike,
    truth: ArrayLike | None = None,
) -> bytes:
    """Per-frame estimates of the four parameters with their median and 95 % interval, as PNG bytes.

    Args:
        frame_indices: ``(n,)`` frame index of each estimate.
        estimates: ``(n, 4)`` per-frame thetas ``[d_y m, psi rad, s_r, s_alpha]`` (psi is drawn in degrees).
        accepted: ``(n,)`` bool, False for the rejected outliers (drawn as crosses).
        median: ``(4,)`` consolidated theta.
        interval95: ``(4, 2)`` its interval.
        truth: optional ``(4,)`` true theta (simulated data), drawn dashed.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    index = np.asarray(frame_indices, dtype=np.float64).reshape(-1)
    values = np.asarray(estimates, dtype=np.float64).reshape(-1, 4)
    kept = np.asarray(accepted, dtype=bool).reshape(-1)
    centre = np.asarray(median, dtype=np.float64).reshape(4)
    band = np.asarray(interval95, dtype=np.float64).reshape(4, 2)
    true = None if truth is None else np.asarray(truth, dtype=np.float64).reshape(4)
    factor = np.array([1.0, 180.0 / math.pi, 1.0, 1.0])
    labels = ("d_y [m]", "psi [deg]", "s_r", "s_alpha")
    figure: Any
    figure, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    try:
        for k, axis in enumerate(axes):
            axis.plot(index[kept], values[kept, k] * factor[k], "o", ms=3, color="tab:blue", label="accepted")
            if (~kept).any():
                axis.plot(index[~kept], values[~kept, k] * factor[k], "x", ms=4, color="tab:red", label="rejected")
            axis.axhline(centre[k] * factor[k], color="black", lw=1, label="median")
            axis.axhspan(band[k, 0] * factor[k], band[k, 1] * factor[k], color="grey", alpha=0.3, label="95 % interval")
            if true is not None:
                axis.axhline(true[k] * factor[k], color="tab:green", lw=1, ls="--", label="truth")
            axis.set_ylabel(labels[k])
            axis.grid(alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=7, ncol=5)
        axes[-1].set_xlabel("frame index")
        figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
    finally:
        plt.close(figure)
    return buffer.getvalue()
