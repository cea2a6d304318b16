"""Training clouds from the realistic world: seeded, held-out seeds and layouts, the three inputs of a frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.data import PointLabel
from fls3d.segment import SegmentError
from fls3d.segment.simulated import (
    HELD_OUT_CLUTTER_XY,
    TRAINING_SEED_BASE,
    SimulatedSettings,
    random_clutter,
    random_layout,
    simulated_clouds,
    simulated_inputs,
)
from fls3d.sim import DEFAULT_BLOCKS, DEFAULT_PILING_XY, BoxSpec, SceneConfig, SimConfig, simulate

ONE_FRAME = SimulatedSettings(frames=1)


@pytest.fixture(scope="module")
def clouds() -> list[tuple[np.ndarray, np.ndarray]]:
    return simulated_clouds(1, seed=3, settings=ONE_FRAME)


def test_a_frame_gives_its_raw_sor_and_fls_crops_with_labels(clouds: list[tuple[np.ndarray, np.ndarray]]) -> None:
    assert len(clouds) == 3  # raw, SOR, FLS-filtered
    (raw, raw_labels), (sor, _), (fls, fls_labels) = clouds
    for points, labels in clouds:
        assert points.dtype == np.float32
        assert points.shape[1] == 3
        assert labels.shape == (points.shape[0],)
        assert set(np.unique(labels)) <= {0, 1}
        assert np.linalg.norm(points, axis=1).max() < 7.0  # cropped to the 6 m working range (displayed range)
    assert len(fls) < len(sor) < len(raw)
    # The realistic world's dirt is there and labelled background: most of a raw crop is not object.
    assert raw_labels.mean() < 0.4
    # The FLS filter keeps the objects and drops most of the rest.
    assert fls_labels.mean() > 2 * raw_labels.mean()


def test_same_seed_same_clouds_and_each_cloud_knows_its_input(clouds: list[tuple[np.ndarray, np.ndarray]]) -> None:
    again = simulated_inputs(1, seed=3, settings=ONE_FRAME)
    assert [kind for _, _, kind in again] == ["raw", "sor", "fls"]
    for (a, la), (b, lb, _) in zip(clouds, again, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(la, lb)


def test_layouts_are_random_separated_and_never_the_default_field() -> None:
    settings = SimulatedSettings()
    default = {(round(b.range_m, 3), round(b.azimuth, 3)) for b in DEFAULT_BLOCKS}
    for r in range(20):
        blocks, boxes = random_layout(settings, np.random.default_rng(r))
        assert len(blocks) == settings.n_blocks
        assert len(boxes) <= settings.extra_boxes
        xy = np.array([[d * math.cos(a), d * math.sin(a)] for d, a, _ in blocks])
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(xy), 1)]
        assert gaps.min() > 0.48
        assert not {(round(d, 3), round(a, 3)) for d, a, _ in blocks} & default
    assert TRAINING_SEED_BASE >= 100_000  # held-out recordings (benchmarks, tests) use seeds far below


def test_labelled_extra_boxes_are_never_of_floor_debris_size() -> None:
    # The simulator's debris (labelled clutter) is at most 0.45 m long (a pipe stub) and 0.24 m across (a
    # stone); a labelled box that small would teach the network that debris is an object.
    settings = SimulatedSettings()
    sizes = []
    for r in range(60):
        _, boxes = random_layout(settings, np.random.default_rng(r))
        sizes += [(length, width, height) for _, _, length, width, height, _ in boxes]
    assert len(sizes) > 40
    for length, width, height in sizes:
        assert max(length, width) >= 0.4
        assert min(length, width) >= 0.15
        assert height >= 0.13


def test_bad_settings_are_refused() -> None:
    with pytest.raises(SegmentError, match="recordings"):
        simulated_clouds(0)
    with pytest.raises(SegmentError, match="inputs"):
        SimulatedSettings(inputs=("raw", "cleaned"))
    with pytest.raises(SegmentError, match="altitude"):
        SimulatedSettings(altitude=(0.8, 0.5))
    with pytest.raises(SegmentError, match="debris"):
        SimulatedSettings(debris=(9, 3))


def test_training_clutter_moves_and_keeps_clear_of_every_held_out_clutter_position() -> None:
    assert DEFAULT_PILING_XY in HELD_OUT_CLUTTER_XY  # the piling of every default blocks and mixed recording
    settings = SimulatedSettings()
    seen = []
    for r in range(60):
        rng = np.random.default_rng(r)
        blocks, boxes = random_layout(settings, rng)
        occupied = [(d * math.cos(a), d * math.sin(a)) for d, a, _ in blocks] + [(b[0], b[1]) for b in boxes]
        pilings, slabs = random_clutter(settings, occupied, rng)
        assert len(pilings) <= settings.clutter_pilings
        assert len(slabs) <= settings.clutter_boxes
        for xy in [*pilings, *((s[0], s[1]) for s in slabs)]:
            seen.append(xy)
            for held_out in HELD_OUT_CLUTTER_XY:
                assert math.dist(xy, held_out) > settings.held_out_clearance
            for other in occupied:
                assert math.dist(xy, other) > 0.7
    spread = np.array(seen)
    assert len(spread) > 40
    assert spread.std(axis=0).min() > 0.5  # clutter all over the view, not one spot


def test_the_simulator_places_clutter_where_the_scene_says_and_labels_it_clutter() -> None:
    default = simulate(SimConfig(seed=4, frames=1, world="realistic"))
    same = simulate(
        SimConfig(seed=4, frames=1, world="realistic", scene=SceneConfig(clutter_pilings=(DEFAULT_PILING_XY,)))
    )
    np.testing.assert_array_equal(default.clouds[0].points, same.clouds[0].points)  # the option's default is today's
    slab = BoxSpec(3.2, 1.2, 1.5, 0.4, 0.6, yaw=0.3)
    moved = simulate(
        SimConfig(
            seed=4,
            frames=1,
            world="realistic",
            # No floor debris (also CLUTTER in the cloud since issue 10 session 5): only the piling and the slab.
            scene=SceneConfig(clutter_pilings=((2.5, -1.0),), clutter_boxes=(slab,), debris=0),
        )
    )
    assert moved.truth is not None
    pose = moved.truth.cloud_poses[0]
    cloud = moved.clouds[0]
    assert cloud.labels is not None
    clutter = np.asarray(cloud.points[cloud.labels == PointLabel.CLUTTER], dtype=np.float64)
    assert len(clutter) > 50
    # Sensor -> world through the vehicle pose and the rig; every clutter return lies on the piling or the slab.
    from fls3d.sim import vehicle_to_sonar3d

    rig = vehicle_to_sonar3d(SimConfig().rig)
    world = (pose @ rig @ np.column_stack([clutter, np.ones(len(clutter))]).T).T[:, :2]
    near_piling = np.hypot(world[:, 0] - 2.5, world[:, 1] + 1.0) < 0.3
    near_slab = np.hypot(world[:, 0] - 3.2, world[:, 1] - 1.2) < 1.0
    # (the realistic world moves some returns along their beam: flicker, mixed ranges)
    assert (near_piling | near_slab).mean() > 0.8
    assert not (np.hypot(world[:, 0] - DEFAULT_PILING_XY[0], world[:, 1] - DEFAULT_PILING_XY[1]) < 0.3).any()
    assert near_piling.any()
    assert near_slab.any()
