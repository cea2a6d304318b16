"""Sensor geometry: the FLS fan, the paper's calibration model theta, the full model (rigid6), rigid transforms."""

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
from fls3d.geometry.mount import POSE_NAMES, TAPE_ANGLE_ACCURACY, TAPE_LENGTH_ACCURACY, MountPose
from fls3d.geometry.rigid6 import (
    MODEL_NAMES,
    RIGID6_NAMES,
    Rigid6,
    calibration_from_rigid6,
    fit_theta,
    project_rigid6,
    rigid6_from_calibration,
    rigid6_from_theta,
    theta_in_plane,
)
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
    "MODEL_NAMES",
    "POSE_NAMES",
    "RIGID6_NAMES",
    "TAPE_ANGLE_ACCURACY",
    "TAPE_LENGTH_ACCURACY",
    "TOML_KEYS",
    "TOML_TABLE",
    "Calibration",
    "FanGeometry",
    "GeometryError",
    "MountPose",
    "Projection",
    "Rigid6",
    "ThetaBlock",
    "apply",
    "calibration_from_rigid6",
    "fit_theta",
    "frd_to_flu",
    "inside_fan",
    "invert",
    "make_pose",
    "project_many",
    "project_points",
    "project_rigid6",
    "project_xy",
    "rigid6_from_calibration",
    "rigid6_from_theta",
    "rotation_rpy",
    "rpy_from_rotation",
    "theta_in_plane",
]
