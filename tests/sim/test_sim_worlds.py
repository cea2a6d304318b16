"""Worlds, scenes and trajectories: the realistic world is the default, the clean one stays selectable, every
scene renders with its truth, and the lively trajectory moves enough for a time offset to show."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.data import PointLabel
from fls3d.sim import SceneConfig, SimConfig, TrajectoryConfig, plan, render_ping_truth, simulate
from fls3d.sim.generate import render_ping


def test_the_realistic_world_is_the_default_and_differs_from_the_clean_one() -> None:
    assert SimConfig().world == "realistic"
    realistic = plan(SimConfig(seed=3, frames=1))
    clean = plan(SimConfig(seed=3, frames=1, world="clean"))
    assert not np.array_equal(render_ping(realistic, 0), render_ping(clean, 0))
    # The clean world ignores the realistic settings entirely.
    tweaked = plan(
        SimConfig(seed=3, frames=1, world="clean", sea_fls=dataclasses.replace(SimConfig().sea_fls, looks=3.0))
    )
    assert np.array_equal(render_ping(tweaked, 0), render_ping(clean, 0))


def test_render_ping_truth_returns_the_same_image_and_a_mask_on_the_objects() -> None:
    layout = plan(SimConfig(seed=4, frames=1))
    truth = render_ping_truth(layout, 0)
    assert np.array_equal(truth.image, render_ping(layout, 0))
    fan = layout.config.fan
    assert truth.object_mask.shape == fan.shape
    assert not np.any(truth.object_mask & ~fan.fan_mask)
    # Each block's centre, drawn where the FLS displays it, lies in (or within 3 px of) the mask.
    vehicle = layout.fls_poses[0]
    centres = np.array([block.center for block in layout.scene.blocks])
    uv = layout.display_pixels(centres, vehicle)
    grown = np.zeros_like(truth.object_mask)
    rows, cols = np.nonzero(truth.object_mask)
    for dr in range(-3, 4):
        for dc in range(-3, 4):
            grown[np.clip(rows + dr, 0, fan.height - 1), np.clip(cols + dc, 0, fan.w - 1)] = True
    assert all(grown[int(v), int(u)] for u, v in uv)
    # The unlabelled piling is drawn but is not an object.
    piling = next(c for c in layout.scene.cylinders if c.clutter)
    u, v = layout.display_pixels(np.array([[piling.center[0], piling.center[1], layout.scene.floor_z - 0.3]]), vehicle)[
        0
    ]
    assert not truth.object_mask[int(v), int(u)]
    assert truth.image[int(v), int(u)] > np.median(truth.image[fan.fan_mask])


def test_simulate_reports_every_ping_mask_through_on_ping() -> None:
    seen: dict[int, np.ndarray] = {}
    data = simulate(SimConfig(seed=2, frames=2, corner_labels=0), on_ping=lambda j, mask: seen.setdefault(j, mask))
    assert sorted(seen) == list(range(len(data.pings)))
    assert all(mask.any() for mask in seen.values())


@pytest.mark.parametrize("kind", ["mixed", "wall"])
def test_every_scene_renders_objects_in_both_sonars(kind: str) -> None:
    config = SimConfig(seed=1, frames=2, scene=SceneConfig(kind=kind), corner_labels=0)
    layout = plan(config)
    data = simulate(config)
    cloud = data.clouds[0]
    assert cloud.labels is not None
    objects = cloud.labels == PointLabel.OBJECT
    assert objects.sum() > 200
    truth = render_ping_truth(layout, 0)
    assert truth.object_mask.sum() > 2000
    if kind == "wall":
        # No floor anywhere in the 3D view: the floor lies 25 m down, beyond the sonar's 15 m.
        assert not np.any(cloud.labels == PointLabel.SEAFLOOR)
    else:
        assert len(layout.scene.cylinders) >= 4
        assert len(layout.scene.spheres) >= 2


def test_the_lively_trajectory_moves_several_times_faster_than_the_drift() -> None:
    def yaw_rate(trajectory: TrajectoryConfig) -> float:
        layout = plan(SimConfig(seed=0, frames=50, trajectory=trajectory))
        yaw = np.unwrap(np.arctan2(layout.fls_poses[:, 1, 0], layout.fls_poses[:, 0, 0]))
        return float(np.max(np.abs(np.diff(yaw) / np.diff(layout.fls_times_s))))

    assert yaw_rate(TrajectoryConfig.lively()) > 4 * yaw_rate(TrajectoryConfig())
    assert np.degrees(yaw_rate(TrajectoryConfig.lively())) > 5.0


def test_the_realistic_fls_sits_above_the_3d_sonar_without_changing_theta() -> None:
    realistic = plan(SimConfig(seed=0, frames=1))
    clean = plan(SimConfig(seed=0, frames=1, world="clean"))
    lift = realistic.config.sea_fls.fls_lift_m
    fls_in_sonar3d = np.linalg.inv(realistic.sonar3d_to_fls)[:3, 3]
    assert fls_in_sonar3d[2] == pytest.approx(-lift)
    # The paper's model drops z: the in-plane part is unchanged, so theta still describes the display exactly.
    assert np.allclose(realistic.sonar3d_to_fls[:2], clean.sonar3d_to_fls[:2])
