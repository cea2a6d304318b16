"""Worlds, scenes and trajectories: the realistic world is the default, the clean one stays selectable, every
scene renders with its truth, and the lively trajectory moves enough for a time offset to show."""

from __future__ import annotations

import dataclasses
from pathlib import Path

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


def test_speckle_stays_put_on_a_still_scene_and_decorrelates_when_the_vehicle_moves() -> None:
    import cv2

    def correlation(trajectory: TrajectoryConfig) -> float:
        layout = plan(SimConfig(seed=6, frames=2, trajectory=trajectory, corner_labels=0))
        # The grain only: each ping minus its 15 x 15 local mean, over the fan beyond the near field.
        grains = []
        for j in (0, 1):
            image = render_ping(layout, j).astype(np.float32)
            grains.append(image - cv2.blur(image, (15, 15)))
        fan = layout.config.fan
        inside = cv2.erode(fan.fan_mask.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
        inside[int(0.8 * fan.height) :] = False
        return float(np.corrcoef(grains[0][inside], grains[1][inside])[0, 1])

    still = correlation(TrajectoryConfig.static())
    moving = correlation(TrajectoryConfig.lively())
    assert still > moving + 0.1


def test_the_pulse_response_rings_behind_the_echo_not_in_front() -> None:
    from fls3d.sim.sea_fls import _pulse_response

    kernel = _pulse_response(0.01, 0.008, 0.2, 0.12, 0.045)
    centre = kernel.size // 2
    behind, front = kernel[centre + 3 :], kernel[: centre - 2]
    assert behind.sum() > 0.3 * kernel.sum()
    assert front.sum() < 1e-3 * kernel.sum()
    # It oscillates: local minima and maxima along the tail.
    assert np.sum(np.diff(np.sign(np.diff(behind))) != 0) >= 4


def test_cli_simulate_writes_one_object_mask_per_ping(tmp_path: Path) -> None:
    import cv2

    from fls3d.cli.app import main

    out = tmp_path / "sim"
    assert main(["simulate", str(out), "--frames", "1", "--scene", "mixed", "--trajectory", "lively"]) == 0
    masks = sorted((out / "truth" / "fls_masks").glob("*.png"))
    images = sorted((out / "fls").glob("*.png"))
    assert [m.name for m in masks] == [i.name for i in images]
    mask = cv2.imread(str(masks[0]), cv2.IMREAD_UNCHANGED)
    assert mask.shape == cv2.imread(str(images[0]), cv2.IMREAD_UNCHANGED).shape
    assert set(np.unique(mask).tolist()) == {0, 255}


def test_the_realistic_world_is_deterministic_and_a_ping_alone_equals_the_same_ping_in_a_run() -> None:
    from fls3d.sim.sea_fls import _world_fields

    config = SimConfig(seed=9, frames=2, corner_labels=0)
    first = simulate(config)
    _world_fields.cache_clear()  # the world-anchored fields are rebuilt from the seed alone
    second = simulate(config)
    assert all(np.array_equal(a.image, b.image) for a, b in zip(first.pings, second.pings, strict=True))
    assert all(np.array_equal(a.points, b.points) for a, b in zip(first.clouds, second.clouds, strict=True))
    assert np.array_equal(render_ping(plan(config), 3), first.pings[3].image)


def test_instance_ids_say_which_block_owns_each_mask_pixel() -> None:
    layout = plan(SimConfig(seed=4, frames=1))
    plain = render_ping_truth(layout, 0)
    truth = render_ping_truth(layout, 0, instances=True)
    assert plain.object_ids is None
    assert truth.object_ids is not None
    assert np.array_equal(truth.image, plain.image)
    assert np.array_equal(truth.object_mask, plain.object_mask)
    assert np.array_equal(truth.object_ids > 0, truth.object_mask)
    # Each block's displayed centre is owned by that block (body k + 1 for block k).
    centres = np.array([block.center for block in layout.scene.blocks])
    uv = layout.display_pixels(centres, layout.fls_poses[0])
    owners = [int(truth.object_ids[int(v), int(u)]) for u, v in uv]
    present = [o for o in owners if o > 0]
    assert len(present) >= 3
    assert all(o == k + 1 for k, o in enumerate(owners) if o > 0)


def test_a_scene_without_bodies_has_no_instance_ids() -> None:
    # a bare floor (no block, debris or piling): the instance map is all background rather than an IndexError
    scene = SceneConfig(kind="blocks", blocks=(), debris=0, clutter_pilings=())
    layout = plan(SimConfig(seed=4, frames=1, scene=scene, corner_labels=0))
    truth = render_ping_truth(layout, 0, instances=True)
    assert truth.object_ids is not None
    assert truth.object_ids.shape == truth.image.shape
    assert not truth.object_ids.any()
    assert not truth.object_mask.any()
