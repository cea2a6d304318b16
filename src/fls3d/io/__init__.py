"""Datasets: in-memory types, the native layout, the paper's snapshots, and safe loading."""

from fls3d.io.dataset import (
    Cloud,
    CornerLabel,
    Dataset,
    FlsPing,
    Frame,
    PointLabel,
    Sonar3DInfo,
    Truth,
    pair_by_timestamp,
)
from fls3d.io.errors import DatasetError

__all__ = [
    "Cloud",
    "CornerLabel",
    "Dataset",
    "DatasetError",
    "FlsPing",
    "Frame",
    "PointLabel",
    "Sonar3DInfo",
    "Truth",
    "pair_by_timestamp",
]
