"""The one overlay renderer: FLS contours, projected-cloud contours and points on the fan, with one legend.

Every picture that lays the cloud over the FLS image (``fls3d overlay``, the overlays of ``fls3d calibrate``,
the report's contact sheet) is drawn by :func:`draw_overlay`, in the colours of :data:`OVERLAY_COLOURS_BGR`
and :data:`LABEL_COLOURS_BGR`, and names what it shows in the same legend. Points are coloured by their truth
label when the cloud has labels (object green, seafloor blue, clutter red, water column yellow, outlier
magenta), else cyan. Drawn with OpenCV; nothing here reads or writes files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.data import PointLabel
from fls3d.features import Crop
from fls3d.geometry import Projection
from fls3d.report.errors import ReportError

__all__ = [
    "LABEL_COLOURS_BGR",
    "OVERLAY_COLOURS_BGR",
    "OVERLAY_NAMES",
    "draw_contours",
    "draw_overlay",
    "draw_points",
    "encode_png",
    "fan_to_bgr",
    "render_overlay",
]

OVERLAY_COLOURS_BGR: dict[str, tuple[int, int, int]] = {
    "fls": (40, 40, 240),
    "start": (0, 200, 255),
    "cloud": (60, 220, 60),
    "points": (255, 200, 0),
}
"""BGR colour of each layer of an overlay: FLS contours red, the cloud at the start orange, the cloud's contours
green, the projected points cyan."""

OVERLAY_NAMES = {
    "fls": "FLS contours",
    "start": "cloud at the start",
    "cloud": "cloud contours",
    "points": "projected points",
}
"""Legend text of each layer."""

LABEL_COLOURS_BGR: dict[int, tuple[int, int, int]] = {
    PointLabel.UNKNOWN: OVERLAY_COLOURS_BGR["points"],
    PointLabel.OBJECT: (60, 220, 60),
    PointLabel.SEAFLOOR: (220, 140, 40),
    PointLabel.CLUTTER: (40, 40, 240),
    PointLabel.WATER_COLUMN: (0, 220, 240),
    PointLabel.OUTLIER: (220, 40, 220),
}
"""BGR colour of points by truth label (unlabelled points take the ``points`` colour)."""


def fan_to_bgr(image: NDArray[np.uint8], *, colormap: int | None = cv2.COLORMAP_BONE) -> NDArray[np.uint8]:
    """``(H, W)`` uint8 fan image (or BGR, returned as a copy) to ``(H, W, 3)`` BGR (``colormap=None``: grey)."""
    array = np.asarray(image)
    if array.dtype != np.uint8 or not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] == 3)):
        raise ReportError(f"fan image must be (H, W) or (H, W, 3) uint8, got {array.shape} {array.dtype}")
    if array.ndim == 3:
        return array.copy()
    if colormap is None:
        return np.asarray(cv2.cvtColor(array, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    return np.asarray(cv2.applyColorMap(array, colormap), dtype=np.uint8)


def draw_points(
    canvas: NDArray[np.uint8],
    u: ArrayLike,
    v: ArrayLike,
    labels: ArrayLike | None = None,
    *,
    radius: int = 0,
) -> NDArray[np.uint8]:
    """Draw points at pixel ``(u, v)`` on a BGR ``canvas`` in place (coloured by ``labels`` if given).

    Args:
        canvas: ``(H, W, 3)`` uint8 BGR image.
        u, v: ``(n,)`` pixel coordinates (points outside the canvas are skipped).
        labels: optional ``(n,)`` :class:`~fls3d.data.PointLabel` values.
        radius: dot radius in pixels (0 draws single pixels).
    """
    cols = np.floor(np.asarray(u, dtype=np.float64).reshape(-1))
    rows = np.floor(np.asarray(v, dtype=np.float64).reshape(-1))
    classes = (
        np.full(cols.size, PointLabel.UNKNOWN, dtype=np.uint8)
        if labels is None
        else np.asarray(labels, dtype=np.uint8).reshape(-1)
    )
    inside = (rows >= 0) & (rows < canvas.shape[0]) & (cols >= 0) & (cols < canvas.shape[1])
    cols, rows, classes = cols[inside].astype(np.intp), rows[inside].astype(np.intp), classes[inside]
    # Clutter and noise first, so object points stay visible on top.
    order = np.argsort(classes == PointLabel.OBJECT, kind="stable")
    palette = np.array([LABEL_COLOURS_BGR.get(k, LABEL_COLOURS_BGR[PointLabel.UNKNOWN]) for k in range(256)])
    if radius <= 0:
        canvas[rows[order], cols[order]] = palette[classes[order]]
        return canvas
    for col, row, label in zip(cols[order], rows[order], classes[order], strict=True):
        colour = tuple(int(c) for c in palette[label])
        cv2.circle(canvas, (int(col), int(row)), radius, colour, thickness=-1, lineType=cv2.LINE_AA)
    return canvas


def draw_contours(
    canvas: NDArray[np.uint8],
    contours: Sequence[NDArray[np.generic]],
    *,
    colour: tuple[int, int, int],
    thickness: int = 1,
) -> NDArray[np.uint8]:
    """Draw closed contours (each ``(K, 1, 2)`` or ``(K, 2)`` pixel ``(u, v)`` arrays) on ``canvas`` in place."""
    shaped = [np.asarray(c, dtype=np.int32).reshape(-1, 1, 2) for c in contours if len(c) > 0]
    if shaped:
        cv2.polylines(canvas, shaped, True, colour, thickness, lineType=cv2.LINE_AA)
    return canvas


def _label_name(label: int) -> str:
    try:
        return PointLabel(label).name.lower().replace("_", " ")
    except ValueError:
        return f"label {label}"


def _text(canvas: NDArray[np.uint8], text: str, origin: tuple[int, int], scale: float) -> None:
    thickness = max(1, round(scale * 1.5))
    cv2.putText(canvas, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thickness + 2, cv2.LINE_AA)
    cv2.putText(canvas, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thickness, cv2.LINE_AA)


def _legend(canvas: NDArray[np.uint8], entries: Sequence[tuple[str, tuple[int, int, int]]], *, top: int) -> None:
    scale = max(0.4, canvas.shape[0] / 1200)
    step = int(22 * scale * 1.6)
    for row, (name, colour) in enumerate(entries):
        y = top + (row + 1) * step
        cv2.circle(canvas, (12, y - 5), max(3, round(5 * scale)), colour, -1, lineType=cv2.LINE_AA)
        _text(canvas, name, (24, y), scale * 0.8)


def draw_overlay(
    image: NDArray[np.uint8],
    *,
    fls_contours: Sequence[NDArray[np.generic]] = (),
    cloud_contours: Sequence[NDArray[np.generic]] = (),
    start_contours: Sequence[NDArray[np.generic]] = (),
    points_uv: tuple[ArrayLike, ArrayLike] | None = None,
    point_labels: ArrayLike | None = None,
    crop: Crop | None = None,
    margin_px: int = 30,
    min_height_px: int = 0,
    colormap: int | None = None,
    point_radius: int = 0,
    title: str = "",
    legend: bool = True,
) -> NDArray[np.uint8]:
    """The overlay picture: the fan with the FLS contours, the cloud's contours and points, title and legend.

    Args:
        image: ``(H, W)`` uint8 fan image (or BGR).
        fls_contours: FLS contours, ``(K, 2)`` int ``(u, v)`` full-image pixels each (red).
        cloud_contours: contours of the projected cloud, same convention (green).
        start_contours: contours of the cloud projected with the start theta (orange).
        points_uv: ``(u, v)`` full-image pixel coordinates of the projected points.
        point_labels: optional ``(n,)`` truth labels of those points (colours by label).
        crop: cut this box (grown by ``margin_px``) out of the picture; ``None`` keeps the whole fan.
        margin_px: margin around ``crop``, pixels.
        min_height_px: the picture is enlarged (nearest neighbour, integer factor) to at least this height.
        colormap: OpenCV colormap of the fan (``None``: grey).
        point_radius: dot radius in pixels (0: single pixels).
        title: a line written at the top left.
        legend: name the layers (and the labels) present under the title.

    Returns:
        ``(h, w, 3)`` uint8 BGR picture.
    """
    canvas = fan_to_bgr(image, colormap=colormap)
    entries: list[tuple[str, tuple[int, int, int]]] = []
    if points_uv is not None:
        draw_points(canvas, points_uv[0], points_uv[1], point_labels, radius=point_radius)
        if point_labels is None:
            entries.append((OVERLAY_NAMES["points"], OVERLAY_COLOURS_BGR["points"]))
        else:
            for label in sorted({int(x) for x in np.asarray(point_labels).reshape(-1)}):
                name = _label_name(label)
                entries.append((f"{name} points", LABEL_COLOURS_BGR.get(label, OVERLAY_COLOURS_BGR["points"])))
    for key, contours in (("fls", fls_contours), ("start", start_contours), ("cloud", cloud_contours)):
        if len(contours):
            draw_contours(canvas, contours, colour=OVERLAY_COLOURS_BGR[key])
            entries.append((OVERLAY_NAMES[key], OVERLAY_COLOURS_BGR[key]))
    if crop is not None:
        top, left = max(0, crop.row0 - margin_px), max(0, crop.col0 - margin_px)
        bottom = min(canvas.shape[0], crop.row0 + crop.height + margin_px)
        right = min(canvas.shape[1], crop.col0 + crop.width + margin_px)
        canvas = np.ascontiguousarray(canvas[top:bottom, left:right])
    factor = max(1, math.ceil(min_height_px / max(1, canvas.shape[0])))
    if factor > 1:
        canvas = np.asarray(cv2.resize(canvas, None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST))
    scale = max(0.4, canvas.shape[0] / 1200)
    top = 0
    if title:
        top = int(22 * scale * 1.6)
        _text(canvas, title, (8, top), scale)
    if legend and entries:
        _legend(canvas, entries, top=top)
    return canvas


def encode_png(picture: NDArray[np.uint8]) -> bytes:
    """PNG bytes of a BGR (or grey) uint8 picture."""
    ok, encoded = cv2.imencode(".png", picture)
    if not ok:
        raise ReportError(f"PNG encoding of a {picture.shape} picture failed")
    return bytes(encoded.tobytes())


def render_overlay(
    image: NDArray[np.uint8],
    projection: Projection,
    labels: NDArray[np.uint8] | None = None,
    *,
    title: str = "",
    legend: bool = True,
) -> NDArray[np.uint8]:
    """The whole fan (bone colormap) with the ``inside`` points of ``projection``, coloured by label.

    Args:
        image: ``(H, W)`` uint8 fan image.
        projection: the cloud projected into this fan (see :func:`fls3d.geometry.project_points`).
        labels: optional ``(N,)`` per-point truth labels.
        title: text drawn at the top left.
        legend: draw the legend of the labels present.

    Returns:
        ``(H, W, 3)`` uint8 BGR image.
    """
    inside = projection.inside
    return draw_overlay(
        image,
        points_uv=(projection.u[inside], projection.v[inside]),
        point_labels=None if labels is None else np.asarray(labels)[inside],
        colormap=cv2.COLORMAP_BONE,
        point_radius=max(1, round(image.shape[0] / 400)),
        title=title,
        legend=legend,
    )
