"""Water Linked Sonar 3D-15 recordings (``.sonar`` files of Range Image Protocol packets) to point clouds.

A recording is a sequence of RIP1/RIP2 packets (``wlsonar.range_image_protocol``): per ping a ``RangeImage``
(``width x height`` pixels, each ``distance / image_pixel_scale`` or 0 for no return) and usually a
``BitmapImageGreyscale8`` signal-strength image with the same header (sequence id and stamp).

Pixel to ray, from ``wlsonar.range_image_to_xyz`` and the 3D-15 integration API ("Coordinate and Image
Conventions": x forward, y right, z down): for column ``i`` and row ``j``::

    yaw   = i / (width - 1)  * fov_h - fov_h / 2
    pitch = j / (height - 1) * fov_v - fov_v / 2
    (x, y, z) = d (cos(pitch) cos(yaw), cos(pitch) sin(yaw), -sin(pitch))

The vendor's triple is already FRD, and fls3d keeps it unchanged: row 0 has the most negative pitch and so the
largest positive z, i.e. row 0 is the *bottom* of the view (below the sonar), the last row the top; column 0 is
to port (negative y). A reflection of z cannot be absorbed by any calibration, so no sign is touched here; the
test suite compares these points with ``wlsonar.range_image_to_xyz`` on a real recording.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, Dataset, Sonar3DInfo
from fls3d.geometry import FanGeometry
from fls3d.io.errors import DatasetError

__all__ = [
    "MODEL_NAME",
    "RangeImageFrame",
    "is_sonar_recording",
    "iter_range_images",
    "iter_sonar_clouds",
    "points_to_range_image",
    "range_frame_to_cloud",
    "range_image_to_points",
    "read_range_images",
    "read_sonar_recording",
    "sonar3d_info",
    "truncation_warnings",
    "write_sonar_recording",
]

MODEL_NAME: Final = "Water Linked Sonar 3D-15"
_MAGICS: Final = (b"RIP1", b"RIP2")
# A recorded packet is not bound by the UDP datagram size that wlsonar assumes by default.
_MAX_PACKET_BYTES: Final = 64 * 1024 * 1024


def is_sonar_recording(path: Path | str) -> bool:
    """True if ``path`` is a file that starts with a Range Image Protocol packet (``RIP1`` or ``RIP2``)."""
    candidate = Path(path)
    if not candidate.is_file():
        return False
    try:
        with open(candidate, "rb") as handle:
            return handle.read(4) in _MAGICS
    except OSError:
        return False


@dataclass(frozen=True)
class RangeImageFrame:
    """One ping of the 3D sonar as recorded.

    Attributes:
        stamp_ns: header time, int ns since the epoch (sonar clock).
        sequence_id: the sonar's ping counter.
        distances: ``(height, width)`` float32 metres, 0 where there is no return.
        strength: ``(height, width)`` uint8 log signal strength (vendor's ``100 log10(linear / 30)``), or
            ``None`` if the recording has no signal-strength image for this ping.
        fov_h, fov_v: field of view in radians.
        range_max: configured range in metres.
        speed_of_sound: m/s.
        frequency: the recorded ``frequency`` field (documented as Hz; recordings hold a small setting code).
    """

    stamp_ns: int
    sequence_id: int
    distances: NDArray[np.float32]
    strength: NDArray[np.uint8] | None
    fov_h: float
    fov_v: float
    range_max: float
    speed_of_sound: float
    frequency: int


def range_image_to_points(
    distances: NDArray[np.floating[Any]], *, fov_h: float, fov_v: float
) -> tuple[NDArray[np.float32], NDArray[np.intp]]:
    """Points (FRD) of the pixels with a return, by the vendor's pixel-to-ray formula (module docstring).

    Args:
        distances: ``(height, width)`` metres, 0 (or negative / non-finite) where there is no return;
            ``height, width >= 2``.
        fov_h, fov_v: horizontal and vertical field of view in radians.

    Returns:
        ``(points, pixels)``: ``(N, 3)`` float32 FRD metres and the ``(N,)`` flat pixel indices they came from,
        in raster order.

    Raises:
        DatasetError: a wrong shape or a field of view outside ``(0, pi)``.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] < 2 or d.shape[1] < 2:
        raise DatasetError(f"a range image must be 2-D with at least 2 x 2 pixels, got shape {d.shape}")
    for name, value in (("fov_h", fov_h), ("fov_v", fov_v)):
        if not (math.isfinite(value) and 0 < value < math.pi):
            raise DatasetError(f"{name} must lie in (0, pi) radians, got {value}")
    height, width = d.shape
    yaw = np.arange(width, dtype=np.float64) / (width - 1) * fov_h - fov_h / 2
    pitch = np.arange(height, dtype=np.float64) / (height - 1) * fov_v - fov_v / 2
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    pixels = np.flatnonzero(valid).astype(np.intp)
    rows, cols = np.divmod(pixels, width)
    r = d.reshape(-1)[pixels]
    horizontal = r * np.cos(pitch[rows])
    points = np.empty((pixels.size, 3), dtype=np.float32)
    points[:, 0] = horizontal * np.cos(yaw[cols])
    points[:, 1] = horizontal * np.sin(yaw[cols])
    points[:, 2] = -r * np.sin(pitch[rows])  # the vendor's z, already down (FRD)
    return points, pixels


def _stamp(header: Any) -> int:
    return int(header.timestamp.seconds) * 1_000_000_000 + int(header.timestamp.nanos)


def read_range_images(path: Path | str) -> tuple[list[RangeImageFrame], dict[str, int]]:
    """Every ``RangeImage`` of a ``.sonar`` recording with its signal-strength image, in file order.

    Returns:
        ``(frames, counts)``; ``counts`` tallies the packets by kind (``range_images``, ``strength_images``,
        ``other_bitmaps``, ``imu_batches``, ``unknown``) and, for a file that ends inside a packet (a recording
        cut short), ``truncated_tail_bytes``: the complete packets before the cut are returned.

    Raises:
        DatasetError: a missing file, a file that is not a recording, or a damaged packet (bad identifier, CRC
            mismatch, truncated packet); the message names the file, the packet number and its byte offset.
    """
    counts: dict[str, int] = {}
    frames = list(iter_range_images(path, counts=counts))
    return frames, counts


def truncation_warnings(counts: dict[str, int]) -> list[str]:
    """The warning of a recording whose last packet is cut (``counts`` of :func:`read_range_images`), or none."""
    cut = counts.get("truncated_tail_bytes", 0)
    if not cut:
        return []
    return [
        f"the recording ends inside a packet (the last {cut} bytes are a cut packet, e.g. a recording stopped by a "
        f"power loss); the {counts.get('range_images', 0)} complete range images before it are kept"
    ]


# A ping's signal-strength bitmap follows its range image within a few packets; waiting this many later range
# images for it bounds the memory of a streamed recording.
_STRENGTH_WAIT: Final = 2


def iter_range_images(path: Path | str, *, counts: dict[str, int] | None = None) -> Iterator[RangeImageFrame]:
    """The ``RangeImage`` packets of a recording one by one, in file order, in bounded memory.

    Each is matched with its SIGNAL_STRENGTH bitmap (same sequence id and stamp) if that arrives before the next
    :data:`_STRENGTH_WAIT` range images. ``counts`` (if given) is filled as :func:`read_range_images` describes.

    Raises:
        DatasetError: as :func:`read_range_images`.
    """
    import wlsonar.range_image_protocol as rip

    source = Path(path)
    if not source.is_file():
        raise DatasetError(f"{source}: {'a directory, not a recording' if source.is_dir() else 'file not found'}")
    if source.stat().st_size == 0:
        raise DatasetError(f"{source}: empty file (0 bytes), not a Water Linked recording")
    tally = counts if counts is not None else {}
    tally.update({"range_images": 0, "strength_images": 0, "other_bitmaps": 0, "imu_batches": 0, "unknown": 0})
    waiting: deque[Any] = deque()
    strength: dict[tuple[int, int], NDArray[np.uint8]] = {}
    index = 0
    try:
        with open(source, "rb") as handle:
            packet = 0
            largest = 0  # bytes of the largest complete packet so far
            while True:
                offset = handle.tell()
                try:
                    message = rip.unpack(handle, max_packet_size=_MAX_PACKET_BYTES)
                except EOFError:
                    break
                except rip.UnknownProtobufTypeError:
                    tally["unknown"] += 1
                    packet += 1
                    continue
                except ValueError as error:
                    tail = source.stat().st_size - offset
                    if packet > 0 and str(error).startswith("Incomplete") and not handle.read(1) and tail <= largest:
                        # the file ends inside this packet: a recording cut short (power, a full disk); the
                        # complete packets before it are the recording, so they are kept and the cut counted. A
                        # tail longer than the largest packet read is no cut packet but a damaged length field
                        # mid-file (the format has no checksum) that read on to the end: an error, as below
                        tally["truncated_tail_bytes"] = tail
                        break
                    what = "not a Range Image Protocol recording" if packet == 0 else "damaged or truncated"
                    raise DatasetError(f"{source}: {what}: packet {packet} at byte {offset}: {error}") from error
                packet += 1
                largest = max(largest, handle.tell() - offset)
                if isinstance(message, rip.RangeImage):
                    tally["range_images"] += 1
                    waiting.append(message)
                    while len(waiting) > _STRENGTH_WAIT:
                        yield _frame(waiting.popleft(), strength, source=source, index=index)
                        index += 1
                elif isinstance(message, rip.BitmapImageGreyscale8):
                    if message.type != rip.BitmapImageType.Value("SIGNAL_STRENGTH_IMAGE"):
                        tally["other_bitmaps"] += 1
                        continue
                    tally["strength_images"] += 1
                    pixels = np.frombuffer(message.image_pixel_data, dtype=np.uint8)
                    if pixels.size == message.width * message.height and message.width and message.height:
                        key = (int(message.header.sequence_id), _stamp(message.header))
                        strength[key] = pixels.reshape(message.height, message.width)
                        while len(strength) > 4 * _STRENGTH_WAIT:
                            strength.pop(next(iter(strength)))
                else:
                    tally["imu_batches"] += 1
            while waiting:
                yield _frame(waiting.popleft(), strength, source=source, index=index)
                index += 1
    except OSError as error:
        raise DatasetError(f"{source}: cannot read ({error.strerror or error})") from error


def iter_sonar_clouds(path: Path | str) -> Iterator[Cloud]:
    """The clouds of a recording one by one (FRD metres, intensity = log signal strength), in file order."""
    source = Path(path)
    for index, frame in enumerate(iter_range_images(source)):
        yield range_frame_to_cloud(frame, source=source, index=index)


def range_frame_to_cloud(frame: RangeImageFrame, *, source: Path, index: int) -> Cloud:
    """The :class:`Cloud` of one range image: FRD points of its returns, intensity its log signal strength."""
    points, pixels = range_image_to_points(frame.distances, fov_h=frame.fov_h, fov_v=frame.fov_v)
    intensity = None
    if frame.strength is not None:
        intensity = frame.strength.reshape(-1)[pixels].astype(np.float32)
    return Cloud(stamp_ns=frame.stamp_ns, points=points, intensity=intensity, source=f"{source}: range image {index}")


def sonar3d_info(frame: RangeImageFrame) -> Sonar3DInfo:
    """The :class:`Sonar3DInfo` of a recording, from one of its range images."""
    height, width = frame.distances.shape
    defaults = Sonar3DInfo()
    return Sonar3DInfo(
        model=MODEL_NAME,
        hfov=frame.fov_h,
        vfov=frame.fov_v,
        width=int(width),
        height=int(height),
        range_min=min(defaults.range_min, frame.range_max / 2),
        range_max=frame.range_max if frame.range_max > 0 else defaults.range_max,
    )


def _frame(
    message: Any, strength: dict[tuple[int, int], NDArray[np.uint8]], *, source: Path, index: int
) -> RangeImageFrame:
    # The strength image is taken out of the table: it belongs to this ping only.
    width, height = int(message.width), int(message.height)
    values = np.asarray(message.image_pixel_data, dtype=np.float64)
    if width < 2 or height < 2 or values.size != width * height:
        raise DatasetError(
            f"{source}: range image {index} holds {values.size} pixels for {width} x {height} (need at least 2 x 2)"
        )
    scale = float(message.image_pixel_scale)
    if not (math.isfinite(scale) and scale > 0):
        raise DatasetError(f"{source}: range image {index} has an invalid pixel scale {scale}")
    key = (int(message.header.sequence_id), _stamp(message.header))
    signal = strength.pop(key, None)
    if signal is not None and signal.shape != (height, width):
        signal = None
    return RangeImageFrame(
        stamp_ns=_stamp(message.header),
        sequence_id=int(message.header.sequence_id),
        distances=(values * scale).astype(np.float32).reshape(height, width),
        strength=signal,
        fov_h=math.radians(float(message.fov_horizontal)),
        fov_v=math.radians(float(message.fov_vertical)),
        range_max=float(message.range),
        speed_of_sound=float(message.speed_of_sound),
        frequency=int(message.frequency),
    )


def read_sonar_recording(path: Path | str, *, fan: FanGeometry | None = None) -> Dataset:
    """A Water Linked 3D-15 ``.sonar`` recording as a cloud-only :class:`Dataset`.

    Each ``RangeImage`` becomes a :class:`Cloud` of its pixels with a return (FRD metres, module docstring),
    stamped with its header time (int ns); ``intensity`` is the log signal strength (0..255 as float32) of the
    ping's signal-strength image when the recording has one. ``pings`` is empty.

    Args:
        path: the ``.sonar`` file.
        fan: FLS geometry to put in the dataset (there is no FLS; default ``FanGeometry()``).

    Returns:
        ``kind="sonar"`` dataset; ``sonar3d`` from the first range image (field of view, image size, configured
        range); ``provenance`` with the packet counts, speed of sound, frequency and sequence ids.

    Raises:
        DatasetError: see :func:`read_range_images`; also a recording without range images, or range images of
            changing size or field of view.
    """
    source = Path(path)
    frames, counts = read_range_images(source)
    if not frames:
        raise DatasetError(f"{source}: the recording holds no range images (packets: {counts})")
    first = frames[0]
    for index, frame in enumerate(frames):
        if frame.distances.shape != first.distances.shape or (frame.fov_h, frame.fov_v) != (first.fov_h, first.fov_v):
            raise DatasetError(
                f"{source}: range image {index} is {frame.distances.shape[1]} x {frame.distances.shape[0]} px, "
                f"{math.degrees(frame.fov_h):g} x {math.degrees(frame.fov_v):g} deg; the first was "
                f"{first.distances.shape[1]} x {first.distances.shape[0]} px, {math.degrees(first.fov_h):g} x "
                f"{math.degrees(first.fov_v):g} deg"
            )
    clouds = [range_frame_to_cloud(frame, source=source, index=index) for index, frame in enumerate(frames)]
    order = np.argsort([cloud.stamp_ns for cloud in clouds], kind="stable")
    info = sonar3d_info(first)
    provenance: dict[str, Any] = {
        "source": "waterlinked",
        "recording": str(source),
        "packets": counts,
        "speed_of_sound_mps": first.speed_of_sound,
        "frequency": first.frequency,
        "sequence_ids": [frames[0].sequence_id, frames[-1].sequence_id],
        "frame_convention": "FRD = the vendor's (x, y, z) unchanged (wlsonar range_image_to_xyz; row 0 is the bottom)",
        "cloud_convention": {"frame": "FRD", "reason": "Water Linked .sonar recording: the vendor's xyz is FRD"},
        "intensity": "log signal strength 0..255 (100 log10(linear / 30))" if clouds[0].intensity is not None else "",
        "warnings": truncation_warnings(counts),
    }
    return Dataset(
        fan=fan or FanGeometry(),
        pings=[],
        clouds=[clouds[int(i)] for i in order],
        sonar3d=info,
        source=source,
        kind="sonar",
        provenance=provenance,
    )


def points_to_range_image(
    points: NDArray[np.floating[Any]], *, width: int, height: int, fov_h: float, fov_v: float
) -> NDArray[np.float64]:
    """The inverse of :func:`range_image_to_points`: FRD points to a ``(height, width)`` range image (metres).

    Each point goes to the pixel whose vendor ray is nearest in yaw and pitch; of several points in one pixel the
    nearest is kept (the sonar reports the strongest reflection, usually the first surface). Points outside the
    field of view are left out; pixels without a point are 0.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    distance = np.linalg.norm(p, axis=1)
    keep = distance > 0
    p, distance = p[keep], distance[keep]
    yaw = np.arctan2(p[:, 1], p[:, 0])
    pitch = np.arcsin(np.clip(-p[:, 2] / distance, -1.0, 1.0))  # the vendor's z = -d sin(pitch)
    cols = np.rint((yaw + fov_h / 2) / fov_h * (width - 1)).astype(np.intp)
    rows = np.rint((pitch + fov_v / 2) / fov_v * (height - 1)).astype(np.intp)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    flat = rows[inside] * width + cols[inside]
    image = np.full(width * height, np.inf)
    np.minimum.at(image, flat, distance[inside])
    image[~np.isfinite(image)] = 0.0
    return image.reshape(height, width)


def write_sonar_recording(
    clouds: Sequence[Cloud],
    path: Path | str,
    *,
    info: Sonar3DInfo | None = None,
    pixel_scale: float = 0.001,
    speed_of_sound: float = 1500.0,
) -> Path:
    """Write clouds as a Water Linked ``.sonar`` recording (RIP2 ``RangeImage`` packets, ``wlsonar.pack``).

    For tests and for users who want a recording in the vendor's format from another source: each cloud (FRD
    metres) becomes a range image by :func:`points_to_range_image` (distances quantised to ``pixel_scale``
    metres, the vendor's 16-bit pixel), stamped with the cloud's stamp, sequence ids from 0. No
    signal-strength image is written.

    Args:
        clouds: the clouds, in the order to write.
        path: the ``.sonar`` file to create (written atomically).
        info: image size, field of view and range (default :class:`Sonar3DInfo` of the 3D-15: 256 x 64,
            90 x 40 deg).

    Raises:
        DatasetError: no clouds, a distance beyond the 16-bit pixel at ``pixel_scale``, or a write failure.
    """
    import io

    import wlsonar.range_image_protocol as rip

    from fls3d.io.atomic import atomic_write_bytes

    target = Path(path)
    if not clouds:
        raise DatasetError(f"{target}: no clouds to write")
    sensor = info or Sonar3DInfo(model=MODEL_NAME)
    buffer = io.BytesIO()
    for sequence, cloud in enumerate(clouds):
        image = points_to_range_image(
            cloud.points, width=sensor.width, height=sensor.height, fov_h=sensor.hfov, fov_v=sensor.vfov
        )
        values = np.rint(image / pixel_scale).astype(np.int64).reshape(-1)
        if values.max(initial=0) > 0xFFFF:
            raise DatasetError(
                f"{target}: cloud {sequence} reaches {image.max():.2f} m, beyond the 16-bit pixel at {pixel_scale} m"
            )
        header = rip.Header(sequence_id=sequence)
        header.timestamp.seconds = cloud.stamp_ns // 1_000_000_000
        header.timestamp.nanos = cloud.stamp_ns % 1_000_000_000
        message = rip.RangeImage(
            header=header,
            speed_of_sound=speed_of_sound,
            range=sensor.range_max,
            frequency=0,
            width=sensor.width,
            height=sensor.height,
            fov_horizontal=math.degrees(sensor.hfov),
            fov_vertical=math.degrees(sensor.vfov),
            image_pixel_scale=pixel_scale,
            image_pixel_data=values.tolist(),
        )
        rip.pack(message, buffer)
    atomic_write_bytes(target, buffer.getvalue())
    return target
