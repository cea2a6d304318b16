"""simulate(): the two sensors agree through the true theta, stamps and offsets, corner labels, truth, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fls3d.data import NS_PER_S, Dataset, PointLabel
from fls3d.features import MaskSettings, bright_mask
from fls3d.geometry import Calibration, project_points
from fls3d.sim import EPOCH_NS, PAPER_THETA, SimConfig, SimulationError, plan, random_theta, simulate
from fls3d.sim.generate import render_ping

# The four default blocks cover about 1.5 % of the fan, so the mask keeps the brightest 2 % (see sim.md).
MASK = MaskSettings(percentile=98.0, min_area_m2=0.01, range_crop=(0.5, 6.0))


def _mask_fractions(dataset: Dataset, calibration: Calibration) -> tuple[float, float]:
    """Fractions of OBJECT and of CLUTTER points (all frames) that project into the bright FLS mask."""
    inside = {PointLabel.OBJECT: [0, 0], PointLabel.CLUTTER: [0, 0]}
    for frame in dataset.frames():
        mask = bright_mask(frame.ping.image, dataset.fan, MASK)
        projection = project_points(frame.cloud.points, calibration, dataset.fan)
        rows, cols = projection.pixel_indices()
        in_mask = np.zeros(len(frame.cloud), dtype=bool)
        in_mask[projection.inside] = mask[rows, cols]
        assert frame.cloud.labels is not None
        for label, counts in inside.items():
            chosen = frame.cloud.labels == label
            counts[0] += int(in_mask[chosen].sum())
            counts[1] += int(chosen.sum())
    (obj_in, obj_all), (clutter_in, clutter_all) = inside[PointLabel.OBJECT], inside[PointLabel.CLUTTER]
    assert obj_all > 1000
    assert clutter_all > 50
    return obj_in / obj_all, clutter_in / clutter_all


def test_object_points_land_on_the_bright_fls_echoes_with_the_true_theta(default_dataset: Dataset) -> None:
    assert default_dataset.truth is not None
    objects, clutter = _mask_fractions(default_dataset, default_dataset.truth.calibration)
    assert objects >= 0.9
    assert clutter < 0.15
    # A wrong theta (10 cm, 3 deg, 5 % off) loses many of them: the agreement is not an accident.
    wrong = Calibration.from_array(default_dataset.truth.calibration.as_array() + np.array([0.1, 0.05, 0.05, 0.05]))
    assert _mask_fractions(default_dataset, wrong)[0] < objects - 0.2


def test_agreement_holds_for_a_random_theta() -> None:
    theta = random_theta(np.random.default_rng(42))
    dataset = simulate(SimConfig(world="clean", seed=42, frames=3, theta=theta, corner_labels=0))
    assert dataset.truth is not None
    assert dataset.truth.calibration == theta
    objects, clutter = _mask_fractions(dataset, theta)
    assert objects >= 0.9
    assert clutter < 0.15


def test_physical_geometry_is_approximated_by_its_fitted_theta(physical_dataset: Dataset) -> None:
    truth = physical_dataset.truth
    assert truth is not None
    assert truth.geometry_mode == "physical"
    assert truth.calibration != PAPER_THETA
    np.testing.assert_allclose(truth.calibration.as_array(), PAPER_THETA.as_array(), atol=0.05)
    assert truth.sonar3d_to_fls[2, 3] != 0.0  # a vertical offset between the sonars
    objects, _ = _mask_fractions(physical_dataset, truth.calibration)
    assert objects >= 0.8
    for label in physical_dataset.corner_labels:
        error = np.linalg.norm(
            project_points(label.points, truth.calibration, physical_dataset.fan).uv - label.fls_uv, axis=1
        )
        assert 0.01 < error.max() < 8.0  # an approximation: close, but not exact


def test_streams_run_at_their_rates_from_the_epoch(default_dataset: Dataset) -> None:
    fls = default_dataset.fls_stamps_ns
    clouds = default_dataset.cloud_stamps_ns
    assert fls.dtype == np.int64
    assert clouds.dtype == np.int64
    assert len(fls) == 2 * len(clouds) == 12
    assert np.median(np.diff(fls)) == pytest.approx(0.1 * NS_PER_S, abs=0.002 * NS_PER_S)
    assert np.median(np.diff(clouds)) == pytest.approx(0.2 * NS_PER_S, abs=0.002 * NS_PER_S)
    assert np.all(np.diff(fls) > 0)
    assert np.all(np.diff(clouds) > 0)
    assert abs(int(fls[0]) - EPOCH_NS) < 0.025 * NS_PER_S


def test_time_offset_shifts_the_cloud_stamps(static_dataset: Dataset) -> None:
    truth = static_dataset.truth
    assert truth is not None
    assert truth.time_offset_s == 0.35
    offset_ns = 0.35 * NS_PER_S
    nominal = EPOCH_NS + np.arange(4) * 0.2 * NS_PER_S - offset_ns
    np.testing.assert_allclose(static_dataset.cloud_stamps_ns, nominal, atol=0.025 * NS_PER_S)
    paired = static_dataset.frames(time_offset_s=truth.time_offset_s)
    assert [f.fls_index for f in paired] == [0, 2, 4, 6]
    assert max(abs(f.gap_ns) for f in paired) < 0.02 * NS_PER_S
    naive = static_dataset.frames()
    assert [f.fls_index for f in naive] != [0, 2, 4, 6]


def test_corner_labels_project_exactly_without_motion(static_dataset: Dataset) -> None:
    truth = static_dataset.truth
    assert truth is not None
    labels = static_dataset.corner_labels
    assert [label.cloud_index for label in labels] == [0, 1, 2, 3]
    assert [label.fls_index for label in labels] == [0, 2, 4, 6]
    for label in labels:
        assert label.points.shape == (4, 3)
        assert label.fls_uv.shape == (4, 2)
        projected = project_points(label.points, truth.calibration, static_dataset.fan)
        assert projected.inside.all()
        np.testing.assert_allclose(projected.uv, label.fls_uv, atol=1e-6)
        sides = np.linalg.norm(np.roll(label.points, -1, axis=0) - label.points, axis=1)
        np.testing.assert_allclose(np.sort(sides), [0.194, 0.194, 0.397, 0.397], atol=1e-9)
        assert not np.isclose(sides[0], sides[1])  # polygon order, not "Z" order


def test_corner_labels_include_the_motion_between_cloud_and_ping(default_dataset: Dataset) -> None:
    truth = default_dataset.truth
    assert truth is not None
    labels = default_dataset.corner_labels
    assert len(labels) == 6  # corner_labels=10 is capped by the number of clouds
    errors = [
        np.abs(project_points(label.points, truth.calibration, default_dataset.fan).uv - label.fls_uv).max()
        for label in labels
    ]
    assert max(errors) > 1e-3  # the vehicle moved between the cloud and the ping
    assert max(errors) < 3.0  # but only a little at 0.1 m/s over a few milliseconds


def test_truth_holds_the_settings_and_poses(default_dataset: Dataset) -> None:
    truth = default_dataset.truth
    assert truth is not None
    config = SimConfig(world="clean", seed=3, frames=6)
    assert truth.calibration == PAPER_THETA
    assert truth.geometry_mode == "paper"
    assert truth.cloud_poses.shape == (6, 4, 4)
    assert truth.fls_poses.shape == (12, 4, 4)
    assert SimConfig.from_dict(truth.settings) == config
    assert SimConfig.from_dict(json.loads(json.dumps(default_dataset.provenance))["settings"]) == config
    assert default_dataset.kind == "memory"
    c, s = np.cos(PAPER_THETA.psi), np.sin(PAPER_THETA.psi)
    np.testing.assert_allclose(truth.sonar3d_to_fls[:2, :2], [[c, -s], [s, c]])
    assert truth.sonar3d_to_fls[1, 3] == PAPER_THETA.dy
    # The vehicle drifts, slowly.
    travel = np.linalg.norm(truth.cloud_poses[-1, :3, 3] - truth.cloud_poses[0, :3, 3])
    assert 1e-4 < travel < 0.2


def test_same_seed_same_dataset_bit_for_bit() -> None:
    config = SimConfig(world="clean", seed=21, frames=2, corner_labels=1)
    first, second = simulate(config), simulate(config)
    for a, b in zip(first.pings, second.pings, strict=True):
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.image, b.image)
    for a, b in zip(first.clouds, second.clouds, strict=True):
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.labels, b.labels)  # type: ignore[arg-type]
    other = simulate(SimConfig(world="clean", seed=22, frames=2, corner_labels=1))
    assert not np.array_equal(first.pings[0].image, other.pings[0].image)
    assert not np.array_equal(first.clouds[0].points, other.clouds[0].points)
    # A frame depends on its own stream only: rendering ping 3 alone gives the same image, and a longer run
    # with the same seed starts with the same times and poses.
    np.testing.assert_array_equal(render_ping(plan(config), 3), first.pings[3].image)
    longer = plan(SimConfig(world="clean", seed=21, frames=5))
    np.testing.assert_array_equal(longer.fls_times_s[:4], plan(config).fls_times_s)
    np.testing.assert_array_equal(longer.cloud_poses[:2], plan(config).cloud_poses)


def test_simulate_rejects_a_non_config() -> None:
    with pytest.raises(SimulationError, match="SimConfig"):
        simulate({"frames": 2})  # type: ignore[arg-type]


def test_progress_is_reported_per_cloud_and_theta_can_come_from_the_seed() -> None:
    config = SimConfig(world="clean", seed=8, frames=3, corner_labels=0).with_random_theta(dy_max=0.2)
    assert config.theta != PAPER_THETA
    assert abs(config.theta.dy) <= 0.2
    assert SimConfig(world="clean", seed=8).with_random_theta(dy_max=0.2).theta == config.theta
    assert SimConfig(world="clean", seed=9).with_random_theta(dy_max=0.2).theta != config.theta
    done: list[int] = []
    dataset = simulate(config, on_frame=done.append)
    assert done == [1, 2, 3]
    assert len(dataset.pings) == 6
    assert dataset.truth is not None
    assert dataset.truth.calibration == config.theta
