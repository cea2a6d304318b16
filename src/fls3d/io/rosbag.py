"""ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 and mcap) to an in-memory :class:`Dataset`, through ``rosbags``.

No ROS installation is needed. What is read:

* FLS: ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` holding fan images (ARCHITECTURE.md layout:
  apex bottom centre, starboard right; ``fls_mirror`` flips a fan drawn the other way round), or
  ``marine_acoustic_msgs/ProjectedSonarImage`` (beams x range bins), rendered here to a fan (:func:`render_fan`).
  A fan image carries no range scale, so for image topics the display range is ``range_max`` (default
  :data:`DEFAULT_IMAGE_RANGE_MAX` with a warning in ``provenance["warnings"]``) and the aperture ``fls_hfov``
  (default the Oculus M750d's 130 deg).
* 3D sonar: ``sensor_msgs/PointCloud2`` with float ``x, y, z`` fields (FLOAT32 or FLOAT64, any offsets and
  point_step, row padding, organised clouds with NaN, either endianness) and an optional ``intensity``.
* ``/tf_static``: the transform between the two sensors' frames (the ``frame_id`` of their messages), possibly
  through a chain of static transforms, becomes the initial guess of theta.

Frames. ROS sensor frames are REP-103 FLU (x forward, y left, z up); fls3d's are FRD (x forward, y starboard,
z down). Cloud points are converted with ``diag(1, -1, -1)`` unless their frame id ends in ``_frd`` (or
``cloud_convention="frd"`` says so). A static transform ``T`` (pose of the cloud frame in the FLS frame, in the
frames' own conventions) becomes ``T_frd = C_fls T C_cloud`` with ``C = diag(1, -1, -1)`` for an FLU frame and
the identity for an FRD one; theta's ``psi`` is its yaw about FRD z and ``d_y`` its FRD y translation (scales 1).

Stamps are the message header stamps in int64 ns (the bag's receive time when a header stamp is zero, with a
warning); each stream is sorted by stamp.
"""

from __future__ import annotations

import functools
import math
import os
import struct
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io.dataset import Cloud, Dataset, FlsPing, Sonar3DInfo, pair_by_timestamp
from fls3d.io.errors import DatasetError
from fls3d.io.export import calibration_from_pose_frd, quaternion_to_rotation

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    "CLOUD_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "DEFAULT_IMAGE_HFOV",
    "DEFAULT_IMAGE_RANGE_MAX",
    "FLS_TYPES",
    "IMAGE_TYPE",
    "MARINE_ACOUSTIC_MSGS",
    "PROJECTED_SONAR_TYPE",
    "TF_TYPE",
    "BagTopic",
    "CloudConvention",
    "DecodedCloud",
    "ProjectedFan",
    "beam_azimuths",
    "decode_compressed_image",
    "decode_image",
    "decode_pointcloud2",
    "drop_unpaired",
    "is_bag",
    "list_bag_topics",
    "make_typestore",
    "read_bag",
    "render_fan",
]

IMAGE_TYPE: Final = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE: Final = "sensor_msgs/msg/CompressedImage"
PROJECTED_SONAR_TYPE: Final = "marine_acoustic_msgs/msg/ProjectedSonarImage"
CLOUD_TYPE: Final = "sensor_msgs/msg/PointCloud2"
TF_TYPE: Final = "tf2_msgs/msg/TFMessage"
FLS_TYPES: Final = (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE, PROJECTED_SONAR_TYPE)

DEFAULT_IMAGE_RANGE_MAX: Final = 6.0
"""Display range (metres) assumed for fan images when ``range_max`` is not given: the paper's 6 m."""

DEFAULT_IMAGE_HFOV: Final = math.radians(130.0)
"""Aperture (radians) assumed for fan images when ``fls_hfov`` is not given: the Oculus M750d's 130 deg."""

CloudConvention = Literal["auto", "flu", "frd"]

MARINE_ACOUSTIC_MSGS: Final[Mapping[str, str]] = {
    "marine_acoustic_msgs/msg/PingInfo": """\
# Information common to a single sonar ping.
float32 frequency        # centre frequency, Hz
float32 sound_speed      # speed of sound used, m/s
float32[] tx_beamwidths  # transmit beam widths, radians
float32[] rx_beamwidths  # receive beam widths, radians
""",
    "marine_acoustic_msgs/msg/SonarImageData": """\
# Sonar intensities, stored range-major: data[range_index][beam_index], beams vary fastest.
uint32 DTYPE_UINT8=0
uint32 DTYPE_INT8=1
uint32 DTYPE_UINT16=2
uint32 DTYPE_INT16=3
uint32 DTYPE_UINT32=4
uint32 DTYPE_INT32=5
uint32 DTYPE_UINT64=6
uint32 DTYPE_INT64=7
uint32 DTYPE_FLOAT32=8
uint32 DTYPE_FLOAT64=9
bool is_bigendian
uint32 dtype
uint32 beam_count
uint8[] data
""",
    "marine_acoustic_msgs/msg/ProjectedSonarImage": """\
# Imaging sonar data: beams with fixed directions, sampled at the same range bins.
std_msgs/Header header
marine_acoustic_msgs/PingInfo ping_info
# Unit vector of each beam centre in the sonar frame.
geometry_msgs/Vector3[] beam_directions
# Range of each sample bin, metres, increasing.
float32[] ranges
marine_acoustic_msgs/SonarImageData image
""",
}
"""``.msg`` definitions of ``marine_acoustic_msgs/ProjectedSonarImage`` and its dependencies (not in rosbags'
stores); used to decode bags that carry no embedded definitions, and to write test bags."""

_SONAR_DTYPES: Final[Mapping[int, str]] = {
    0: "u1",
    1: "i1",
    2: "u2",
    3: "i2",
    4: "u4",
    5: "i4",
    6: "u8",
    7: "i8",
    8: "f4",
    9: "f8",
}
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
# encoding -> (channels, bytes per channel, colour order for the grey conversion)
_IMAGE_ENCODINGS: Final[Mapping[str, tuple[int, int, int | None]]] = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "mono16": (1, 2, None),
    "16uc1": (1, 2, None),
    "bgr8": (3, 1, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, 1, cv2.COLOR_RGB2GRAY),
    "8uc3": (3, 1, cv2.COLOR_BGR2GRAY),
    "bgra8": (4, 1, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, 1, cv2.COLOR_RGBA2GRAY),
    "8uc4": (4, 1, cv2.COLOR_BGRA2GRAY),
}
_TF_MESSAGE: Final = "geometry_msgs/TransformStamped[] transforms\n"
_FRD_SUFFIX: Final = "_frd"
_REPAIR_HINTS: Final[Mapping[str, str]] = {
    ".bag": " A recording cut short can be re-indexed with `rosbag reindex`.",
    ".mcap": " A recording cut short can be salvaged with `mcap recover`.",
}
_MAX_RENDER_HEIGHT: Final = 4096


# --- typestore -----------------------------------------------------------------------------------------------


def make_typestore(*, ros1: bool = False) -> Typestore:
    """A rosbags typestore (ROS 1 Noetic or ROS 2 Humble) with :data:`MARINE_ACOUSTIC_MSGS` (and, for ROS 1,
    ``tf2_msgs/TFMessage``) registered; a fresh one on each call, so a caller may register more types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in MARINE_ACOUSTIC_MSGS.items():
        types.update(get_types_from_msg(text, name))
    if TF_TYPE not in store.fielddefs:  # rosbags' ROS 1 store has no tf2_msgs
        types.update(get_types_from_msg(_TF_MESSAGE, TF_TYPE))
    store.register(types)
    return store


@functools.lru_cache(maxsize=2)
def _default_typestore(ros1: bool) -> Typestore:
    # Shared and only read from: building a store costs ~0.1 s, more than reading a small bag.
    return make_typestore(ros1=ros1)


def _type_closure(store: Typestore, msgtype: str) -> dict[str, Any]:
    """``msgtype`` and every type its fields use, as rosbags field definitions from ``store``."""
    found: dict[str, Any] = {}
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in found or name not in store.fielddefs:
            continue
        found[name] = store.fielddefs[name]
        stack: list[Any] = [found[name]]
        while stack:
            item = stack.pop()
            if isinstance(item, str):
                if item in store.fielddefs and item not in found:
                    pending.append(item)
            elif isinstance(item, tuple | list):
                stack.extend(item)
    return found


def _complete_typestore(reader: AnyReader, msgtypes: Sequence[str]) -> None:
    # Types a bag does not define (ROS 2 bags without embedded definitions, or with only some of them) come
    # from the default store, so a bag with a ProjectedSonarImage topic but no definition for it still decodes.
    default = _default_typestore(not reader.is2)
    missing: dict[str, Any] = {}
    for msgtype in msgtypes:
        if msgtype not in reader.typestore.fielddefs:
            closure = _type_closure(default, msgtype)
            missing.update({k: v for k, v in closure.items() if k not in reader.typestore.fielddefs})
    if missing:
        reader.typestore.register(missing)


# --- opening -------------------------------------------------------------------------------------------------


def is_bag(path: Path | str) -> bool:
    """True if ``path`` looks like a bag: a ``.bag``, ``.mcap`` or ``.db3`` file, or a directory with
    ``metadata.yaml`` (a ROS 2 bag)."""
    candidate = Path(path)
    if candidate.is_dir():
        return (candidate / "metadata.yaml").is_file()
    return candidate.suffix.lower() in (".bag", ".mcap", ".db3")


def _library_errors() -> tuple[type[BaseException], ...]:
    # What rosbags and its storage back ends raise on a damaged or foreign file.
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    errors: list[type[BaseException]] = [
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        SerdeError,
        TypesysError,
        OSError,
        EOFError,
        ValueError,
        KeyError,
        IndexError,
        struct.error,
        AssertionError,
    ]
    try:
        import apsw

        errors.append(apsw.Error)
    except ImportError:  # pragma: no cover - rosbags requires apsw; sqlite3 is the fallback
        pass
    import sqlite3

    errors.append(sqlite3.Error)
    try:
        from ruamel.yaml.error import YAMLError

        errors.append(YAMLError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errors)


def _describe(error: BaseException) -> str:
    text = str(error).strip() or type(error).__name__
    return text if len(text) < 300 else text[:297] + "..."


def _open_reader(path: Path) -> AnyReader:
    if not path.exists():
        raise DatasetError(f"{path}: file not found")
    if not is_bag(path):
        raise DatasetError(
            f"{path}: not a bag (expected a ROS 1 .bag, a ROS 2 .mcap or .db3 file, or a ROS 2 bag directory "
            "with metadata.yaml)"
        )
    from rosbags.highlevel import AnyReader

    errors = _library_errors()
    try:
        reader = AnyReader([path], default_typestore=_default_typestore(path.suffix.lower() == ".bag"))
        reader.open()
    except errors as error:
        hint = _REPAIR_HINTS.get(path.suffix.lower(), "")
        raise DatasetError(
            f"{path}: cannot open the bag ({_describe(error)}); is it truncated or damaged?{hint}"
        ) from None
    return reader


# --- topics --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: its name, message type (``pkg/msg/Name``) and message count."""

    name: str
    msgtype: str
    count: int


def _topics(reader: AnyReader) -> list[BagTopic]:
    return sorted(
        (BagTopic(name, info.msgtype or "(mixed types)", int(info.msgcount)) for name, info in reader.topics.items()),
        key=lambda topic: topic.name,
    )


def list_bag_topics(path: Path | str) -> list[BagTopic]:
    """Every topic of the bag at ``path``, sorted by name.

    Raises:
        DatasetError: missing, foreign, truncated or damaged bag (the message names the file).
    """
    source = Path(path)
    reader = _open_reader(source)
    try:
        return _topics(reader)
    finally:
        reader.close()


def _short_type(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def _topic_list(topics: Sequence[BagTopic]) -> str:
    if not topics:
        return "(none)"
    return ", ".join(f"{t.name} [{_short_type(t.msgtype)}, {t.count} msgs]" for t in topics)


def _choose_topic(
    topics: Sequence[BagTopic],
    requested: str | None,
    accepted: Sequence[str],
    *,
    what: str,
    option: str,
    where: Path,
) -> BagTopic:
    accepted_text = " or ".join(_short_type(t) for t in accepted)
    if requested is not None:
        match = [t for t in topics if t.name == requested or t.name == "/" + requested.lstrip("/")]
        if not match:
            raise DatasetError(f"{where}: no topic {requested!r} in the bag; topics: {_topic_list(topics)}")
        if match[0].msgtype not in accepted:
            raise DatasetError(
                f"{where}: topic {match[0].name} holds {_short_type(match[0].msgtype)}; {what} needs {accepted_text}"
            )
        return match[0]
    candidates = [t for t in topics if t.msgtype in accepted and t.count > 0]
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise DatasetError(f"{where}: no {what} topic ({accepted_text}) in the bag; topics: {_topic_list(topics)}")
    raise DatasetError(
        f"{where}: {len(candidates)} candidate {what} topics: {_topic_list(candidates)}; choose one with {option}"
    )


# --- images --------------------------------------------------------------------------------------------------


def _grey_from_array(array: NDArray[Any], conversion: int | None, *, where: str) -> NDArray[np.uint8]:
    if array.dtype == np.uint16:
        array = (array >> 8).astype(np.uint8)
    elif array.dtype != np.uint8:
        raise DatasetError(f"{where}: unsupported pixel depth {array.dtype} (need 8 or 16 bit)")
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 3:
        if conversion is None:
            conversion = cv2.COLOR_BGR2GRAY if array.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        array = cv2.cvtColor(np.ascontiguousarray(array), conversion)
    return np.ascontiguousarray(array, dtype=np.uint8)


def decode_image(
    *, data: Any, height: int, width: int, encoding: str, step: int, is_bigendian: int | bool, where: str = "image"
) -> NDArray[np.uint8]:
    """A ``sensor_msgs/Image`` as an ``(height, width)`` uint8 grey image.

    Encodings: ``mono8``/``8UC1`` (as is), ``mono16``/``16UC1`` (high byte), ``bgr8``/``rgb8``/``8UC3`` and
    ``bgra8``/``rgba8``/``8UC4`` (OpenCV's luma, exact for grey pictures with equal channels). ``step`` is the row
    stride in bytes (rows may be padded).

    Raises:
        DatasetError: an unsupported encoding, or a data size that does not match (``where`` names the message).
    """
    key = encoding.strip().lower()
    if key not in _IMAGE_ENCODINGS:
        raise DatasetError(
            f"{where}: unsupported image encoding {encoding!r} (supported: mono8, mono16, 8UC1, 16UC1, bgr8, rgb8, "
            "bgra8, rgba8, 8UC3, 8UC4)"
        )
    channels, depth, conversion = _IMAGE_ENCODINGS[key]
    row_bytes = width * channels * depth
    if height < 1 or width < 1 or step < row_bytes:
        raise DatasetError(f"{where}: image {width} x {height} with step {step} < {row_bytes} bytes per row")
    raw = np.frombuffer(memoryview(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    raw = raw.reshape(-1).view(np.uint8)
    if raw.size < step * (height - 1) + row_bytes:
        raise DatasetError(f"{where}: image data holds {raw.size} bytes, {width} x {height} {encoding} needs more")
    rows = np.lib.stride_tricks.as_strided(raw, shape=(height, row_bytes), strides=(step, 1))
    if depth == 2:
        dtype = np.dtype(">u2" if is_bigendian else "<u2")
        pixels: NDArray[Any] = np.ascontiguousarray(rows).view(dtype).astype(np.uint16)
    else:
        pixels = rows
    return _grey_from_array(pixels.reshape(height, width, channels), conversion, where=where)


def decode_compressed_image(*, data: Any, fmt: str, where: str = "image") -> NDArray[np.uint8]:
    """A ``sensor_msgs/CompressedImage`` (PNG, JPEG, ... anything OpenCV decodes) as a uint8 grey image.

    Colour images are converted with OpenCV's luma (decoded images are BGR); 16-bit ones keep their high byte.

    Raises:
        DatasetError: ``compressedDepth`` images or data OpenCV cannot decode.
    """
    if "compresseddepth" in fmt.replace(" ", "").lower():
        raise DatasetError(f"{where}: compressedDepth images ({fmt!r}) are depth maps, not sonar fans")
    buffer = np.frombuffer(memoryview(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    decoded = cv2.imdecode(buffer.reshape(-1).view(np.uint8), cv2.IMREAD_UNCHANGED) if buffer.size else None
    if decoded is None:
        raise DatasetError(f"{where}: cannot decode the compressed image (format {fmt!r}, {buffer.size} bytes)")
    return _grey_from_array(decoded, None, where=where)


# --- projected sonar images ----------------------------------------------------------------------------------


def beam_azimuths(directions: NDArray[np.float64], *, where: str = "beam_directions") -> NDArray[np.float64]:
    """Azimuth of each beam in radians, starboard positive, from its direction vector.

    The forward axis is the axis the beams point along on average, the lateral axis the one of the two others
    along which they spread. The sign follows right-handed ROS frames: for a forward ``x`` (REP-103 FLU) or
    forward ``z`` with lateral ``y`` (the sonar_image_proc reading of ProjectedSonarImage), ``+y`` is port, so
    ``azimuth = atan2(-y, forward)``; for forward ``z`` with lateral ``x`` (camera optical frame), ``+x`` is
    starboard, so ``azimuth = atan2(x, z)``.

    Args:
        directions: ``(B, 3)`` beam direction vectors (need not be unit length).

    Raises:
        DatasetError: no beams, non-finite vectors, or beams that do not share a forward axis.
    """
    vectors = np.asarray(directions, dtype=np.float64)
    if vectors.ndim != 2 or vectors.shape[1] != 3 or vectors.shape[0] < 2:
        raise DatasetError(f"{where}: need at least 2 beam direction vectors of 3 components, got {vectors.shape}")
    if not np.all(np.isfinite(vectors)):
        raise DatasetError(f"{where}: non-finite beam directions")
    forward = int(np.argmax(np.abs(vectors.mean(axis=0))))
    if np.any(np.sign(vectors[:, forward]) != np.sign(vectors[:, forward].mean())):
        raise DatasetError(f"{where}: the beams do not all point to the same side of the sonar")
    others = [axis for axis in range(3) if axis != forward]
    lateral = max(others, key=lambda axis: float(np.ptp(vectors[:, axis])))
    ahead = vectors[:, forward] * np.sign(vectors[:, forward].mean())
    across = vectors[:, lateral]
    starboard_sign = 1.0 if (forward == 2 and lateral == 0) else -1.0
    azimuths: NDArray[np.float64] = np.arctan2(starboard_sign * across, ahead)
    return azimuths


@dataclass(frozen=True)
class ProjectedFan:
    """The fan a ProjectedSonarImage renders into, and the pixel -> sample lookup that draws it.

    Attributes:
        fan: the fan geometry (symmetric about the forward axis, covering every beam and range bin).
        pixels: flat indices of the fan pixels that lie over a beam and a range bin.
        samples: for each of ``pixels``, the flat index ``range_bin * n_beams + beam`` of its nearest sample.
    """

    fan: FanGeometry
    pixels: NDArray[np.intp]
    samples: NDArray[np.intp]

    @classmethod
    def build(
        cls,
        azimuths: NDArray[np.float64],
        ranges: NDArray[np.float64],
        *,
        fan: FanGeometry | None = None,
        height: int | None = None,
        where: str = "sonar image",
    ) -> ProjectedFan:
        """The lookup for beams at ``azimuths`` (radians, starboard positive) and bins at ``ranges`` (metres).

        Args:
            azimuths: ``(B,)`` beam azimuths, in the order of the data's beam index (any order).
            ranges: ``(R,)`` strictly increasing, non-negative range bin centres.
            fan: render into this fan (a later message with other settings reuses the first one's fan); by
                default a fan just covering the beams (half a beam spacing beyond the outer beams) and bins.
            height: image height of the default fan in pixels; default one pixel per range bin.

        Raises:
            DatasetError: too few beams or bins, unsorted or negative ranges, an aperture of 360 deg or more.
        """
        az = np.asarray(azimuths, dtype=np.float64).reshape(-1)
        rg = np.asarray(ranges, dtype=np.float64).reshape(-1)
        if az.size < 2 or rg.size < 2:
            raise DatasetError(f"{where}: need at least 2 beams and 2 range bins, got {az.size} and {rg.size}")
        if not (np.all(np.isfinite(rg)) and np.all(np.diff(rg) > 0) and rg[0] >= 0):
            raise DatasetError(f"{where}: ranges must be finite, non-negative and strictly increasing")
        order = np.argsort(az, kind="stable")
        sorted_az = az[order]
        beam_step = float(np.median(np.diff(sorted_az)))
        bin_step = float(np.median(np.diff(rg)))
        if beam_step <= 0:
            raise DatasetError(f"{where}: beam azimuths must differ")
        half_aperture = float(np.max(np.abs(sorted_az))) + beam_step / 2
        near, far = max(0.0, float(rg[0]) - bin_step / 2), float(rg[-1]) + bin_step / 2
        if fan is None:
            if height is None:
                height = round(far / bin_step)
            height = int(min(max(height, 2), _MAX_RENDER_HEIGHT))
            try:
                fan = FanGeometry(
                    height=height,
                    range_max=far,
                    hfov=2 * half_aperture,
                    n_beams=int(az.size),
                    range_min=min(near, far / 2),
                )
            except GeometryError as error:
                raise DatasetError(f"{where}: {error}") from None
        v, u = np.mgrid[0 : fan.height, 0 : fan.w]
        r, a = fan.pixel_to_polar(u.ravel() + 0.5, v.ravel() + 0.5)
        covered = (r >= near) & (r < far) & (np.abs(a) <= half_aperture) & fan.fan_mask.ravel()
        pixels = np.flatnonzero(covered).astype(np.intp)
        beam_position = np.clip(np.searchsorted(sorted_az, a[pixels]), 1, az.size - 1)
        closer_left = np.abs(a[pixels] - sorted_az[beam_position - 1]) <= np.abs(sorted_az[beam_position] - a[pixels])
        beam = order[np.where(closer_left, beam_position - 1, beam_position)]
        bin_position = np.clip(np.searchsorted(rg, r[pixels]), 1, rg.size - 1)
        closer_low = np.abs(r[pixels] - rg[bin_position - 1]) <= np.abs(rg[bin_position] - r[pixels])
        range_bin = np.where(closer_low, bin_position - 1, bin_position)
        samples = (range_bin * az.size + beam).astype(np.intp)
        return cls(fan=fan, pixels=pixels, samples=samples)


def _intensity_to_uint8(values: NDArray[Any]) -> NDArray[np.uint8]:
    # Integers span their type's positive range; floats are expected normalised to [0, 1].
    if values.dtype == np.uint8:
        return values
    if np.issubdtype(values.dtype, np.integer):
        top = float(np.iinfo(values.dtype).max)
        scaled = np.clip(values.astype(np.float64), 0.0, None) * (255.0 / top)
    else:
        with np.errstate(invalid="ignore"):
            scaled = np.nan_to_num(np.clip(values.astype(np.float64), 0.0, 1.0), nan=0.0) * 255.0
    result: NDArray[np.uint8] = np.rint(scaled).astype(np.uint8)
    return result


def render_fan(intensities: NDArray[Any], lookup: ProjectedFan) -> NDArray[np.uint8]:
    """Draw ``(R, B)`` sonar intensities (range-major) into ``lookup.fan`` by nearest sample.

    Integer intensities are scaled from their type's positive range to 0..255 (uint8 as is); floats are taken
    as normalised to [0, 1]. Pixels outside the beams or bins are 0.

    Returns:
        ``lookup.fan.shape`` uint8 fan image (apex bottom centre, starboard right).
    """
    image = np.zeros(lookup.fan.height * lookup.fan.w, dtype=np.uint8)
    flat = _intensity_to_uint8(np.asarray(intensities).reshape(-1))
    image[lookup.pixels] = flat[lookup.samples]
    return image.reshape(lookup.fan.shape)


def _sonar_intensities(message: Any, n_ranges: int, n_beams: int, *, where: str) -> NDArray[Any]:
    image = message.image
    code = int(image.dtype)
    if code not in _SONAR_DTYPES:
        raise DatasetError(f"{where}: unknown SonarImageData dtype {code} (known: 0..9)")
    if int(image.beam_count) != n_beams:
        raise DatasetError(f"{where}: beam_count {image.beam_count} but {n_beams} beam directions")
    dtype = np.dtype(_SONAR_DTYPES[code]).newbyteorder(">" if image.is_bigendian else "<")
    raw = np.asarray(image.data, dtype=np.uint8).reshape(-1)
    expected = n_ranges * n_beams * dtype.itemsize
    if raw.size != expected:
        raise DatasetError(
            f"{where}: image data holds {raw.size} bytes, {n_ranges} ranges x {n_beams} beams of {dtype.name} "
            f"need {expected}"
        )
    values: NDArray[Any] = raw.view(dtype).reshape(n_ranges, n_beams)
    return values.astype(dtype.newbyteorder("="))


# --- point clouds --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DecodedCloud:
    """Points of one PointCloud2, in the message's own frame convention.

    Attributes:
        points: ``(N, 3)`` float32, finite.
        intensity: ``(N,)`` float32 or ``None`` if the cloud has no ``intensity`` field.
        dropped_nonfinite: points dropped because a coordinate was NaN or infinite.
    """

    points: NDArray[np.float32]
    intensity: NDArray[np.float32] | None
    dropped_nonfinite: int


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
        A :class:`DecodedCloud` with non-finite points dropped (and counted). Coordinates are float32
        (FLOAT64 ones are rounded to float32); the frame is the message's.

    Raises:
        DatasetError: no float x, y or z field, a field outside the point, or too little data.
    """
    by_name = {str(f.name): f for f in fields}
    missing = [axis for axis in ("x", "y", "z") if axis not in by_name]
    if missing:
        present = ", ".join(by_name) or "none"
        raise DatasetError(f"{where}: PointCloud2 has no {', '.join(missing)} field (fields: {present})")
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    wanted = ["x", "y", "z"] + (["intensity"] if "intensity" in by_name else [])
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
    intensity = table["intensity"].astype(np.float32) if "intensity" in names else None
    dropped = int(finite.size - np.count_nonzero(finite))
    if dropped:
        points = points[finite]
        intensity = intensity[finite] if intensity is not None else None
    return DecodedCloud(points=np.ascontiguousarray(points), intensity=intensity, dropped_nonfinite=dropped)


# --- static transforms ---------------------------------------------------------------------------------------


def _frame(name: str) -> str:
    return name.strip().lstrip("/")


def _frame_is_frd(frame: str, convention: CloudConvention) -> bool:
    if convention == "auto":
        return frame.lower().endswith(_FRD_SUFFIX)
    return convention == "frd"


def _tf_chain(
    edges: Mapping[tuple[str, str], NDArray[np.float64]], source: str, target: str
) -> tuple[NDArray[np.float64], list[str]] | None:
    """Pose of ``target`` in ``source`` composed along static edges (either direction), with the frame path."""
    neighbours: dict[str, list[tuple[str, NDArray[np.float64]]]] = {}
    for (parent, child), pose in edges.items():
        inverse = np.eye(4)
        inverse[:3, :3] = pose[:3, :3].T
        inverse[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
        neighbours.setdefault(parent, []).append((child, pose))
        neighbours.setdefault(child, []).append((parent, inverse))
    queue: deque[tuple[str, NDArray[np.float64], list[str]]] = deque([(source, np.eye(4), [source])])
    seen = {source}
    while queue:
        frame, pose, path = queue.popleft()
        if frame == target:
            return pose, path
        for other, step in neighbours.get(frame, []):
            if other not in seen:
                seen.add(other)
                queue.append((other, pose @ step, [*path, other]))
    return None


# --- reading a bag -------------------------------------------------------------------------------------------


@dataclass
class _Streams:
    pings: list[FlsPing] = field(default_factory=list)
    clouds: list[Cloud] = field(default_factory=list)
    fls_frame: str | None = None
    cloud_frame: str | None = None
    zero_stamps: int = 0
    fan: FanGeometry | None = None
    lookups: dict[bytes, ProjectedFan] = field(default_factory=dict)
    geometry_changes: int = 0
    static_edges: dict[tuple[str, str], NDArray[np.float64]] = field(default_factory=dict)


def _stamp_ns(message: Any, bag_time_ns: int, streams: _Streams) -> int:
    stamp = message.header.stamp
    value = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    if value == 0:
        streams.zero_stamps += 1
        return int(bag_time_ns)
    return value


def _decode_projected(
    message: Any, streams: _Streams, *, fan_height: int | None, where: str
) -> tuple[NDArray[np.uint8], FanGeometry]:
    directions = np.array([[d.x, d.y, d.z] for d in message.beam_directions], dtype=np.float64).reshape(-1, 3)
    ranges = np.asarray(message.ranges, dtype=np.float64).reshape(-1)
    key = directions.tobytes() + b"|" + ranges.tobytes()
    lookup = streams.lookups.get(key)
    if lookup is None:
        azimuths = beam_azimuths(directions, where=f"{where} beam_directions")
        if streams.lookups:
            streams.geometry_changes += 1
        lookup = ProjectedFan.build(azimuths, ranges, fan=streams.fan, height=fan_height, where=where)
        streams.lookups[key] = lookup
    intensities = _sonar_intensities(message, ranges.size, directions.shape[0], where=where)
    return render_fan(intensities, lookup), lookup.fan


def _decode_fls(
    message: Any, msgtype: str, streams: _Streams, *, fan_height: int | None, where: str
) -> tuple[NDArray[np.uint8], FanGeometry | None]:
    if msgtype == PROJECTED_SONAR_TYPE:
        return _decode_projected(message, streams, fan_height=fan_height, where=where)
    if msgtype == COMPRESSED_IMAGE_TYPE:
        return decode_compressed_image(data=message.data, fmt=str(message.format), where=where), None
    image = decode_image(
        data=message.data,
        height=int(message.height),
        width=int(message.width),
        encoding=str(message.encoding),
        step=int(message.step),
        is_bigendian=bool(message.is_bigendian),
        where=where,
    )
    return image, None


def _image_fan(shape: tuple[int, int], *, range_max: float, hfov: float, where: str) -> FanGeometry:
    height, width = shape
    try:
        return FanGeometry(height=height, width=width, range_max=range_max, hfov=hfov)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from None


def _iterate(reader: AnyReader, connections: Sequence[Connection], path: Path) -> Iterator[tuple[Any, int, Any]]:
    errors = _library_errors()
    iterator = reader.messages(connections=connections)
    count = 0
    while True:
        try:
            connection, bag_time, raw = next(iterator)
        except StopIteration:
            return
        except errors as error:
            raise DatasetError(
                f"{path}: cannot read message {count + 1} ({_describe(error)}); is the bag truncated?"
            ) from None
        count += 1
        try:
            message = reader.deserialize(raw, connection.msgtype)
        except errors as error:
            raise DatasetError(
                f"{path}: cannot decode message {count} on {connection.topic} ({_describe(error)})"
            ) from None
        yield connection, int(bag_time), message


def _check_settings(
    range_max: float | None, fls_hfov: float | None, fan_height: int | None, max_gap_s: float | None
) -> None:
    if range_max is not None and not (math.isfinite(range_max) and range_max > 0):
        raise DatasetError(f"range_max must be a positive number of metres, got {range_max}")
    if fls_hfov is not None and not (math.isfinite(fls_hfov) and 0 < fls_hfov < 2 * math.pi):
        raise DatasetError(f"fls_hfov must lie in (0, 2 pi) radians, got {fls_hfov}")
    if fan_height is not None and not (2 <= fan_height <= _MAX_RENDER_HEIGHT):
        raise DatasetError(f"fan_height must lie in [2, {_MAX_RENDER_HEIGHT}] pixels, got {fan_height}")
    if max_gap_s is not None and not (math.isfinite(max_gap_s) and max_gap_s >= 0):
        raise DatasetError(f"max_gap_s must be a non-negative number of seconds, got {max_gap_s}")


def read_bag(
    path: Path | str,
    *,
    fls_topic: str | None = None,
    cloud_topic: str | None = None,
    range_max: float | None = None,
    fls_hfov: float | None = None,
    fls_mirror: bool = False,
    fan_height: int | None = None,
    cloud_convention: CloudConvention = "auto",
    max_gap_s: float | None = None,
) -> Dataset:
    """Read the FLS and 3D-sonar streams of a ROS bag into a :class:`Dataset` (module docstring).

    Args:
        path: a ROS 1 ``.bag``, a ROS 2 bag directory, or a ROS 2 ``.mcap`` / ``.db3`` file.
        fls_topic, cloud_topic: the topics to read; found automatically when the bag has exactly one candidate
            of each kind (Image / CompressedImage / ProjectedSonarImage; PointCloud2).
        range_max: display range of fan-image topics in metres (default :data:`DEFAULT_IMAGE_RANGE_MAX`, with a
            warning); ignored for ProjectedSonarImage, whose range bins fix it.
        fls_hfov: aperture of fan-image topics in radians (default :data:`DEFAULT_IMAGE_HFOV`).
        fls_mirror: flip the fan images left-right (for drivers that draw starboard on the left).
        fan_height: image height in pixels for rendered ProjectedSonarImage fans (default one pixel per bin).
        cloud_convention: ``"auto"`` (FLU unless the frame id ends in ``_frd``), ``"flu"`` or ``"frd"``.
        max_gap_s: if given, drop the messages with no partner of the other stream within this many seconds
            (see :func:`drop_unpaired`).

    Returns:
        A ``kind="bag"`` dataset: FLS images ``(H, W)`` uint8, clouds ``(N, 3)`` float32 FRD metres, stamps int64
        ns, both streams sorted. ``provenance`` holds ``bag``, ``fls_topic``, ``cloud_topic`` (with types and
        frames), ``initial_theta`` = ``{dy, psi, radius_scale, az_scale}`` and ``tf_static`` when a static
        transform links the two frames, and ``warnings`` (a list of strings; empty if none).

    Raises:
        DatasetError: a missing, foreign, truncated or damaged bag, a missing or ambiguous topic, undecodable
            messages, images of changing size, a PointCloud2 without float x, y, z; the message names the file.
    """
    source = Path(path)
    _check_settings(range_max, fls_hfov, fan_height, max_gap_s)
    if cloud_convention not in ("auto", "flu", "frd"):
        raise DatasetError(f"cloud_convention must be 'auto', 'flu' or 'frd', got {cloud_convention!r}")
    reader = _open_reader(source)
    try:
        topics = _topics(reader)
        fls = _choose_topic(topics, fls_topic, FLS_TYPES, what="FLS", option="--fls-topic", where=source)
        cloud = _choose_topic(topics, cloud_topic, (CLOUD_TYPE,), what="3D-sonar", option="--cloud-topic", where=source)
        if fls.name == cloud.name:
            raise DatasetError(f"{source}: the FLS and 3D-sonar topics are both {fls.name}")
        tf_topics = {t.name for t in topics if t.msgtype == TF_TYPE and t.name.rstrip("/").endswith("tf_static")}
        wanted = {fls.name, cloud.name} | tf_topics
        connections = [c for c in reader.connections if c.topic in wanted]
        try:
            _complete_typestore(reader, sorted({c.msgtype for c in connections}))
        except _library_errors() as error:
            raise DatasetError(f"{source}: cannot load the message types ({_describe(error)})") from None
        streams = _read_streams(
            reader,
            connections,
            source,
            fls=fls,
            cloud=cloud,
            fan_height=fan_height,
            fls_mirror=fls_mirror,
            cloud_convention=cloud_convention,
        )
    finally:
        reader.close()
    return _assemble(
        source,
        streams,
        fls=fls,
        cloud=cloud,
        range_max=range_max,
        fls_hfov=fls_hfov,
        fls_mirror=fls_mirror,
        cloud_convention=cloud_convention,
        max_gap_s=max_gap_s,
    )


def _read_streams(
    reader: AnyReader,
    connections: Sequence[Connection],
    source: Path,
    *,
    fls: BagTopic,
    cloud: BagTopic,
    fan_height: int | None,
    fls_mirror: bool,
    cloud_convention: CloudConvention,
) -> _Streams:
    streams = _Streams()
    counters = {fls.name: 0, cloud.name: 0}
    image_shapes: list[tuple[int, int]] = []
    # Compressed fans are decoded on a thread pool (cv2 releases the GIL while it decodes) and appended in
    # message order once the bag has been read.
    pending: list[tuple[int, str, Future[NDArray[np.uint8]]]] = []
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as decoder:
        _read_messages(
            reader,
            connections,
            source,
            streams,
            counters,
            image_shapes,
            pending,
            decoder,
            fls=fls,
            fan_height=fan_height,
            fls_mirror=fls_mirror,
            cloud_convention=cloud_convention,
        )
        for stamp, where, image in pending:
            _append_ping(image.result(), None, stamp, streams, image_shapes, fls_mirror, where=where)
    return streams


def _read_messages(
    reader: AnyReader,
    connections: Sequence[Connection],
    source: Path,
    streams: _Streams,
    counters: dict[str, int],
    image_shapes: list[tuple[int, int]],
    pending: list[tuple[int, str, Future[NDArray[np.uint8]]]],
    decoder: ThreadPoolExecutor,
    *,
    fls: BagTopic,
    fan_height: int | None,
    fls_mirror: bool,
    cloud_convention: CloudConvention,
) -> None:
    for connection, bag_time, message in _iterate(reader, connections, source):
        topic = connection.topic
        where = f"{source}: {topic} message {counters.get(topic, 0)}"
        try:
            if connection.msgtype == TF_TYPE:
                _add_static_transforms(message, streams)
                continue
            counters[topic] += 1
            stamp = _stamp_ns(message, bag_time, streams)
            if topic == fls.name and fls.msgtype == COMPRESSED_IMAGE_TYPE:
                streams.fls_frame = streams.fls_frame or _frame(str(message.header.frame_id))
                job = decoder.submit(_decode_compressed_message, message.data, str(message.format), where)
                pending.append((stamp, where, job))
            elif topic == fls.name:
                _add_ping(message, stamp, fls.msgtype, streams, image_shapes, fan_height, fls_mirror, where=where)
            else:
                _add_cloud(message, stamp, streams, cloud_convention, where=where)
        except AttributeError as error:
            # The bag's own definition of the type lacks a field we read (another version of the message).
            raise DatasetError(
                f"{where}: the message lacks a field fls3d reads ({error}); its definition of "
                f"{_short_type(connection.msgtype)} differs from the one fls3d knows"
            ) from None


def _decode_compressed_message(data: Any, fmt: str, where: str) -> NDArray[np.uint8]:
    return decode_compressed_image(data=data, fmt=fmt, where=where)


def _add_ping(
    message: Any,
    stamp: int,
    msgtype: str,
    streams: _Streams,
    image_shapes: list[tuple[int, int]],
    fan_height: int | None,
    fls_mirror: bool,
    *,
    where: str,
) -> None:
    streams.fls_frame = streams.fls_frame or _frame(str(message.header.frame_id))
    image, fan = _decode_fls(message, msgtype, streams, fan_height=fan_height, where=where)
    _append_ping(image, fan, stamp, streams, image_shapes, fls_mirror, where=where)


def _append_ping(
    image: NDArray[np.uint8],
    fan: FanGeometry | None,
    stamp: int,
    streams: _Streams,
    image_shapes: list[tuple[int, int]],
    fls_mirror: bool,
    *,
    where: str,
) -> None:
    if fan is not None:
        streams.fan = streams.fan or fan
    elif not image_shapes:
        image_shapes.append((int(image.shape[0]), int(image.shape[1])))
    elif image.shape != image_shapes[0]:
        first = image_shapes[0]
        raise DatasetError(
            f"{where}: image is {image.shape[1]} x {image.shape[0]} px, the first was {first[1]} x {first[0]}; "
            "one dataset holds one fan size"
        )
    if fls_mirror:
        image = np.ascontiguousarray(image[:, ::-1])
    streams.pings.append(FlsPing(stamp_ns=stamp, image=image, source=where))


def _add_cloud(message: Any, stamp: int, streams: _Streams, cloud_convention: CloudConvention, *, where: str) -> None:
    frame = _frame(str(message.header.frame_id))
    streams.cloud_frame = streams.cloud_frame or frame
    decoded = decode_pointcloud2(
        data=message.data,
        fields=message.fields,
        point_step=int(message.point_step),
        row_step=int(message.row_step),
        width=int(message.width),
        height=int(message.height),
        is_bigendian=bool(message.is_bigendian),
        where=where,
    )
    points = decoded.points
    if not _frame_is_frd(frame, cloud_convention):
        points = points * np.array([1.0, -1.0, -1.0], dtype=np.float32)
    streams.clouds.append(
        Cloud(
            stamp_ns=stamp,
            points=points,
            intensity=decoded.intensity,
            dropped_nonfinite=decoded.dropped_nonfinite,
            source=where,
        )
    )


def _add_static_transforms(message: Any, streams: _Streams) -> None:
    for item in message.transforms:
        t, q = item.transform.translation, item.transform.rotation
        try:
            rotation = quaternion_to_rotation([q.x, q.y, q.z, q.w])
        except GeometryError:
            continue  # a broken entry that does not link our frames must not stop the extraction
        pose = np.eye(4)
        pose[:3, :3] = rotation
        pose[:3, 3] = [float(t.x), float(t.y), float(t.z)]
        streams.static_edges[(_frame(str(item.header.frame_id)), _frame(str(item.child_frame_id)))] = pose


def _initial_guess(streams: _Streams, cloud_convention: CloudConvention) -> dict[str, Any]:
    fls_frame, cloud_frame = streams.fls_frame, streams.cloud_frame
    if not streams.static_edges or not fls_frame or not cloud_frame:
        return {}
    chain = _tf_chain(streams.static_edges, fls_frame, cloud_frame)
    if chain is None:
        return {}
    pose_native, path = chain
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    fls_change = np.eye(4) if fls_frame.lower().endswith(_FRD_SUFFIX) else flip
    cloud_change = np.eye(4) if _frame_is_frd(cloud_frame, cloud_convention) else flip
    pose_frd = fls_change @ pose_native @ cloud_change
    calibration, dropped = calibration_from_pose_frd(pose_frd, where=f"/tf_static {fls_frame} -> {cloud_frame}")
    return {
        "initial_theta": calibration.to_toml_table(),
        "tf_static": {
            "parent": fls_frame,
            "child": cloud_frame,
            "chain": path,
            "pose_native": pose_native.tolist(),
            "pose_frd": pose_frd.tolist(),
            "dropped_by_model": dropped,
            "note": "pose of the 3D-sonar frame in the FLS frame; theta keeps its FRD yaw (psi) and y (dy)",
        },
    }


def _assemble(
    source: Path,
    streams: _Streams,
    *,
    fls: BagTopic,
    cloud: BagTopic,
    range_max: float | None,
    fls_hfov: float | None,
    fls_mirror: bool,
    cloud_convention: CloudConvention,
    max_gap_s: float | None,
) -> Dataset:
    warnings: list[str] = []
    if not streams.pings or not streams.clouds:
        raise DatasetError(f"{source}: the bag holds {len(streams.pings)} FLS and {len(streams.clouds)} cloud messages")
    if fls.msgtype == PROJECTED_SONAR_TYPE:
        assert streams.fan is not None
        fan = streams.fan
        if range_max is not None:
            warnings.append("range_max is ignored for ProjectedSonarImage topics: their range bins fix the fan")
        if streams.geometry_changes:
            warnings.append(
                f"the sonar geometry (beams or range bins) changed {streams.geometry_changes} times; every ping is "
                f"drawn into the first ping's fan ({fan.range_max:.2f} m)"
            )
    else:
        if range_max is None:
            warnings.append(
                f"{fls.name} holds fan images without a range scale; assuming a display range of "
                f"{DEFAULT_IMAGE_RANGE_MAX:g} m (set range_max / --range-max)"
            )
        height, width = streams.pings[0].image.shape
        fan = _image_fan(
            (int(height), int(width)),
            range_max=DEFAULT_IMAGE_RANGE_MAX if range_max is None else range_max,
            hfov=DEFAULT_IMAGE_HFOV if fls_hfov is None else fls_hfov,
            where=f"{source}: {fls.name}",
        )
    if streams.zero_stamps:
        warnings.append(f"{streams.zero_stamps} messages had a zero header stamp; their bag time was used")
    dropped = sum(c.dropped_nonfinite for c in streams.clouds)
    pings = sorted(streams.pings, key=lambda ping: ping.stamp_ns)
    clouds = sorted(streams.clouds, key=lambda item: item.stamp_ns)
    provenance: dict[str, Any] = {
        "source": "rosbag",
        "bag": str(source),
        "fls_topic": {"name": fls.name, "type": _short_type(fls.msgtype), "frame_id": streams.fls_frame or ""},
        "cloud_topic": {
            "name": cloud.name,
            "type": _short_type(cloud.msgtype),
            "frame_id": streams.cloud_frame or "",
            "convention": "FRD" if _frame_is_frd(streams.cloud_frame or "", cloud_convention) else "FLU->FRD",
        },
        "fls_mirror": bool(fls_mirror),
        "nonfinite_points_dropped": int(dropped),
    }
    provenance.update(_initial_guess(streams, cloud_convention))
    if streams.static_edges and "initial_theta" not in provenance:
        warnings.append(
            f"/tf_static has no chain from {streams.fls_frame!r} to {streams.cloud_frame!r}; no initial guess"
        )
    dataset = Dataset(
        fan=fan,
        pings=pings,
        clouds=clouds,
        sonar3d=Sonar3DInfo(model=f"PointCloud2 {cloud.name}"),
        source=source,
        kind="bag",
        provenance=provenance,
    )
    if max_gap_s is not None:
        before = (len(dataset.pings), len(dataset.clouds))
        dataset = drop_unpaired(dataset, max_gap_s=max_gap_s)
        after = (len(dataset.pings), len(dataset.clouds))
        provenance["max_gap_s"] = float(max_gap_s)
        if after != before:
            warnings.append(
                f"max gap {max_gap_s:g} s dropped {before[0] - after[0]} FLS and {before[1] - after[1]} cloud "
                "messages without a partner"
            )
    provenance["warnings"] = warnings
    return dataset


def drop_unpaired(dataset: Dataset, *, max_gap_s: float) -> Dataset:
    """``dataset`` without the pings and clouds that have no message of the other stream within ``max_gap_s``.

    Pairing itself stays with :meth:`Dataset.frames`; this only trims stretches where one sensor recorded
    alone, keeping every ping near some cloud (so a later time-offset search still has neighbours).

    Raises:
        DatasetError: ``max_gap_s`` negative or not finite, or nothing left.
    """
    if not (math.isfinite(max_gap_s) and max_gap_s >= 0):
        raise DatasetError(f"max_gap_s must be a non-negative number of seconds, got {max_gap_s}")
    fls_stamps, cloud_stamps = dataset.fls_stamps_ns, dataset.cloud_stamps_ns
    kept_clouds, _, _ = pair_by_timestamp(fls_stamps, cloud_stamps, max_gap_s=max_gap_s)
    kept_pings, _, _ = pair_by_timestamp(cloud_stamps, fls_stamps, max_gap_s=max_gap_s)
    if kept_clouds.size == 0:
        where = dataset.source if dataset.source is not None else "dataset"
        raise DatasetError(f"{where}: no cloud has an FLS ping within {max_gap_s} s")
    return Dataset(
        fan=dataset.fan,
        pings=[dataset.pings[int(i)] for i in kept_pings],
        clouds=[dataset.clouds[int(i)] for i in kept_clouds],
        sonar3d=dataset.sonar3d,
        truth=dataset.truth,
        corner_labels=[],
        source=dataset.source,
        kind=dataset.kind,
        provenance=dataset.provenance,
    )
