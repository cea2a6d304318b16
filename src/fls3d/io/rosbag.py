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

import math
import os
import struct
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, Dataset, FlsPing, Sonar3DInfo, pair_by_timestamp
from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io.errors import DatasetError
from fls3d.io.export import calibration_from_pose_frd, quaternion_to_rotation
from fls3d.io.ros.images import (
    MAX_RENDER_HEIGHT,
    ProjectedFan,
    beam_azimuths,
    decode_compressed_image,
    decode_image,
    render_fan,
    sonar_intensities,
)
from fls3d.io.ros.messages import (
    CLOUD_TYPE,
    COMPRESSED_IMAGE_TYPE,
    FLS_TYPES,
    IMAGE_TYPE,
    MARINE_ACOUSTIC_MSGS,
    PROJECTED_SONAR_TYPE,
    TF_TYPE,
    complete_typestore,
    default_typestore,
    make_typestore,
)
from fls3d.io.ros.pointcloud import DecodedCloud, decode_pointcloud2

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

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

_FRD_SUFFIX: Final = "_frd"

_REPAIR_HINTS: Final[Mapping[str, str]] = {
    ".bag": " A recording cut short can be re-indexed with `rosbag reindex`.",
    ".mcap": " A recording cut short can be salvaged with `mcap recover`.",
}

DEFAULT_IMAGE_RANGE_MAX: Final = 6.0
"""Display range (metres) assumed for fan images when ``range_max`` is not given: the paper's 6 m."""

DEFAULT_IMAGE_HFOV: Final = math.radians(130.0)
"""Aperture (radians) assumed for fan images when ``fls_hfov`` is not given: the Oculus M750d's 130 deg."""

CloudConvention = Literal["auto", "flu", "frd"]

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
        reader = AnyReader([path], default_typestore=default_typestore(path.suffix.lower() == ".bag"))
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
    intensities = sonar_intensities(message, ranges.size, directions.shape[0], where=where)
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
    if fan_height is not None and not (2 <= fan_height <= MAX_RENDER_HEIGHT):
        raise DatasetError(f"fan_height must lie in [2, {MAX_RENDER_HEIGHT}] pixels, got {fan_height}")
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
            complete_typestore(reader, sorted({c.msgtype for c in connections}))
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
