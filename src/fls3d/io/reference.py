"""The paper authors' snapshot layout (a few seconds of both sonars in numpy files): read, and write for tests.

::

    snapshot_NNNN/
      sonar.npy            (K, H, W, 3) uint8 BGR fan images, stored mirrored left-right; (K, H, W) grey accepted
      sonar_times.npy      (K,) integer nanoseconds
      points.npy           object array of M (N_i, 3) float clouds (a pickle), or a plain (M, N, 3) float array
      points_times.npy     (M,) integer nanoseconds
      camera.npy, camera_times.npy   ignored (absent or a dummy in the released data)
      correspondences.json optional [{points_frame, sonar_frame, fls_uv: 4 x 2 px, pcl_points: 4 x 3 m}],
                           corners in "Z" order (swap the last two for a polygon)

The display range and aperture of the images are not stored: ``range_max`` (default 6 m) and ``hfov`` (default
130 degrees) are the reader's arguments. ``points.npy`` is unpickled with :mod:`fls3d.io.safe_pickle`, which
refuses anything but numpy arrays. ``fls_uv`` is taken in the un-mirrored (displayed) image, the one the
authors' code works in after flipping.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, CornerLabel, Dataset, FlsPing, Sonar3DInfo
from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io._checks import (
    as_fan_image,
    check_cloud_units,
    check_clouds_not_all_empty,
    check_corner_labels,
    check_sorted_stamps,
    check_stamp_spacing,
    checked_streams,
    corner_labels_from_json,
    corner_labels_to_json,
)
from fls3d.io.atomic import atomic_directory, write_file_synced
from fls3d.io.errors import DatasetError
from fls3d.io.safe_pickle import load_npy, load_point_clouds

__all__ = [
    "CORRESPONDENCES_JSON",
    "DEFAULT_HFOV",
    "DEFAULT_RANGE_MAX",
    "POINTS_NPY",
    "POINTS_TIMES_NPY",
    "SONAR_NPY",
    "SONAR_TIMES_NPY",
    "read_snapshot",
    "write_snapshot",
]

SONAR_NPY = "sonar.npy"
SONAR_TIMES_NPY = "sonar_times.npy"
POINTS_NPY = "points.npy"
POINTS_TIMES_NPY = "points_times.npy"
CORRESPONDENCES_JSON = "correspondences.json"
DEFAULT_RANGE_MAX = 6.0
"""Display range of the released snapshots in metres (not stored in the files)."""
DEFAULT_HFOV = math.radians(130.0)
"""Horizontal aperture of the Oculus M750d in radians."""


def _required(root: Path, name: str) -> Path:
    path = root / name
    if not path.is_file():
        raise DatasetError(f"{path}: file not found (a paper snapshot needs {name})")
    return path


def _read_times(path: Path, expected: int, *, what: str, counted_in: str) -> list[int]:
    times = load_npy(path)
    if times.ndim != 1 or not np.issubdtype(times.dtype, np.integer):
        raise DatasetError(f"{path}: expected a 1-D integer array of nanoseconds, got {times.dtype} {times.shape}")
    if times.shape[0] != expected:
        raise DatasetError(f"{path}: holds {times.shape[0]} stamps but {counted_in} holds {expected} {what}")
    stamps = [int(stamp) for stamp in times]
    check_sorted_stamps(stamps, where=str(path), stream=what)
    check_stamp_spacing(stamps, where=str(path), stream=what)
    return stamps


def _read_images(path: Path) -> tuple[list[NDArray[np.uint8]], tuple[int, int]]:
    sonar = load_npy(path)
    if sonar.dtype != np.uint8:
        raise DatasetError(f"{path}: expected uint8 images, got {sonar.dtype}")
    if not (sonar.ndim == 3 or (sonar.ndim == 4 and sonar.shape[3] in (1, 3, 4))):
        raise DatasetError(f"{path}: expected (K, H, W, 3) BGR or (K, H, W) grey images, got shape {sonar.shape}")
    if sonar.shape[1] < 2 or sonar.shape[2] < 2:
        raise DatasetError(f"{path}: images of {sonar.shape[1]} x {sonar.shape[2]} pixels are too small")
    # Stored mirrored: the flip puts starboard on the right, as everywhere else in fls3d.
    images = [
        np.ascontiguousarray(as_fan_image(image, None, where=f"{path}[{k}]")[:, ::-1]) for k, image in enumerate(sonar)
    ]
    return images, (int(sonar.shape[1]), int(sonar.shape[2]))


def _read_clouds(path: Path, stamps_path: Path) -> list[Cloud]:
    arrays = load_point_clouds(path)
    stamps = _read_times(stamps_path, len(arrays), what="3D-sonar clouds", counted_in=POINTS_NPY)
    clouds = []
    for index, (array, stamp) in enumerate(zip(arrays, stamps, strict=True)):
        points = array.astype(np.float32)
        finite = np.all(np.isfinite(points), axis=1)
        dropped = int(points.shape[0] - np.count_nonzero(finite))
        cloud = Cloud(
            stamp_ns=stamp,
            points=np.ascontiguousarray(points[finite]) if dropped else points,
            dropped_nonfinite=dropped,
            source=f"{path}[{index}]",
        )
        check_cloud_units(cloud, range_max=Sonar3DInfo().range_max, where=f"{path}: cloud {index}")
        clouds.append(cloud)
    return clouds


def _read_correspondences(root: Path, *, n_clouds: int, n_pings: int) -> list[CornerLabel]:
    path = root / CORRESPONDENCES_JSON
    if not path.exists():
        return []
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: not valid JSON ({error})") from error
    labels = corner_labels_from_json(entries, where=str(path), z_order=True)
    check_corner_labels(labels, n_clouds=n_clouds, n_pings=n_pings, where=str(path))
    return labels


def read_snapshot(path: Path | str, *, range_max: float = DEFAULT_RANGE_MAX, hfov: float = DEFAULT_HFOV) -> Dataset:
    """Read a paper snapshot directory (module docstring).

    Args:
        path: the ``snapshot_NNNN`` directory (or its ``sonar.npy``).
        range_max: display range of the images in metres (not in the files).
        hfov: horizontal aperture in radians.

    Returns:
        A :class:`Dataset` with ``kind="paper"``: grey ``(H, W)`` uint8 images un-mirrored (starboard right), the
        fan ``FanGeometry(height=H, width=W, range_max, hfov)``, clouds ``(N, 3)`` float32 in the 3D-sonar frame
        with non-finite points dropped and counted, stamps int ns, corner labels in polygon order.

    Raises:
        DatasetError: a missing file, a stamp count differing from the image or cloud count, unsorted stamps, a
            refused pickle, malformed clouds or correspondences, or no cloud with any point; the message names
            the file.
    """
    root = Path(path)
    if root.name == SONAR_NPY and root.is_file():
        root = root.parent
    if not root.is_dir():
        raise DatasetError(f"{root}: snapshot directory not found")
    sonar_path = _required(root, SONAR_NPY)
    sonar_times_path = _required(root, SONAR_TIMES_NPY)
    points_path = _required(root, POINTS_NPY)
    points_times_path = _required(root, POINTS_TIMES_NPY)
    images, (height, width) = _read_images(sonar_path)
    try:
        fan = FanGeometry(height=height, width=width, range_max=float(range_max), hfov=float(hfov))
    except GeometryError as error:
        raise DatasetError(f"{root}: {error}") from error
    fls_stamps = _read_times(sonar_times_path, len(images), what="FLS images", counted_in=SONAR_NPY)
    pings = [
        FlsPing(stamp_ns=stamp, image=image, source=f"{sonar_path}[{k}]")
        for k, (image, stamp) in enumerate(zip(images, fls_stamps, strict=True))
    ]
    clouds = _read_clouds(points_path, points_times_path)
    check_clouds_not_all_empty(clouds, where=str(points_path))
    labels = _read_correspondences(root, n_clouds=len(clouds), n_pings=len(pings))
    provenance: dict[str, Any] = {
        "format": "paper snapshot",
        "snapshot": root.name,
        "range_max_m": float(range_max),
        "hfov_deg": math.degrees(hfov),
        "camera": "present" if (root / "camera.npy").exists() else "absent",
    }
    return Dataset(
        fan=fan,
        pings=pings,
        clouds=clouds,
        corner_labels=labels,
        source=root,
        kind="paper",
        provenance=provenance,
    )


def _npy_bytes(array: NDArray[Any], *, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def write_snapshot(dataset: Dataset, path: Path | str, *, overwrite: bool = False) -> Path:
    """Write ``dataset`` in the paper's snapshot layout (for tests and ``fls3d simulate --format paper``).

    Images are written as mirrored BGR ``(K, H, W, 3)`` uint8, clouds as an object array of float32 ``(N_i, 3)``
    arrays, corners in "Z" order; no camera files. The layout cannot hold the fan's range and aperture, point
    intensities or labels, the truth or the provenance: read back with the same ``range_max`` and ``hfov``.
    Written atomically like :func:`fls3d.io.native.write_native`.

    Args:
        dataset: images ``dataset.fan.shape`` uint8; clouds ``(N, 3)`` finite floats in the 3D-sonar frame.
        path: the snapshot directory to create.
        overwrite: replace an existing dataset directory.

    Returns:
        ``path`` as a :class:`Path`.

    Raises:
        DatasetError: invalid content (the message names the item) or a file-system failure.
    """
    target = Path(path)
    where = str(target)
    fan = dataset.fan
    streams = checked_streams(dataset, where=where)
    clouds, images = streams.clouds, streams.images
    fls_stamps, cloud_stamps = streams.fls_stamps, streams.cloud_stamps
    point_arrays = np.empty(len(clouds), dtype=object)
    for index, cloud in enumerate(clouds):
        points = np.asarray(cloud.points)
        if points.ndim != 2 or points.shape[1] != 3 or not np.issubdtype(points.dtype, np.floating):
            raise DatasetError(
                f"{where}: cloud {index} must be a float (N, 3) array, got {points.dtype} {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise DatasetError(f"{where}: cloud {index} holds non-finite points; drop them before writing")
        point_arrays[index] = points.astype(np.float32)
    mirrored = np.zeros((len(images), *fan.shape, 3), dtype=np.uint8)
    for k, image in enumerate(images):
        mirrored[k] = image[:, ::-1, np.newaxis]
    with atomic_directory(target, overwrite=overwrite) as staging:
        write_file_synced(staging / SONAR_TIMES_NPY, _npy_bytes(np.array(fls_stamps, dtype=np.int64)))
        write_file_synced(staging / POINTS_NPY, _npy_bytes(point_arrays, allow_pickle=True))
        write_file_synced(staging / POINTS_TIMES_NPY, _npy_bytes(np.array(cloud_stamps, dtype=np.int64)))
        if dataset.corner_labels:
            entries = corner_labels_to_json(dataset.corner_labels, z_order=True)
            write_file_synced(staging / CORRESPONDENCES_JSON, (json.dumps(entries, indent=1) + "\n").encode("utf-8"))
        # Written last: sonar.npy marks the directory as a snapshot.
        write_file_synced(staging / SONAR_NPY, _npy_bytes(mirrored))
    return target
