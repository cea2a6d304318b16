"""Readers and writers: the native layout, the paper's snapshots, bags, .sonar recordings, safe loading.

They produce the types of :mod:`fls3d.data`; nothing in the core imports this package.
"""

from fls3d.io.atomic import atomic_directory, atomic_write_bytes, atomic_write_text
from fls3d.io.calibration_file import read_calibration, write_calibration_toml
from fls3d.io.detect import detect_layout, read_dataset
from fls3d.io.errors import DatasetError
from fls3d.io.native import read_native, write_native
from fls3d.io.ply import read_ply, write_ply
from fls3d.io.reference import read_snapshot, write_snapshot
from fls3d.io.safe_pickle import load_npy, load_point_clouds

__all__ = [
    "DatasetError",
    "atomic_directory",
    "atomic_write_bytes",
    "atomic_write_text",
    "detect_layout",
    "load_npy",
    "load_point_clouds",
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
