"""Sensor geometry: the FLS fan, the paper's calibration model theta, and rigid transforms."""

from fls3d.geometry.calibration import (
    TOML_KEYS,
    TOML_TABLE,
    Calibration,
    Projection,
    ThetaBlock,
    inside_fan,
    project_many,
    project_points,
    project_xy,
)
from fls3d.geometry.errors import GeometryError
from fls3d.geometry.fan import FanGeometry
from fls3d.geometry.transforms import (
    FRD_TO_FLU,
    apply,
    frd_to_flu,
    invert,
    make_pose,
    rotation_rpy,
    rpy_from_rotation,
)

__all__ = [
    "FRD_TO_FLU",
    "TOML_KEYS",
    "TOML_TABLE",
    "Calibration",
    "FanGeometry",
    "GeometryError",
    "Projection",
    "ThetaBlock",
    "apply",
    "frd_to_flu",
    "inside_fan",
    "invert",
    "make_pose",
    "project_many",
    "project_points",
    "project_xy",
    "rotation_rpy",
    "rpy_from_rotation",
]
