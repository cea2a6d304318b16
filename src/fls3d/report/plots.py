"""Plots of the report, as PNG bytes: loss profiles and cloud views (matplotlib; overlays: :mod:`.overlay`).

matplotlib is imported inside the functions with the Agg backend, so importing this module stays cheap and
never needs a display. Nothing here writes files: the caller does (through :mod:`fls3d.io.atomic`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.data import PointLabel
from fls3d.report.errors import ReportError
from fls3d.report.overlay import LABEL_COLOURS_BGR

__all__ = ["ProfileCurve", "ReportError", "cloud_views_png", "profiles_png"]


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
