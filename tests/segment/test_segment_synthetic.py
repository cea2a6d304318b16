"""Synthetic training clouds: seeded, labelled, occluded faces gone, noise kept off the blocks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fls3d.segment import SegmentError, SyntheticSettings, synthetic_cloud, synthetic_clouds


def test_same_seed_same_clouds_and_a_longer_run_extends_a_shorter_one() -> None:
    short = synthetic_clouds(3, seed=5)
    long = synthetic_clouds(5, seed=5)
    for a, b in zip(short, long[:3], strict=True):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.labels, b.labels)
    other = synthetic_clouds(1, seed=6)[0]
    assert other.points.shape != short[0].points.shape or not np.array_equal(other.points, short[0].points)


def test_clouds_hold_blocks_and_other_points_with_labels() -> None:
    clouds = synthetic_clouds(20, seed=1)
    for cloud in clouds:
        assert cloud.points.dtype == np.float32
        assert cloud.points.shape[1] == 3
        assert cloud.labels.shape == (cloud.points.shape[0],)
        assert set(np.unique(cloud.labels)) <= {0, 1}
        assert np.count_nonzero(cloud.labels == 1) > 50
    assert any(cloud.degraded for cloud in clouds)


def _level(points: np.ndarray, tilt: float) -> np.ndarray:
    c, s = np.cos(tilt), np.sin(tilt)
    to_sensor = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return points @ to_sensor  # inverse rotation: sensor -> level


def test_faces_away_from_the_sensor_and_the_bottom_are_removed() -> None:
    # One block, no floor, no noise, no jitter, fixed tilt: every block point must see the sensor.
    settings = SyntheticSettings(
        n_blocks=1,
        tilt=(0.2, 0.2),
        altitude=(0.6, 0.6),
        range_noise=0.0,
        undegraded_fraction=1.0,
        floor_modes=(0.0, 0.0, 1.0),
    )
    cloud = synthetic_cloud(settings, np.random.default_rng(3))
    level = _level(cloud.points.astype(np.float64), 0.2)
    assert np.all(cloud.labels == 1)
    # Nothing on the bottom face (z = altitude, the substrate) except the edges shared with side faces.
    bottom = np.abs(level[:, 2] - 0.6) < 1e-6
    assert bottom.mean() < 0.05
    # The top face (z = altitude - height) is visible from a sensor above it.
    assert np.any(np.abs(level[:, 2] - (0.6 - 0.194)) < 1e-6)
    # A point of a face turned away from the sensor is seen through the block: 2 cm back toward the sensor
    # lies inside the box. No point may be such. (Box pose from the top face, which is sampled whole.)
    top = np.abs(level[:, 2] - (0.6 - 0.194)) < 1e-6
    centre = level[top].mean(axis=0)
    _, _, vt = np.linalg.svd(level[top, :2] - centre[:2])
    axes = vt  # rows: the long and the short axis of the footprint
    back = level - 0.02 * level / np.linalg.norm(level, axis=1, keepdims=True)
    local = (back[:, :2] - centre[:2]) @ axes.T
    inside = (
        (np.abs(local[:, 0]) < 0.397 / 2 - 1e-3)
        & (np.abs(local[:, 1]) < 0.194 / 2 - 1e-3)
        & (back[:, 2] > 0.6 - 0.194 + 1e-3)
        & (back[:, 2] < 0.6 - 1e-3)
    )
    assert not inside.any()


def test_noise_stays_away_from_the_blocks_and_above_the_floor() -> None:
    settings = SyntheticSettings(
        undegraded_fraction=0.0,
        floor_modes=(0.0, 0.0, 1.0),
        min_noise_distance=0.05,
        empty_returns=(0.0, 0.0),
        spurious=(0.0, 0.0),
        piling_probability=0.0,
    )
    cloud = synthetic_cloud(settings, np.random.default_rng(8))
    blocks = cloud.points[cloud.labels == 1]
    noise = cloud.points[cloud.labels == 0]
    assert noise.shape[0] >= settings.noise_points[0]
    distance, _ = cKDTree(blocks).query(noise)
    # Blocks get range jitter after the rejection test, so allow a few sigma of it.
    assert distance.min() >= settings.min_noise_distance - 4 * settings.range_noise


def test_the_realistic_worlds_returns_are_background_and_within_range() -> None:
    # Blocks only, plus one kind of return at a time: whatever is added is labelled 0.
    quiet = {"floor_modes": (0.0, 0.0, 1.0), "undegraded_fraction": 0.0, "noise_points": (0, 0)}
    quiet |= {"range_noise": 0.0, "empty_returns": (0.0, 0.0), "spurious": (0.0, 0.0), "piling_probability": 0.0}
    base = synthetic_cloud(SyntheticSettings(**quiet), np.random.default_rng(4))
    assert np.all(base.labels == 1)

    empty = synthetic_cloud(SyntheticSettings(**(quiet | {"empty_returns": (0.05, 0.05)})), np.random.default_rng(4))
    added = empty.points[empty.labels == 0]
    # 5 % of the 256 x 64 grid at a uniform range in 0.3-10 m, of which those within 6 m are kept.
    assert 0.45 * 819 < len(added) < 0.7 * 819
    assert np.linalg.norm(added, axis=1).max() <= 6.0 + 1e-5
    azimuth = np.degrees(np.arctan2(added[:, 1], added[:, 0]))
    assert np.abs(azimuth).max() <= 45.0 + 1e-4
    assert np.ptp(azimuth) > 60.0  # spread over the fan

    moved = synthetic_cloud(SyntheticSettings(**(quiet | {"spurious": (0.3, 0.3)})), np.random.default_rng(4))
    share = np.mean(moved.labels == 0)
    assert 0.2 < share < 0.4  # about 30 % of the block returns moved along their beam, now background
    direction = moved.points / np.linalg.norm(moved.points, axis=1, keepdims=True)
    # A moved return stays on a beam of the blocks: its direction matches a block point's.
    distance, _ = cKDTree(base.points / np.linalg.norm(base.points, axis=1, keepdims=True)).query(direction)
    assert np.median(distance) < 0.02

    piling = synthetic_cloud(SyntheticSettings(**(quiet | {"piling_probability": 1.0})), np.random.default_rng(4))
    post = piling.points[piling.labels == 0]
    assert len(post) > 20
    assert np.ptp(post[:, 2]) > 1.0  # tall: from the floor to above the sensor
    assert np.all(np.hypot(post[:, 0], post[:, 1]) > 2.5)


def test_undegraded_clouds_have_no_noise() -> None:
    settings = SyntheticSettings(undegraded_fraction=1.0, floor_modes=(0.0, 0.0, 1.0))
    for i in range(3):
        cloud = synthetic_cloud(settings, np.random.default_rng(i))
        assert not cloud.degraded
        assert np.all(cloud.labels == 1)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(SegmentError, match="integer >= 1"):
        synthetic_clouds(0)
    with pytest.raises(SegmentError, match="floor_modes"):
        SyntheticSettings(floor_modes=(0.5, 0.5, 0.5))
