"""The FLS mount: the pose of the FLS relative to the 3D sonar, six numbers in metres and radians.

Convention (issue 13): ``(x, y, z)`` is the FLS origin in the 3D sonar's FRD frame, metres; the FLS axes are the
3D sonar's turned by yaw, then pitch, then roll (Z-Y-X aerospace, :func:`~fls3d.geometry.rotation_rpy`): a
positive yaw turns the FLS boresight to starboard, a positive pitch raises its nose, a positive roll dips its
starboard side. The pose as a matrix is ``T_sonar3d_fls`` (maps FLS coordinates into the 3D-sonar frame).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry.errors import GeometryError
from fls3d.geometry.transforms import invert, make_pose, rpy_from_rotation

__all__ = ["POSE_NAMES", "TAPE_ANGLE_ACCURACY", "TAPE_LENGTH_ACCURACY", "MountPose"]

POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
"""The six pose components in their canonical order (metres, metres, metres, radians, radians, radians)."""

TAPE_LENGTH_ACCURACY = 0.01
"""One-sigma accuracy of a tape-measured mount offset, metres: the default accuracy of a measured mount."""
TAPE_ANGLE_ACCURACY = 0.0087
"""One-sigma accuracy of a tape- or level-measured mount roll or pitch, radians (about 0.5 deg)."""


@dataclass(frozen=True)
class MountPose:
    """Pose of the FLS in the 3D sonar's FRD frame (see the module docstring).

    Attributes:
        x, y, z: FLS origin in the 3D-sonar frame, metres (forward, starboard, down).
        roll, pitch, yaw: FLS axes relative to the 3D sonar's, radians (Z-Y-X; pitch in (-pi/2, pi/2)).
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in POSE_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
                raise GeometryError(f"mount {name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise GeometryError(f"mount {name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if abs(self.pitch) >= math.pi / 2:
            raise GeometryError(f"mount pitch must lie in (-pi/2, pi/2) rad, got {self.pitch}")

    @classmethod
    def from_array(cls, values: ArrayLike) -> MountPose:
        """Build from ``[x, y, z, roll, pitch, yaw]`` (m, m, m, rad, rad, rad)."""
        array = np.asarray(values, dtype=np.float64).reshape(-1)
        if array.shape != (6,):
            raise GeometryError(f"a mount pose needs 6 values (x, y, z, roll, pitch, yaw), got {array.size}")
        return cls(*(float(value) for value in array))

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, z, roll, pitch, yaw]`` as float64 ``(6,)``."""
        return np.array([getattr(self, name) for name in POSE_NAMES], dtype=np.float64)

    def to_dict(self) -> dict[str, float]:
        """``{x, y, z, roll, pitch, yaw}`` in metres and radians (the ``pose`` table of calibration files)."""
        return {name: float(getattr(self, name)) for name in POSE_NAMES}

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], *, source: str = "pose") -> MountPose:
        """Inverse of :meth:`to_dict`; ``source`` names the file or table in error messages."""
        missing = [name for name in POSE_NAMES if name not in table]
        if missing:
            raise GeometryError(f"{source}: pose lacks {', '.join(missing)}")
        try:
            return cls(*(table[name] for name in POSE_NAMES))
        except GeometryError as error:
            raise GeometryError(f"{source}: {error}") from error

    def matrix(self) -> NDArray[np.float64]:
        """``T_sonar3d_fls`` (4 x 4): ``p_sonar3d = R p_fls + t``."""
        return make_pose((self.x, self.y, self.z), roll=self.roll, pitch=self.pitch, yaw=self.yaw)

    def sonar3d_to_fls(self) -> NDArray[np.float64]:
        """``T_fls_sonar3d`` (4 x 4): ``p_fls = R^T (p_sonar3d - t)``."""
        return invert(self.matrix())

    @classmethod
    def from_matrix(cls, pose: ArrayLike) -> MountPose:
        """From ``T_sonar3d_fls`` (4 x 4 rigid)."""
        matrix = np.asarray(pose, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.isfinite(matrix).all():
            raise GeometryError(f"a mount pose matrix must be a finite 4 x 4 array, got shape {matrix.shape}")
        roll, pitch, yaw = rpy_from_rotation(matrix[:3, :3])
        return cls(float(matrix[0, 3]), float(matrix[1, 3]), float(matrix[2, 3]), roll, pitch, yaw)

    @classmethod
    def from_sonar3d_to_fls(cls, pose: ArrayLike) -> MountPose:
        """From ``T_fls_sonar3d`` (the simulator's truth ``sonar3d_to_fls``)."""
        matrix = np.asarray(pose, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.isfinite(matrix).all():
            raise GeometryError(f"sonar3d_to_fls must be a finite 4 x 4 array, got shape {matrix.shape}")
        return cls.from_matrix(invert(matrix))
