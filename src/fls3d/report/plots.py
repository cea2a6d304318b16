"""Pictures of the report, as PNG bytes: contour overlays (OpenCV), loss profiles and cloud views (matplotlib).

matplotlib is imported inside the functions with the Agg backend, so importing this module stays cheap and
never needs a display. Nothing here writes files: the caller does (through :mod:`fls3d.io.atomic`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.data import PointLabel
from fls3d.errors import Fls3dError
from fls3d.features import Crop
from fls3d.report.overlay import LABEL_COLOURS_BGR

__all__ = ["ProfileCurve", "ReportError", "cloud_views_png", "contour_overlay_png", "profiles_png"]

_FLS_BGR = (40, 40, 240)
_CLOUD_BGR = (60, 220, 60)
_POINT_BGR = (255, 200, 0)


class ReportError(Fls3dError):
    """A picture of the report could not be made (malformed input)."""


def _png(image: NDArray[np.uint8]) -> bytes:
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ReportError("PNG encoding failed")
    return bytes(encoded.tobytes())


def contour_overlay_png(
    image: NDArray[np.uint8],
    *,
    fls_contours: Sequence[NDArray[np.int32]],
    cloud_contours: Sequence[NDArray[np.int32]],
    points_uv: tuple[ArrayLike, ArrayLike],
    crop: Crop | None = None,
    margin_px: int = 30,
    min_height_px: int = 260,
    title: str = "",
) -> bytes:
    """The FLS image with its contours (red), the projected cloud's contours (green) and points (cyan).

    Args:
        image: ``(H, W)`` uint8 fan image (or BGR).
        fls_contours: FLS contours, ``(K, 2)`` int32 ``(u, v)`` full-image pixels each.
        cloud_contours: contours of the projected cloud, same convention.
        points_uv: ``(u, v)`` pixel coordinates of the projected points.
        crop: cut this box (grown by ``margin_px``) out of the picture; ``None`` keeps the whole fan.
        margin_px: margin around ``crop``, pixels.
        min_height_px: the cut-out is enlarged (nearest neighbour, integer factor) to at least this height.
        title: a line written at the top left.

    Returns:
        PNG bytes.
    """
    array = np.asarray(image)
    if array.dtype != np.uint8 or array.ndim not in (2, 3):
        raise ReportError(f"overlay needs an (H, W) uint8 image, got {array.dtype} {array.shape}")
    canvas = np.asarray(cv2.cvtColor(array, cv2.COLOR_GRAY2BGR), dtype=np.uint8) if array.ndim == 2 else array.copy()
    u = np.asarray(points_uv[0], dtype=np.float64).reshape(-1)
    v = np.asarray(points_uv[1], dtype=np.float64).reshape(-1)
    rows, cols = np.floor(v), np.floor(u)
    inside = (rows >= 0) & (rows < canvas.shape[0]) & (cols >= 0) & (cols < canvas.shape[1])
    canvas[rows[inside].astype(np.intp), cols[inside].astype(np.intp)] = _POINT_BGR
    for contours, colour in ((fls_contours, _FLS_BGR), (cloud_contours, _CLOUD_BGR)):
        shaped = [np.asarray(c, dtype=np.int32).reshape(-1, 1, 2) for c in contours if len(c)]
        if shaped:
            cv2.polylines(canvas, shaped, True, colour, 1, lineType=cv2.LINE_AA)
    if crop is not None:
        top, left = max(0, crop.row0 - margin_px), max(0, crop.col0 - margin_px)
        bottom = min(canvas.shape[0], crop.row0 + crop.height + margin_px)
        right = min(canvas.shape[1], crop.col0 + crop.width + margin_px)
        canvas = np.ascontiguousarray(canvas[top:bottom, left:right])
    factor = max(1, math.ceil(min_height_px / max(1, canvas.shape[0])))
    if factor > 1:
        canvas = np.asarray(cv2.resize(canvas, None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST))
    if title:
        for colour, thickness in (((0, 0, 0), 3), ((255, 255, 255), 1)):
            cv2.putText(canvas, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, thickness, cv2.LINE_AA)
    return _png(canvas)


@dataclass(frozen=True)
class ProfileCurve:
    """One parameter's 1-D loss profile, in display units.

    Attributes:
        label: axis label with its unit, e.g. ``"d_y offset [cm]"``.
        offsets: ``(n,)`` offsets from the solution, display units.
        loss: ``(n,)`` mean combined loss.
        basin: ``(low, high)`` offsets where the monotone basin ends, display units.
        truth: offset of the true value from the solution (simulated data), display units, or ``None``.
    """

    label: str
    offsets: NDArray[np.float64]
    loss: NDArray[np.float64]
    basin: tuple[float, float]
    truth: float | None = None


def _figure_png(figure: Any, dpi: int) -> bytes:
    from matplotlib import pyplot as plt

    try:
        figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=dpi)
    finally:
        plt.close(figure)
    return buffer.getvalue()


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def profiles_png(curves: Sequence[ProfileCurve], *, title: str = "") -> bytes:
    """A row of loss profiles (one panel per parameter), the monotone basin shaded, as PNG bytes."""
    if not curves:
        raise ReportError("no loss profile to draw")
    plt = _pyplot()
    figure, axes = plt.subplots(1, len(curves), figsize=(3.6 * len(curves), 3.2), squeeze=False)
    for axis, curve in zip(axes[0], curves, strict=True):
        axis.axvspan(curve.basin[0], curve.basin[1], color="tab:green", alpha=0.15, label="monotone basin")
        axis.plot(curve.offsets, curve.loss, "-o", ms=2.5, lw=1.2, color="tab:blue", label="loss")
        axis.axvline(0.0, color="black", lw=1, label="solution")
        if curve.truth is not None and math.isfinite(curve.truth):
            axis.axvline(curve.truth, color="tab:red", lw=1, ls="--", label="truth")
        axis.set_xlabel(curve.label)
        axis.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean weighted loss")
    axes[0][0].legend(fontsize=7, loc="lower left")
    if title:
        figure.suptitle(title, fontsize=10)
    return _figure_png(figure, 100)


def _colours(labels: NDArray[np.uint8] | None, count: int, default: str) -> list[Any] | str:
    if labels is None:
        return default
    table = {label: tuple(c / 255 for c in reversed(bgr)) for label, bgr in LABEL_COLOURS_BGR.items()}
    fallback = table[PointLabel.UNKNOWN]
    return [table.get(int(label), fallback) for label in labels[:count]]


def cloud_views_png(
    points: ArrayLike,
    keep: ArrayLike,
    labels: ArrayLike | None = None,
    *,
    title: str = "",
    after_title: str = "after",
) -> bytes:
    """Top (x-y) and side (x-z) views of a cloud before and after a filter, as PNG bytes.

    Args:
        points: ``(N, 3)`` 3D-sonar points (FRD: x forward, y starboard, z down), metres.
        keep: ``(N,)`` bool, the filter's decision.
        labels: optional ``(N,)`` :class:`~fls3d.data.PointLabel` values (colours as in the overlays).
        title: figure title.
        after_title: title of the filtered column.
    """
    cloud = np.asarray(points, dtype=np.float64)
    kept = np.asarray(keep, dtype=bool)
    if cloud.ndim != 2 or cloud.shape[1] != 3 or kept.shape != (cloud.shape[0],):
        raise ReportError(f"cloud views need (N, 3) points and (N,) keep, got {cloud.shape} and {kept.shape}")
    classes = None if labels is None else np.asarray(labels, dtype=np.uint8).reshape(-1)
    plt = _pyplot()
    figure, axes = plt.subplots(2, 2, figsize=(11, 7))
    finite = np.isfinite(cloud).all(axis=1)
    ranges = cloud[finite] if finite.any() else np.zeros((1, 3))
    lows = np.percentile(ranges, 0.5, axis=0) - 0.2
    highs = np.percentile(ranges, 99.5, axis=0) + 0.2
    for column, (selected, name) in enumerate(((np.ones_like(kept), "before"), (kept, after_title))):
        subset = cloud[selected]
        colours = _colours(None if classes is None else classes[selected], subset.shape[0], "tab:blue")
        top, side = axes[0][column], axes[1][column]
        top.scatter(subset[:, 1], subset[:, 0], s=2, c=colours, linewidths=0)
        top.set_xlim(lows[1], highs[1])
        top.set_ylim(lows[0], highs[0])
        top.set_xlabel("y starboard [m]")
        top.set_ylabel("x forward [m]")
        top.set_title(f"{name}: top view ({subset.shape[0]} points)", fontsize=9)
        side.scatter(subset[:, 0], subset[:, 2], s=2, c=colours, linewidths=0)
        side.set_xlim(lows[0], highs[0])
        side.set_ylim(highs[2], lows[2])  # z points down: the seafloor at the bottom
        side.set_xlabel("x forward [m]")
        side.set_ylabel("z down [m]")
        side.set_title(f"{name}: side view", fontsize=9)
        for axis in (top, side):
            axis.grid(alpha=0.3)
    if classes is not None:
        handles = [
            plt.Line2D(
                [], [], ls="", marker="o", ms=5, color=tuple(c / 255 for c in reversed(LABEL_COLOURS_BGR[int(k)]))
            )
            for k in sorted(set(classes.tolist()))
        ]
        names = [PointLabel(int(k)).name.lower().replace("_", " ") for k in sorted(set(classes.tolist()))]
        axes[0][0].legend(handles, names, fontsize=7, loc="upper left")
    if title:
        figure.suptitle(title, fontsize=10)
    return _figure_png(figure, 90)
