"""Rigid transforms (SE3 as 4 x 4 homogeneous matrices) and the FRD <-> FLU frame change.

Rotations use the aerospace Z-Y-X convention in FRD: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; positive yaw
turns +x towards +y (starboard), positive pitch raises the nose (+x towards -z, i.e. up), positive roll dips the
starboard side. A pose ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``: ``p_a = T_a_b @ p_b``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry._validate import as_points
from fls3d.geometry.errors import GeometryError

__all__ = [
    "FRD_TO_FLU",
    "apply",
    "frd_to_flu",
    "invert",
    "make_pose",
    "rotation_rpy",
    "rpy_from_rotation",
]

FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
"""Change of basis from FRD (x forward, y starboard, z down) to REP-103 FLU; it is its own inverse."""


def rotation_rpy(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """3 x 3 rotation from roll, pitch, yaw in radians (Z-Y-X, FRD; see the module docstring)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rotation: NDArray[np.float64] = rz @ ry @ rx
    return rotation


def rpy_from_rotation(rotation: ArrayLike) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_rpy` (roll, pitch, yaw in radians; pitch in [-pi/2, pi/2])."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise GeometryError(f"rotation must be 3 x 3, got shape {r.shape}")
    pitch = -math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return roll, pitch, yaw


def make_pose(
    translation: ArrayLike = (0.0, 0.0, 0.0), *, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0
) -> NDArray[np.float64]:
    """4 x 4 pose from a translation (metres) and roll, pitch, yaw (radians)."""
    t = np.asarray(translation, dtype=np.float64).reshape(-1)
    if t.shape != (3,):
        raise GeometryError(f"translation must hold 3 values, got {t.size}")
    pose = np.eye(4)
    pose[:3, :3] = rotation_rpy(roll, pitch, yaw)
    pose[:3, 3] = t
    return pose


def _as_pose(pose: ArrayLike, name: str) -> NDArray[np.float64]:
    matrix = np.asarray(pose, dtype=np.float64)
    if matrix.shape != (4, 4):
        raise GeometryError(f"{name} must be a 4 x 4 homogeneous matrix, got shape {matrix.shape}")
    return matrix


def invert(pose: ArrayLike) -> NDArray[np.float64]:
    """Inverse of a rigid 4 x 4 pose."""
    matrix = _as_pose(pose, "pose")
    inverse = np.eye(4)
    inverse[:3, :3] = matrix[:3, :3].T
    inverse[:3, 3] = -matrix[:3, :3].T @ matrix[:3, 3]
    return inverse


def apply(pose: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Map ``(N, 3)`` points from a pose's child frame into its parent frame: ``R p + t``."""
    matrix = _as_pose(pose, "pose")
    xyz = as_points(points, min_columns=3)[:, :3]
    result: NDArray[np.float64] = xyz @ matrix[:3, :3].T + matrix[:3, 3]
    return result


def frd_to_flu(pose: ArrayLike) -> NDArray[np.float64]:
    """Express a pose between two FRD frames as the same physical pose between their FLU counterparts."""
    matrix = _as_pose(pose, "pose")
    change = np.eye(4)
    change[:3, :3] = FRD_TO_FLU
    result: NDArray[np.float64] = change @ matrix @ change
    return result
