"""Writing a :class:`Dataset` as a bag the way real drivers record it (a sample bag, and test bags).

* FLS as the APL Oculus driver publishes it: ``marine_acoustic_msgs/ProjectedSonarImage`` (or its former name
  ``acoustic_msgs/ProjectedSonarImage`` for ROS 1), frame ``oculus`` with z forward, x down, y port (beam
  direction ``(0, -sin a, cos a)`` for azimuth ``a``, starboard positive), uint8 samples range-major, and a
  ``beam_count`` the driver leaves at 0; or a drawn fan ``sensor_msgs/Image`` mono8.
* 3D sonar as Water Linked's drivers publish it: ``sensor_msgs/PointCloud2`` of float32 ``x, y, z, intensity``
  holding the sonar's FRD xyz unchanged, frame ``sonar_frame`` (Sonar-3D-15-ROS-driver, topic
  ``/sonar_point_cloud``) or ``sonar_link`` (waterlinked_sonar_3d15).

The fan image is sampled at the beam centres and range bins by nearest pixel; the reader draws it back with
the same geometry (one bin per pixel row, ``fan.n_beams`` beams over ``fan.hfov``).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import FanGeometry
from fls3d.io.errors import DatasetError
from fls3d.io.ros.messages import (
    CLOUD_TYPE,
    IMAGE_TYPE,
    LEGACY_PROJECTED_SONAR_TYPE,
    PROJECTED_SONAR_TYPE,
    make_typestore,
)

__all__ = [
    "APL_FLS_FRAME",
    "BagFlavour",
    "FlsStyle",
    "fan_to_beams",
    "write_driver_bag",
]

BagFlavour = Literal["ros1", "sqlite3", "mcap"]
FlsStyle = Literal["projected", "legacy-projected", "image"]
APL_FLS_FRAME: Final = "oculus"
FLS_TOPIC: Final = "/oculus/sonar_image"
IMAGE_TOPIC: Final = "/oculus/fan_image"
WATERLINKED_TOPIC: Final = "/sonar_point_cloud"


def fan_to_beams(
    image: NDArray[np.uint8], fan: FanGeometry
) -> tuple[NDArray[np.uint8], NDArray[np.float64], NDArray[np.float64]]:
    """Sample a fan image at ``fan.n_beams`` beam centres and one range bin per pixel row.

    Returns:
        ``(samples, azimuths, ranges)``: ``(R, B)`` uint8 range-major, ``(B,)`` radians starboard positive,
        ``(R,)`` bin centres in metres (float32-exact).
    """
    azimuths = fan.beam_azimuths()
    bin_size = fan.range_max / fan.height
    ranges = ((np.arange(fan.height) + 0.5) * bin_size).astype(np.float32).astype(np.float64)
    u, v = fan.polar_to_pixel(*np.broadcast_arrays(ranges[:, None], azimuths[None, :]))
    columns = np.clip(np.floor(u).astype(np.intp), 0, fan.w - 1)
    rows = np.clip(np.floor(v).astype(np.intp), 0, fan.height - 1)
    samples: NDArray[np.uint8] = np.ascontiguousarray(image[rows, columns])
    return samples, azimuths, ranges


class _Writer:
    def __init__(self, path: Path, flavour: BagFlavour) -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.ros1 = flavour == "ros1"
        self.store = make_typestore(ros1=self.ros1)
        if self.ros1:
            self.writer: Any = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if flavour == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
        self.connections: dict[str, Any] = {}

    def header(self, stamp_ns: int, frame: str) -> Any:
        types = self.store.types
        stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        if self.ros1:
            return types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        raw = self.store.serialize_ros1(message, msgtype) if self.ros1 else self.store.serialize_cdr(message, msgtype)
        self.writer.write(self.connections[topic], stamp_ns, raw)


def _projected(writer: _Writer, msgtype: str, ping: FlsPing, fan: FanGeometry) -> Any:
    types = writer.store.types
    package = msgtype.split("/")[0]
    samples, azimuths, ranges = fan_to_beams(ping.image, fan)
    vector = types["geometry_msgs/msg/Vector3"]
    directions = [vector(x=0.0, y=float(-np.sin(a)), z=float(np.cos(a))) for a in azimuths]
    ping_info = types[f"{package}/msg/PingInfo"](
        frequency=1.2e6,
        sound_speed=1500.0,
        tx_beamwidths=np.full(azimuths.size, fan.vfov, dtype=np.float32),
        rx_beamwidths=np.full(azimuths.size, fan.hfov / fan.n_beams, dtype=np.float32),
    )
    data = types[f"{package}/msg/SonarImageData"](is_bigendian=False, dtype=0, beam_count=0, data=samples.reshape(-1))
    return types[msgtype](
        header=writer.header(ping.stamp_ns, APL_FLS_FRAME),
        ping_info=ping_info,
        beam_directions=directions,
        ranges=ranges.astype(np.float32),
        image=data,
    )


def _image(writer: _Writer, ping: FlsPing) -> Any:
    height, width = ping.image.shape
    return writer.store.types[IMAGE_TYPE](
        header=writer.header(ping.stamp_ns, APL_FLS_FRAME),
        height=height,
        width=width,
        encoding="mono8",
        is_bigendian=0,
        step=width,
        data=np.ascontiguousarray(ping.image).reshape(-1),
    )


def _cloud(writer: _Writer, cloud: Cloud, frame: str) -> Any:
    types = writer.store.types
    n = len(cloud)
    table = np.zeros((n, 4), dtype="<f4")
    table[:, :3] = cloud.points
    if cloud.intensity is not None:
        table[:, 3] = cloud.intensity
    field = types["sensor_msgs/msg/PointField"]
    fields = [
        field(name=name, offset=4 * i, datatype=7, count=1) for i, name in enumerate(("x", "y", "z", "intensity"))
    ]
    return types[CLOUD_TYPE](
        header=writer.header(cloud.stamp_ns, frame),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * n,
        data=table.reshape(-1).view(np.uint8),
        is_dense=True,
    )


def write_driver_bag(
    dataset: Dataset,
    path: Path | str,
    *,
    flavour: BagFlavour = "mcap",
    fls_style: FlsStyle = "projected",
    cloud_frame: str = "sonar_frame",
    cloud_topic: str = WATERLINKED_TOPIC,
    on_message: Any = None,
) -> Path:
    """Write ``dataset`` as a bag the way the APL Oculus driver and Water Linked's drivers record (module docstring).

    Args:
        dataset: pings ``dataset.fan.shape`` uint8; clouds FRD metres (written unchanged, as Water Linked does).
        path: a ``.bag`` file (``flavour="ros1"``) or a ROS 2 bag directory to create (must not exist).
        flavour: ``ros1``, ``sqlite3`` or ``mcap``.
        fls_style: ``projected`` (marine_acoustic_msgs), ``legacy-projected`` (acoustic_msgs, as the ROS 1
            driver) or ``image`` (a drawn fan, mono8).
        cloud_frame, cloud_topic: the PointCloud2 frame id and topic.
        on_message: optional callable called with the number of messages written so far (progress).

    Returns:
        ``path``.

    Raises:
        DatasetError: ``path`` exists, or the bag cannot be written.
    """
    target = Path(path)
    if target.exists():
        raise DatasetError(f"{target}: already exists; a bag is never overwritten")
    fan = dataset.fan
    msgtype = {
        "projected": PROJECTED_SONAR_TYPE,
        "legacy-projected": LEGACY_PROJECTED_SONAR_TYPE,
        "image": IMAGE_TYPE,
    }[fls_style]
    fls_topic = IMAGE_TOPIC if fls_style == "image" else FLS_TOPIC
    events: list[tuple[int, int, Any]] = [(p.stamp_ns, 0, p) for p in dataset.pings]
    events += [(c.stamp_ns, 1, c) for c in dataset.clouds]
    events.sort(key=lambda item: (item[0], item[1]))
    writer = _Writer(target, flavour)
    try:
        writer.writer.open()
    except Exception as error:  # rosbags raises its own writer errors and OSError
        raise DatasetError(f"{target}: cannot create the bag ({error})") from error
    try:
        for count, (stamp, kind, item) in enumerate(_items(events), start=1):
            if kind == 0:
                message = _image(writer, item) if fls_style == "image" else _projected(writer, msgtype, item, fan)
                writer.write(fls_topic, msgtype, stamp, message)
            else:
                writer.write(cloud_topic, CLOUD_TYPE, stamp, _cloud(writer, item, cloud_frame))
            if on_message is not None:
                on_message(count)
    finally:
        writer.writer.close()
    return target


def _items(events: Iterable[tuple[int, int, Any]]) -> Iterable[tuple[int, int, Any]]:
    yield from events
