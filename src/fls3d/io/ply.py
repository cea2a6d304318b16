"""3D-sonar clouds as binary little-endian PLY files (readable by CloudCompare, MeshLab, Open3D, plyfile).

One ``vertex`` element with ``x``, ``y``, ``z`` float32 in the 3D-sonar frame (FRD, metres), and optionally
``intensity`` float32 and ``label`` uint8 (:class:`~fls3d.data.PointLabel`). The PLY holds no timestamp:
the native layout keeps stamps in ``frames.csv``.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import plyfile
from numpy.typing import NDArray

from fls3d.data import Cloud
from fls3d.io.atomic import atomic_write_bytes
from fls3d.io.errors import DatasetError

__all__ = ["encode_ply", "read_ply", "write_ply"]

_COMMENT = "fls3d cloud: 3D-sonar frame (FRD: x forward, y starboard, z down), metres"


def _checked_arrays(
    cloud: Cloud, where: str
) -> tuple[NDArray[np.float32], NDArray[np.float32] | None, NDArray[np.uint8] | None]:
    points = np.asarray(cloud.points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise DatasetError(f"{where}: cloud points must have shape (N, 3), got {points.shape}")
    if not np.issubdtype(points.dtype, np.floating):
        raise DatasetError(f"{where}: cloud points must be floating point metres, got dtype {points.dtype}")
    points32 = points.astype(np.float32, copy=False)
    if not np.all(np.isfinite(points32)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(points32), axis=1)))
        raise DatasetError(f"{where}: cloud has {bad} non-finite points (NaN or infinite); drop them before writing")
    n = points32.shape[0]
    intensity = None
    if cloud.intensity is not None:
        raw_intensity = np.asarray(cloud.intensity)
        if raw_intensity.shape != (n,) or not np.issubdtype(raw_intensity.dtype, np.number):
            raise DatasetError(
                f"{where}: cloud intensity must be a numeric ({n},) array, "
                f"got shape {raw_intensity.shape} dtype {raw_intensity.dtype}"
            )
        intensity = raw_intensity.astype(np.float32, copy=False)
        if not np.all(np.isfinite(intensity)):
            raise DatasetError(f"{where}: cloud intensity holds non-finite values")
    labels = None
    if cloud.labels is not None:
        raw_labels = np.asarray(cloud.labels)
        if raw_labels.shape != (n,) or not np.issubdtype(raw_labels.dtype, np.integer):
            raise DatasetError(
                f"{where}: cloud labels must be an integer ({n},) array, "
                f"got shape {raw_labels.shape} dtype {raw_labels.dtype}"
            )
        if raw_labels.size and (raw_labels.min() < 0 or raw_labels.max() > 255):
            raise DatasetError(f"{where}: cloud labels must lie in [0, 255] (uint8)")
        labels = raw_labels.astype(np.uint8, copy=False)
    return points32, intensity, labels


def encode_ply(
    cloud: Cloud, *, where: str = "cloud", extra: Mapping[str, NDArray[np.floating[Any]]] | None = None
) -> bytes:
    """The binary little-endian PLY bytes of ``cloud`` (see the module docstring for the fields).

    Args:
        cloud: points ``(N, 3)`` float (cast to float32), finite; optional ``intensity`` ``(N,)`` and ``labels``
            ``(N,)`` in [0, 255].
        where: names the cloud or file in error messages.
        extra: more float32 per-point properties by name (e.g. ``fls_intensity`` from ``fls3d fuse``), each
            ``(N,)`` and finite; written after the standard ones.

    Raises:
        DatasetError: wrong shapes or dtypes, or non-finite values (the PLY reader would drop them silently).
    """
    points, intensity, labels = _checked_arrays(cloud, where)
    extras = _checked_extra(extra or {}, points.shape[0], where)
    fields: list[tuple[str, str]] = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if intensity is not None:
        fields.append(("intensity", "<f4"))
    if labels is not None:
        fields.append(("label", "u1"))
    fields += [(name, "<f4") for name in extras]
    vertex = np.empty(points.shape[0], dtype=fields)
    vertex["x"], vertex["y"], vertex["z"] = points[:, 0], points[:, 1], points[:, 2]
    if intensity is not None:
        vertex["intensity"] = intensity
    if labels is not None:
        vertex["label"] = labels
    for name, values in extras.items():
        vertex[name] = values
    element = plyfile.PlyElement.describe(vertex, "vertex")
    buffer = io.BytesIO()
    plyfile.PlyData([element], text=False, byte_order="<", comments=[_COMMENT]).write(buffer)
    return buffer.getvalue()


def write_ply(path: Path | str, cloud: Cloud, *, extra: Mapping[str, NDArray[np.floating[Any]]] | None = None) -> None:
    """Write ``cloud`` to ``path`` as binary little-endian PLY, atomically (see :func:`encode_ply`).

    Raises:
        DatasetError: invalid cloud or unwritable file; the message names ``path``.
    """
    atomic_write_bytes(path, encode_ply(cloud, where=str(path), extra=extra))


def _checked_extra(
    extra: Mapping[str, NDArray[np.floating[Any]]], n: int, where: str
) -> dict[str, NDArray[np.float32]]:
    reserved = {"x", "y", "z", "intensity", "label"}
    checked: dict[str, NDArray[np.float32]] = {}
    for name, raw in extra.items():
        if name in reserved or not name.isidentifier():
            raise DatasetError(f"{where}: extra PLY property name {name!r} is reserved or not an identifier")
        values = np.asarray(raw)
        if values.shape != (n,) or not np.issubdtype(values.dtype, np.number):
            raise DatasetError(f"{where}: extra property {name} must be a numeric ({n},) array, got {values.shape}")
        values32 = values.astype(np.float32, copy=False)
        if not np.all(np.isfinite(values32)):
            raise DatasetError(f"{where}: extra property {name} holds non-finite values")
        checked[name] = values32
    return checked


def _property_dtypes(element: plyfile.PlyElement) -> dict[str, np.dtype[np.generic]]:
    return {prop.name: np.dtype(prop.val_dtype) for prop in element.properties if hasattr(prop, "val_dtype")}


def read_ply(path: Path | str, *, stamp_ns: int = 0) -> Cloud:
    """Read a PLY cloud (binary or ASCII) as a :class:`Cloud` in the 3D-sonar frame.

    Args:
        path: the ``.ply`` file; it needs a ``vertex`` element with float ``x``, ``y``, ``z`` (float32 or
            float64, metres). ``intensity`` (any numeric type) and ``label`` (an integer type within [0, 255])
            are read if present; other properties and elements are ignored.
        stamp_ns: the cloud's stamp in int nanoseconds (PLY files hold none).

    Returns:
        The cloud: points ``(N, 3)`` float32. Points with a non-finite coordinate or intensity are dropped and
        counted in ``dropped_nonfinite``; the cloud may be empty.

    Raises:
        DatasetError: missing or unparsable file, no ``vertex`` element, missing or non-float coordinates, or a
            label outside [0, 255]; the message names the file.
    """
    source = Path(path)
    if not source.is_file():
        raise DatasetError(f"{source}: PLY file not found")
    try:
        with open(source, "rb") as handle:
            data = plyfile.PlyData.read(handle)
            names = [element.name for element in data.elements]
            if "vertex" not in names:
                raise DatasetError(f"{source}: PLY has no 'vertex' element (elements: {', '.join(names) or 'none'})")
            vertex = data["vertex"]
            dtypes = _property_dtypes(vertex)
            for axis in ("x", "y", "z"):
                if axis not in dtypes:
                    raise DatasetError(f"{source}: PLY vertex element lacks the '{axis}' property")
                if not np.issubdtype(dtypes[axis], np.floating):
                    raise DatasetError(f"{source}: PLY vertex '{axis}' must be float or double, got {dtypes[axis]}")
            # np.array copies out of plyfile's memory map, so the file can be closed.
            points = np.stack([np.array(vertex[axis], dtype=np.float32) for axis in ("x", "y", "z")], axis=1)
            intensity = None
            if "intensity" in dtypes:
                if not np.issubdtype(dtypes["intensity"], np.number):
                    raise DatasetError(f"{source}: PLY vertex 'intensity' must be numeric, got {dtypes['intensity']}")
                intensity = np.array(vertex["intensity"], dtype=np.float32)
            raw_labels = None
            if "label" in dtypes:
                if not np.issubdtype(dtypes["label"], np.integer):
                    raise DatasetError(f"{source}: PLY vertex 'label' must be an integer type, got {dtypes['label']}")
                raw_labels = np.array(vertex["label"])
    except DatasetError:
        raise
    except (plyfile.PlyParseError, ValueError, TypeError, KeyError, IndexError, OSError, EOFError) as error:
        raise DatasetError(f"{source}: not a readable PLY file ({error})") from error
    finite = np.all(np.isfinite(points), axis=1)
    if intensity is not None:
        finite &= np.isfinite(intensity)
    dropped = int(points.shape[0] - np.count_nonzero(finite))
    labels = None
    if raw_labels is not None:
        raw_labels = raw_labels[finite]
        if raw_labels.size and (raw_labels.min() < 0 or raw_labels.max() > 255):
            raise DatasetError(f"{source}: PLY labels must lie in [0, 255]")
        labels = raw_labels.astype(np.uint8)
    if dropped:
        points = points[finite]
        intensity = intensity[finite] if intensity is not None else None
    return Cloud(
        stamp_ns=int(stamp_ns),
        points=np.ascontiguousarray(points),
        intensity=intensity,
        labels=labels,
        dropped_nonfinite=dropped,
        source=str(source),
    )
