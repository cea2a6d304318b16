"""The training-free baseline on a hand-made scene: floor, a block, a wall too big to be one, stray points."""

from __future__ import annotations

import numpy as np

from fls3d.segment import fit_floor, segment_baseline


def _scene() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    # Level scene (z down), floor at z = 0.6, then tilted 15 deg as the sonar sees it.
    gx, gy = np.meshgrid(np.arange(0.8, 5.0, 0.03), np.arange(-1.5, 1.5, 0.03))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.6)])
    top = rng.uniform([1.8, -0.1, 0.0], [2.2, 0.1, 0.0], size=(300, 3))
    top[:, 2] = 0.6 - 0.19
    front = rng.uniform([1.8, -0.1, 0.41], [1.8, 0.1, 0.6], size=(200, 3))
    block = np.concatenate([top, front])
    # Remove the floor under the block.
    under = (floor[:, 0] > 1.8) & (floor[:, 0] < 2.2) & (np.abs(floor[:, 1]) < 0.1)
    floor = floor[~under]
    # As dense as the 3D-15's beam grid makes a wall at 3.5 m (0.353 x 0.635 deg: 2.2 x 3.9 cm, ~1200 points per
    # square metre); at the 800 points it had before session 11 it fell apart into block-sized fragments.
    wall = rng.uniform([3.5, -1.4, 0.0], [3.5, 1.4, 0.6], size=(2000, 3))
    stray = rng.uniform([1.0, -1.0, -0.5], [4.0, 1.0, 0.0], size=(20, 3))
    points = np.concatenate([floor, block, wall, stray])
    labels = np.concatenate([np.zeros(len(floor)), np.ones(len(block)), np.zeros(len(wall) + len(stray))])
    tilt = np.radians(15.0)
    c, s = np.cos(tilt), np.sin(tilt)
    to_sensor = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return points @ to_sensor.T, labels.astype(np.uint8)


def test_the_floor_is_found_under_the_tilt() -> None:
    points, _ = _scene()
    plane = fit_floor(points)
    assert plane is not None
    assert abs(np.degrees(np.arccos(plane.normal[2])) - 15.0) < 1.0
    assert abs(plane.offset - 0.6) < 0.02


def test_only_the_block_is_kept() -> None:
    points, labels = _scene()
    predicted = segment_baseline(points)
    block = labels == 1
    assert predicted[block].mean() > 0.9  # the block's points, but the lowest rows near the floor
    assert predicted[~block].sum() <= 5  # not the floor, the wall or the strays


def test_an_empty_or_tiny_cloud_has_no_block() -> None:
    assert segment_baseline(np.zeros((0, 3))).shape == (0,)
    assert segment_baseline(np.ones((3, 3))).sum() == 0


def test_a_block_s_foot_is_block_and_a_noisy_floor_is_not() -> None:
    # The block's side faces reach down to the floor: the points 1.5-4 cm above it are block (the default
    # clearance of 0.04 m before session 11 labelled them floor); the floor's own range noise (sigma 4 mm, a
    # little under the realistic world's 5 mm) stays floor.
    rng = np.random.default_rng(1)
    gx, gy = np.meshgrid(np.arange(0.8, 4.0, 0.02), np.arange(-1.0, 1.0, 0.02))
    floor = np.column_stack([gx.ravel(), gy.ravel(), 0.6 + rng.normal(0.0, 0.004, gx.size)])
    floor = floor[~((floor[:, 0] > 1.8) & (floor[:, 0] < 2.2) & (np.abs(floor[:, 1]) < 0.1))]
    front = rng.uniform([1.8, -0.1, 0.41], [1.8, 0.1, 0.6], size=(600, 3))
    top = rng.uniform([1.8, -0.1, 0.41], [2.2, 0.1, 0.41], size=(400, 3))
    points = np.concatenate([floor, front, top])
    predicted = segment_baseline(points)
    height = 0.6 - front[:, 2]
    foot = predicted[len(floor) : len(floor) + len(front)][(height > 0.015) & (height < 0.04)]
    assert foot.size > 50
    assert foot.mean() > 0.9
    assert predicted[: len(floor)].mean() < 0.01
