"""The shared dataset types: the two sensor streams, frames, labels and the ground truth (no file I/O).

A dataset holds two independent streams, FLS pings and 3D-sonar clouds, each with its own timestamps (int64
nanoseconds since the epoch). A :class:`Frame` is one cloud paired with the FLS ping nearest in time; its
``index`` is the index of the cloud in the cloud stream (for a paper snapshot, the index in ``points.npy``).

Time offset convention: ``time_offset_s`` is added to the 3D-sonar stamps to put them on the FLS clock, so a
cloud stamped ``t`` pairs with the ping nearest to ``t + time_offset_s``.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.data.errors import DatasetError
from fls3d.data.lazy import FrameSequence, stream_stamps_ns
from fls3d.data.pairing import NS_PER_S, pair_by_timestamp
from fls3d.geometry import Calibration, FanGeometry

__all__ = [
    "NS_PER_S",
    "Cloud",
    "CornerLabel",
    "Dataset",
    "FlsPing",
    "Frame",
    "PointLabel",
    "Sonar3DInfo",
    "Truth",
]


class PointLabel(enum.IntEnum):
    """Per-point truth label of a 3D-sonar point (stored as uint8 in the PLY ``label`` field)."""

    UNKNOWN = 0
    OBJECT = 1
    SEAFLOOR = 2
    CLUTTER = 3
    WATER_COLUMN = 4
    OUTLIER = 5


@dataclass(frozen=True)
class FlsPing:
    """One FLS fan image.

    Attributes:
        stamp_ns: acquisition time, int nanoseconds since the epoch (FLS clock).
        image: ``(H, W)`` uint8 fan image (ARCHITECTURE.md orientation: apex bottom centre, starboard right).
        source: where it came from (file name or topic), for error messages.
    """

    stamp_ns: int
    image: NDArray[np.uint8]
    source: str = ""


@dataclass(frozen=True)
class Cloud:
    """One 3D-sonar point cloud in the 3D-sonar frame (FRD, metres).

    Attributes:
        stamp_ns: acquisition time, int nanoseconds since the epoch (3D-sonar clock).
        points: ``(N, 3)`` float32, finite (non-finite points are dropped on reading and counted).
        intensity: optional ``(N,)`` float32 return strength.
        labels: optional ``(N,)`` uint8 :class:`PointLabel` values (simulated data).
        dropped_nonfinite: how many NaN or infinite points were dropped when this cloud was read.
        source: where it came from (file name or topic), for error messages.
    """

    stamp_ns: int
    points: NDArray[np.float32]
    intensity: NDArray[np.float32] | None = None
    labels: NDArray[np.uint8] | None = None
    dropped_nonfinite: int = 0
    source: str = ""

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True)
class Frame:
    """A cloud paired with its nearest FLS ping.

    Attributes:
        index: index of the cloud in the dataset's cloud stream.
        fls_index: index of the ping in the dataset's FLS stream.
        ping: the FLS ping.
        cloud: the 3D-sonar cloud.
        gap_ns: ``ping.stamp_ns - (cloud.stamp_ns + offset)``, signed nanoseconds.
    """

    index: int
    fls_index: int
    ping: FlsPing
    cloud: Cloud
    gap_ns: int


@dataclass(frozen=True)
class CornerLabel:
    """Hand label behind the paper's Table I: four block corners seen in both sensors.

    Attributes:
        cloud_index: index of the cloud (``points_frame`` in the paper's correspondences.json).
        fls_index: index of the FLS ping (``sonar_frame``).
        fls_uv: ``(4, 2)`` float64 pixel corners ``(u, v)``, in polygon order (around the face).
        points: ``(4, 3)`` float64 3D-sonar-frame corners in metres, same order as ``fls_uv``.
    """

    cloud_index: int
    fls_index: int
    fls_uv: NDArray[np.float64]
    points: NDArray[np.float64]


@dataclass(frozen=True)
class Sonar3DInfo:
    """The 3D sonar's nominal parameters (defaults: Water Linked Sonar 3D-15).

    Angles in radians, ranges in metres; ``width`` x ``height`` is the range image the sonar produces.
    """

    model: str = "Water Linked Sonar 3D-15"
    hfov: float = float(np.radians(90.0))
    vfov: float = float(np.radians(40.0))
    width: int = 256
    height: int = 64
    range_min: float = 0.2
    range_max: float = 15.0


@dataclass(frozen=True)
class Truth:
    """Ground truth of a simulated dataset.

    Attributes:
        calibration: the true theta (exact in ``paper`` geometry, a best 4-parameter fit in ``physical``).
        time_offset_s: true offset to add to 3D-sonar stamps to reach the FLS clock, seconds.
        geometry_mode: ``"paper"`` or ``"physical"``.
        sonar3d_to_fls: 4 x 4 pose of the 3D sonar in the FLS frame (``p_fls = T @ p_sonar3d``).
        cloud_poses: ``(M, 4, 4)`` vehicle poses in the world at each cloud's true time.
        fls_poses: ``(K, 4, 4)`` vehicle poses in the world at each ping's true time.
        settings: the simulator settings, JSON-compatible.
    """

    calibration: Calibration
    time_offset_s: float = 0.0
    geometry_mode: str = "paper"
    sonar3d_to_fls: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    cloud_poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4, 4)))
    fls_poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4, 4)))
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass
class Dataset:
    """A recording of both sonars (or of the 3D sonar alone), in memory.

    Attributes:
        fan: geometry of the FLS images.
        pings: FLS pings sorted by stamp (empty for a cloud-only recording).
        clouds: 3D-sonar clouds sorted by stamp.
        sonar3d: nominal parameters of the 3D sonar.
        truth: ground truth, for simulated data.
        corner_labels: hand labels (paper Table I), possibly empty.
        source: the directory or file it was read from, if any.
        kind: ``"native"``, ``"paper"`` or ``"memory"``.
        provenance: free-form JSON-compatible description of where the data came from.
    """

    fan: FanGeometry
    pings: Sequence[FlsPing]
    clouds: Sequence[Cloud]
    sonar3d: Sonar3DInfo = field(default_factory=Sonar3DInfo)
    truth: Truth | None = None
    corner_labels: list[CornerLabel] = field(default_factory=list)
    source: Path | None = None
    kind: str = "memory"
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = str(self.source) if self.source is not None else "dataset"
        for name, stream in (("FLS", self.pings), ("3D-sonar", self.clouds)):
            stamps = stream_stamps_ns(stream)
            if stamps.size > 1 and np.any(np.diff(stamps) < 0):
                first = int(np.argmax(np.diff(stamps) < 0))
                raise DatasetError(
                    f"{where}: {name} timestamps are not sorted (message {first + 1} is older than message {first})"
                )

    @property
    def fls_stamps_ns(self) -> NDArray[np.int64]:
        """``(K,)`` FLS stamps in nanoseconds."""
        return stream_stamps_ns(self.pings)

    @property
    def cloud_stamps_ns(self) -> NDArray[np.int64]:
        """``(M,)`` 3D-sonar stamps in nanoseconds."""
        return stream_stamps_ns(self.clouds)

    def frames(self, *, max_gap_s: float | None = None, time_offset_s: float = 0.0) -> FrameSequence:
        """Pair every cloud with its nearest FLS ping (see :func:`pair_by_timestamp`).

        Args:
            max_gap_s: drop pairs whose stamps differ by more than this many seconds; ``None`` keeps all.
            time_offset_s: seconds added to the 3D-sonar stamps before pairing.

        Returns:
            Frames in cloud order; clouds with no ping within ``max_gap_s`` are left out. The sequence builds
            each frame when it is accessed (a lazily read dataset loads its ping and cloud then).
        """
        cloud_index, fls_index, gaps = pair_by_timestamp(
            self.fls_stamps_ns, self.cloud_stamps_ns, max_gap_s=max_gap_s, time_offset_s=time_offset_s
        )
        return FrameSequence(
            self,
            np.asarray(cloud_index, dtype=np.intp),
            np.asarray(fls_index, dtype=np.intp),
            np.asarray(gaps, dtype=np.int64),
        )
