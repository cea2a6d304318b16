"""3D-sonar clouds from ``sensor_msgs/PointCloud2``: any float x, y, z layout, organised clouds, both byte orders."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from fls3d.io.errors import DatasetError

__all__ = [
    "DecodedCloud",
    "decode_pointcloud2",
]

_POINTFIELD_DTYPES: Final[Mapping[int, str]] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}

_POINTFIELD_NAMES: Final[Mapping[int, str]] = {
    1: "INT8",
    2: "UINT8",
    3: "INT16",
    4: "UINT16",
    5: "INT32",
    6: "UINT32",
    7: "FLOAT32",
    8: "FLOAT64",
}


# --- point clouds --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DecodedCloud:
    """Points of one PointCloud2, in the message's own frame convention.

    Attributes:
        points: ``(N, 3)`` float32, finite.
        intensity: ``(N,)`` float32 or ``None`` if the cloud has no usable ``intensity`` field.
        dropped_nonfinite: points dropped because a coordinate was NaN or infinite.
        dropped_zero: points dropped because they lay at exactly ``(0, 0, 0)`` ("no return" for some drivers).
        intensity_skipped: why an ``intensity`` field was not read (unknown datatype, outside the point, a
            count other than 1), or ``""``.
    """

    points: NDArray[np.float32]
    intensity: NDArray[np.float32] | None
    dropped_nonfinite: int
    dropped_zero: int = 0
    intensity_skipped: str = ""


def decode_pointcloud2(
    *,
    data: Any,
    fields: Sequence[Any],
    point_step: int,
    row_step: int,
    width: int,
    height: int,
    is_bigendian: int | bool,
    where: str = "PointCloud2",
) -> DecodedCloud:
    """Read ``x, y, z`` (FLOAT32 or FLOAT64) and an optional ``intensity`` from a PointCloud2's raw data.

    Args:
        data: the ``data`` byte array.
        fields: the ``fields`` (objects with ``name``, ``offset``, ``datatype``, ``count``, as sensor_msgs/PointField).
        point_step, row_step: bytes per point and per row (rows may be padded).
        width, height: points per row and rows (``height > 1``: an organised cloud).
        is_bigendian: byte order of the data.
        where: names the message in error messages.

    Returns:
        A :class:`DecodedCloud` with non-finite points and points at exactly ``(0, 0, 0)`` dropped (and
        counted). Coordinates are float32 (FLOAT64 ones are rounded to float32); the frame is the message's. An
        ``intensity`` field that cannot be read (unknown datatype, overrunning the point, count other than 1) is
        skipped, with the reason in ``intensity_skipped``: the points are still good.

    Raises:
        DatasetError: no float x, y or z field, an x, y or z field outside the point, or too little data.
    """
    by_name = {str(f.name): f for f in fields}
    missing = [axis for axis in ("x", "y", "z") if axis not in by_name]
    if missing:
        present = ", ".join(by_name) or "none"
        raise DatasetError(f"{where}: PointCloud2 has no {', '.join(missing)} field (fields: {present})")
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    intensity_skipped = ""
    if "intensity" in by_name:
        intensity_skipped = _intensity_problem(by_name["intensity"], point_step)
    wanted = ["x", "y", "z"] + (["intensity"] if "intensity" in by_name and not intensity_skipped else [])
    for name in wanted:
        spec = by_name[name]
        code = int(spec.datatype)
        if name != "intensity" and code not in (7, 8):
            kind = _POINTFIELD_NAMES.get(code, f"code {code}")
            raise DatasetError(f"{where}: field {name} is {kind}; x, y, z must be FLOAT32 or FLOAT64")
        if code not in _POINTFIELD_DTYPES:
            raise DatasetError(f"{where}: field {name} has unknown datatype {code}")
        dtype = np.dtype(order + _POINTFIELD_DTYPES[code])
        if int(spec.offset) + dtype.itemsize > point_step:
            raise DatasetError(
                f"{where}: field {name} at offset {spec.offset} ({dtype.itemsize} bytes) overruns point_step "
                f"{point_step}"
            )
        names.append(name)
        formats.append(dtype)
        offsets.append(int(spec.offset))
    if width < 0 or height < 0 or point_step <= 0:
        raise DatasetError(f"{where}: invalid cloud size {width} x {height}, point_step {point_step}")
    if height > 1 and row_step < width * point_step:
        raise DatasetError(f"{where}: row_step {row_step} < width {width} x point_step {point_step}")
    raw = np.asarray(data).reshape(-1).view(np.uint8) if isinstance(data, np.ndarray) else np.frombuffer(data, np.uint8)
    stride = row_step if height > 1 else width * point_step
    needed = stride * (height - 1) + width * point_step if height and width else 0
    if raw.size < needed:
        raise DatasetError(f"{where}: data holds {raw.size} bytes, {width} x {height} points need {needed}")
    record = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    if height <= 1 or stride == width * point_step:
        table = np.frombuffer(np.ascontiguousarray(raw[:needed]), dtype=record)
    else:
        rows = np.lib.stride_tricks.as_strided(raw, shape=(height, width * point_step), strides=(stride, 1))
        table = np.ascontiguousarray(rows).view(record).reshape(-1)
    points = np.empty((table.size, 3), dtype=np.float32)
    for column, axis in enumerate(("x", "y", "z")):
        points[:, column] = table[axis]
    finite = np.isfinite(points).all(axis=1)
    zero = ~np.any(points, axis=1)
    keep = finite & ~zero
    intensity = table["intensity"].astype(np.float32) if "intensity" in names else None
    dropped = int(finite.size - np.count_nonzero(finite))
    dropped_zero = int(np.count_nonzero(zero))
    if dropped or dropped_zero:
        points = points[keep]
        intensity = intensity[keep] if intensity is not None else None
    return DecodedCloud(
        points=np.ascontiguousarray(points),
        intensity=intensity,
        dropped_nonfinite=dropped,
        dropped_zero=dropped_zero,
        intensity_skipped=intensity_skipped,
    )


def _intensity_problem(spec: Any, point_step: int) -> str:
    code = int(spec.datatype)
    if code not in _POINTFIELD_DTYPES:
        return f"intensity field has unknown datatype {code}"
    size = np.dtype(_POINTFIELD_DTYPES[code]).itemsize
    if int(spec.offset) + size > point_step:
        return f"intensity field at offset {spec.offset} ({size} bytes) overruns point_step {point_step}"
    count = int(getattr(spec, "count", 1))
    if count not in (0, 1):
        return f"intensity field has count {count} (need 1)"
    return ""
