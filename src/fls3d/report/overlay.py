"""Overlays of projected 3D-sonar points on the FLS fan, drawn with OpenCV (no file I/O here).

Colours follow the truth labels when the cloud has them (object green, seafloor blue, clutter red, water column
yellow, outlier magenta); unlabelled points are drawn in cyan.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import PointLabel
from fls3d.geometry import Projection

__all__ = ["LABEL_COLOURS_BGR", "draw_contours", "draw_points", "fan_to_bgr", "render_overlay"]

LABEL_COLOURS_BGR: dict[int, tuple[int, int, int]] = {
    PointLabel.UNKNOWN: (255, 255, 0),
    PointLabel.OBJECT: (60, 220, 60),
    PointLabel.SEAFLOOR: (220, 140, 40),
    PointLabel.CLUTTER: (40, 40, 240),
    PointLabel.WATER_COLUMN: (0, 220, 240),
    PointLabel.OUTLIER: (220, 40, 220),
}


def fan_to_bgr(image: NDArray[np.uint8], *, colormap: int | None = cv2.COLORMAP_BONE) -> NDArray[np.uint8]:
    """``(H, W)`` uint8 fan image to ``(H, W, 3)`` BGR, through an OpenCV colormap (``None``: plain grey)."""
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"fan image must be (H, W) uint8, got {image.shape} {image.dtype}")
    if colormap is None:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    return np.asarray(cv2.applyColorMap(image, colormap), dtype=np.uint8)


def draw_points(
    canvas: NDArray[np.uint8],
    projection: Projection,
    labels: NDArray[np.uint8] | None = None,
    *,
    radius: int = 1,
    colour: tuple[int, int, int] | None = None,
) -> NDArray[np.uint8]:
    """Draw the ``inside`` points of ``projection`` on a BGR ``canvas`` in place; returns the canvas.

    Args:
        canvas: ``(H, W, 3)`` uint8 BGR image.
        projection: the projected cloud (pixels).
        labels: optional ``(N,)`` :class:`~fls3d.data.PointLabel` values choosing each point's colour.
        radius: dot radius in pixels (0 draws single pixels).
        colour: one BGR colour for all points, overriding ``labels``.
    """
    inside = projection.inside
    cols = np.round(projection.u[inside]).astype(np.int32)
    rows = np.round(projection.v[inside]).astype(np.int32)
    point_labels = labels[inside] if labels is not None else np.full(cols.size, PointLabel.UNKNOWN, dtype=np.uint8)
    # Draw clutter and noise first so object points stay visible on top.
    order = np.argsort(point_labels == PointLabel.OBJECT, kind="stable")
    for col, row, label in zip(cols[order], rows[order], point_labels[order], strict=True):
        bgr = colour or LABEL_COLOURS_BGR.get(int(label), LABEL_COLOURS_BGR[PointLabel.UNKNOWN])
        if radius <= 0:
            if 0 <= row < canvas.shape[0] and 0 <= col < canvas.shape[1]:
                canvas[row, col] = bgr
        else:
            cv2.circle(canvas, (int(col), int(row)), radius, bgr, thickness=-1, lineType=cv2.LINE_AA)
    return canvas


def draw_contours(
    canvas: NDArray[np.uint8],
    contours: Sequence[NDArray[np.generic]],
    *,
    colour: tuple[int, int, int],
    thickness: int = 1,
) -> NDArray[np.uint8]:
    """Draw OpenCV-style contours (each ``(K, 1, 2)`` or ``(K, 2)`` pixel arrays) on ``canvas`` in place."""
    shaped = [np.asarray(c, dtype=np.int32).reshape(-1, 1, 2) for c in contours if len(c) > 0]
    if shaped:
        cv2.drawContours(canvas, shaped, -1, colour, thickness, lineType=cv2.LINE_AA)
    return canvas


def render_overlay(
    image: NDArray[np.uint8],
    projection: Projection,
    labels: NDArray[np.uint8] | None = None,
    *,
    title: str = "",
    legend: bool = True,
) -> NDArray[np.uint8]:
    """A BGR picture of the fan with the projected points drawn on it, a title and a label legend.

    Args:
        image: ``(H, W)`` uint8 fan image.
        projection: the cloud projected into this fan (see :func:`fls3d.geometry.project_points`).
        labels: optional per-point truth labels.
        title: text drawn at the top left.
        legend: draw the colour legend of the labels present.

    Returns:
        ``(H, W, 3)`` uint8 BGR image.
    """
    canvas = fan_to_bgr(image)
    radius = max(1, round(image.shape[0] / 400))
    draw_points(canvas, projection, labels, radius=radius)
    scale = max(0.4, image.shape[0] / 1200)
    if title:
        _text(canvas, title, (8, int(24 * scale * 1.6)), scale)
    if legend:
        present = sorted({int(x) for x in labels[projection.inside]}) if labels is not None else [0]
        for row, label in enumerate(present):
            y = int((row + 2) * 26 * scale * 1.6)
            cv2.circle(canvas, (14, y - 5), max(3, radius + 2), LABEL_COLOURS_BGR.get(label, (255, 255, 255)), -1)
            _text(canvas, PointLabel(label).name.lower().replace("_", " "), (26, y), scale * 0.8)
    return canvas


def _text(canvas: NDArray[np.uint8], text: str, origin: tuple[int, int], scale: float) -> None:
    thickness = max(1, round(scale * 1.5))
    cv2.putText(canvas, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thickness + 2, cv2.LINE_AA)
    cv2.putText(canvas, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thickness, cv2.LINE_AA)
