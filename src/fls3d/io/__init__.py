"""Datasets: in-memory types, the native layout, the paper's snapshots, and safe loading."""

from fls3d.io.atomic import atomic_directory, atomic_write_bytes, atomic_write_text
from fls3d.io.calibration_file import read_calibration, write_calibration_toml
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
from fls3d.io.detect import detect_layout, read_dataset
from fls3d.io.errors import DatasetError
from fls3d.io.native import read_native, write_native
from fls3d.io.ply import read_ply, write_ply
from fls3d.io.reference import read_snapshot, write_snapshot
from fls3d.io.safe_pickle import load_npy, load_point_clouds
from fls3d.io.slicing import parse_frame_slice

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
    "atomic_directory",
    "atomic_write_bytes",
    "atomic_write_text",
    "detect_layout",
    "load_npy",
    "load_point_clouds",
    "pair_by_timestamp",
    "parse_frame_slice",
    "read_calibration",
    "read_dataset",
    "read_native",
    "read_ply",
    "read_snapshot",
    "write_calibration_toml",
    "write_native",
    "write_ply",
    "write_snapshot",
]
