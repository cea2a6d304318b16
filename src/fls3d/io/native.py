"""The native dataset layout: plain files that common tools read (TOML, CSV, PNG, PLY, JSON, NPZ).

::

    DATASET/
      dataset.toml        [format] version = 1
                          [fls] range_max_m, hfov_deg, vfov_deg, width, height, n_beams, range_min_m
                          [sonar3d] model, hfov_deg, vfov_deg, width, height, range_min_m, range_max_m
                          [provenance] free-form table (no null values: TOML has none)
                          [truth] (simulated data) dy, psi, radius_scale, az_scale, time_offset_s,
                                  geometry_mode, sonar3d_to_fls (4 x 4 nested list)
      frames.csv          index,fls_file,fls_stamp_ns,cloud_file,cloud_stamp_ns
      fls/NNNNNN.png      grey uint8 fan images, NNNNNN = index within the FLS stream
      cloud/NNNNNN.ply    binary little-endian PLY (see fls3d.io.ply), NNNNNN = index within the cloud stream
      labels.json         optional corner labels, polygon order
      truth/poses.npz     optional: cloud_poses (M, 4, 4), fls_poses (K, 4, 4), float64
      truth/settings.json optional: the simulator settings (JSON keeps nulls and nesting exactly)

Each row of ``frames.csv`` is one message: it appends its FLS image (if any) to the FLS stream and its cloud (if
any) to the cloud stream, and ``index`` is the row number. The writer writes one message per row, sorted by
stamp; the reader also accepts rows that fill both (hand-made or bag-extracted pairs). The two streams keep
their own rates; pairing happens later, in :meth:`Dataset.frames`.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import os
import tomllib
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tomli_w
from numpy.typing import NDArray

from fls3d.data import Cloud, Dataset, FlsPing, LazyStream, Sonar3DInfo, Truth
from fls3d.geometry import TOML_KEYS, Calibration, FanGeometry, GeometryError
from fls3d.io._checks import (
    check_cloud_units,
    check_clouds_not_all_empty,
    check_corner_labels,
    check_stamp_spacing,
    checked_streams,
    corner_labels_from_json,
    corner_labels_to_json,
    decode_grey_png,
    json_compatible,
)
from fls3d.io.atomic import atomic_directory, write_file_synced
from fls3d.io.errors import DatasetError
from fls3d.io.ply import encode_ply, read_ply

__all__ = [
    "DATASET_TOML",
    "FORMAT_VERSION",
    "FRAMES_COLUMNS",
    "FRAMES_CSV",
    "LABELS_JSON",
    "POSES_NPZ",
    "SETTINGS_JSON",
    "NativeStreamWriter",
    "read_native",
    "write_native",
]

FORMAT_VERSION = 1
DATASET_TOML = "dataset.toml"
FRAMES_CSV = "frames.csv"
LABELS_JSON = "labels.json"
POSES_NPZ = "truth/poses.npz"
SETTINGS_JSON = "truth/settings.json"
FRAMES_COLUMNS = ("index", "fls_file", "fls_stamp_ns", "cloud_file", "cloud_stamp_ns")

# Level 1 halves a speckled 600 x 1088 fan (655 kB raw -> 351 kB) in 13 ms; level 9 saves 1 % more in 21 ms.
# The run-length strategy is faster still and smaller on fans (a simulated fan: 8.4 ms and 236 kB against
# 10.8 ms and 263 kB with the default strategy; random speckle: 10 ms against 18 ms, same size).
_PNG_COMPRESSION = 1
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, _PNG_COMPRESSION, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]


# --- writing -------------------------------------------------------------------------------------------------


def _fan_table(fan: FanGeometry) -> dict[str, Any]:
    return {
        "range_max_m": float(fan.range_max),
        "hfov_deg": math.degrees(fan.hfov),
        "vfov_deg": math.degrees(fan.vfov),
        "width": int(fan.w),
        "height": int(fan.height),
        "n_beams": int(fan.n_beams),
        "range_min_m": float(fan.range_min),
    }


def _sonar3d_table(info: Sonar3DInfo) -> dict[str, Any]:
    return {
        "model": str(info.model),
        "hfov_deg": math.degrees(info.hfov),
        "vfov_deg": math.degrees(info.vfov),
        "width": int(info.width),
        "height": int(info.height),
        "range_min_m": float(info.range_min),
        "range_max_m": float(info.range_max),
    }


def _checked_poses(poses: Any, expected: int, *, name: str, where: str) -> NDArray[np.float64]:
    array = np.asarray(poses)
    if array.ndim != 3 or array.shape[1:] != (4, 4) or not np.issubdtype(array.dtype, np.number):
        raise DatasetError(f"{where}: {name} must be a numeric (n, 4, 4) array, got shape {array.shape}")
    if array.shape[0] not in (0, expected):
        raise DatasetError(f"{where}: {name} holds {array.shape[0]} poses for {expected} messages (need 0 or equal)")
    result = array.astype(np.float64)
    if not np.all(np.isfinite(result)):
        raise DatasetError(f"{where}: {name} holds non-finite values")
    return result


def _checked_transform(value: Any, *, where: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: sonar3d_to_fls must be a 4 x 4 matrix of numbers") from error
    if array.shape != (4, 4) or not np.all(np.isfinite(array)):
        raise DatasetError(f"{where}: sonar3d_to_fls must be a finite 4 x 4 matrix, got shape {array.shape}")
    return array


def _truth_table(truth: Truth, *, where: str) -> dict[str, Any]:
    if not math.isfinite(truth.time_offset_s):
        raise DatasetError(f"{where}: truth time_offset_s must be finite, got {truth.time_offset_s}")
    table: dict[str, Any] = dict(truth.calibration.to_toml_table())
    table["time_offset_s"] = float(truth.time_offset_s)
    table["geometry_mode"] = str(truth.geometry_mode)
    table["sonar3d_to_fls"] = _checked_transform(truth.sonar3d_to_fls, where=where).tolist()
    return table


def _frames_rows(fls_stamps: list[int], cloud_stamps: list[int]) -> list[list[str]]:
    messages = [(stamp, 0, index) for index, stamp in enumerate(fls_stamps)]
    messages += [(stamp, 1, index) for index, stamp in enumerate(cloud_stamps)]
    # At equal stamps the ping comes first, so a tie reads back in the order it was written.
    messages.sort()
    rows = []
    for row, (stamp, stream, index) in enumerate(messages):
        if stream == 0:
            rows.append([str(row), f"fls/{index:06d}.png", str(stamp), "", ""])
        else:
            rows.append([str(row), "", "", f"cloud/{index:06d}.ply", str(stamp)])
    return rows


def _encode_png(image: NDArray[np.uint8], *, where: str) -> bytes:
    params = [cv2.IMWRITE_PNG_COMPRESSION, _PNG_COMPRESSION, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]
    ok, buffer = cv2.imencode(".png", image, params)
    if not ok:
        raise DatasetError(f"{where}: OpenCV could not encode the image as PNG")
    return bytes(buffer.tobytes())


def write_native(dataset: Dataset, path: Path | str, *, overwrite: bool = False) -> Path:
    """Write ``dataset`` in the native layout (module docstring) into the directory ``path``.

    Everything is checked before the first file is written, then written into ``PATH.partial-<random>`` and
    renamed to ``path`` at the end, so a failure leaves no half dataset (see :func:`atomic_directory`).

    Args:
        dataset: FLS images must be ``dataset.fan.shape`` uint8; clouds ``(N, 3)`` finite float (written as
            float32, FRD metres); truth poses ``(0 or len(stream), 4, 4)``; ``provenance`` a TOML-compatible
            table (no ``None``); ``truth.settings`` JSON-compatible (``None`` allowed).
        path: the dataset directory to create.
        overwrite: replace an existing non-empty dataset directory (one holding ``dataset.toml`` or ``sonar.npy``).

    Returns:
        ``path`` as a :class:`Path`.

    Raises:
        DatasetError: invalid content (the message names the item) or a file-system failure.
    """
    target = Path(path)
    where = str(target)
    fan = dataset.fan
    streams = checked_streams(dataset, where=where)
    pings, clouds, images = streams.pings, streams.clouds, streams.images
    fls_stamps, cloud_stamps = streams.fls_stamps, streams.cloud_stamps
    document: dict[str, Any] = {
        "format": {"version": FORMAT_VERSION},
        "fls": _fan_table(fan),
        "sonar3d": _sonar3d_table(dataset.sonar3d),
        "provenance": json_compatible(dataset.provenance, where=f"{where}: provenance", allow_none=False),
    }
    truth = dataset.truth
    settings_text = ""
    poses: dict[str, NDArray[np.float64]] = {}
    if truth is not None:
        document["truth"] = _truth_table(truth, where=f"{where}: truth")
        settings = json_compatible(truth.settings, where=f"{where}: truth settings")
        settings_text = json.dumps(settings, indent=2, sort_keys=True, allow_nan=False) + "\n"
        poses["cloud_poses"] = _checked_poses(truth.cloud_poses, len(clouds), name="cloud_poses", where=where)
        poses["fls_poses"] = _checked_poses(truth.fls_poses, len(pings), name="fls_poses", where=where)
    toml_text = tomli_w.dumps(document)

    with atomic_directory(target, overwrite=overwrite) as staging:
        (staging / "fls").mkdir()
        (staging / "cloud").mkdir()
        # PNG encoding dominates the write and cv2 releases the GIL while it encodes, so threads scale it
        # over the cores; map() keeps the order and re-raises the first error.
        names = [f"fls/{index:06d}.png" for index in range(len(images))]
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            encoded = pool.map(
                lambda item: _encode_png(item[1], where=f"{where}: {item[0]}"), zip(names, images, strict=True)
            )
            for name, data in zip(names, encoded, strict=True):
                write_file_synced(staging / name, data)
        for index, cloud in enumerate(clouds):
            name = f"cloud/{index:06d}.ply"
            write_file_synced(staging / name, encode_ply(cloud, where=f"{where}: {name}"))
        rows = io.StringIO()
        writer = csv.writer(rows, lineterminator="\n")
        writer.writerow(FRAMES_COLUMNS)
        writer.writerows(_frames_rows(fls_stamps, cloud_stamps))
        write_file_synced(staging / FRAMES_CSV, rows.getvalue().encode("utf-8"))
        if dataset.corner_labels:
            labels = {
                "version": 1,
                "order": "polygon",
                "labels": corner_labels_to_json(dataset.corner_labels, z_order=False),
            }
            write_file_synced(staging / LABELS_JSON, (json.dumps(labels, indent=1) + "\n").encode("utf-8"))
        if truth is not None:
            (staging / "truth").mkdir()
            buffer = io.BytesIO()
            np.savez(buffer, cloud_poses=poses["cloud_poses"], fls_poses=poses["fls_poses"])
            write_file_synced(staging / POSES_NPZ, buffer.getvalue())
            write_file_synced(staging / SETTINGS_JSON, settings_text.encode("utf-8"))
        # Written last: a directory with dataset.toml is a finished dataset.
        write_file_synced(staging / DATASET_TOML, toml_text.encode("utf-8"))
    return target


class NativeStreamWriter:
    """Writes a native dataset message by message, in bounded memory (``fls3d extract`` writes as it reads).

    Usage::

        with NativeStreamWriter(out) as writer:
            for ping in pings: writer.add_ping(ping)
            for cloud in clouds: writer.add_cloud(cloud)
            writer.finish(fan=fan, sonar3d=info, provenance=provenance)

    Messages may come in any order and interleaved; files are named by arrival within their stream and
    ``frames.csv`` lists them by stamp (ties: ping first), so only the stamps stay in memory. PNG encoding runs on
    a thread pool with at most ``2 x cores`` images in flight. Everything is written into a staging directory
    renamed to ``path`` by a successful :meth:`finish` (:func:`fls3d.io.atomic.atomic_directory`); leaving the
    block without :meth:`finish`, or with an error, leaves no dataset.
    """

    def __init__(self, path: Path | str, *, overwrite: bool = False) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self._stack = contextlib.ExitStack()
        self._staging: Path | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._pending: deque[tuple[str, Future[bytes]]] = deque()
        self._window = 2 * (os.cpu_count() or 1)
        self._fls: list[tuple[int, str]] = []
        self._clouds: list[tuple[int, str]] = []
        self._shape: tuple[int, int] | None = None
        self._points = 0
        self._dropped = 0
        self._finished = False

    def __enter__(self) -> NativeStreamWriter:
        self._staging = self._stack.enter_context(atomic_directory(self.path, overwrite=self.overwrite))
        (self._staging / "fls").mkdir()
        (self._staging / "cloud").mkdir()
        self._pool = self._stack.enter_context(ThreadPoolExecutor(max_workers=os.cpu_count() or 1))
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: Any) -> None:
        if kind is None and not self._finished:
            try:
                raise DatasetError(f"{self.path}: the stream writer was closed without finish(); nothing written")
            except DatasetError as problem:
                self._stack.__exit__(type(problem), problem, problem.__traceback__)
                raise
        self._stack.__exit__(kind, error, trace)

    @property
    def counts(self) -> tuple[int, int]:
        """``(pings, clouds)`` added so far."""
        return len(self._fls), len(self._clouds)

    def _drain(self, keep: int) -> None:
        assert self._staging is not None
        while len(self._pending) > keep:
            name, job = self._pending.popleft()
            write_file_synced(self._staging / name, job.result())

    def add_ping(self, ping: FlsPing) -> None:
        """Queue one FLS image (``(H, W)`` uint8, the same size as the first)."""
        assert self._pool is not None, "use NativeStreamWriter as a context manager"
        where = f"{self.path}: FLS image {len(self._fls)}"
        image = np.asarray(ping.image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise DatasetError(f"{where}: FLS images must be 2-D uint8, got {image.dtype} of shape {image.shape}")
        shape = (int(image.shape[0]), int(image.shape[1]))
        if self._shape is None:
            self._shape = shape
        elif shape != self._shape:
            raise DatasetError(
                f"{where}: image is {shape[1]} x {shape[0]} px, the first was {self._shape[1]} x {self._shape[0]}"
            )
        name = f"fls/{len(self._fls):06d}.png"
        self._fls.append((int(ping.stamp_ns), name))
        self._pending.append((name, self._pool.submit(_encode_png, np.ascontiguousarray(image), where=where)))
        self._drain(self._window)

    def add_cloud(self, cloud: Cloud) -> None:
        """Write one cloud (PLY) now."""
        assert self._staging is not None, "use NativeStreamWriter as a context manager"
        name = f"cloud/{len(self._clouds):06d}.ply"
        write_file_synced(self._staging / name, encode_ply(cloud, where=f"{self.path}: {name}"))
        self._clouds.append((int(cloud.stamp_ns), name))
        self._points += len(cloud)
        self._dropped += cloud.dropped_nonfinite

    def finish(self, *, fan: FanGeometry, sonar3d: Sonar3DInfo, provenance: Mapping[str, Any]) -> Path:
        """Write ``frames.csv`` and ``dataset.toml``; the dataset appears at ``path`` when the block ends.

        Raises:
            DatasetError: images of another size than ``fan``, no message at all, clouds that are all empty,
                repeated or mis-scaled stamps (what :func:`read_native` refuses), or provenance TOML cannot hold.
        """
        assert self._staging is not None, "use NativeStreamWriter as a context manager"
        if self._shape is not None and self._shape != fan.shape:
            raise DatasetError(
                f"{self.path}: FLS images are {self._shape[1]} x {self._shape[0]} px, the fan {fan.w} x {fan.height}"
            )
        if not self._fls and not self._clouds:
            raise DatasetError(f"{self.path}: no FLS image and no cloud to write")
        # what read_native would refuse is not written: a dataset that cannot be opened is no result
        if self._clouds and not self._points:
            detail = f" ({self._dropped} non-finite points were dropped)" if self._dropped else ""
            raise DatasetError(f"{self.path}: all {len(self._clouds)} 3D-sonar clouds are empty{detail}")
        for sensor, items in (("FLS", self._fls), ("3D-sonar", self._clouds)):
            check_stamp_spacing(sorted(stamp for stamp, _ in items), where=str(self.path), stream=sensor)
        document: dict[str, Any] = {
            "format": {"version": FORMAT_VERSION},
            "fls": _fan_table(fan),
            "sonar3d": _sonar3d_table(sonar3d),
            "provenance": json_compatible(dict(provenance), where=f"{self.path}: provenance", allow_none=False),
        }
        toml_text = tomli_w.dumps(document)
        self._drain(0)
        messages = [(stamp, 0, name) for stamp, name in self._fls] + [(stamp, 1, name) for stamp, name in self._clouds]
        messages.sort()
        rows = io.StringIO()
        writer = csv.writer(rows, lineterminator="\n")
        writer.writerow(FRAMES_COLUMNS)
        for row, (stamp, stream, name) in enumerate(messages):
            if stream == 0:
                writer.writerow([str(row), name, str(stamp), "", ""])
            else:
                writer.writerow([str(row), "", "", name, str(stamp)])
        write_file_synced(self._staging / FRAMES_CSV, rows.getvalue().encode("utf-8"))
        write_file_synced(self._staging / DATASET_TOML, toml_text.encode("utf-8"))
        self._finished = True
        return self.path


# --- reading -------------------------------------------------------------------------------------------------


def _table(document: Mapping[str, Any], name: str, *, where: str, required: bool) -> Mapping[str, Any]:
    table = document.get(name)
    if table is None:
        if required:
            raise DatasetError(f"{where}: missing the [{name}] table")
        return {}
    if not isinstance(table, Mapping):
        raise DatasetError(f"{where}: [{name}] must be a table")
    return table


def _number(table: Mapping[str, Any], key: str, *, where: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if value is None:
        raise DatasetError(f"{where}: missing {key}")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DatasetError(f"{where}: {key} must be a finite number, got {value!r}")
    return float(value)


def _integer(table: Mapping[str, Any], key: str, *, where: str, default: int | None = None) -> int:
    value = table.get(key, default)
    if value is None:
        raise DatasetError(f"{where}: missing {key}")
    if isinstance(value, bool) or not isinstance(value, int):
        raise DatasetError(f"{where}: {key} must be an integer, got {value!r}")
    return int(value)


def _string(table: Mapping[str, Any], key: str, *, where: str, default: str) -> str:
    value = table.get(key, default)
    if not isinstance(value, str):
        raise DatasetError(f"{where}: {key} must be a string, got {value!r}")
    return value


def _read_fan(document: Mapping[str, Any], *, where: str) -> FanGeometry:
    here = f"{where} [fls]"
    table = _table(document, "fls", where=where, required=True)
    defaults = FanGeometry()
    try:
        return FanGeometry(
            height=_integer(table, "height", where=here),
            width=_integer(table, "width", where=here) if "width" in table else None,
            range_max=_number(table, "range_max_m", where=here),
            hfov=math.radians(_number(table, "hfov_deg", where=here)),
            vfov=math.radians(_number(table, "vfov_deg", where=here, default=math.degrees(defaults.vfov))),
            n_beams=_integer(table, "n_beams", where=here, default=defaults.n_beams),
            range_min=_number(table, "range_min_m", where=here, default=defaults.range_min),
        )
    except GeometryError as error:
        raise DatasetError(f"{here}: {error}") from error


def _read_sonar3d(document: Mapping[str, Any], *, where: str) -> Sonar3DInfo:
    here = f"{where} [sonar3d]"
    table = _table(document, "sonar3d", where=where, required=False)
    defaults = Sonar3DInfo()
    info = Sonar3DInfo(
        model=_string(table, "model", where=here, default=defaults.model),
        hfov=math.radians(_number(table, "hfov_deg", where=here, default=math.degrees(defaults.hfov))),
        vfov=math.radians(_number(table, "vfov_deg", where=here, default=math.degrees(defaults.vfov))),
        width=_integer(table, "width", where=here, default=defaults.width),
        height=_integer(table, "height", where=here, default=defaults.height),
        range_min=_number(table, "range_min_m", where=here, default=defaults.range_min),
        range_max=_number(table, "range_max_m", where=here, default=defaults.range_max),
    )
    if not (0 <= info.range_min < info.range_max) or info.width < 1 or info.height < 1:
        raise DatasetError(f"{here}: needs 0 <= range_min_m < range_max_m and positive width, height")
    if not (0 < info.hfov < 2 * math.pi and 0 < info.vfov < math.pi):
        raise DatasetError(f"{here}: hfov_deg must lie in (0, 360) and vfov_deg in (0, 180)")
    return info


def _member(root: Path, relative: str, *, where: str) -> Path:
    candidate = Path(relative)
    if candidate.is_absolute() or ".." in candidate.parts:
        raise DatasetError(f"{where}: {relative!r} must be a path inside the dataset directory")
    return root / candidate


def _stamp(value: str, *, where: str, column: str) -> int:
    try:
        return int(value)
    except ValueError as error:
        raise DatasetError(f"{where}: {column} must be an integer number of nanoseconds, got {value!r}") from error


def _read_frames_csv(root: Path) -> tuple[list[tuple[str, int, int]], list[tuple[str, int, int]]]:
    """``(fls, clouds)``, each a list of ``(relative file, stamp_ns, frames.csv line)`` in stream order."""
    csv_path = root / FRAMES_CSV
    if not csv_path.is_file():
        raise DatasetError(f"{csv_path}: file not found")
    try:
        # utf-8-sig: a spreadsheet may have added a byte-order mark when the file was edited by hand.
        text = csv_path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(f"{csv_path}: cannot read ({error})") from error
    reader = csv.DictReader(io.StringIO(text))
    columns = reader.fieldnames or []
    missing = [column for column in FRAMES_COLUMNS if column not in columns]
    if missing:
        raise DatasetError(f"{csv_path}: header lacks {', '.join(missing)} (expected {','.join(FRAMES_COLUMNS)})")
    fls: list[tuple[str, int, int]] = []
    clouds: list[tuple[str, int, int]] = []
    try:
        for row_number, row in enumerate(reader):
            line = reader.line_num
            where = f"{csv_path} line {line}"
            values = {column: (row.get(column) or "").strip() for column in FRAMES_COLUMNS}
            if _stamp(values["index"], where=where, column="index") != row_number:
                raise DatasetError(f"{where}: index is {values['index']}, expected the row number {row_number}")
            filled = False
            for kind, stream in (("fls", fls), ("cloud", clouds)):
                name, stamp = values[f"{kind}_file"], values[f"{kind}_stamp_ns"]
                if bool(name) != bool(stamp):
                    raise DatasetError(f"{where}: {kind}_file and {kind}_stamp_ns must be both filled or both empty")
                if name:
                    stream.append((name, _stamp(stamp, where=where, column=f"{kind}_stamp_ns"), line))
                    filled = True
            if not filled:
                raise DatasetError(f"{where}: the row names neither an FLS image nor a cloud")
    except csv.Error as error:
        raise DatasetError(f"{csv_path} line {reader.line_num}: malformed CSV ({error})") from error
    for name, stream in (("FLS", fls), ("3D-sonar", clouds)):
        for position in range(1, len(stream)):
            if stream[position][1] < stream[position - 1][1]:
                raise DatasetError(
                    f"{csv_path} line {stream[position][2]}: {name} stamp {stream[position][1]} ns is older than the "
                    f"previous {name} message ({stream[position - 1][1]} ns, line {stream[position - 1][2]})"
                )
        check_stamp_spacing(
            [stamp for _, stamp, _ in stream],
            where=str(csv_path),
            stream=name,
            names=[f"line {line}" for _, _, line in stream],
        )
    return fls, clouds


def _read_ping(root: Path, name: str, stamp: int, line: int, fan: FanGeometry) -> FlsPing:
    path = _member(root, name, where=f"{root / FRAMES_CSV} line {line}")
    if not path.is_file():
        raise DatasetError(f"{path}: FLS image listed in {FRAMES_CSV} line {line} not found")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise DatasetError(f"{path}: cannot read ({error.strerror or error})") from error
    return FlsPing(stamp_ns=stamp, image=decode_grey_png(data, fan, where=str(path)), source=str(path))


def _read_cloud(root: Path, name: str, stamp: int, line: int, range_max: float) -> Cloud:
    path = _member(root, name, where=f"{root / FRAMES_CSV} line {line}")
    if not path.is_file():
        raise DatasetError(f"{path}: cloud listed in {FRAMES_CSV} line {line} not found")
    cloud = read_ply(path, stamp_ns=stamp)
    check_cloud_units(cloud, range_max=range_max, where=str(path))
    return cloud


def _read_ping_row(root: Path, rows: Sequence[tuple[str, int, int]], fan: FanGeometry, index: int) -> FlsPing:
    name, stamp, line = rows[index]
    return _read_ping(root, name, stamp, line, fan)


def _read_cloud_row(root: Path, rows: Sequence[tuple[str, int, int]], range_max: float, index: int) -> Cloud:
    name, stamp, line = rows[index]
    return _read_cloud(root, name, stamp, line, range_max)


def _read_labels(root: Path, *, n_clouds: int, n_pings: int) -> list[Any]:
    path = root / LABELS_JSON
    if not path.exists():
        return []
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: not valid JSON ({error})") from error
    if not isinstance(document, Mapping):
        raise DatasetError(f"{path}: expected an object with version, order and labels")
    if document.get("version") != 1:
        raise DatasetError(f"{path}: unsupported labels version {document.get('version')!r} (expected 1)")
    order = document.get("order", "polygon")
    if order not in ("polygon", "z"):
        raise DatasetError(f"{path}: order must be 'polygon' or 'z', got {order!r}")
    labels = corner_labels_from_json(document.get("labels"), where=str(path), z_order=order == "z")
    check_corner_labels(labels, n_clouds=n_clouds, n_pings=n_pings, where=str(path))
    return labels


def _read_truth(root: Path, document: Mapping[str, Any], *, n_clouds: int, n_pings: int) -> Truth | None:
    where = f"{root / DATASET_TOML} [truth]"
    table = _table(document, "truth", where=str(root / DATASET_TOML), required=False)
    if not table:
        return None
    theta = [_number(table, key, where=where) for key in TOML_KEYS]
    try:
        calibration = Calibration(*theta)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error
    poses: dict[str, NDArray[np.float64]] = {"cloud_poses": np.zeros((0, 4, 4)), "fls_poses": np.zeros((0, 4, 4))}
    poses_path = root / POSES_NPZ
    if poses_path.exists():
        try:
            with np.load(poses_path, allow_pickle=False) as archive:
                stored = {key: archive[key] for key in archive.files}
        except (OSError, ValueError, EOFError) as error:
            raise DatasetError(f"{poses_path}: not a readable .npz of plain arrays ({error})") from error
        expected = {"cloud_poses": n_clouds, "fls_poses": n_pings}
        for key, count in expected.items():
            if key in stored:
                poses[key] = _checked_poses(stored[key], count, name=key, where=str(poses_path))
    settings: Any = {}
    settings_path = root / SETTINGS_JSON
    if settings_path.exists():
        try:
            settings = json.loads(settings_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise DatasetError(f"{settings_path}: not valid JSON ({error})") from error
        if not isinstance(settings, dict):
            raise DatasetError(f"{settings_path}: expected a JSON object, got {type(settings).__name__}")
    geometry_mode = _string(table, "geometry_mode", where=where, default="paper")
    return Truth(
        calibration=calibration,
        time_offset_s=_number(table, "time_offset_s", where=where, default=0.0),
        geometry_mode=geometry_mode,
        sonar3d_to_fls=_checked_transform(table.get("sonar3d_to_fls", np.eye(4).tolist()), where=where),
        cloud_poses=poses["cloud_poses"],
        fls_poses=poses["fls_poses"],
        settings=settings,
    )


def read_native(path: Path | str, *, lazy: bool = False) -> Dataset:
    """Read a native dataset directory (module docstring) into memory, or lazily.

    Args:
        path: the dataset directory (or its ``dataset.toml``).
        lazy: read each FLS image and cloud only when it is accessed (:class:`~fls3d.data.LazyStream`; the last
            few are kept), so a long recording takes the memory of a few frames. Every listed file must exist
            up front; a file that cannot be decoded raises the same :class:`DatasetError` when it is accessed.

    Returns:
        A :class:`Dataset` with ``kind="native"`` and ``source`` the directory: FLS images ``(H, W)`` uint8 of
        the ``[fls]`` fan, clouds ``(N, 3)`` float32 in the 3D-sonar frame with non-finite points dropped and
        counted, stamps int ns from ``frames.csv``, corner labels in polygon order, truth if present.

    Raises:
        DatasetError: a missing or malformed file, an image of the wrong size or depth (3-channel images are
            converted to grey, 16-bit ones refused), unsorted stamps, labels outside the streams, or no cloud
            with any point; the message names the file (and the ``frames.csv`` line).
    """
    root = Path(path)
    if root.name == DATASET_TOML and root.is_file():
        root = root.parent
    toml_path = root / DATASET_TOML
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset directory not found")
    if not toml_path.is_file():
        raise DatasetError(f"{toml_path}: file not found (a native dataset needs {DATASET_TOML})")
    try:
        document = tomllib.loads(toml_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise DatasetError(f"{toml_path}: not valid TOML ({error})") from error
    where = str(toml_path)
    version = _table(document, "format", where=where, required=True).get("version")
    if version != FORMAT_VERSION:
        raise DatasetError(f"{where}: unsupported [format] version {version!r} (this reader knows {FORMAT_VERSION})")
    fan = _read_fan(document, where=where)
    sonar3d = _read_sonar3d(document, where=where)
    provenance = dict(_table(document, "provenance", where=where, required=False))
    fls_rows, cloud_rows = _read_frames_csv(root)
    pings: Sequence[FlsPing]
    clouds: Sequence[Cloud]
    if lazy:
        for kind, rows in (("FLS image", fls_rows), ("cloud", cloud_rows)):
            for name, _, line in rows:
                if not _member(root, name, where=f"{root / FRAMES_CSV} line {line}").is_file():
                    raise DatasetError(f"{root / name}: {kind} listed in {FRAMES_CSV} line {line} not found")
        pings = LazyStream([stamp for _, stamp, _ in fls_rows], functools.partial(_read_ping_row, root, fls_rows, fan))
        clouds = LazyStream(
            [stamp for _, stamp, _ in cloud_rows],
            functools.partial(_read_cloud_row, root, cloud_rows, sonar3d.range_max),
        )
    else:
        pings = [_read_ping(root, name, stamp, line, fan) for name, stamp, line in fls_rows]
        clouds = [_read_cloud(root, name, stamp, line, sonar3d.range_max) for name, stamp, line in cloud_rows]
    check_clouds_not_all_empty(clouds, where=str(root))  # stops at the first cloud with points
    labels = _read_labels(root, n_clouds=len(clouds), n_pings=len(pings))
    truth = _read_truth(root, document, n_clouds=len(clouds), n_pings=len(pings))
    return Dataset(
        fan=fan,
        pings=pings,
        clouds=clouds,
        sonar3d=sonar3d,
        truth=truth,
        corner_labels=labels,
        source=root,
        kind="native",
        provenance=provenance,
    )
