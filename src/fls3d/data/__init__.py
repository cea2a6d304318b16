"""The shared types of fls3d, below everything that uses them.

``fls3d.io`` produces these types from files; ``calib``, ``denoise``, ``evaluate``, ``sim`` and ``report``
consume them. Nothing here reads or writes a file.
"""

from fls3d.data.errors import DatasetError
from fls3d.data.lazy import FrameSequence, LazyStream, stream_stamps_ns
from fls3d.data.pairing import NS_PER_S, pair_by_timestamp
from fls3d.data.selection import parse_frame_slice, spread_positions
from fls3d.data.types import Cloud, CornerLabel, Dataset, FlsPing, Frame, PointLabel, Sonar3DInfo, Truth

__all__ = [
    "NS_PER_S",
    "Cloud",
    "CornerLabel",
    "Dataset",
    "DatasetError",
    "FlsPing",
    "Frame",
    "FrameSequence",
    "LazyStream",
    "PointLabel",
    "Sonar3DInfo",
    "Truth",
    "pair_by_timestamp",
    "parse_frame_slice",
    "spread_positions",
    "stream_stamps_ns",
]
