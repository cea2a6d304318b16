"""Per-point labels from labelCloud's JSON boxes (the tool the paper's authors labelled their clouds with).

labelCloud's ``centroid`` format (``labelCloud/io/labels/centroid.py`` in ch-sa/labelCloud), one JSON file per
point cloud, named after the cloud file's stem::

    {"folder": ..., "filename": ..., "path": ...,
     "objects": [{"name": "block",
                  "centroid": {"x": .., "y": .., "z": ..},
                  "dimensions": {"length": .., "width": .., "height": ..},
                  "rotations": {"x": .., "y": .., "z": ..}}]}

``length``, ``width``, ``height`` are the box's extents along its own x, y, z axes, in the cloud's units
(metres) and frame. The rotations are Euler angles applied x, then y, then z (``R = Rz Ry Rx``), in degrees by
default; labelCloud's ``relative_rotation`` option writes radians in (-pi, pi] instead (``rotations="radians"``
here). A point is inside a box when its coordinates in the box's frame lie within half the extents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.segment.errors import SegmentError

__all__ = ["LabelBox", "labels_from_boxes", "parse_labelcloud"]


@dataclass(frozen=True)
class LabelBox:
    """One labelled box: centre (metres), extents along its own axes (metres), rotation matrix, class name."""

    name: str
    center: NDArray[np.float64]
    size: NDArray[np.float64]
    rotation: NDArray[np.float64]

    def contains(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """``(N,)`` True for the points inside the box (boundary included)."""
        local = (points - self.center) @ self.rotation  # rows: R^T (p - c)
        inside: NDArray[np.bool_] = np.all(np.abs(local) <= self.size / 2.0 + 1e-9, axis=1)
        return inside


def _rotation(x: float, y: float, z: float) -> NDArray[np.float64]:
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    result: NDArray[np.float64] = rz @ ry @ rx
    return result


def _number(table: Any, key: str, where: str) -> float:
    if not isinstance(table, dict) or key not in table:
        raise SegmentError(f"{where}: missing {key!r}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SegmentError(f"{where}: {key!r} must be a finite number, got {value!r}")
    return float(value)


def parse_labelcloud(
    data: Any, *, source: str = "labelCloud file", rotations: Literal["degrees", "radians"] = "degrees"
) -> list[LabelBox]:
    """The boxes of one parsed labelCloud centroid-format JSON document (module docstring).

    Raises:
        SegmentError: naming ``source`` and the object, when a field is missing or not a finite number.
    """
    if rotations not in ("degrees", "radians"):
        raise SegmentError(f"rotations must be 'degrees' or 'radians', got {rotations!r}")
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise SegmentError(f"{source}: not a labelCloud centroid-format file (no 'objects' list)")
    boxes = []
    for i, item in enumerate(data["objects"]):
        where = f"{source}: object {i}"
        if not isinstance(item, dict):
            raise SegmentError(f"{where}: expected an object, got {type(item).__name__}")
        center = np.array([_number(item.get("centroid"), axis, f"{where} centroid") for axis in "xyz"])
        size = np.array(
            [_number(item.get("dimensions"), key, f"{where} dimensions") for key in ("length", "width", "height")]
        )
        if np.any(size <= 0):
            raise SegmentError(f"{where}: dimensions must be positive, got {size.tolist()}")
        angles = [_number(item.get("rotations"), axis, f"{where} rotations") for axis in "xyz"]
        if rotations == "degrees":
            angles = [math.radians(a) for a in angles]
        boxes.append(LabelBox(name=str(item.get("name", "")), center=center, size=size, rotation=_rotation(*angles)))
    return boxes


def labels_from_boxes(
    points: ArrayLike, boxes: Sequence[LabelBox], *, classes: Sequence[str] | None = None
) -> NDArray[np.uint8]:
    """``(N,)`` uint8 labels: 1 for points inside any box (of ``classes`` when given), else 0.

    Args:
        points: ``(N, 3)`` points in the frame the boxes were drawn in (metres).
        boxes: from :func:`parse_labelcloud`.
        classes: box names that count as the object; ``None`` counts every box.
    """
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise SegmentError(f"points must be an (N, 3) array in metres, got shape {array.shape}")
    labels = np.zeros(array.shape[0], dtype=np.uint8)
    for box in boxes:
        if classes is None or box.name in classes:
            labels[box.contains(array)] = 1
    return labels
