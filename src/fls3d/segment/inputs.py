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
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.segment.baseline import FloorPlane, fit_floor
from fls3d.segment.errors import SegmentError

__all__ = ["INPUT_FRAMES", "NOMINAL_ALTITUDE", "NOMINAL_TILT", "InputFrame", "floor_frame", "to_input_frame"]

InputFrame = Literal["sensor", "floor"]
INPUT_FRAMES: tuple[str, ...] = ("sensor", "floor")
"""``sensor``: the 3D sonar's FRD frame as recorded; ``floor``: :func:`floor_frame`."""

NOMINAL_TILT = math.radians(15.0)
"""Downward pitch of the fallback floor plane, radians (the simulator's and a typical ROV mount's)."""
NOMINAL_ALTITUDE = 0.6
"""Height of the sensor above the fallback floor plane, metres."""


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
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise SegmentError(f"points must be an (N, 3) array in metres, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise SegmentError("points must be finite (drop NaN and infinite points first)")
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
