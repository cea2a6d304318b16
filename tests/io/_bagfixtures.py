"""Small ROS bags written with rosbags' writers from synthetic frames, for the rosbag tests and the benchmark.

Each bag holds an FLS topic (``/fls``: Image mono8, CompressedImage PNG or ProjectedSonarImage), a PointCloud2
topic (``/sonar3d/points``) in FLU (the ROS convention) and optionally ``/tf_static``. :class:`BagContent` keeps
what was written, in fls3d's conventions (FRD clouds, fan images), so a test can compare the extraction with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.io.rosbag import (
    CLOUD_TYPE,
    COMPRESSED_IMAGE_TYPE,
    IMAGE_TYPE,
    PROJECTED_SONAR_TYPE,
    TF_TYPE,
    make_typestore,
)

BagKind = Literal["ros1", "sqlite3", "mcap"]
FlsKind = Literal["image", "compressed", "projected"]
CloudLayout = Literal["xyzi32", "xyz64_be_padded", "organised_nan"]

START_NS = 1_700_000_000_000_000_000
FLS_PERIOD_NS = 100_000_000
CLOUD_PERIOD_NS = 200_000_000
FLS_TOPIC = "/fls"
CLOUD_TOPIC = "/sonar3d/points"
FLS_FRAME = "fls_link"
CLOUD_FRAME = "sonar3d_link"
FLU_FROM_FRD = np.array([1.0, -1.0, -1.0], dtype=np.float32)


@dataclass
class BagContent:
    """What a fixture bag holds, in fls3d's conventions."""

    path: Path
    fls_stamps: list[int] = field(default_factory=list)
    images: list[NDArray[np.uint8]] = field(default_factory=list)
    intensities: list[NDArray[np.uint8]] = field(default_factory=list)
    cloud_stamps: list[int] = field(default_factory=list)
    clouds_frd: list[NDArray[np.float32]] = field(default_factory=list)
    intensity: list[NDArray[np.float32] | None] = field(default_factory=list)
    dropped: list[int] = field(default_factory=list)
    azimuths: NDArray[np.float64] | None = None
    ranges: NDArray[np.float64] | None = None


def fan_image(rng: np.random.Generator, fan: FanGeometry) -> NDArray[np.uint8]:
    image = rng.integers(1, 256, size=fan.shape, dtype=np.uint8)
    image[~fan.fan_mask] = 0
    return image


def _header(store: Any, stamp_ns: int, frame: str, ros1: bool) -> Any:
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    if ros1:
        return types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def image_message(store: Any, header: Any, image: NDArray[np.uint8]) -> Any:
    height, width = image.shape
    return store.types[IMAGE_TYPE](
        header=header,
        height=height,
        width=width,
        encoding="mono8",
        is_bigendian=0,
        step=width,
        data=np.ascontiguousarray(image).reshape(-1),
    )


def compressed_message(store: Any, header: Any, image: NDArray[np.uint8]) -> Any:
    ok, encoded = cv2.imencode(".png", image)
    assert ok
    return store.types[COMPRESSED_IMAGE_TYPE](header=header, format="png", data=encoded.reshape(-1))


def sonar_geometry(n_beams: int, n_ranges: int, range_max: float, hfov: float) -> tuple[NDArray[Any], NDArray[Any]]:
    """Beam azimuths (starboard positive) and range bin centres of a ProjectedSonarImage fixture."""
    step = hfov / n_beams
    azimuths = -hfov / 2 + step * (np.arange(n_beams) + 0.5)
    bin_size = range_max / n_ranges
    ranges = (np.arange(n_ranges) + 0.5) * bin_size
    return azimuths, ranges.astype(np.float32).astype(np.float64)


def projected_message(
    store: Any, header: Any, intensities: NDArray[np.uint8], azimuths: NDArray[Any], ranges: NDArray[Any]
) -> Any:
    types = store.types
    vector = types["geometry_msgs/msg/Vector3"]
    # sonar_image_proc's reading: z forward, +y to port, so azimuth = atan2(-y, z).
    directions = [vector(x=0.0, y=float(-np.sin(a)), z=float(np.cos(a))) for a in azimuths]
    ping = types["marine_acoustic_msgs/msg/PingInfo"](
        frequency=1.2e6,
        sound_speed=1500.0,
        tx_beamwidths=np.full(len(azimuths), 0.3, dtype=np.float32),
        rx_beamwidths=np.full(len(azimuths), 0.01, dtype=np.float32),
    )
    data = types["marine_acoustic_msgs/msg/SonarImageData"](
        is_bigendian=False, dtype=0, beam_count=len(azimuths), data=np.ascontiguousarray(intensities).reshape(-1)
    )
    return types[PROJECTED_SONAR_TYPE](
        header=header,
        ping_info=ping,
        beam_directions=directions,
        ranges=np.asarray(ranges, dtype=np.float32),
        image=data,
    )


def cloud_bytes(
    points_flu: NDArray[np.float32], intensity: NDArray[np.float32], layout: CloudLayout
) -> tuple[bytes, list[tuple[str, int, int, int]], int, int, int, int, bool]:
    """``(data, fields, point_step, row_step, width, height, is_bigendian)`` of a PointCloud2 in ``layout``.

    ``fields`` are ``(name, offset, datatype, count)``.
    """
    n = points_flu.shape[0]
    if layout == "xyzi32":
        record = np.dtype({"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4, "offsets": [0, 4, 8, 12]})
        fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
        table = np.zeros(n, dtype=record)
        for column, axis in enumerate("xyz"):
            table[axis] = points_flu[:, column]
        table["intensity"] = intensity
        return table.tobytes(), fields, 16, 16 * n, n, 1, False
    if layout == "xyz64_be_padded":
        # Doubles, big endian, a uint16 intensity in between and 6 bytes of padding: point_step 40.
        record = np.dtype(
            {
                "names": ["intensity", "x", "y", "z"],
                "formats": [">u2", ">f8", ">f8", ">f8"],
                "offsets": [2, 8, 16, 24],
                "itemsize": 40,
            }
        )
        fields = [("intensity", 2, 4, 1), ("x", 8, 8, 1), ("y", 16, 8, 1), ("z", 24, 8, 1)]
        table = np.zeros(n, dtype=record)
        for column, axis in enumerate("xyz"):
            table[axis] = points_flu[:, column].astype(np.float64)
        table["intensity"] = intensity.astype(np.uint16)
        return table.tobytes(), fields, 40, 40 * n, n, 1, True
    # Organised: 2 rows padded by 8 bytes each; every third slot is NaN (no return), the rest hold the points.
    slots = n + n // 2
    width = (slots + 1) // 2
    record = np.dtype({"names": ["x", "y", "z"], "formats": ["<f4"] * 3, "offsets": [0, 4, 8], "itemsize": 12})
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]
    table = np.zeros(2 * width, dtype=record)
    for axis in "xyz":
        table[axis] = np.nan
    filled = np.flatnonzero(np.arange(2 * width) % 3 != 2)[:n]
    for column, axis in enumerate("xyz"):
        table[axis][filled] = points_flu[:, column]
    rows = table.view(np.uint8).reshape(2, width * 12)
    padded = np.concatenate([rows, np.zeros((2, 8), dtype=np.uint8)], axis=1)
    return padded.tobytes(), fields, 12, width * 12 + 8, width, 2, False


def cloud_message(store: Any, header: Any, payload: tuple[Any, ...]) -> Any:
    data, fields, point_step, row_step, width, height, big = payload
    point_field = store.types["sensor_msgs/msg/PointField"]
    return store.types[CLOUD_TYPE](
        header=header,
        height=height,
        width=width,
        fields=[point_field(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=big,
        point_step=point_step,
        row_step=row_step,
        data=np.frombuffer(data, dtype=np.uint8).copy(),
        is_dense=height == 1,
    )


def tf_message(store: Any, transforms: Sequence[tuple[str, str, NDArray[np.float64]]], ros1: bool) -> Any:
    """A TFMessage of ``(parent, child, 4 x 4 pose of child in parent)`` entries."""
    from fls3d.io.export import rotation_to_quaternion

    types = store.types
    entries = []
    for parent, child, pose in transforms:
        qx, qy, qz, qw = rotation_to_quaternion(pose[:3, :3])
        entries.append(
            types["geometry_msgs/msg/TransformStamped"](
                header=_header(store, START_NS, parent, ros1),
                child_frame_id=child,
                transform=types["geometry_msgs/msg/Transform"](
                    translation=types["geometry_msgs/msg/Vector3"](x=pose[0, 3], y=pose[1, 3], z=pose[2, 3]),
                    rotation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
                ),
            )
        )
    return types[TF_TYPE](transforms=entries)


class _BagWriter:
    """One writer interface over rosbags' ROS 1 and ROS 2 writers."""

    def __init__(self, path: Path, kind: BagKind) -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.ros1 = kind == "ros1"
        self.store = make_typestore(ros1=self.ros1)
        if self.ros1:
            self.writer: Any = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
        self.connections: dict[str, Any] = {}

    def __enter__(self) -> _BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        raw = self.store.serialize_ros1(message, msgtype) if self.ros1 else self.store.serialize_cdr(message, msgtype)
        self.writer.write(self.connections[topic], stamp_ns, raw)


def bag_path(directory: Path, name: str, kind: BagKind) -> Path:
    """Where a bag of ``kind`` goes: ROS 1 is a ``.bag`` file, ROS 2 a directory."""
    return directory / (f"{name}.bag" if kind == "ros1" else name)


def write_bag(
    path: Path,
    *,
    kind: BagKind,
    fls: FlsKind = "image",
    layout: CloudLayout = "xyzi32",
    n_pings: int = 5,
    n_clouds: int = 3,
    n_points: int = 40,
    fan: FanGeometry | None = None,
    n_beams: int = 16,
    n_ranges: int = 24,
    seed: int = 0,
    transforms: Sequence[tuple[str, str, NDArray[np.float64]]] = (),
    extra_clouds: Sequence[str] = (),
    fls_frame: str = FLS_FRAME,
    cloud_frame: str = CLOUD_FRAME,
) -> BagContent:
    """Write a bag with ``n_pings`` FLS messages at 10 Hz and ``n_clouds`` clouds at 5 Hz; return its content."""
    rng = np.random.default_rng(seed)
    fan = fan or FanGeometry(height=30)
    content = BagContent(path=path)
    messages: list[tuple[int, str, str, Any]] = []
    with _BagWriter(path, kind) as writer:
        store, ros1 = writer.store, writer.ros1
        if fls == "projected":
            content.azimuths, content.ranges = sonar_geometry(n_beams, n_ranges, fan.range_max, fan.hfov)
        for k in range(n_pings):
            stamp = START_NS + k * FLS_PERIOD_NS
            header = _header(store, stamp, fls_frame, ros1)
            if fls == "projected":
                assert content.azimuths is not None
                assert content.ranges is not None
                values = rng.integers(0, 256, size=(n_ranges, n_beams), dtype=np.uint8)
                content.intensities.append(values)
                message = projected_message(store, header, values, content.azimuths, content.ranges)
                msgtype = PROJECTED_SONAR_TYPE
            else:
                image = fan_image(rng, fan)
                content.images.append(image)
                if fls == "image":
                    message, msgtype = image_message(store, header, image), IMAGE_TYPE
                else:
                    message, msgtype = compressed_message(store, header, image), COMPRESSED_IMAGE_TYPE
            content.fls_stamps.append(stamp)
            messages.append((stamp + 1_000, FLS_TOPIC, msgtype, message))
        for m in range(n_clouds):
            stamp = START_NS + 20_000_000 + m * CLOUD_PERIOD_NS
            points_frd = rng.normal(scale=3.0, size=(n_points, 3)).astype(np.float32)
            points_flu = points_frd * FLU_FROM_FRD
            intensity = rng.integers(0, 1000, size=n_points).astype(np.float32)
            payload = cloud_bytes(points_flu, intensity, layout)
            header = _header(store, stamp, cloud_frame, ros1)
            messages.append((stamp + 2_000, CLOUD_TOPIC, CLOUD_TYPE, cloud_message(store, header, payload)))
            for topic in extra_clouds:
                messages.append((stamp + 3_000, topic, CLOUD_TYPE, cloud_message(store, header, payload)))
            content.cloud_stamps.append(stamp)
            content.clouds_frd.append(points_frd)
            content.intensity.append(None if layout == "organised_nan" else intensity)
            n_total = payload[4] * payload[5]
            content.dropped.append(n_total - n_points)
        if transforms:
            messages.append((START_NS, "/tf_static", TF_TYPE, tf_message(store, transforms, ros1)))
        for bag_time, topic, msgtype, message in sorted(messages, key=lambda item: item[0]):
            writer.write(topic, msgtype, bag_time, message)
    return content


def write_dataset_bag(dataset: Dataset, path: Path, *, kind: BagKind) -> None:
    """Write a dataset's FLS pings (Image mono8) and clouds (PointCloud2 in FLU, with intensity) into a bag."""
    messages: list[tuple[int, str, str, Any]] = []
    with _BagWriter(path, kind) as writer:
        store, ros1 = writer.store, writer.ros1
        for ping in dataset.pings:
            header = _header(store, ping.stamp_ns, FLS_FRAME, ros1)
            messages.append((ping.stamp_ns, FLS_TOPIC, IMAGE_TYPE, image_message(store, header, ping.image)))
        for cloud in dataset.clouds:
            intensity = cloud.intensity if cloud.intensity is not None else np.zeros(len(cloud), np.float32)
            payload = cloud_bytes(cloud.points * FLU_FROM_FRD, intensity, "xyzi32")
            header = _header(store, cloud.stamp_ns, CLOUD_FRAME, ros1)
            messages.append((cloud.stamp_ns, CLOUD_TOPIC, CLOUD_TYPE, cloud_message(store, header, payload)))
        for bag_time, topic, msgtype, message in sorted(messages, key=lambda item: item[0]):
            writer.write(topic, msgtype, bag_time, message)
