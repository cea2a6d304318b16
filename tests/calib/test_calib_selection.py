"""Point selection without a floor, and a calibration on a floor-free wall scene at real-sonar contrast."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from fls3d.calib import CloudSelectionSettings, calibrate_dataset, select_points
from fls3d.data import Cloud, Dataset, FlsPing, Truth
from fls3d.geometry import Calibration, FanGeometry, project_points

WATERLINKED = Path(__file__).resolve().parents[1] / "data" / "waterlinked" / "ship_short.sonar"


def test_a_flat_hull_bottom_above_the_sonar_is_not_a_floor() -> None:
    rng = np.random.default_rng(0)
    hull = np.column_stack([rng.uniform(1, 5, 3000), rng.uniform(-2, 2, 3000), rng.normal(-0.8, 0.005, 3000)])
    keel = np.column_stack([rng.uniform(1, 5, 300), rng.normal(0, 0.05, 300), rng.uniform(-0.8, -0.5, 300)])
    selected = select_points(np.vstack([hull, keel]), CloudSelectionSettings(), range_max_default=6.0)
    assert selected.floor is None
    assert selected.n_floor == 0
    assert selected.xy.shape[0] == 3300
    # The same hull over a real floor: the floor goes, the hull stays.
    floor = np.column_stack([rng.uniform(1, 5, 3000), rng.uniform(-2, 2, 3000), rng.normal(1.5, 0.005, 3000)])
    selected = select_points(np.vstack([hull, keel, floor]), CloudSelectionSettings(), range_max_default=6.0)
    assert selected.floor is not None
    assert selected.floor[3] > 1.4
    assert 2900 <= selected.n_floor <= 3100


def test_the_real_ship_hull_recording_keeps_its_structure() -> None:
    from fls3d.io import read_dataset

    data = read_dataset(WATERLINKED)
    for cloud in data.clouds[:3]:
        selected = select_points(cloud.points, CloudSelectionSettings(), range_max_default=10.0)
        assert selected.floor is None
        assert selected.n_floor == 0
        assert selected.xy.shape[0] >= min(CloudSelectionSettings().max_points, selected.n_input) // 2


def _wall_points(rng: np.random.Generator, shift: float, yaw: float) -> np.ndarray:
    """A pier wall seen obliquely with a corner and pilings at several ranges (FRD, metres), no floor."""
    along = rng.uniform(0.0, 1.0, 2400)[:, None]
    wall = np.array([2.2, -1.8]) + along * np.array([2.2, 2.6])
    side = np.array([4.4, 0.8]) + rng.uniform(0.0, 1.0, 900)[:, None] * np.array([-1.6, 0.9])
    parts = [wall, side]
    for centre in ((2.1, -1.2), (2.9, -0.1), (3.7, 0.5)):
        angle = rng.uniform(0, 2 * math.pi, 300)
        parts.append(np.column_stack([centre[0] + 0.12 * np.cos(angle), centre[1] + 0.12 * np.sin(angle)]))
    xy = np.vstack(parts)
    xy[:, 0] -= shift
    c, s = math.cos(yaw), math.sin(yaw)
    xy = xy @ np.array([[c, s], [-s, c]])
    z = rng.uniform(-1.0, 1.0, xy.shape[0])
    points = np.column_stack([xy + rng.normal(0, 0.005, xy.shape), z])
    return points.astype(np.float32)


def _fls_image(points: np.ndarray, theta: Calibration, fan: FanGeometry, rng: np.random.Generator) -> np.ndarray:
    """Speckle (std/mean about 0.3) with the structure at 1.8x its background, no saturation, blurred by the PSF."""
    layer = np.zeros(fan.shape, np.float32)
    projection = project_points(points, theta, fan)
    uv = projection.uv[projection.inside].astype(int)
    layer[uv[:, 1], uv[:, 0]] = 1.0
    layer = cv2.GaussianBlur(cv2.dilate(layer, np.ones((3, 3), np.uint8)), (0, 0), 1.0)
    layer = np.clip(layer * 3, 0, 1)
    image = 60.0 * rng.gamma(9.0, 1 / 9.0, fan.shape) * (1.0 + 0.8 * layer)
    image = np.clip(image, 0, 250).astype(np.uint8)
    image[~fan.fan_mask] = 0
    return image


def test_calibration_on_a_wall_without_floor_finds_the_truth() -> None:
    fan = FanGeometry(height=240, n_beams=256)
    theta = Calibration(dy=0.12, psi=math.radians(4.0), s_r=1.02, s_alpha=0.98)
    rng = np.random.default_rng(5)
    pings, clouds = [], []
    start = 1_700_000_000_000_000_000
    for k in range(6):
        points = _wall_points(rng, 0.02 * k, 0.01 * math.sin(k))
        stamp = start + k * 200_000_000
        pings.append(FlsPing(stamp_ns=stamp, image=_fls_image(points, theta, fan, rng), source=f"wall/{k}"))
        clouds.append(Cloud(stamp_ns=stamp, points=points, source=f"wall/{k}"))
    data = Dataset(fan=fan, pings=pings, clouds=clouds, truth=Truth(calibration=theta, time_offset_s=0.0))
    result = calibrate_dataset(data)
    error = result.calibration.as_array() - theta.as_array()
    assert abs(error[0]) < 0.02
    assert abs(error[1]) < math.radians(0.5)
    assert abs(error[2]) < 0.015
    assert abs(error[3]) < 0.015


def test_without_a_floor_only_points_in_the_fls_aperture_are_kept() -> None:
    # A vertical wall 4 m ahead seen by a 3D sonar tilted 15 deg down: points from 25 deg above to 25 deg below
    # its axis. The FLS (20 deg vertical aperture, same tilt) hears only those within about 10 deg of the axis.
    rng = np.random.default_rng(1)
    elevation = rng.uniform(-math.radians(25), math.radians(25), 4000)
    world_down = elevation + math.radians(15.0)
    slant = 4.0 / np.cos(world_down)
    wall = np.column_stack([slant * np.cos(elevation), rng.uniform(-2, 2, 4000), slant * np.sin(elevation)])
    vfov = math.radians(20.0)
    selected = select_points(wall, CloudSelectionSettings(), range_max_default=8.0, fls_half_aperture=vfov / 2)
    kept = np.arctan2(selected.z, np.hypot(selected.xy[:, 0], selected.xy[:, 1]))
    assert selected.floor is None
    # No floor: the gate is centred on the 3D sonar's axis (the shared tilt), not on the wall's median elevation.
    assert np.abs(kept).max() <= 0.5 * vfov + math.radians(2.0) + 1e-9
    assert selected.n_aperture == 4000 - selected.xy.shape[0] > 0
    # The horizontal ranges the paper's model uses spread less once the unheard points are gone.
    assert np.ptp(selected.xy[:, 0]) < 0.6 * np.ptp(wall[:, 0])
    # No margin keeps them all.
    every = select_points(
        wall, CloudSelectionSettings(elevation_margin=None), range_max_default=8.0, fls_half_aperture=vfov / 2
    )
    assert every.xy.shape[0] == 4000
