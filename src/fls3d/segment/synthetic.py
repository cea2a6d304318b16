"""Synthetic training clouds (paper, section IV.A), in the 3D sonar's frame (FRD, metres), numpy only.

A cloud holds the four cinder blocks in a field arrangement: each block's surface is sampled uniformly, then
the faces turned away from the sensor and the bottom face (toward the substrate) are removed, which models
self-occlusion and the acoustic shadow. Noise is drawn from a Gaussian centred on the block structure, and any
candidate closer than ``min_noise_distance`` to a block point is rejected, so noise fills the volume around the
blocks rather than the blocks themselves. A fraction of the clouds is left undegraded.

Two additions to the paper's recipe, because the clouds PointNet sees at evaluation hold them:

* a seafloor, sampled on the sonar's own beam grid (so its density falls with range as in a real cloud), with
  the floor under and behind each block (its acoustic shadow) removed; and kept whole, only near the blocks
  (what the FLS mask leaves), or not at all;
* random rig geometry (altitude, tilt, heading) and block positions, so the network does not learn one layout;
* in the degraded clouds, the realistic world's other returns, all labelled background: noise returns at a
  uniform random range on random beams of the sonar's grid (pixels with no echo that report one anyway),
  surface returns moved along their beam by 0.35-2.5 m (flicker to another echo, spurious isolated echoes), and
  an unlabelled piling (a vertical cylinder) standing somewhere in the fan.

Everything is drawn from ``SeedSequence(seed, spawn_key=(index,))``: cloud ``i`` depends on the seed and ``i``
only, so a longer run extends a shorter one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fls3d.segment.errors import SegmentError

__all__ = ["SyntheticCloud", "SyntheticSettings", "synthetic_cloud", "synthetic_clouds"]

_BLOCK_SIZE = (0.397, 0.194, 0.194)  # length, width, height of a cinder block (as the simulator's), metres


@dataclass(frozen=True)
class SyntheticSettings:
    """How synthetic clouds are drawn (lengths in metres, angles in radians).

    Attributes:
        n_blocks: blocks in the field.
        block_size: length, width, height of one block.
        field_range: range of the field centre ahead of the sensor, ``(min, max)``.
        field_spread: half-size of the square in which block centres are drawn around the field centre.
        altitude: sensor height above the floor, ``(min, max)``.
        tilt: sensor pitch down, ``(min, max)``.
        surface_spacing: mean spacing of the sampled block surface points, ``(min, max)`` (drawn per cloud, so
            the block share of a cloud varies as it does with range and beam grid).
        range_noise: standard deviation of the jitter added to block and floor points.
        noise_points: number of noise points of a degraded cloud, ``(min, max)``.
        noise_sigma: standard deviation of the Gaussian noise around the block structure, ``(min, max)``.
        min_noise_distance: noise candidates closer than this to a block point are rejected.
        undegraded_fraction: fraction of the clouds left without noise.
        floor_modes: probabilities of (whole floor, floor near the blocks only, no floor).
        floor_beams: azimuth x elevation beams of the floor grid (the Water Linked 3D-15's 256 x 64 by default).
        hfov, vfov: the sensor's fields of view for the floor grid.
        range_max: the floor is cut at this range (the FLS working range).
        near_floor_margin: "near the blocks" means within this horizontal distance of a block's footprint.
        empty_returns: noise returns per cloud as a share of the beam grid, ``(min, max)`` (drawn per cloud; only
            those within ``range_max`` are kept).
        spurious: share of the block and floor returns moved along their beam, ``(min, max)``.
        spurious_extent: ``(min, max)`` of that move, metres (log-uniform; 80 % nearer, 20 % farther).
        piling_probability: probability that a cloud holds an unlabelled piling (radius 0.1 m, 3-5.5 m out).
    """

    n_blocks: int = 4
    block_size: tuple[float, float, float] = _BLOCK_SIZE
    field_range: tuple[float, float] = (1.5, 4.0)
    field_spread: float = 0.9
    altitude: tuple[float, float] = (0.45, 0.8)
    tilt: tuple[float, float] = (math.radians(10.0), math.radians(20.0))
    surface_spacing: tuple[float, float] = (0.015, 0.04)
    range_noise: float = 0.01
    noise_points: tuple[int, int] = (50, 600)
    noise_sigma: tuple[float, float] = (0.3, 1.2)
    min_noise_distance: float = 0.04
    undegraded_fraction: float = 0.15
    floor_modes: tuple[float, float, float] = (0.5, 0.3, 0.2)
    floor_beams: tuple[int, int] = (256, 64)
    hfov: float = math.radians(90.0)
    vfov: float = math.radians(40.0)
    range_max: float = 6.0
    near_floor_margin: float = 0.3
    empty_returns: tuple[float, float] = (0.0, 0.06)
    spurious: tuple[float, float] = (0.0, 0.15)
    spurious_extent: tuple[float, float] = (0.35, 2.5)
    piling_probability: float = 0.5

    def __post_init__(self) -> None:
        if not (isinstance(self.n_blocks, int) and self.n_blocks >= 1):
            raise SegmentError(f"n_blocks must be an integer >= 1, got {self.n_blocks!r}")
        if len(self.floor_modes) != 3 or min(self.floor_modes) < 0 or not math.isclose(sum(self.floor_modes), 1.0):
            raise SegmentError(f"floor_modes must be 3 probabilities summing to 1, got {self.floor_modes}")
        if not 0.0 <= self.undegraded_fraction <= 1.0:
            raise SegmentError(f"undegraded_fraction must lie in [0, 1], got {self.undegraded_fraction}")
        if min(self.surface_spacing) <= 0 or self.min_noise_distance < 0:
            raise SegmentError("surface_spacing must be > 0 and min_noise_distance >= 0 metres")
        if not 0.0 <= self.piling_probability <= 1.0:
            raise SegmentError(f"piling_probability must lie in [0, 1], got {self.piling_probability}")
        if not (0 < self.spurious_extent[0] <= self.spurious_extent[1]):
            raise SegmentError(f"spurious_extent must be (min, max) with 0 < min <= max, got {self.spurious_extent}")
        for name in ("field_range", "altitude", "tilt", "noise_points", "noise_sigma", "empty_returns", "spurious"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
                raise SegmentError(f"{name} must be (min, max) with 0 <= min <= max, got {getattr(self, name)}")


@dataclass(frozen=True)
class SyntheticCloud:
    """One synthetic cloud.

    Attributes:
        points: ``(N, 3)`` float32 points in the sensor frame (FRD, metres).
        labels: ``(N,)`` uint8, 1 for block points and 0 for everything else (floor, noise).
        degraded: False for the clouds left without noise.
    """

    points: NDArray[np.float32]
    labels: NDArray[np.uint8]
    degraded: bool


def _rotation_z(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _block_surface(
    center: NDArray[np.float64], yaw: float, size: tuple[float, float, float], spacing: float, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Uniform samples of the box's six faces in a level frame (z down): ``(points, outward normals)``."""
    half = np.asarray(size, dtype=np.float64) / 2.0
    points = []
    normals = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        area = 4.0 * half[others[0]] * half[others[1]]
        count = max(4, round(area / spacing**2))
        for sign in (1.0, -1.0):
            local = rng.uniform(-1.0, 1.0, size=(count, 3)) * half
            local[:, axis] = sign * half[axis]
            normal = np.zeros((count, 3))
            normal[:, axis] = sign
            points.append(local)
            normals.append(normal)
    rotation = _rotation_z(yaw)
    return np.concatenate(points) @ rotation.T + center, np.concatenate(normals) @ rotation.T


def synthetic_cloud(settings: SyntheticSettings, rng: np.random.Generator) -> SyntheticCloud:
    """Draw one synthetic cloud (see the module docstring); ``rng`` supplies every random draw."""
    altitude = float(rng.uniform(*settings.altitude))
    tilt = float(rng.uniform(*settings.tilt))
    # Level frame: origin at the sensor, x ahead (horizontal), y starboard, z down; the floor is z = altitude.
    field_range = float(rng.uniform(*settings.field_range))
    field_bearing = float(rng.uniform(-0.35, 0.35))
    field_center = np.array([field_range * math.cos(field_bearing), field_range * math.sin(field_bearing)])
    length, _, height = settings.block_size
    centers: list[NDArray[np.float64]] = []
    for _ in range(200 * settings.n_blocks):
        if len(centers) == settings.n_blocks:
            break
        candidate = field_center + rng.uniform(-settings.field_spread, settings.field_spread, size=2)
        if all(np.hypot(*(candidate - other)) > 1.2 * length for other in centers):
            centers.append(candidate)
    yaws = rng.uniform(-math.pi, math.pi, size=len(centers))

    spacing = float(rng.uniform(*settings.surface_spacing))
    block_points = []
    for center_xy, yaw in zip(centers, yaws, strict=True):
        center = np.array([center_xy[0], center_xy[1], altitude - height / 2.0])
        points, normals = _block_surface(center, float(yaw), settings.block_size, spacing, rng)
        toward_sensor = -points  # the sensor sits at the origin
        facing = np.einsum("ij,ij->i", normals, toward_sensor) > 0
        not_bottom = normals[:, 2] < 0.5  # the bottom face (normal +z, down) lies on the substrate
        block_points.append(points[facing & not_bottom])
    blocks = np.concatenate(block_points) if block_points else np.zeros((0, 3))
    blocks = blocks + rng.normal(0.0, settings.range_noise, size=blocks.shape)

    floor = _floor(settings, altitude, tilt, centers, yaws, rng)
    degraded = bool(rng.uniform() >= settings.undegraded_fraction)
    noise = _noise(settings, blocks, altitude, rng) if degraded else np.zeros((0, 3))

    # The realistic world's returns are degradation too: an undegraded cloud holds only blocks and floor.
    piling = _piling(settings, altitude, spacing, rng) if degraded else np.zeros((0, 3))
    level = np.concatenate([blocks, floor, piling])
    labels = np.concatenate([np.ones(len(blocks), dtype=np.uint8), np.zeros(len(floor) + len(piling), dtype=np.uint8)])
    # Sensor frame: the sensor's x axis points `tilt` below the horizon, (cos t, 0, sin t) in the level frame.
    c, s = math.cos(tilt), math.sin(tilt)
    to_sensor = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    sensor = level @ to_sensor.T
    if degraded:
        sensor, labels = _spurious(settings, sensor, labels, rng)
        sensor = np.concatenate([sensor, noise @ to_sensor.T, _empty_returns(settings, rng)])
    labels = np.concatenate([labels, np.zeros(len(sensor) - len(labels), dtype=np.uint8)])
    order = rng.permutation(len(sensor))
    return SyntheticCloud(
        points=np.ascontiguousarray(sensor[order], dtype=np.float32), labels=labels[order], degraded=degraded
    )


def _floor(
    settings: SyntheticSettings,
    altitude: float,
    tilt: float,
    centers: list[NDArray[np.float64]],
    yaws: NDArray[np.float64],
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    mode = int(rng.choice(3, p=np.asarray(settings.floor_modes)))
    if mode == 2:
        return np.zeros((0, 3))
    n_az, n_el = settings.floor_beams
    azimuth = np.linspace(-settings.hfov / 2, settings.hfov / 2, n_az)
    elevation = np.linspace(-settings.vfov / 2, settings.vfov / 2, n_el) + tilt  # beam depression in the level frame
    az_grid, el_grid = np.meshgrid(azimuth, elevation)
    down = el_grid.ravel() > math.radians(1.0)
    az, el = az_grid.ravel()[down], el_grid.ravel()[down]
    slant = altitude / np.sin(el)
    horizontal = slant * np.cos(el)
    floor = np.column_stack([horizontal * np.cos(az), horizontal * np.sin(az), np.full(az.size, altitude)])
    floor = floor[slant <= settings.range_max]
    floor[:, 2] += rng.normal(0.0, settings.range_noise, size=len(floor))
    length, width, height = settings.block_size
    hidden = np.zeros(len(floor), dtype=bool)
    near = np.zeros(len(floor), dtype=bool)
    for center, yaw in zip(centers, yaws, strict=True):
        local = (floor[:, :2] - center) @ _rotation_z(float(yaw))[:2, :2]
        inside = (np.abs(local[:, 0]) <= length / 2) & (np.abs(local[:, 1]) <= width / 2)
        # The block's shadow: the floor behind it, out to where a ray grazing its top edge lands.
        distance = np.hypot(*center)
        shadow_end = distance * altitude / max(altitude - height, 1e-3)
        bearing = np.arctan2(floor[:, 1], floor[:, 0]) - math.atan2(center[1], center[0])
        half_angle = math.atan2(max(length, width) / 2, distance)
        radius = np.hypot(floor[:, 0], floor[:, 1])
        shadow = (np.abs(bearing) <= half_angle) & (radius >= distance) & (radius <= shadow_end)
        hidden |= inside | shadow
        near |= (np.abs(local[:, 0]) <= length / 2 + settings.near_floor_margin) & (
            np.abs(local[:, 1]) <= width / 2 + settings.near_floor_margin
        )
    keep = ~hidden if mode == 0 else (~hidden & near)
    return floor[keep]


def _piling(
    settings: SyntheticSettings, altitude: float, spacing: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """The sensor-facing half of a vertical cylinder from the floor up to 1 m above the sensor (level frame)."""
    if rng.uniform() >= settings.piling_probability:
        return np.zeros((0, 3))
    radius, distance, bearing = 0.1, float(rng.uniform(3.0, 5.5)), float(rng.uniform(-0.75, 0.75))
    axis = np.array([distance * math.cos(bearing), distance * math.sin(bearing)])
    height = altitude + 1.0
    count = max(8, round(math.pi * radius * height / spacing**2))
    angle = bearing + math.pi + rng.uniform(-math.pi / 2, math.pi / 2, count)  # the half facing the sensor
    z = rng.uniform(-1.0, altitude, count)
    points = np.column_stack([axis[0] + radius * np.cos(angle), axis[1] + radius * np.sin(angle), z])
    points[:, :2] += rng.normal(0.0, settings.range_noise, size=(count, 2))
    return points


def _spurious(
    settings: SyntheticSettings, sensor: NDArray[np.float64], labels: NDArray[np.uint8], rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """Move a share of the returns along their beam (flicker, isolated echoes): they become background."""
    share = float(rng.uniform(*settings.spurious))
    moved = rng.uniform(size=len(sensor)) < share
    if not moved.any():
        return sensor, labels
    low, high = settings.spurious_extent
    jump = np.exp(rng.uniform(math.log(low), math.log(high), int(moved.sum())))
    jump = np.where(rng.uniform(size=jump.size) < 0.8, -jump, jump)
    radius = np.linalg.norm(sensor[moved], axis=1)
    new_radius = np.clip(radius + jump, 0.3, None)
    result = sensor.copy()
    result[moved] *= (new_radius / np.maximum(radius, 1e-9))[:, None]
    labels = labels.copy()
    labels[moved] = 0
    keep = np.linalg.norm(result, axis=1) <= settings.range_max
    return result[keep], labels[keep]


def _empty_returns(settings: SyntheticSettings, rng: np.random.Generator) -> NDArray[np.float64]:
    """Noise returns on random beams of the grid at a uniform range in 0.3-10 m, kept within ``range_max``."""
    n_az, n_el = settings.floor_beams
    count = int(rng.uniform(*settings.empty_returns) * n_az * n_el)
    azimuth = rng.uniform(-settings.hfov / 2, settings.hfov / 2, count)
    elevation = rng.uniform(-settings.vfov / 2, settings.vfov / 2, count)
    distance = rng.uniform(0.3, 10.0, count)
    directions = np.column_stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    points = directions * distance[:, None]
    return points[distance <= settings.range_max]


def _noise(
    settings: SyntheticSettings, blocks: NDArray[np.float64], altitude: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    count = int(rng.integers(settings.noise_points[0], settings.noise_points[1] + 1))
    if count == 0 or len(blocks) == 0:
        return np.zeros((0, 3))
    sigma = float(rng.uniform(*settings.noise_sigma))
    centre = blocks.mean(axis=0)
    tree = cKDTree(blocks)
    kept: list[NDArray[np.float64]] = []
    total = 0
    for _ in range(10):
        candidates = centre + rng.normal(0.0, sigma, size=(2 * count, 3))
        distance, _ = tree.query(candidates, k=1)
        # Nothing echoes from below the substrate.
        accepted = candidates[(distance >= settings.min_noise_distance) & (candidates[:, 2] < altitude)]
        kept.append(accepted)
        total += len(accepted)
        if total >= count:
            break
    return np.concatenate(kept)[:count]


def synthetic_clouds(count: int, *, seed: int = 0, settings: SyntheticSettings | None = None) -> list[SyntheticCloud]:
    """``count`` synthetic clouds; cloud ``i`` is drawn from ``SeedSequence(seed, spawn_key=(i,))``.

    Raises:
        SegmentError: when ``count`` is not a positive integer.
    """
    if not (isinstance(count, int) and count >= 1):
        raise SegmentError(f"the number of synthetic clouds must be an integer >= 1, got {count!r}")
    settings = settings or SyntheticSettings()
    return [
        synthetic_cloud(settings, np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(i,)))))
        for i in range(count)
    ]
