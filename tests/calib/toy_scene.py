"""A small, fast stand-in for the simulator: blocks seen from above by both sonars, with a known theta.

FLS image: bright filled rotated rectangles (the block tops) drawn through ``project_points`` with the true theta
into a FanGeometry fan, on Rayleigh speckle. Cloud: points on the block tops and sides with Gaussian noise,
clumped clutter, sparse outliers and optionally a seafloor plane.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, CornerLabel, Dataset, FlsPing, Truth
from fls3d.geometry import Calibration, FanGeometry, project_points

BLOCKS = (
    # centre x, centre y (m, 3D-sonar frame), yaw (rad)
    (2.4, -0.7, 0.3),
    (2.9, 0.4, -0.5),
    (3.6, -0.2, 1.1),
    (4.1, 0.8, 0.1),
)
BLOCK_SIZE = (0.4, 0.2)
FLOOR_Z = 1.2
TOY_VFOV = math.radians(70.0)
BLOCK_HEIGHT = 0.2


@dataclass(frozen=True)
class ToyFrame:
    image: NDArray[np.uint8]
    points: NDArray[np.float32]
    corners: NDArray[np.float64]  # (n_blocks, 4, 3)


def block_corners(cx: float, cy: float, yaw: float) -> NDArray[np.float64]:
    half_l, half_w = BLOCK_SIZE[0] / 2, BLOCK_SIZE[1] / 2
    local = np.array([[half_l, half_w], [half_l, -half_w], [-half_l, -half_w], [-half_l, half_w]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def moved_blocks(frame: int, *, speed: float = 0.01) -> list[tuple[float, float, float]]:
    """Blocks as seen at frame ``frame``: the vehicle creeps forward (``speed`` m per frame) and yaws a little."""
    dx = -speed * (frame + 1.5 * math.sin(1.3 * frame))
    yaw = 0.004 * math.sin(0.3 * frame) + 2.0 * speed * math.sin(0.9 * frame)
    c, s = math.cos(yaw), math.sin(yaw)
    moved = []
    for cx, cy, byaw in BLOCKS:
        x, y = cx + dx, cy
        moved.append((c * x - s * y, s * x + c * y, byaw + yaw))
    return moved


def render_frame(
    theta: Calibration,
    fan: FanGeometry,
    rng: np.random.Generator,
    *,
    blocks: list[tuple[float, float, float]] | None = None,
    floor: bool = False,
    clutter: bool = True,
    noise_m: float = 0.01,
) -> ToyFrame:
    blocks = blocks if blocks is not None else list(BLOCKS)
    image = rng.rayleigh(18.0, size=fan.shape)
    corners3 = []
    for cx, cy, yaw in blocks:
        corners = block_corners(cx, cy, yaw)
        dense = np.concatenate([np.linspace(corners[i], corners[(i + 1) % 4], 24, endpoint=False) for i in range(4)])
        projection = project_points(dense, theta, fan)
        polygon = np.round((projection.uv - 0.5) * 8).astype(np.int32)
        layer = np.zeros(fan.shape, dtype=np.uint8)
        cv2.fillPoly(layer, [polygon], 1, lineType=cv2.LINE_8, shift=3)
        image = np.where(layer > 0, rng.normal(200.0, 20.0, size=fan.shape), image)
        corners3.append(np.column_stack([corners, np.full(4, FLOOR_Z - BLOCK_HEIGHT)]))
    image = np.clip(image, 0, 255).astype(np.uint8)
    image[~fan.fan_mask] = 0

    parts = []
    for cx, cy, yaw in blocks:
        corners = block_corners(cx, cy, yaw)
        a, b = rng.random((160, 1)), rng.random((160, 1))
        top = corners[0] + a * (corners[1] - corners[0]) + b * (corners[3] - corners[0])
        parts.append(np.column_stack([top, np.full(160, FLOOR_Z - BLOCK_HEIGHT)]))
        edge = rng.integers(0, 4, 120)
        t = rng.random((120, 1))
        side = corners[edge] + t * (corners[(edge + 1) % 4] - corners[edge])
        parts.append(np.column_stack([side, FLOOR_Z - BLOCK_HEIGHT * rng.random(120)]))
    cloud = np.concatenate(parts)
    cloud[:, :2] += rng.normal(0.0, noise_m, size=(cloud.shape[0], 2))
    if clutter:
        for _ in range(3):
            centre = np.array([rng.uniform(1.5, 5.0), rng.uniform(-1.5, 1.5), rng.uniform(0.3, 1.0)])
            parts_clump = centre + rng.normal(0.0, 0.05, size=(25, 3))
            cloud = np.concatenate([cloud, parts_clump])
        sparse = np.column_stack([rng.uniform(1.0, 5.5, 80), rng.uniform(-2.5, 2.5, 80), rng.uniform(0.0, FLOOR_Z, 80)])
        cloud = np.concatenate([cloud, sparse])
    if floor:
        grid = np.column_stack([rng.uniform(1.0, 5.5, 2500), rng.uniform(-2.5, 2.5, 2500)])
        cloud = np.concatenate([cloud, np.column_stack([grid, FLOOR_Z + rng.normal(0, 0.01, 2500)])])
    return ToyFrame(image=image, points=cloud.astype(np.float32), corners=np.array(corners3))


def toy_dataset(
    n_frames: int,
    theta: Calibration,
    *,
    fan: FanGeometry | None = None,
    seed: int = 0,
    floor: bool = False,
    time_offset_s: float = 0.0,
    period_s: float = 0.2,
    speed: float = 0.01,
) -> Dataset:
    """``n_frames`` frames of the moving toy scene; clouds stamped on the 3D-sonar clock (``-time_offset_s``).

    The toy image draws every block whatever its elevation (no vertical beam: the blocks lie 20-30 deg below
    the sonar's plane, the clutter up to it), so the dataset's fan says so with a 70 deg vertical aperture;
    otherwise the point selection's elevation gate would rightly drop what a 20 deg FLS could not hear.
    """
    fan = dataclasses.replace(fan or FanGeometry(height=300), vfov=TOY_VFOV)
    rng = np.random.default_rng(seed)
    pings, clouds, labels = [], [], []
    start = 1_700_000_000_000_000_000
    for k in range(n_frames):
        frame = render_frame(theta, fan, rng, blocks=moved_blocks(k, speed=speed), floor=floor)
        stamp = start + round(k * period_s * 1e9)
        pings.append(FlsPing(stamp_ns=stamp, image=frame.image, source=f"toy/{k}"))
        clouds.append(Cloud(stamp_ns=stamp - round(time_offset_s * 1e9), points=frame.points, source=f"toy/{k}.ply"))
        corners = frame.corners[0]
        uv = project_points(corners, theta, fan).uv
        labels.append(CornerLabel(cloud_index=k, fls_index=k, fls_uv=uv, points=corners))
    return Dataset(
        fan=fan,
        pings=pings,
        clouds=clouds,
        truth=Truth(calibration=theta, time_offset_s=time_offset_s),
        corner_labels=labels,
    )
