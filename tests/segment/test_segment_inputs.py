"""The floor-aligned input frame: heights above the cloud's own floor, whatever the sonar's mount."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.segment import SegmentError
from fls3d.segment.inputs import NOMINAL_ALTITUDE, column_features, floor_frame, to_input_frame


def _scene_in_sensor_frame(tilt: float, altitude: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A level floor with a 0.2 m box on it, seen by a sonar pitched down by ``tilt`` at ``altitude``.

    Returns the points in the sensor frame (FRD) and their true heights above the floor."""
    rng = np.random.default_rng(seed)
    floor = np.column_stack([rng.uniform(0.5, 5.0, 3000), rng.uniform(-2.0, 2.0, 3000), np.zeros(3000)])
    box = np.column_stack([rng.uniform(2.0, 2.4, 400), rng.uniform(-0.2, 0.2, 400), rng.uniform(0.0, 0.2, 400)])
    world = np.vstack([floor, box])  # x forward, y starboard, third column: height above the floor
    heights = world[:, 2].copy()
    level = np.column_stack([world[:, 0], world[:, 1], altitude - world[:, 2]])  # level FRD at the sensor
    # The sensor pitched down by tilt: its x axis points forward and down.
    c, s = math.cos(tilt), math.sin(tilt)
    x_axis, z_axis = np.array([c, 0.0, s]), np.array([-s, 0.0, c])
    sensor = np.column_stack([level @ x_axis, level[:, 1], level @ z_axis])
    return sensor, heights


@pytest.mark.parametrize(("tilt_deg", "altitude"), [(10.0, 0.45), (15.0, 0.6), (25.0, 0.9)])
def test_heights_are_recovered_whatever_the_mount(tilt_deg: float, altitude: float) -> None:
    sensor, heights = _scene_in_sensor_frame(math.radians(tilt_deg), altitude, seed=1)
    aligned, plane, found = floor_frame(sensor)
    assert found
    np.testing.assert_allclose(-aligned[:, 2], heights, atol=2e-3)  # z down: minus the height
    np.testing.assert_allclose(plane.offset, altitude, atol=2e-3)
    # Forward stays forward: the box sits at the same horizontal distance under every mount.
    box = heights > 0.01
    assert 2.0 - 1e-2 < np.median(aligned[box, 0]) < 2.4 + 1e-2
    assert abs(np.median(aligned[box, 1])) < 0.05


def test_a_cloud_without_a_floor_falls_back_to_the_nominal_plane() -> None:
    rng = np.random.default_rng(0)
    blob = rng.normal([3.0, 0.0, -1.0], 0.3, size=(200, 3))  # a shoal of fish: no plane anywhere
    aligned, plane, found = floor_frame(blob)
    assert not found
    assert plane.offset == NOMINAL_ALTITUDE
    assert aligned.shape == blob.shape
    assert aligned.dtype == np.float32
    np.testing.assert_array_equal(to_input_frame(blob, "sensor"), blob.astype(np.float32))


def test_bad_input_is_refused() -> None:
    with pytest.raises(SegmentError, match=r"\(N, 3\)"):
        floor_frame(np.zeros((4, 2)))
    with pytest.raises(SegmentError, match="finite"):
        floor_frame(np.full((4, 3), np.nan))
    with pytest.raises(SegmentError, match="input frame"):
        to_input_frame(np.zeros((4, 3)), "world")
    assert floor_frame(np.zeros((0, 3)))[0].shape == (0, 3)


def test_column_features_tell_a_piling_from_a_block_of_the_same_height() -> None:
    # Floor frame (z = minus the height): a 0.2 m block and a 1 m piling, each sampled up its side, on a floor.
    rng = np.random.default_rng(3)
    floor = np.column_stack([rng.uniform(0.0, 3.0, 2000), rng.uniform(-1.0, 1.0, 2000), np.zeros(2000)])
    block = np.column_stack([np.full(60, 1.0), rng.uniform(-0.1, 0.1, 60), -rng.uniform(0.0, 0.2, 60)])
    piling = np.column_stack([np.full(60, 2.0), rng.uniform(-0.05, 0.05, 60), -rng.uniform(0.0, 1.0, 60)])
    stray = np.array([[1.0, 0.0, -0.9]])  # one noise return above the block
    points = np.vstack([floor, block, piling, stray])
    features = column_features(points)
    assert features.shape == (points.shape[0], 2)
    assert features.dtype == np.float32
    low_block = slice(2000, 2060)
    low_piling = 2060 + np.flatnonzero(-piling[:, 2] < 0.2)
    # The same heights, columns apart: the block's column tops out at its own top despite the stray return.
    assert np.all(features[low_block, 0] < 0.21)
    assert np.all(features[low_piling, 0] > 0.6)
    # The count holds the point itself: a lone point far from everything has a column of one.
    lone = column_features(np.array([[0.0, 0.0, 0.0], [5.0, 5.0, -0.3]]))
    np.testing.assert_allclose(lone, [[0.0, 1.0], [0.3, 1.0]], atol=1e-6)
    assert column_features(np.zeros((0, 3))).shape == (0, 2)
    with pytest.raises(SegmentError, match=r"\(N, 3\)"):
        column_features(np.zeros((4, 2)))
