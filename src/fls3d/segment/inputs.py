"""The frame PointNet sees a cloud in: the cloud's own floor, not the sensor's mount.

PointNet has no neighbourhood: a point is "block" or "floor" from its coordinates and the cloud's max-pooled
global feature alone. In the 3D sonar's frame the floor is a plane whose height and slope are the sonar's
altitude and tilt, so a network trained over a range of mounts has to infer that plane from the global feature,
and on a cloud where it guesses a few centimetres wrong it calls the floor around the blocks "block" (measured:
``docs/design/segment.md``, "The floor-aligned input frame"). A field team's mount is never the simulator's.

:func:`floor_frame` therefore expresses every cloud in a frame fixed to its own floor, found by the baseline's
seeded RANSAC (:func:`fls3d.segment.fit_floor`): origin at the foot of the sensor on the floor, x the sensor's
forward axis projected onto the floor, z down along the floor normal (so ``z = -height above the floor``), y
completing a right-handed FRD frame. A cloud that shows no floor (too few floor points, a wall) falls back to the
nominal plane of :data:`NOMINAL_TILT` and :data:`NOMINAL_ALTITUDE`, the same way in training and inference.

:func:`column_features` gives every point the only neighbourhood a PointNet without local grouping can use: how
tall the column of points standing within :data:`COLUMN_RADIUS` of it (horizontally, on the floor) is, and how many
points it holds. A cinder block's face and a piling's foot are alike at their own height; what parts them is that
the piling goes on upwards (measured on the moved layout: ``docs/design/segment.md``, "Session 5").
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.segment.baseline import FloorPlane, as_points, fit_floor
from fls3d.segment.errors import SegmentError

__all__ = [
    "COLUMN_QUANTILE",
    "COLUMN_RADIUS",
    "INPUT_FRAMES",
    "NOMINAL_ALTITUDE",
    "NOMINAL_TILT",
    "POINT_FEATURES",
    "InputFrame",
    "column_features",
    "floor_frame",
    "to_input_frame",
]

InputFrame = Literal["sensor", "floor"]
INPUT_FRAMES: tuple[str, ...] = ("sensor", "floor")
"""``sensor``: the 3D sonar's FRD frame as recorded; ``floor``: :func:`floor_frame`."""

NOMINAL_TILT = math.radians(15.0)
"""Downward pitch of the fallback floor plane, radians (the simulator's and a typical ROV mount's)."""
NOMINAL_ALTITUDE = 0.6
"""Height of the sensor above the fallback floor plane, metres."""

POINT_FEATURES: tuple[str, ...] = ("xyz", "column")
"""``xyz``: the three coordinates only; ``column``: those plus :func:`column_features`."""
COLUMN_RADIUS = 0.15
"""Horizontal radius of a point's column, metres (a cinder block is 0.39 x 0.19 m, a piling 0.2 m across)."""
COLUMN_QUANTILE = 0.9
"""The column's top is this quantile of its points' heights (the lower one of a pair), not its highest point: the
realistic world's noise returns at random ranges put a stray point above almost every block of a raw crop
(measured on the moved layout, 4 frames: the 3rd-highest point put block columns' 90th percentile at 0.40-0.46 m,
the 0.9 quantile at 0.18-0.20 m, against 0.44-0.80 m for the piling and slab kept by the FLS filter)."""


def _nominal_plane() -> FloorPlane:
    # z down, the sonar pitched down by the tilt: the floor's downward normal leans forward in the sensor frame.
    normal = np.array([math.sin(NOMINAL_TILT), 0.0, math.cos(NOMINAL_TILT)])
    return FloorPlane(normal=normal, offset=NOMINAL_ALTITUDE, inliers=0)


def floor_frame(points: ArrayLike) -> tuple[NDArray[np.float32], FloorPlane, bool]:
    """A cloud in the frame of its own floor (module docstring).

    Args:
        points: ``(N, 3)`` points in the 3D sonar's frame (FRD, metres); may be empty.

    Returns:
        ``(N, 3)`` float32 points in the floor frame (metres; z is minus the height above the floor), the plane
        used, and whether it was found in the cloud (``False``: the nominal fallback).

    Raises:
        SegmentError: when ``points`` is not a finite ``(N, 3)`` array.
    """
    array = as_points(points)
    plane = fit_floor(array) if array.shape[0] >= 3 else None
    found = plane is not None
    if plane is None:
        plane = _nominal_plane()
    down = plane.normal / np.linalg.norm(plane.normal)
    forward = np.array([1.0, 0.0, 0.0]) - down[0] * down
    norm = float(np.linalg.norm(forward))
    if norm < 1e-6:  # the sensor looks straight down the normal: any horizontal axis will do
        forward = np.array([0.0, 1.0, 0.0]) - down[1] * down
        norm = float(np.linalg.norm(forward))
    forward /= norm
    right = np.cross(down, forward)  # FRD: x cross y = z, so y = z cross x
    origin = plane.offset * down
    rotation = np.stack([forward, right, down])
    aligned = (array - origin) @ rotation.T
    return np.ascontiguousarray(aligned, dtype=np.float32), plane, found


def to_input_frame(points: ArrayLike, frame: str) -> NDArray[np.float32]:
    """``(N, 3)`` float32 points in the network's input frame ``frame`` (:data:`INPUT_FRAMES`), metres."""
    if frame == "floor":
        return floor_frame(points)[0]
    if frame == "sensor":
        array: NDArray[Any] = np.asarray(points, dtype=np.float32)
        return array
    raise SegmentError(f"input frame must be one of {INPUT_FRAMES}, got {frame!r}")


def column_features(aligned: ArrayLike) -> NDArray[np.float32]:
    """Per point, the column of points standing around it on the floor.

    Args:
        aligned: ``(N, 3)`` points in the floor frame of :func:`floor_frame` (metres, z = minus the height).

    Returns:
        ``(N, 2)`` float32: the height above the floor of the column's top (the :data:`COLUMN_QUANTILE` quantile
        of the heights of the points within :data:`COLUMN_RADIUS` horizontally, the point itself included),
        metres, and the number of points in the column.

    Raises:
        SegmentError: when ``aligned`` is not a finite ``(N, 3)`` array.
    """
    from scipy.spatial import cKDTree

    array = as_points(aligned)
    count = array.shape[0]
    out = np.zeros((count, 2), dtype=np.float32)
    if count == 0:
        return out
    height = -array[:, 2]
    pairs = cKDTree(array[:, :2]).query_pairs(COLUMN_RADIUS, output_type="ndarray")
    own = np.arange(count)
    first = np.concatenate([own, pairs[:, 0], pairs[:, 1]])
    second = np.concatenate([own, pairs[:, 1], pairs[:, 0]])
    # Group each point's neighbours, lowest first; the top is the COLUMN_QUANTILE-th of its group.
    order = np.lexsort((height[second], first))
    starts = np.searchsorted(first[order], own, side="left")
    sizes = np.bincount(first, minlength=count)
    pick = starts + np.floor(COLUMN_QUANTILE * (sizes - 1)).astype(np.int64)
    out[:, 0] = height[second[order][pick]]
    out[:, 1] = sizes
    return out
