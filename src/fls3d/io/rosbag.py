"""ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 and mcap) to an in-memory :class:`Dataset`, through ``rosbags``.

No ROS installation is needed. What is read:

* FLS: every message type of the decoder table :data:`fls3d.io.ros.decoders.FLS_DECODERS`:
  ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` holding fan images (ARCHITECTURE.md layout: apex
  bottom centre, starboard right; ``fls_mirror`` flips a fan drawn the other way round), or
  ``marine_acoustic_msgs/ProjectedSonarImage`` and its former name ``acoustic_msgs/ProjectedSonarImage`` (beams x
  range bins, any of the message's versions), rendered here to a fan (:func:`render_fan`).
  A fan image carries no range scale, so for image topics the display range is ``range_max`` (default
  :data:`DEFAULT_IMAGE_RANGE_MAX` with a warning in ``provenance["warnings"]``) and the aperture ``fls_hfov``
  (default the Oculus M750d's 130 deg).
* 3D sonar: ``sensor_msgs/PointCloud2`` with float ``x, y, z`` fields (FLOAT32 or FLOAT64, any offsets and
  point_step, row padding, organised clouds with NaN, either endianness) and an optional ``intensity``.
* ``/tf_static``: the transform between the two sensors' frames (the ``frame_id`` of their messages), possibly
  through a chain of static transforms, becomes the initial guess of theta.

Frames. ROS sensor frames are REP-103 FLU (x forward, y left, z up); fls3d's are FRD (x forward, y starboard,
z down). Cloud points are read as FRD when the driver is known to publish FRD (:func:`cloud_convention_for`:
Water Linked's drivers publish the sonar's FRD xyz unchanged under ``sonar_frame`` / ``sonar_link`` and on
``/sonar_point_cloud``; a frame id ending in ``_frd``), else converted from FLU with ``diag(1, -1, -1)``;
``cloud_convention="flu"|"frd"`` overrides, and ``provenance["cloud_convention"]`` says which and why. A static
transform ``T`` (pose of the cloud frame in the FLS frame, in the frames' own conventions) becomes
``T_frd = C_fls T C_cloud^-1``, ``C`` the frame's FRD-from-native rotation: for a ProjectedSonarImage frame read
from its beam directions (the APL driver: z forward, x down, y port), else ``diag(1, -1, -1)`` for FLU and the
identity for FRD; theta's ``psi`` is its yaw about FRD z and ``d_y`` its FRD y translation (scales 1).

Stamps are the message header stamps in int64 ns (the bag's receive time when a header stamp is zero, with a
warning); each stream is sorted by stamp.
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, Dataset, FlsPing, Sonar3DInfo, pair_by_timestamp
from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io._checks import check_cloud_units, check_clouds_not_all_empty
from fls3d.io.errors import DatasetError
from fls3d.io.export import calibration_from_pose_frd, quaternion_to_rotation
from fls3d.io.ros.decoders import FLS_DECODERS, FlsDecodeState, decoder_definitions, fls_types
from fls3d.io.ros.images import (
    MAX_RENDER_HEIGHT,
    SONAR_LAYOUTS,
    ProjectedFan,
    SonarLayout,
    beam_azimuths,
    decode_compressed_image,
    decode_image,
    render_fan,
)
from fls3d.io.ros.intensity import INTENSITY_SCALINGS, IntensityScaling
from fls3d.io.ros.messages import (
    ACOUSTIC_MSGS,
    CLOUD_TYPE,
    COMPRESSED_IMAGE_TYPE,
    IMAGE_TYPE,
    LEGACY_PROJECTED_SONAR_TYPE,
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
    "ACOUSTIC_MSGS",
    "CLOUD_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "DEFAULT_IMAGE_HFOV",
    "DEFAULT_IMAGE_RANGE_MAX",
    "FRD_CLOUD_FRAMES",
    "FRD_CLOUD_TOPICS",
    "IMAGE_TYPE",
    "LEGACY_PROJECTED_SONAR_TYPE",
    "MARINE_ACOUSTIC_MSGS",
    "PROJECTED_SONAR_TYPE",
    "TF_TYPE",
    "BagEvent",
    "BagReadOptions",
    "BagReader",
    "BagTopic",
    "CloudConvention",
    "DecodedCloud",
    "ProjectedFan",
    "beam_azimuths",
    "cloud_convention_for",
    "decode_compressed_image",
    "decode_image",
    "decode_pointcloud2",
    "drop_unpaired",
    "flip_cloud_convention",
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

FRD_CLOUD_FRAMES: Final[Mapping[str, str]] = {
    "sonar_frame": "the frame of Water Linked's Sonar-3D-15-ROS-driver, which publishes the sonar's FRD xyz",
    "sonar_link": "the frame of Water Linked's waterlinked_sonar_3d15 driver and the community 3D-15 driver, "
    "which publish the sonar's FRD xyz",
}
"""PointCloud2 frame ids of drivers known to publish FRD points (the Water Linked 3D-15's own xyz, unchanged)."""

FRD_CLOUD_TOPICS: Final[Mapping[str, str]] = {
    "/sonar_point_cloud": "the topic of Water Linked's Sonar-3D-15-ROS-driver, which publishes the sonar's FRD xyz",
}
"""PointCloud2 topics of drivers known to publish FRD points."""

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
        # a ROS 2 bag directory takes the hint of the storage files it holds
        suffixes = {child.suffix.lower() for child in path.iterdir()} if path.is_dir() else {path.suffix.lower()}
        hint = next((_REPAIR_HINTS[suffix] for suffix in sorted(suffixes) if suffix in _REPAIR_HINTS), "")
        raise DatasetError(
            f"{path}: cannot open the bag ({_describe(error)}); is it truncated or damaged?{hint}"
        ) from error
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


_BAG_CLOUD_RANGE_M = 100.0
"""Range assumed by the units check of bag clouds (:func:`~fls3d.io._checks.check_cloud_units` trips at 10 x)."""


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
        if match[0].count == 0:
            raise DatasetError(f"{where}: the {what} topic {match[0].name} holds no message")
        return match[0]
    candidates = [t for t in topics if t.msgtype in accepted and t.count > 0]
    if len(candidates) == 1:
        return candidates[0]
    silent = [t for t in topics if t.msgtype in accepted and t.count == 0]
    if not candidates and silent:
        # the topic was recorded but its driver never published: say so, not "no topic"
        raise DatasetError(
            f"{where}: the {what} topic{'s' if len(silent) > 1 else ''} {', '.join(t.name for t in silent)} "
            f"({_short_type(silent[0].msgtype)}) hold{'' if len(silent) > 1 else 's'} no message; topics: "
            f"{_topic_list(topics)}"
        )
    if not candidates:
        raise DatasetError(f"{where}: no {what} topic ({accepted_text}) in the bag; topics: {_topic_list(topics)}")
    raise DatasetError(
        f"{where}: {len(candidates)} candidate {what} topics: {_topic_list(candidates)}; choose one with {option}"
    )


# --- static transforms ---------------------------------------------------------------------------------------


def _frame(name: str) -> str:
    return name.strip().lstrip("/")


def cloud_convention_for(
    frame: str, topic: str = "", *, requested: CloudConvention = "auto"
) -> tuple[Literal["FRD", "FLU"], str]:
    """The convention of a PointCloud2 and why: ``("FRD" | "FLU", reason)``.

    ``requested`` ``"frd"`` / ``"flu"`` (the ``--cloud-frame`` flag) wins. Otherwise a frame id of
    :data:`FRD_CLOUD_FRAMES`, a topic of :data:`FRD_CLOUD_TOPICS` or a frame id ending in ``_frd`` is FRD, and
    every other frame FLU by REP-103.
    """
    if requested == "frd":
        return "FRD", "--cloud-frame frd given"
    if requested == "flu":
        return "FLU", "--cloud-frame flu given"
    name = _frame(frame).lower()
    if name in FRD_CLOUD_FRAMES:
        return "FRD", f"frame id {name!r} is {FRD_CLOUD_FRAMES[name]}"
    key = "/" + topic.strip().lstrip("/")
    if key in FRD_CLOUD_TOPICS:
        return "FRD", f"topic {key} is {FRD_CLOUD_TOPICS[key]}"
    if name.endswith(_FRD_SUFFIX):
        return "FRD", f"frame id {name!r} ends in {_FRD_SUFFIX}"
    return "FLU", f"frame id {name!r} is not a known FRD driver's, so REP-103 FLU (override with --cloud-frame frd)"


def _frame_is_frd(frame: str, convention: CloudConvention, topic: str = "") -> bool:
    return cloud_convention_for(frame, topic, requested=convention)[0] == "FRD"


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


@dataclass(frozen=True)
class BagReadOptions:
    """How :class:`BagReader` reads a bag (see :func:`read_bag` for each option)."""

    fls_topic: str | None = None
    cloud_topic: str | None = None
    range_max: float | None = None
    fls_hfov: float | None = None
    fls_mirror: bool = False
    fan_height: int | None = None
    cloud_convention: CloudConvention = "auto"
    max_gap_s: float | None = None
    fls_layout: SonarLayout = "range-major"
    intensity_scaling: IntensityScaling = "auto"
    read_fls: bool = True
    read_cloud: bool = True

    def check(self) -> None:
        """Raise :class:`DatasetError` naming the first invalid option."""
        if not (self.read_fls or self.read_cloud):
            raise DatasetError("a bag read needs at least one of its FLS and cloud streams")
        if self.range_max is not None and not (math.isfinite(self.range_max) and self.range_max > 0):
            raise DatasetError(f"range_max must be a positive number of metres, got {self.range_max}")
        if self.fls_hfov is not None and not (math.isfinite(self.fls_hfov) and 0 < self.fls_hfov < 2 * math.pi):
            raise DatasetError(f"fls_hfov must lie in (0, 2 pi) radians, got {self.fls_hfov}")
        if self.fan_height is not None and not (2 <= self.fan_height <= MAX_RENDER_HEIGHT):
            raise DatasetError(f"fan_height must lie in [2, {MAX_RENDER_HEIGHT}] pixels, got {self.fan_height}")
        if self.max_gap_s is not None and not (math.isfinite(self.max_gap_s) and self.max_gap_s >= 0):
            raise DatasetError(f"max_gap_s must be a non-negative number of seconds, got {self.max_gap_s}")
        if self.cloud_convention not in ("auto", "flu", "frd"):
            raise DatasetError(f"cloud_convention must be 'auto', 'flu' or 'frd', got {self.cloud_convention!r}")
        if self.fls_layout not in SONAR_LAYOUTS:
            raise DatasetError(f"fls_layout must be one of {', '.join(SONAR_LAYOUTS)}, got {self.fls_layout!r}")
        if self.intensity_scaling not in INTENSITY_SCALINGS:
            raise DatasetError(
                f"intensity_scaling must be one of {', '.join(INTENSITY_SCALINGS)}, got {self.intensity_scaling!r}"
            )


@dataclass(frozen=True)
class BagEvent:
    """One decoded message of :meth:`BagReader.events`: an FLS ping or a cloud (exactly one is set)."""

    ping: FlsPing | None = None
    cloud: Cloud | None = None


def _image_fan(shape: tuple[int, int], *, range_max: float, hfov: float, where: str) -> FanGeometry:
    height, width = shape
    try:
        return FanGeometry(height=height, width=width, range_max=range_max, hfov=hfov)
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error


class BagReader:
    """Reads the FLS and 3D-sonar streams of one bag, holding what the reading needs between messages.

    ``read()`` returns the whole :class:`Dataset`; ``events()`` yields the decoded messages one by one in bag
    order (for writing as it reads, in bounded memory) and ``dataset_header()`` gives, once the events are
    exhausted, the fan, sensor info and provenance of the stream (a dataset without pings and clouds).
    """

    def __init__(self, path: Path | str, options: BagReadOptions | None = None) -> None:
        self.source = Path(path)
        self.options = options or BagReadOptions()
        self.options.check()
        self.decode_state = FlsDecodeState(
            fan_height=self.options.fan_height, layout=self.options.fls_layout, scaling=self.options.intensity_scaling
        )
        self.fls: BagTopic | None = None
        self.cloud: BagTopic | None = None
        self.fls_frame: str | None = None
        self.cloud_frame: str | None = None
        self.zero_stamps = 0
        self.repeated_stamps: dict[str, int] = {}
        self._stamps_seen: dict[str, set[int]] = {}
        self.static_edges: dict[tuple[str, str], NDArray[np.float64]] = {}
        self.image_shape: tuple[int, int] | None = None
        self.n_pings = 0
        self.n_clouds = 0
        self.nonfinite_dropped = 0
        self.zero_dropped = 0
        self.intensity_skipped: dict[str, int] = {}

    # -- the whole bag ------------------------------------------------------------------------------------------

    def read(self) -> Dataset:
        """Every ping and cloud of the bag as a ``kind="bag"`` :class:`Dataset` (see :func:`read_bag`)."""
        pings: list[FlsPing] = []
        clouds: list[Cloud] = []
        for event in self.events():
            if event.ping is not None:
                pings.append(event.ping)
            elif event.cloud is not None:
                clouds.append(event.cloud)
        header = self.dataset_header()
        dataset = Dataset(
            fan=header.fan,
            pings=sorted(pings, key=lambda ping: ping.stamp_ns),
            clouds=sorted(clouds, key=lambda item: item.stamp_ns),
            sonar3d=header.sonar3d,
            source=self.source,
            kind="bag",
            provenance=header.provenance,
        )
        check_clouds_not_all_empty(dataset.clouds, where=f"{self.source}: {self.cloud.name if self.cloud else ''}")
        warnings: list[str] = header.provenance["warnings"]
        max_gap_s = self.options.max_gap_s
        if max_gap_s is not None:
            before = (len(dataset.pings), len(dataset.clouds))
            dataset = drop_unpaired(dataset, max_gap_s=max_gap_s)
            after = (len(dataset.pings), len(dataset.clouds))
            header.provenance["max_gap_s"] = float(max_gap_s)
            if after != before:
                warnings.append(
                    f"max gap {max_gap_s:g} s dropped {before[0] - after[0]} FLS and {before[1] - after[1]} cloud "
                    "messages without a partner"
                )
        return dataset

    # -- streaming ----------------------------------------------------------------------------------------------

    def events(self) -> Iterator[BagEvent]:
        """The bag's FLS pings and clouds, decoded, in bag order (threaded decoders keep the order)."""
        reader = _open_reader(self.source)
        try:
            topics = _topics(reader)
            if self.options.read_fls:
                self.fls = _choose_topic(
                    topics, self.options.fls_topic, fls_types(), what="FLS", option="--fls-topic", where=self.source
                )
            if self.options.read_cloud:
                self.cloud = _choose_topic(
                    topics,
                    self.options.cloud_topic,
                    (CLOUD_TYPE,),
                    what="3D-sonar",
                    option="--cloud-topic",
                    where=self.source,
                )
            if self.fls is not None and self.cloud is not None and self.fls.name == self.cloud.name:
                raise DatasetError(f"{self.source}: the FLS and 3D-sonar topics are both {self.fls.name}")
            tf_topics = {t.name for t in topics if t.msgtype == TF_TYPE and t.name.rstrip("/").endswith("tf_static")}
            wanted = {topic.name for topic in (self.fls, self.cloud) if topic is not None} | tf_topics
            connections = [c for c in reader.connections if c.topic in wanted]
            try:
                complete_typestore(reader, sorted({c.msgtype for c in connections}), decoder_definitions())
            except _library_errors() as error:
                raise DatasetError(f"{self.source}: cannot load the message types ({_describe(error)})") from error
            yield from self._decoded(reader, connections)
        finally:
            reader.close()

    def _decoded(self, reader: AnyReader, connections: Sequence[Connection]) -> Iterator[BagEvent]:
        fls_name = self.fls.name if self.fls is not None else None
        decoder = FLS_DECODERS[self.fls.msgtype] if self.fls is not None else None
        window = max(2, 2 * (os.cpu_count() or 1))
        pending: deque[tuple[int, str, Future[Any] | None, Any]] = deque()
        counters: dict[str, int] = {}
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            for connection, bag_time, message in _iterate(reader, connections, self.source):
                topic = connection.topic
                index = counters.get(topic, 0)
                where = f"{self.source}: {topic} message {index}"
                try:
                    if connection.msgtype == TF_TYPE:
                        self._add_static_transforms(message)
                        continue
                    counters[topic] = index + 1
                    stamp = self._stamp_ns(message, bag_time)
                    seen = self._stamps_seen.setdefault(topic, set())
                    if stamp in seen:
                        # a republished or re-stamped message: a stream holds one message per stamp
                        self.repeated_stamps[topic] = self.repeated_stamps.get(topic, 0) + 1
                        continue
                    seen.add(stamp)
                    if topic == fls_name and decoder is not None:
                        self.fls_frame = self.fls_frame or _frame(str(message.header.frame_id))
                        if decoder.threaded:
                            job = pool.submit(decoder.decode, message, self.decode_state, where)
                            pending.append((stamp, where, job, None))
                        else:
                            pending.append((stamp, where, None, decoder.decode(message, self.decode_state, where)))
                    else:
                        pending.append((stamp, where, None, self._cloud(message, stamp, where=where)))
                except AttributeError as error:
                    # The bag's own definition of the type lacks a field we read (another version of the message).
                    raise DatasetError(
                        f"{where}: the message lacks a field fls3d reads ({error}); its definition of "
                        f"{_short_type(connection.msgtype)} differs from the one fls3d knows"
                    ) from error
                while len(pending) > window or (pending and pending[0][2] is None):
                    yield self._finish(pending.popleft())
            while pending:
                yield self._finish(pending.popleft())

    def _finish(self, item: tuple[int, str, Future[Any] | None, Any]) -> BagEvent:
        stamp, where, job, value = item
        if isinstance(value, Cloud):
            return BagEvent(cloud=value)
        decoded = job.result() if job is not None else value
        image = decoded.image
        if decoded.fan is None:
            shape = (int(image.shape[0]), int(image.shape[1]))
            if self.image_shape is None:
                self.image_shape = shape
            elif shape != self.image_shape:
                first = self.image_shape
                raise DatasetError(
                    f"{where}: image is {shape[1]} x {shape[0]} px, the first was {first[1]} x {first[0]}; "
                    "one dataset holds one fan size"
                )
        if self.options.fls_mirror:
            image = np.ascontiguousarray(image[:, ::-1])
        self.n_pings += 1
        return BagEvent(ping=FlsPing(stamp_ns=stamp, image=image, source=where))

    def _stamp_ns(self, message: Any, bag_time_ns: int) -> int:
        stamp = message.header.stamp
        value = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if value == 0:
            self.zero_stamps += 1
            return int(bag_time_ns)
        return value

    def _cloud(self, message: Any, stamp: int, *, where: str) -> Cloud:
        assert self.cloud is not None
        frame = _frame(str(message.header.frame_id))
        self.cloud_frame = self.cloud_frame or frame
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
        if not _frame_is_frd(frame, self.options.cloud_convention, self.cloud.name):
            points = points * np.array([1.0, -1.0, -1.0], dtype=np.float32)
        self.nonfinite_dropped += decoded.dropped_nonfinite
        self.zero_dropped += decoded.dropped_zero
        if decoded.intensity_skipped:
            self.intensity_skipped[decoded.intensity_skipped] = (
                self.intensity_skipped.get(decoded.intensity_skipped, 0) + 1
            )
        self.n_clouds += 1
        cloud = Cloud(
            stamp_ns=stamp,
            points=points,
            intensity=decoded.intensity,
            dropped_nonfinite=decoded.dropped_nonfinite,
            source=where,
        )
        # a bag does not say which 3D sonar it holds: 1 km (any 3D imaging sonar's reach) still trips on millimetres
        check_cloud_units(cloud, range_max=_BAG_CLOUD_RANGE_M, where=where, reach="the reach of any 3D imaging sonar")
        return cloud

    def _add_static_transforms(self, message: Any) -> None:
        for item in message.transforms:
            t, q = item.transform.translation, item.transform.rotation
            try:
                rotation = quaternion_to_rotation([q.x, q.y, q.z, q.w])
            except GeometryError:
                continue  # a broken entry that does not link our frames must not stop the extraction
            pose = np.eye(4)
            pose[:3, :3] = rotation
            pose[:3, 3] = [float(t.x), float(t.y), float(t.z)]
            self.static_edges[(_frame(str(item.header.frame_id)), _frame(str(item.child_frame_id)))] = pose

    # -- after the events ---------------------------------------------------------------------------------------

    def _fls_axes(self) -> tuple[NDArray[np.float64], str]:
        if self.decode_state.frame_axes is not None:
            return self.decode_state.frame_axes, "from the beam directions"
        frame = (self.fls_frame or "").lower()
        if frame.endswith(_FRD_SUFFIX):
            return np.eye(3), "FRD (frame id ends in _frd)"
        return np.diag([1.0, -1.0, -1.0]), "REP-103 FLU"

    def _initial_guess(self) -> dict[str, Any]:
        fls_frame, cloud_frame = self.fls_frame, self.cloud_frame
        if not self.static_edges or not fls_frame or not cloud_frame:
            return {}
        chain = _tf_chain(self.static_edges, fls_frame, cloud_frame)
        if chain is None:
            return {}
        pose_native, path = chain
        fls_axes, fls_reason = self._fls_axes()
        fls_change = np.eye(4)
        fls_change[:3, :3] = fls_axes
        cloud_change = np.eye(4)
        assert self.cloud is not None
        if not _frame_is_frd(cloud_frame, self.options.cloud_convention, self.cloud.name):
            cloud_change = np.diag([1.0, -1.0, -1.0, 1.0])
        pose_frd = fls_change @ pose_native @ np.linalg.inv(cloud_change)
        calibration, dropped = calibration_from_pose_frd(pose_frd, where=f"/tf_static {fls_frame} -> {cloud_frame}")
        return {
            "initial_theta": calibration.to_toml_table(),
            "tf_static": {
                "parent": fls_frame,
                "child": cloud_frame,
                "chain": path,
                "pose_native": pose_native.tolist(),
                "pose_frd": pose_frd.tolist(),
                "fls_axes": fls_axes.tolist(),
                "fls_axes_from": fls_reason,
                "dropped_by_model": dropped,
                "note": "pose of the 3D-sonar frame in the FLS frame; theta keeps its FRD yaw (psi) and y (dy)",
            },
        }

    def dataset_header(self) -> Dataset:
        """Fan, sensor info and provenance of the streams read so far (no pings or clouds in it).

        Raises:
            DatasetError: the bag held no FLS ping or no cloud.
        """
        fls, cloud, options = self.fls, self.cloud, self.options
        missing_fls = options.read_fls and (fls is None or not self.n_pings)
        missing_cloud = options.read_cloud and (cloud is None or not self.n_clouds)
        if missing_fls or missing_cloud:
            raise DatasetError(f"{self.source}: the bag holds {self.n_pings} FLS and {self.n_clouds} cloud messages")
        warnings: list[str] = []
        fan = FanGeometry()
        if fls is None:
            pass
        elif FLS_DECODERS[fls.msgtype].carries_fan:
            assert self.decode_state.fan is not None
            fan = self.decode_state.fan
            if options.range_max is not None:
                warnings.append("range_max is ignored for ProjectedSonarImage topics: their range bins fix the fan")
            if self.decode_state.geometry_changes:
                warnings.append(
                    f"the sonar geometry (beams or range bins) changed {self.decode_state.geometry_changes} times; "
                    f"every ping is drawn into the first ping's fan ({fan.range_max:.2f} m)"
                )
        else:
            if options.range_max is None:
                warnings.append(
                    f"{fls.name} holds fan images without a range scale; assuming a display range of "
                    f"{DEFAULT_IMAGE_RANGE_MAX:g} m (set range_max / --range-max)"
                )
            assert self.image_shape is not None
            fan = _image_fan(
                self.image_shape,
                range_max=DEFAULT_IMAGE_RANGE_MAX if options.range_max is None else options.range_max,
                hfov=DEFAULT_IMAGE_HFOV if options.fls_hfov is None else options.fls_hfov,
                where=f"{self.source}: {fls.name}",
            )
        if self.zero_stamps:
            warnings.append(f"{self.zero_stamps} messages had a zero header stamp; their bag time was used")
        for topic, count in sorted(self.repeated_stamps.items()):
            warnings.append(f"{topic}: {count} messages repeated an earlier header stamp of the topic; dropped")
        provenance: dict[str, Any] = {"source": "rosbag", "bag": str(self.source)}
        if fls is not None:
            provenance["fls_topic"] = {
                "name": fls.name,
                "type": _short_type(fls.msgtype),
                "frame_id": self.fls_frame or "",
            }
            provenance.update(
                {
                    "fls_mirror": bool(options.fls_mirror),
                    "fls_layout": options.fls_layout,
                    "intensity_scaling": options.intensity_scaling,
                }
            )
        if cloud is not None:
            for reason, count in sorted(self.intensity_skipped.items()):
                warnings.append(f"{cloud.name}: {reason} in {count} clouds; intensity skipped, points kept")
            convention, reason = cloud_convention_for(
                self.cloud_frame or "", cloud.name, requested=options.cloud_convention
            )
            provenance["cloud_topic"] = {
                "name": cloud.name,
                "type": _short_type(cloud.msgtype),
                "frame_id": self.cloud_frame or "",
                "convention": "FRD" if convention == "FRD" else "FLU->FRD",
            }
            provenance["cloud_convention"] = {
                "frame": convention,
                "reason": reason,
                "other": "--cloud-frame " + ("flu" if convention == "FRD" else "frd"),
            }
            provenance["nonfinite_points_dropped"] = int(self.nonfinite_dropped)
            provenance["zero_points_dropped"] = int(self.zero_dropped)
        if fls is not None and cloud is not None:
            provenance.update(self._initial_guess())
        if self.static_edges and "initial_theta" not in provenance:
            warnings.append(
                f"/tf_static has no chain from {self.fls_frame!r} to {self.cloud_frame!r}; no initial guess"
            )
        provenance["warnings"] = warnings
        return Dataset(
            fan=fan,
            pings=[],
            clouds=[],
            sonar3d=Sonar3DInfo(model=f"PointCloud2 {cloud.name}") if cloud is not None else Sonar3DInfo(),
            source=self.source,
            kind="bag",
            provenance=provenance,
        )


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
            ) from error
        count += 1
        try:
            message = reader.deserialize(raw, connection.msgtype)
        except errors as error:
            raise DatasetError(
                f"{path}: cannot decode message {count} on {connection.topic} ({_describe(error)})"
            ) from error
        yield connection, int(bag_time), message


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
    fls_layout: SonarLayout = "range-major",
    intensity_scaling: IntensityScaling = "auto",
) -> Dataset:
    """Read the FLS and 3D-sonar streams of a ROS bag into a :class:`Dataset` (module docstring).

    Args:
        path: a ROS 1 ``.bag``, a ROS 2 bag directory, or a ROS 2 ``.mcap`` / ``.db3`` file.
        fls_topic, cloud_topic: the topics to read; found automatically when the bag has exactly one candidate
            of each kind (a type of the FLS decoder table; PointCloud2).
        range_max: display range of fan-image topics in metres (default :data:`DEFAULT_IMAGE_RANGE_MAX`, with a
            warning); ignored for ProjectedSonarImage, whose range bins fix it.
        fls_hfov: aperture of fan-image topics in radians (default :data:`DEFAULT_IMAGE_HFOV`).
        fls_mirror: flip the fan images left-right (for drivers that draw starboard on the left).
        fan_height: image height in pixels for rendered ProjectedSonarImage fans (default one pixel per bin).
        cloud_convention: ``"auto"`` (:func:`cloud_convention_for`), ``"flu"`` or ``"frd"``.
        max_gap_s: if given, drop the messages with no partner of the other stream within this many seconds
            (see :func:`drop_unpaired`).
        fls_layout: order of ProjectedSonarImage samples: ``range-major`` (``data[range][beam]``, what every
            reference implementation writes) or ``beam-major``.
        intensity_scaling: ``auto`` (default), ``linear``, ``percentile`` or ``log``
            (:mod:`fls3d.io.ros.intensity`).

    Returns:
        A ``kind="bag"`` dataset: FLS images ``(H, W)`` uint8, clouds ``(N, 3)`` float32 FRD metres (points at
        ``(0, 0, 0)`` and non-finite ones dropped and counted), stamps int64 ns, both streams sorted.
        ``provenance`` holds ``bag``, ``fls_topic``, ``cloud_topic`` (with types and frames),
        ``cloud_convention`` (``frame``, ``reason``, ``other``: the flag that reads the other convention),
        ``initial_theta`` = ``{dy, psi, radius_scale, az_scale}`` and ``tf_static`` when a static transform links
        the two frames, and ``warnings`` (a list of strings; empty if none).

    Raises:
        DatasetError: a missing, foreign, truncated or damaged bag, a missing or ambiguous topic, undecodable
            messages, images of changing size, a PointCloud2 without float x, y, z; the message names the file.
    """
    options = BagReadOptions(
        fls_topic=fls_topic,
        cloud_topic=cloud_topic,
        range_max=range_max,
        fls_hfov=fls_hfov,
        fls_mirror=fls_mirror,
        fan_height=fan_height,
        cloud_convention=cloud_convention,
        max_gap_s=max_gap_s,
        fls_layout=fls_layout,
        intensity_scaling=intensity_scaling,
    )
    return BagReader(path, options).read()


def flip_cloud_convention(dataset: Dataset) -> Dataset:
    """``dataset`` with every cloud read in the other convention (FRD <-> FLU: ``y, z`` negated).

    ``provenance["cloud_convention"]`` is updated (``frame`` swapped, the reason saying so), so a caller that
    checks the other convention (``calibrate``'s coarse stage) can report which one it kept.
    """
    flip = np.array([1.0, -1.0, -1.0], dtype=np.float32)
    clouds = [dataclasses.replace(cloud, points=cloud.points * flip) for cloud in dataset.clouds]
    provenance = dict(dataset.provenance)
    current = provenance.get("cloud_convention", {})
    frame = current.get("frame", "FRD") if isinstance(current, dict) else "FRD"
    other = "FLU" if frame == "FRD" else "FRD"
    provenance["cloud_convention"] = {
        "frame": other,
        "reason": f"flipped from {frame}",
        "other": "--cloud-frame " + ("flu" if other == "FRD" else "frd"),
    }
    return dataclasses.replace(dataset, clouds=clouds, provenance=provenance)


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
