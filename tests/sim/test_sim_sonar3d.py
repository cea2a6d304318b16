"""The 3D-sonar renderer: configured valid fraction and range noise, patchy dropouts, clumped clutter, labels."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fls3d.data import Cloud, PointLabel, Sonar3DInfo
from fls3d.sim import (
    RigConfig,
    SimulationError,
    Sonar3DSettings,
    default_scene,
    point_pixels,
    render_cloud,
    vehicle_to_sonar3d,
)
from fls3d.sim.scene import Scene

INFO = Sonar3DInfo()
SCENE = default_scene(altitude=RigConfig().altitude)
POSE = vehicle_to_sonar3d(RigConfig())


def _render(seed: int, *, turbidity: float = 1.0, **settings: float) -> Cloud:
    return render_cloud(
        SCENE,
        POSE,
        info=INFO,
        settings=Sonar3DSettings(**settings),
        turbidity=turbidity,
        rng=np.random.default_rng(seed),
    )


def _surface(cloud: Cloud) -> np.ndarray:
    assert cloud.labels is not None
    return (cloud.labels == PointLabel.OBJECT) | (cloud.labels == PointLabel.SEAFLOOR)


def _pixel_set(cloud: Cloud) -> set[tuple[int, int]]:
    rows, cols, inside = point_pixels(cloud.points[_surface(cloud)], INFO)
    assert inside.all()
    return set(zip(rows.tolist(), cols.tolist(), strict=True))


def _world(points: np.ndarray) -> np.ndarray:
    return points.astype(np.float64) @ POSE[:3, :3].T + POSE[:3, 3]


def _distance_to_box_surface(points_world: np.ndarray, scene: Scene) -> np.ndarray:
    best = np.full(points_world.shape[0], np.inf)
    for box in scene.boxes:
        q = np.abs((points_world - np.asarray(box.center)) @ box.rotation) - box.half_size
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        best = np.minimum(best, np.abs(outside + inside))
    return best


def test_cloud_format_and_field_of_view() -> None:
    cloud = _render(0)
    assert cloud.points.dtype == np.float32
    assert cloud.points.shape[1] == 3
    assert cloud.intensity is not None
    assert cloud.intensity.dtype == np.float32
    assert cloud.labels is not None
    assert cloud.labels.dtype == np.uint8
    assert len(cloud.intensity) == len(cloud.labels) == len(cloud)
    _, _, inside = point_pixels(cloud.points, INFO)
    assert inside.all()
    distance = np.linalg.norm(cloud.points, axis=1)
    assert distance.min() >= INFO.range_min - 0.1
    assert distance.max() <= INFO.range_max + 0.5
    labels = set(np.unique(cloud.labels).tolist())
    assert {PointLabel.OBJECT, PointLabel.SEAFLOOR, PointLabel.CLUTTER} <= labels


def test_dropouts_remove_the_configured_fraction_in_patches() -> None:
    kept, neighbour_rates = [], []
    for seed in range(6):
        full = _pixel_set(_render(seed, dropout_fraction=0.0))
        thinned = _pixel_set(_render(seed, dropout_fraction=0.2))
        assert thinned <= full
        kept.append(len(thinned) / len(full))
        dropped = full - thinned
        # Of the 4-neighbours (with returns) of a dropped pixel, how many are dropped too?
        neighbours = [
            (r + dr, c + dc) in dropped
            for r, c in dropped
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
            if (r + dr, c + dc) in full
        ]
        neighbour_rates.append(np.mean(neighbours))
    assert np.mean(kept) == pytest.approx(0.8, abs=0.04)
    assert np.mean(neighbour_rates) > 0.6  # i.i.d. dropouts would give 0.2


def test_seafloor_range_noise_has_the_configured_sigma() -> None:
    settings = {"range_noise_a": 0.01, "range_noise_b": 0.01, "dropout_fraction": 0.0}
    normalised = []
    for seed in range(3):
        cloud = _render(seed, turbidity=0.0, **settings)
        assert cloud.labels is not None
        floor = cloud.points[cloud.labels == PointLabel.SEAFLOOR].astype(np.float64)
        measured = np.linalg.norm(floor, axis=1)
        down = (floor / measured[:, None]) @ POSE[:3, :3].T
        exact = (SCENE.floor_z - POSE[2, 3]) / down[:, 2]
        normalised.append((measured - exact) / (0.01 + 0.01 * exact))
    residual = np.concatenate(normalised)
    robust_std = 1.4826 * np.median(np.abs(residual - np.median(residual)))
    assert robust_std == pytest.approx(1.0, abs=0.08)
    assert np.median(residual) == pytest.approx(0.0, abs=0.05)


def test_constant_range_noise() -> None:
    cloud = _render(1, turbidity=0.0, range_noise_a=0.03, range_noise_b=0.0, dropout_fraction=0.0)
    assert cloud.labels is not None
    floor = cloud.points[cloud.labels == PointLabel.SEAFLOOR].astype(np.float64)
    measured = np.linalg.norm(floor, axis=1)
    exact = (SCENE.floor_z - POSE[2, 3]) / ((floor / measured[:, None]) @ POSE[:3, :3].T)[:, 2]
    residual = measured - exact
    assert 1.4826 * np.median(np.abs(residual - np.median(residual))) == pytest.approx(0.03, rel=0.08)


def test_object_points_lie_on_the_blocks() -> None:
    cloud = _render(2)
    assert cloud.labels is not None
    objects = _world(cloud.points[cloud.labels == PointLabel.OBJECT])
    assert objects.shape[0] > 300
    distance = _distance_to_box_surface(objects, SCENE)
    assert np.percentile(distance, 95) < 0.08
    # Every block is seen.
    nearest = np.argmin([np.linalg.norm(objects - np.asarray(b.center), axis=1) for b in SCENE.boxes], axis=0)
    assert set(nearest.tolist()) == set(range(len(SCENE.boxes)))


def test_clutter_comes_in_clumps_beside_the_blocks() -> None:
    clutter = np.concatenate(
        [
            c.points[c.labels == PointLabel.CLUTTER]
            for c in (_render(s, turbidity=2.0) for s in range(3))
            if c.labels is not None
        ]
    ).astype(np.float64)
    assert clutter.shape[0] > 60
    spacing = cKDTree(clutter).query(clutter, k=2)[0][:, 1]
    rng = np.random.default_rng(0)
    uniform = rng.uniform(clutter.min(axis=0), clutter.max(axis=0), size=clutter.shape)
    uniform_spacing = cKDTree(uniform).query(uniform, k=2)[0][:, 1]
    assert np.median(spacing) < 0.4 * np.median(uniform_spacing)
    world = _world(clutter)
    to_block = np.min([np.linalg.norm(world[:, :2] - np.asarray(b.center)[:2], axis=1) for b in SCENE.boxes], axis=0)
    assert np.median(to_block) < 0.9
    # Clutter is in the water, not inside a block.
    assert not any(box.contains(world).any() for box in SCENE.boxes)


def test_turbidity_raises_clutter_and_dropouts_monotonically() -> None:
    clutter, surface = [], []
    for turbidity in (0.0, 1.0, 3.0):
        clouds = [_render(seed, turbidity=turbidity) for seed in range(3)]
        labels = [c.labels for c in clouds if c.labels is not None]
        clutter.append(sum(int(np.isin(lab, (PointLabel.CLUTTER, PointLabel.WATER_COLUMN)).sum()) for lab in labels))
        surface.append(sum(int(_surface(c).sum()) for c in clouds))
    assert clutter[0] == 0
    assert clutter[0] < clutter[1] < clutter[2]
    assert surface[0] > surface[1] > surface[2]


def test_same_stream_same_cloud() -> None:
    first, second = _render(9), _render(9)
    np.testing.assert_array_equal(first.points, second.points)
    assert first.labels is not None
    assert second.labels is not None
    np.testing.assert_array_equal(first.labels, second.labels)
    assert not np.array_equal(first.points, _render(10).points)


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(SimulationError, match="4 x 4"):
        render_cloud(SCENE, np.eye(3), rng=np.random.default_rng(0))
    with pytest.raises(SimulationError, match="turbidity"):
        render_cloud(SCENE, POSE, turbidity=float("nan"), rng=np.random.default_rng(0))
    with pytest.raises(SimulationError, match="subrays"):
        Sonar3DSettings(subrays=0)


def test_a_realistic_cloud_without_isolated_returns_renders() -> None:
    """``SeaCloudSettings.isolated = 0`` is a valid setting (an ideal sensor): no spurious run, no crash, and the
    cloud's surface points are the realistic cloud's less the spurious ones (same streams otherwise)."""
    from fls3d.sim import SeaCloudSettings

    def render(isolated: float) -> Cloud:
        return render_cloud(
            SCENE, POSE, info=INFO, rng=np.random.default_rng(3), sea=SeaCloudSettings(isolated=isolated, flicker=0.0)
        )

    ideal, realistic = render(0.0), render(0.06)
    assert ideal.points.shape[0] > 1000
    assert ideal.points.shape[0] == realistic.points.shape[0]
    moved = np.any(ideal.points != realistic.points, axis=1)
    assert 0.01 < moved.mean() < 0.2  # about the 6 % of spurious returns, nothing else
