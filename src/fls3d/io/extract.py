"""Recordings to a native dataset, written as they are read (``fls3d extract``), in bounded memory.

Two ways in:

* one recording holding both sensors (a bag) or the 3D sonar alone (a Water Linked ``.sonar``):
  :func:`extract_recording`;
* two recordings made separately, joined by time (:func:`extract_pair`): an FLS source (a bag, or a folder of
  stamped fan images, :mod:`fls3d.io.fanfolder`) and a cloud source (a bag or a ``.sonar``). A time offset, if
  known, is added to the cloud stamps (cloud clock + offset = FLS clock) before writing; otherwise
  ``calibrate --time-offset auto`` finds it later. The two streams must overlap in time: if no cloud has an FLS
  ping within the pairing gap, nothing is written and the message gives both time spans.

Messages go one by one into :class:`fls3d.io.native.NativeStreamWriter`; only the stamps stay in memory. The one
exception is ``max_gap_s`` on a single bag (dropping messages without a partner), which needs both streams'
stamps first and reads the bag into memory.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from fls3d.data import Cloud, FlsPing, Sonar3DInfo, pair_by_timestamp
from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io.errors import DatasetError
from fls3d.io.fanfolder import is_fan_folder, iter_fan_folder
from fls3d.io.native import NativeStreamWriter, write_native
from fls3d.io.rosbag import DEFAULT_IMAGE_HFOV, DEFAULT_IMAGE_RANGE_MAX, BagReader, BagReadOptions, is_bag
from fls3d.io.waterlinked import (
    is_sonar_recording,
    iter_range_images,
    range_frame_to_cloud,
    sonar3d_info,
    truncation_warnings,
)

__all__ = ["DEFAULT_PAIR_GAP_S", "ExtractSummary", "extract_pair", "extract_recording"]

DEFAULT_PAIR_GAP_S: Final = 0.5
"""Largest ping-cloud gap (seconds) that counts as a pair when :func:`extract_pair` checks the overlap."""

Progress = Callable[[int], None]


@dataclass(frozen=True)
class ExtractSummary:
    """What an extraction wrote.

    Attributes:
        path: the dataset directory.
        n_pings, n_clouds: messages written.
        n_pairs: clouds with an FLS ping within ``pair_gap_s`` (after the time offset).
        gaps_ms: ``(median, max)`` absolute gap of those pairs in milliseconds, or ``None`` without pairs.
        provenance: the dataset's provenance (topics, conventions, warnings, ...).
    """

    path: Path
    n_pings: int
    n_clouds: int
    n_pairs: int
    gaps_ms: tuple[float, float] | None
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def warnings(self) -> list[str]:
        """The warnings collected while reading."""
        found = self.provenance.get("warnings", [])
        return [str(item) for item in found] if isinstance(found, list) else []


def _pairs(fls: list[int], clouds: list[int], gap_s: float) -> tuple[int, tuple[float, float] | None]:
    if not fls or not clouds:
        return 0, None
    _, _, gaps = pair_by_timestamp(np.sort(np.asarray(fls)), np.sort(np.asarray(clouds)), max_gap_s=gap_s)
    if gaps.size == 0:
        return 0, None
    absolute = np.abs(gaps) / 1e6
    return int(gaps.size), (float(np.median(absolute)), float(absolute.max()))


def _image_fan(first: FlsPing | None, *, range_max: float | None, fls_hfov: float | None, where: str) -> FanGeometry:
    if first is None:
        return FanGeometry()
    height, width = first.image.shape
    try:
        return FanGeometry(
            height=int(height),
            width=int(width),
            range_max=DEFAULT_IMAGE_RANGE_MAX if range_max is None else range_max,
            hfov=DEFAULT_IMAGE_HFOV if fls_hfov is None else fls_hfov,
        )
    except GeometryError as error:
        raise DatasetError(f"{where}: {error}") from error


class _Counting:
    """Feeds a writer, keeps the stamps and the first ping, reports progress."""

    def __init__(self, writer: NativeStreamWriter, progress: Progress | None, offset_ns: int = 0) -> None:
        self.writer = writer
        self.progress = progress
        self.offset_ns = offset_ns
        self.fls: list[int] = []
        self.clouds: list[int] = []
        self.first_ping: FlsPing | None = None

    def _tick(self) -> None:
        if self.progress is not None:
            self.progress(len(self.fls) + len(self.clouds))

    def ping(self, ping: FlsPing) -> None:
        self.first_ping = self.first_ping or ping
        self.writer.add_ping(ping)
        self.fls.append(int(ping.stamp_ns))
        self._tick()

    def cloud(self, cloud: Cloud) -> None:
        if self.offset_ns:
            cloud = dataclasses.replace(cloud, stamp_ns=int(cloud.stamp_ns) + self.offset_ns)
        self.writer.add_cloud(cloud)
        self.clouds.append(int(cloud.stamp_ns))
        self._tick()


def _sonar_clouds(path: Path, info: list[Sonar3DInfo], counts: dict[str, int] | None = None) -> Iterator[Cloud]:
    for index, frame in enumerate(iter_range_images(path, counts=counts)):
        if not info:
            info.append(sonar3d_info(frame))
        yield range_frame_to_cloud(frame, source=path, index=index)


def _sonar_provenance(path: Path, n_clouds: int) -> dict[str, Any]:
    return {
        "source": "waterlinked",
        "recording": str(path),
        "clouds": n_clouds,
        "frame_convention": "FRD = the vendor's (x, y, z) unchanged (wlsonar range_image_to_xyz; row 0 is the bottom)",
    }


_SONAR_CONVENTION: Final = {"frame": "FRD", "reason": "Water Linked .sonar recording: the vendor's xyz is FRD"}


def extract_recording(
    recording: Path | str,
    out: Path | str,
    *,
    options: BagReadOptions | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
) -> ExtractSummary:
    """Extract one bag (both sensors) or one ``.sonar`` recording (3D sonar only) into a native dataset.

    Raises:
        DatasetError: anything :class:`fls3d.io.rosbag.BagReader` or the ``.sonar`` reader refuses, a target
            that exists (without ``overwrite``), or a recording of another kind; nothing is left half-written.
    """
    source, target = Path(recording), Path(out)
    opts = options or BagReadOptions()
    if source.is_file() and (source.suffix.lower() == ".sonar" or is_sonar_recording(source)):
        info: list[Sonar3DInfo] = []
        with NativeStreamWriter(target, overwrite=overwrite) as writer:
            feed = _Counting(writer, progress)
            counts: dict[str, int] = {}
            for cloud in _sonar_clouds(source, info, counts):
                feed.cloud(cloud)
            if not info:
                raise DatasetError(f"{source}: the recording holds no range images")
            provenance = _sonar_provenance(source, len(feed.clouds)) | {"cloud_convention": dict(_SONAR_CONVENTION)}
            provenance["warnings"] = truncation_warnings(counts)
            writer.finish(fan=FanGeometry(), sonar3d=info[0], provenance=provenance)
        return ExtractSummary(target, 0, len(feed.clouds), 0, None, provenance)
    if not (is_bag(source) or not source.exists()):
        raise DatasetError(
            f"{source}: not a recording fls3d extracts (a ROS .bag, a ROS 2 bag directory, .mcap or .db3, or a "
            "Water Linked .sonar file)"
        )
    if opts.max_gap_s is not None:
        # Dropping the messages without a partner needs both streams' stamps before the first is written.
        reader = BagReader(source, opts)
        data = reader.read()
        write_native(data, target, overwrite=overwrite)
        pairs, gaps = _pairs(
            [p.stamp_ns for p in data.pings], [c.stamp_ns for c in data.clouds], opts.max_gap_s or DEFAULT_PAIR_GAP_S
        )
        return ExtractSummary(target, len(data.pings), len(data.clouds), pairs, gaps, dict(data.provenance))
    reader = BagReader(source, opts)
    with NativeStreamWriter(target, overwrite=overwrite) as writer:
        feed = _Counting(writer, progress)
        for event in reader.events():
            if event.ping is not None:
                feed.ping(event.ping)
            elif event.cloud is not None:
                feed.cloud(event.cloud)
        header = reader.dataset_header()
        writer.finish(fan=header.fan, sonar3d=header.sonar3d, provenance=header.provenance)
    pairs, gaps = _pairs(feed.fls, feed.clouds, DEFAULT_PAIR_GAP_S)
    return ExtractSummary(target, len(feed.fls), len(feed.clouds), pairs, gaps, dict(header.provenance))


def extract_pair(
    fls_source: Path | str,
    cloud_source: Path | str,
    out: Path | str,
    *,
    options: BagReadOptions | None = None,
    time_offset_s: float = 0.0,
    pair_gap_s: float = DEFAULT_PAIR_GAP_S,
    overwrite: bool = False,
    progress: Progress | None = None,
) -> ExtractSummary:
    """Join an FLS source and a cloud source recorded separately into one native dataset, by time.

    Args:
        fls_source: a bag (its FLS topic; ``options.fls_topic`` picks one) or a folder of stamped fan images
            (:mod:`fls3d.io.fanfolder`; ``options.range_max`` / ``fls_hfov`` give its fan, default 6 m / 130 deg
            with a warning).
        cloud_source: a bag (its PointCloud2 topic; conventions as :func:`fls3d.io.rosbag.cloud_convention_for`)
            or a Water Linked ``.sonar`` recording.
        out: the dataset directory to create.
        options: bag reading options (topics, layout, scaling, cloud convention, fan of image topics).
        time_offset_s: seconds added to every cloud stamp (cloud clock + offset = FLS clock).
        pair_gap_s: largest ping-cloud gap that counts as a pair in the overlap check.
        overwrite: replace an existing dataset at ``out``.
        progress: called with the number of messages written so far.

    Returns:
        The :class:`ExtractSummary`; ``provenance`` holds ``fls_source`` and ``cloud_source`` (each reader's own
        provenance), ``cloud_convention``, ``time_offset_applied_s`` and ``warnings``.

    Raises:
        DatasetError: a source of an unknown kind, anything its reader refuses, or two streams that do not
            overlap in time (no cloud within ``pair_gap_s`` of a ping); nothing is written then.
    """
    fls_path, cloud_path, target = Path(fls_source), Path(cloud_source), Path(out)
    opts = options or BagReadOptions()
    if not (math.isfinite(time_offset_s) and math.isfinite(pair_gap_s) and pair_gap_s > 0):
        raise DatasetError(f"time offset {time_offset_s} s and pairing gap {pair_gap_s} s must be finite (gap > 0)")
    warnings: list[str] = []
    with NativeStreamWriter(target, overwrite=overwrite) as writer:
        feed = _Counting(writer, progress, offset_ns=round(time_offset_s * 1e9))
        # -- the FLS stream
        if is_bag(fls_path) and fls_path.exists():
            fls_reader = BagReader(fls_path, dataclasses.replace(opts, read_cloud=False))
            for event in fls_reader.events():
                if event.ping is not None:
                    feed.ping(event.ping)
            fls_header = fls_reader.dataset_header()
            fan = fls_header.fan
            fls_provenance = dict(fls_header.provenance)
            warnings += [f"{fls_path}: {w}" for w in fls_provenance.pop("warnings", [])]
        elif is_fan_folder(fls_path):
            for ping in iter_fan_folder(fls_path):
                feed.ping(ping)
            fan = _image_fan(feed.first_ping, range_max=opts.range_max, fls_hfov=opts.fls_hfov, where=str(fls_path))
            if opts.range_max is None:
                warnings.append(
                    f"{fls_path}: fan images carry no range scale; assuming {DEFAULT_IMAGE_RANGE_MAX:g} m "
                    "(set --range-max)"
                )
            fls_provenance = {"source": "fan folder", "folder": str(fls_path)}
        else:
            raise DatasetError(
                f"{fls_path}: not an FLS source (a ROS bag, or a folder of fan images named by their ns stamp or "
                "listed in stamps.csv)"
            )
        # -- the cloud stream
        if cloud_path.is_file() and (cloud_path.suffix.lower() == ".sonar" or is_sonar_recording(cloud_path)):
            info: list[Sonar3DInfo] = []
            sonar_counts: dict[str, int] = {}
            for cloud in _sonar_clouds(cloud_path, info, sonar_counts):
                feed.cloud(cloud)
            if not info:
                raise DatasetError(f"{cloud_path}: the recording holds no range images")
            sonar3d = info[0]
            cloud_provenance = _sonar_provenance(cloud_path, len(feed.clouds))
            warnings += [f"{cloud_path}: {w}" for w in truncation_warnings(sonar_counts)]
            convention: dict[str, Any] = dict(_SONAR_CONVENTION)
        elif is_bag(cloud_path) and cloud_path.exists():
            cloud_reader = BagReader(cloud_path, dataclasses.replace(opts, read_fls=False))
            for event in cloud_reader.events():
                if event.cloud is not None:
                    feed.cloud(event.cloud)
            cloud_header = cloud_reader.dataset_header()
            sonar3d = cloud_header.sonar3d
            cloud_provenance = dict(cloud_header.provenance)
            warnings += [f"{cloud_path}: {w}" for w in cloud_provenance.pop("warnings", [])]
            convention = dict(cloud_provenance.get("cloud_convention", {}))
        else:
            raise DatasetError(f"{cloud_path}: not a cloud source (a ROS bag or a Water Linked .sonar recording)")
        pairs, gaps = _pairs(feed.fls, feed.clouds, pair_gap_s)
        if pairs == 0:
            spans = [
                f"{name} {min(stamps) / 1e9:.3f} .. {max(stamps) / 1e9:.3f} s"
                for name, stamps in (("FLS", feed.fls), ("clouds", feed.clouds))
                if stamps
            ]
            raise DatasetError(
                f"{fls_path} + {cloud_path}: no cloud has an FLS ping within {pair_gap_s:g} s "
                f"({', '.join(spans)}, clouds after the {time_offset_s:+g} s offset); the recordings do not overlap "
                "in time: give --time-offset SECONDS (cloud clock + offset = FLS clock)"
            )
        provenance: dict[str, Any] = {
            "source": "extract --fls/--cloud",
            "fls_source": fls_provenance,
            "cloud_source": cloud_provenance,
            "cloud_convention": convention,
            "time_offset_applied_s": float(time_offset_s),
            "warnings": warnings,
        }
        writer.finish(fan=fan, sonar3d=sonar3d, provenance=provenance)
    return ExtractSummary(target, len(feed.fls), len(feed.clouds), pairs, gaps, provenance)
