"""Pictures of a calibration: contour overlays before and after, and the per-frame estimates (PNG bytes).

Both functions return encoded PNG bytes; the caller writes them (through :mod:`fls3d.io.atomic`). matplotlib
is imported inside the functions with the Agg backend, so importing this module stays cheap.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.calib.errors import CalibrationError

__all__ = ["estimates_png", "overlay_png"]

_FLS_BGR = (40, 40, 240)
_BEFORE_BGR = (0, 200, 255)
_AFTER_BGR = (60, 220, 60)
_POINT_BGR = (255, 200, 0)


def _polylines(canvas: NDArray[np.uint8], contours: Sequence[NDArray[np.int32]], colour: tuple[int, int, int]) -> None:
    if contours:
        cv2.polylines(canvas, [c.reshape(-1, 1, 2) for c in contours], True, colour, 1, lineType=cv2.LINE_AA)


def overlay_png(
    image: NDArray[np.uint8],
    *,
    fls_contours: Sequence[NDArray[np.int32]],
    before: Sequence[NDArray[np.int32]],
    after: Sequence[NDArray[np.int32]],
    points_after: tuple[ArrayLike, ArrayLike],
    crop: tuple[slice, slice] | None = None,
    title: str = "",
) -> bytes:
    """The FLS image with its contours (red), the cloud contours at the start (orange) and at the result (green)
    and the points projected with the result (cyan), as PNG bytes.

    Args:
        image: ``(H, W)`` uint8 FLS fan image.
        fls_contours: FLS contours, ``(K, 2)`` int32 ``(u, v)`` full-image pixels each.
        before: cloud contours at the start theta.
        after: cloud contours at the calibrated theta.
        points_after: ``(u, v)`` pixel coordinates of the points projected with the calibrated theta.
        crop: optional ``(rows, cols)`` slices to cut out (e.g. the box around the targets).
        title: a line of text written in the top-left corner.
    """
    grey = np.asarray(image, dtype=np.uint8)
    if grey.ndim != 2:
        raise CalibrationError(f"overlay needs an (H, W) grey image, got shape {grey.shape}")
    canvas: NDArray[np.uint8] = np.asarray(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    u = np.asarray(points_after[0], dtype=np.float64)
    v = np.asarray(points_after[1], dtype=np.float64)
    rows, cols = np.floor(v).astype(np.intp), np.floor(u).astype(np.intp)
    keep = (rows >= 0) & (rows < canvas.shape[0]) & (cols >= 0) & (cols < canvas.shape[1])
    canvas[rows[keep], cols[keep]] = _POINT_BGR
    _polylines(canvas, list(fls_contours), _FLS_BGR)
    _polylines(canvas, list(before), _BEFORE_BGR)
    _polylines(canvas, list(after), _AFTER_BGR)
    if crop is not None:
        canvas = np.ascontiguousarray(canvas[crop])
    scale = max(1, math.ceil(480 / max(1, canvas.shape[0])))
    if scale > 1:
        canvas = np.asarray(
            cv2.resize(canvas, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST), dtype=np.uint8
        )
    legend = "red FLS  orange start  green result  cyan points"
    for line, text in enumerate(filter(None, (title, legend))):
        cv2.putText(canvas, text, (6, 16 + 16 * line), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    ok, encoded = cv2.imencode(".png", canvas)
    if not ok:
        raise CalibrationError("PNG encoding of the overlay failed")
    return bytes(encoded.tobytes())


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
