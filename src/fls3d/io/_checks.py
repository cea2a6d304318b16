"""Checks and conversions shared by the dataset readers and writers; every message names the file or item."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, CornerLabel, Dataset, FlsPing
from fls3d.geometry import FanGeometry
from fls3d.io.errors import DatasetError

__all__ = [
    "WritableStreams",
    "as_fan_image",
    "check_cloud_units",
    "check_clouds_not_all_empty",
    "check_corner_labels",
    "check_sorted_stamps",
    "check_stamp_spacing",
    "check_writable_image",
    "checked_streams",
    "corner_labels_from_json",
    "corner_labels_to_json",
    "decode_grey_png",
    "json_compatible",
    "z_order_swap",
]


def json_compatible(value: Any, *, where: str, allow_none: bool = True, path: str = "") -> Any:
    """``value`` as plain JSON types (dict with str keys, list, str, int, float, bool, None); tuples become lists.

    numpy scalars and arrays are converted with ``tolist()``. Non-finite floats are refused (JSON has none), and
    so is ``None`` when ``allow_none`` is False (TOML has no null). ``where`` names the file, ``path`` the key.
    """
    here = path or "(top level)"
    if isinstance(value, np.generic | np.ndarray):
        value = value.tolist()
    if value is None:
        if not allow_none:
            raise DatasetError(f"{where}: {here} is None, which TOML cannot store")
        return None
    if isinstance(value, bool | str | int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DatasetError(f"{where}: {here} is {value}, which JSON cannot store")
        return value
    if isinstance(value, Mapping):
        converted = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise DatasetError(f"{where}: {here} has a non-string key {key!r}")
            converted[key] = json_compatible(item, where=where, allow_none=allow_none, path=f"{path}.{key}".lstrip("."))
        return converted
    if isinstance(value, list | tuple):
        return [
            json_compatible(item, where=where, allow_none=allow_none, path=f"{path}[{index}]")
            for index, item in enumerate(value)
        ]
    raise DatasetError(f"{where}: {here} is a {type(value).__name__}, which is not JSON-compatible")


def check_sorted_stamps(stamps: Sequence[int], *, where: str, stream: str) -> None:
    """Raise if ``stamps`` (int ns) decrease anywhere; ``where`` names the file, ``stream`` the sensor."""
    for position in range(1, len(stamps)):
        if stamps[position] < stamps[position - 1]:
            raise DatasetError(
                f"{where}: {stream} timestamps are not sorted: message {position} ({stamps[position]} ns) is older "
                f"than message {position - 1} ({stamps[position - 1]} ns)"
            )


_MIN_PERIOD_NS = 100_000
"""Median spacing below which a sonar stream's stamps cannot be nanoseconds: 100 us is a 10 kHz ping rate, while
FLS and 3D sonars ping at 1-50 Hz; stamps written in seconds or milliseconds land far below it."""


def check_stamp_spacing(stamps: Sequence[int], *, where: str, stream: str, names: Sequence[str] | None = None) -> None:
    """Raise if a sorted stream repeats a stamp or its spacing says the stamps are not nanoseconds.

    Args:
        stamps: the stream's stamps, int ns, sorted (checked elsewhere).
        where: the file, for the message.
        stream: the sensor ("FLS", "3D-sonar").
        names: what each message is called in the error (default ``message i``; ``frames.csv`` gives its lines).
    """

    def label(position: int) -> str:
        return names[position] if names is not None else f"message {position}"

    if len(stamps) < 2:
        return
    steps = np.diff(np.asarray(stamps, dtype=np.int64))
    positive = steps[steps > 0]
    median = float(np.median(positive)) if positive.size else 0.0
    units = ""
    if len(stamps) >= 3 and median < _MIN_PERIOD_NS:
        units = (
            f"; the {stream} stamps are a median {median:g} ns apart, a rate no sonar pings at: they look like "
            "seconds or milliseconds, while fls3d reads int64 nanoseconds since the epoch"
        )
    repeated = np.flatnonzero(steps == 0)
    if repeated.size:
        position = int(repeated[0]) + 1
        raise DatasetError(
            f"{where}: {stream} stamp {stamps[position]} ns appears twice ({label(position - 1)} and "
            f"{label(position)}; {repeated.size} repeated in all); each message needs its own stamp{units}"
        )
    if units:
        raise DatasetError(f"{where}: {units[2:]}")


_UNIT_FACTOR = 10.0
"""A cloud whose median point lies this many times beyond the 3D sonar's range cannot be in metres."""


def check_cloud_units(cloud: Cloud, *, range_max: float, where: str, reach: str = "the 3D sonar's range") -> None:
    """Raise if ``cloud`` (metres, by contract) lies so far beyond ``range_max`` (m) that it must be in mm or cm.

    A cloud written in millimetres reads as a cloud kilometres away: every point then falls outside the FLS fan,
    and denoising or calibration silently finds nothing. The median distance is compared, so a few far
    outliers do not trip it. ``reach`` names what ``range_max`` is in the message.
    """
    if len(cloud) == 0 or not (math.isfinite(range_max) and range_max > 0):
        return
    median = float(np.median(np.linalg.norm(np.asarray(cloud.points, dtype=np.float64), axis=1)))
    if median > _UNIT_FACTOR * range_max:
        raise DatasetError(
            f"{where}: the points lie a median {median:.1f} m from the sonar, {median / range_max:.0f} times "
            f"{reach} of {range_max:g} m: is the cloud in millimetres (or centimetres)? fls3d reads "
            "metres; scale the points before reading"
        )


def check_clouds_not_all_empty(clouds: Sequence[Cloud], *, where: str) -> None:
    """Raise if there is no cloud or every cloud is empty: such a dataset cannot be calibrated or denoised."""
    if not clouds:
        raise DatasetError(f"{where}: the dataset holds no 3D-sonar cloud")
    if all(len(cloud) == 0 for cloud in clouds):
        dropped = sum(cloud.dropped_nonfinite for cloud in clouds)
        detail = f" ({dropped} non-finite points were dropped)" if dropped else ""
        raise DatasetError(f"{where}: all {len(clouds)} 3D-sonar clouds are empty{detail}")


def check_writable_image(ping: FlsPing, fan: FanGeometry, *, where: str) -> NDArray[np.uint8]:
    """The ping's image if it is a ``fan.shape`` uint8 grey image, else raise naming ``where``."""
    image = np.asarray(ping.image)
    if image.dtype != np.uint8:
        raise DatasetError(f"{where}: must be uint8, got {image.dtype}")
    if image.shape != fan.shape:
        raise DatasetError(f"{where}: has shape {image.shape}, the fan needs {fan.shape} (height, width)")
    return image


def as_fan_image(image: NDArray[Any], fan: FanGeometry | None, *, where: str) -> NDArray[np.uint8]:
    """A decoded image as a grey uint8 ``(H, W)`` fan image.

    3- and 4-channel images (BGR, BGRA) are converted to grey with OpenCV's weights. 16-bit and floating images
    are refused: their intensity scale is unknown, and rescaling would silently change every mask threshold.
    If ``fan`` is given the shape must be ``fan.shape``.
    """
    if image.dtype != np.uint8:
        raise DatasetError(
            f"{where}: FLS image must be 8-bit grey, got {image.dtype}; convert it to uint8 first "
            "(the intensity scale of other depths is unknown)"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    elif image.ndim != 2:
        raise DatasetError(f"{where}: FLS image must be (H, W) grey or (H, W, 3) colour, got shape {image.shape}")
    if fan is not None and image.shape != fan.shape:
        raise DatasetError(
            f"{where}: FLS image has shape {image.shape}, the dataset's fan is {fan.shape} (height, width)"
        )
    return np.ascontiguousarray(image)


def decode_grey_png(data: bytes, fan: FanGeometry | None, *, where: str) -> NDArray[np.uint8]:
    """Decode PNG (or any OpenCV-readable) bytes into a grey uint8 fan image (see :func:`as_fan_image`)."""
    if not data:  # OpenCV asserts on an empty buffer instead of returning None
        raise DatasetError(f"{where}: empty file (0 bytes), not an image")
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as error:
        raise DatasetError(f"{where}: not a readable image file") from error
    if image is None:
        raise DatasetError(f"{where}: not a readable image file")
    return as_fan_image(image, fan, where=where)


def z_order_swap(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Swap the last two of four corners: converts "Z" order to polygon order and back."""
    return corners[[0, 1, 3, 2]]


def _corner_array(value: Any, columns: int, *, where: str, name: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: {name} must be a 4 x {columns} list of numbers") from error
    if array.shape != (4, columns):
        raise DatasetError(f"{where}: {name} must be a 4 x {columns} list of numbers, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise DatasetError(f"{where}: {name} holds non-finite values")
    return array


def _label_index(entry: Mapping[str, Any], key: str, *, where: str) -> int:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise DatasetError(f"{where}: {key} must be an integer index, got {value!r}")
    return value


def corner_labels_from_json(entries: Any, *, where: str, z_order: bool) -> list[CornerLabel]:
    """Parse ``[{points_frame, sonar_frame, fls_uv: 4x2, pcl_points: 4x3}, ...]`` into corner labels.

    ``z_order=True`` for the paper's files (corners in "Z" order), converted to polygon order here.
    """
    if not isinstance(entries, list):
        raise DatasetError(f"{where}: expected a list of corner labels, got {type(entries).__name__}")
    labels = []
    for number, entry in enumerate(entries):
        item = f"{where}: label {number}"
        if not isinstance(entry, Mapping):
            raise DatasetError(f"{item} must be an object, got {type(entry).__name__}")
        missing = [key for key in ("points_frame", "sonar_frame", "fls_uv", "pcl_points") if key not in entry]
        if missing:
            raise DatasetError(f"{item} lacks {', '.join(missing)}")
        uv = _corner_array(entry["fls_uv"], 2, where=item, name="fls_uv")
        points = _corner_array(entry["pcl_points"], 3, where=item, name="pcl_points")
        if z_order:
            uv, points = z_order_swap(uv), z_order_swap(points)
        labels.append(
            CornerLabel(
                cloud_index=_label_index(entry, "points_frame", where=item),
                fls_index=_label_index(entry, "sonar_frame", where=item),
                fls_uv=uv,
                points=points,
            )
        )
    return labels


def corner_labels_to_json(labels: Sequence[CornerLabel], *, z_order: bool) -> list[dict[str, Any]]:
    """The inverse of :func:`corner_labels_from_json`."""
    entries = []
    for label in labels:
        uv = np.asarray(label.fls_uv, dtype=np.float64)
        points = np.asarray(label.points, dtype=np.float64)
        if z_order:
            uv, points = z_order_swap(uv), z_order_swap(points)
        entries.append(
            {
                "points_frame": int(label.cloud_index),
                "sonar_frame": int(label.fls_index),
                "fls_uv": uv.tolist(),
                "pcl_points": points.tolist(),
            }
        )
    return entries


def check_corner_labels(labels: Sequence[CornerLabel], *, n_clouds: int, n_pings: int, where: str) -> None:
    """Raise unless every label has 4 x 2 / 4 x 3 finite corners and indices inside both streams."""
    for number, label in enumerate(labels):
        item = f"{where}: label {number}"
        _corner_array(label.fls_uv, 2, where=item, name="fls_uv")
        _corner_array(label.points, 3, where=item, name="pcl_points")
        if not 0 <= label.cloud_index < n_clouds:
            raise DatasetError(f"{item}: points_frame {label.cloud_index} is outside the {n_clouds} clouds")
        if not 0 <= label.fls_index < n_pings:
            raise DatasetError(f"{item}: sonar_frame {label.fls_index} is outside the {n_pings} FLS images")


@dataclass(frozen=True)
class WritableStreams:
    """A dataset's two streams, checked for writing (see :func:`checked_streams`)."""

    pings: list[FlsPing]
    clouds: list[Cloud]
    images: list[NDArray[np.uint8]]
    fls_stamps: list[int]
    cloud_stamps: list[int]


def checked_streams(dataset: Dataset, *, where: str) -> WritableStreams:
    """Check what every writer needs before it writes anything: images of the fan's shape, sorted stamps, and
    corner labels that point at existing messages; ``where`` names the target in the messages."""
    pings, clouds = list(dataset.pings), list(dataset.clouds)
    images = [check_writable_image(ping, dataset.fan, where=f"{where}: FLS image {i}") for i, ping in enumerate(pings)]
    fls_stamps = [int(ping.stamp_ns) for ping in pings]
    cloud_stamps = [int(cloud.stamp_ns) for cloud in clouds]
    check_sorted_stamps(fls_stamps, where=where, stream="FLS")
    check_sorted_stamps(cloud_stamps, where=where, stream="3D-sonar")
    check_corner_labels(dataset.corner_labels, n_clouds=len(clouds), n_pings=len(pings), where=f"{where}: labels")
    return WritableStreams(pings, clouds, images, fls_stamps, cloud_stamps)
