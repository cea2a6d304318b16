"""The realistic world against the real-sonar statistics of issue 10 (each within 25 % unless said otherwise).

FLS figures are measured on the default ``blocks`` scene (the real images were debris on a tank floor); 3D-sonar
figures on the ``wall`` scene, because the real Water Linked recording looks at a ship's hull with no floor.
Definitions: :mod:`fls3d.sim.stats`. The clean world is measured too where the realistic world must differ
from it. Statistics the realistic world does not reproduce yet are strict xfails, with the measured value in
the reason (``docs/design/sim.md`` says why); they will report when they start to pass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fls3d.data import PointLabel
from fls3d.sim import SceneConfig, SimConfig, plan, render_ping_truth
from fls3d.sim.generate import render_frame_cloud
from fls3d.sim.stats import CloudStatistics, FlsStatistics, cloud_statistics, combine_fls, fls_statistics

PINGS = (0, 3, 6)
RECORDING = Path(__file__).resolve().parents[1] / "data" / "waterlinked" / "ship_short.sonar"


def _fls(world: str) -> FlsStatistics:
    layout = plan(SimConfig(seed=3, frames=4, world=world))
    fan = layout.config.fan
    rendered = [render_ping_truth(layout, j) for j in PINGS]
    return combine_fls([fls_statistics(p.image, fan, p.object_mask) for p in rendered])


@pytest.fixture(scope="module")
def realistic() -> FlsStatistics:
    return _fls("realistic")


@pytest.fixture(scope="module")
def clean() -> FlsStatistics:
    return _fls("clean")


@pytest.fixture(scope="module")
def wall_clouds() -> CloudStatistics:
    layout = plan(SimConfig(seed=3, frames=5, scene=SceneConfig(kind="wall"), corner_labels=0))
    clouds = [render_frame_cloud(layout, k) for k in range(5)]
    return cloud_statistics(clouds, layout.config.sonar3d)


def near(value: float, target: float, tolerance: float = 0.25) -> bool:
    return (1 - tolerance) * target <= value <= (1 + tolerance) * target


# --- FLS ---------------------------------------------------------------------------------------------------


def test_objects_stand_out_1_7_times_and_never_saturate(realistic: FlsStatistics, clean: FlsStatistics) -> None:
    assert near(realistic.object_ratio, 1.7)
    assert realistic.object_saturated < 0.005
    assert clean.object_saturated > 0.1  # the clean world saturates its block faces: the realistic one must not


def test_a_fifth_of_the_object_pixels_pass_the_backgrounds_99_5th_percentile(realistic: FlsStatistics) -> None:
    assert near(realistic.object_above_p995, 0.21)


@pytest.mark.parametrize(("index", "target"), [(0, 33.0), (1, 71.0), (2, 140.0), (3, 190.0)])
def test_grey_quantiles_match_the_real_images(realistic: FlsStatistics, index: int, target: float) -> None:
    assert near(realistic.quantiles[index], target)


def test_the_blanked_near_field_leaves_about_one_percent_of_the_fan_black(realistic: FlsStatistics) -> None:
    assert near(realistic.zero_share, 0.0085)


def test_speckle_contrast_and_grain(realistic: FlsStatistics) -> None:
    assert near(realistic.speckle_contrast, 0.19)
    assert near(realistic.correlation_px[0], 1.3)
    assert near(realistic.correlation_px[1], 1.6)
    # A long-tailed texture: the correlation has not died out a few grains away.
    assert realistic.correlation_tail > 0.05


def test_the_seabed_band_peaks_the_range_profile_and_holds_most_bright_background(realistic: FlsStatistics) -> None:
    assert near(realistic.profile_peak_ratio, 1.9)
    assert realistic.band_share > 0.5


def test_the_fan_edges_are_dimmer_than_its_centre(realistic: FlsStatistics, clean: FlsStatistics) -> None:
    assert 0.75 <= realistic.edge_centre_ratio <= 0.87
    assert realistic.edge_centre_ratio < clean.edge_centre_ratio - 0.05


def test_the_near_field_has_radial_streaks(realistic: FlsStatistics) -> None:
    assert realistic.streak_contrast > 1.2


def test_shadows_are_mostly_filled(realistic: FlsStatistics, clean: FlsStatistics) -> None:
    assert near(realistic.shadow_median, 1.01)
    assert realistic.shadow_median > clean.shadow_median + 0.1  # the clean world's shadows are darker


def test_a_few_objects_cast_a_deep_shadow(realistic: FlsStatistics) -> None:
    # The soft debris (a plank, a crate) near the seabed band: its weak ringing tail cannot fill its shadow.
    assert 0.04 <= realistic.shadow_below_06 <= 0.12


def test_objects_cover_four_percent_of_the_fan(realistic: FlsStatistics) -> None:
    assert near(realistic.object_share, 0.042)


def test_without_debris_the_four_blocks_cover_far_less_and_cast_no_deep_shadow() -> None:
    layout = plan(SimConfig(seed=3, frames=4, scene=SceneConfig(debris=0)))
    fan = layout.config.fan
    bare = combine_fls([fls_statistics(p.image, fan, p.object_mask) for p in (render_ping_truth(layout, 0),)])
    assert bare.object_share < 0.034
    assert bare.shadow_below_06 < 0.04


# Compared in the mask's own units as well as px (docs/design/detector.md, "The 99.5 % mask statistic, session 11"):
# at the mask size where the real largest patch would hold our share of the mask (~30 %), the real mask has
# ~100 patches per 1000 mask px against our 38-47 (ARIS-like fans: 9-53): no image size reconciles the two.
@pytest.mark.xfail(strict=True, reason="largest patch ~600 px on a block face, ~95 patches (real: ~136 px, ~44)")
def test_the_99_5_percent_mask_is_scattered_small_patches(realistic: FlsStatistics) -> None:
    assert near(realistic.p995_largest, 136.0)
    assert near(realistic.p995_patches, 44.0)


def test_the_largest_bright_patch_is_far_smaller_than_in_the_clean_world(
    realistic: FlsStatistics, clean: FlsStatistics
) -> None:
    assert realistic.p995_patches > 2 * clean.p995_patches


# --- 3D sonar ----------------------------------------------------------------------------------------------


def test_surface_noise_is_5_mm_in_0_76_mm_steps(wall_clouds: CloudStatistics) -> None:
    assert near(wall_clouds.surface_noise_m, 0.005)
    assert wall_clouds.range_step_m == pytest.approx(0.00076, rel=0.05)


def test_horizontal_neighbours_jump_like_the_real_recording(wall_clouds: CloudStatistics) -> None:
    assert near(wall_clouds.neighbour_jump, 0.075)


def test_ranges_flicker_between_clouds(wall_clouds: CloudStatistics) -> None:
    assert near(wall_clouds.frame_jump, 0.22)
    assert near(wall_clouds.frame_jump_smooth, 0.09)


def test_isolated_points_and_their_share_at_far_range(wall_clouds: CloudStatistics) -> None:
    assert near(wall_clouds.isolated, 0.105)
    assert near(wall_clouds.isolated_far, 0.14)


def test_wrong_returns_are_labelled_outliers_and_the_piling_clutter() -> None:
    layout = plan(SimConfig(seed=3, frames=1))
    cloud = render_frame_cloud(layout, 0)
    assert cloud.labels is not None
    points = np.asarray(cloud.points, dtype=np.float64)
    outliers = cloud.labels == PointLabel.OUTLIER
    assert 0.05 < outliers.mean() < 0.2
    # The piling stands to port at 4-5 m: the points there that hit it are clutter, not objects.
    world = (
        points @ layout.sonar3d_pose(layout.cloud_poses[0])[:3, :3].T
        + layout.sonar3d_pose(layout.cloud_poses[0])[:3, 3]
    )
    piling = next(c for c in layout.scene.cylinders if c.clutter)
    above_floor = world[:, 2] < layout.scene.floor_z - 0.1
    on_piling = piling.contains(world, margin=0.02) & above_floor & ~outliers
    assert on_piling.sum() > 5
    assert np.all(cloud.labels[on_piling] == PointLabel.CLUTTER)


def test_debris_is_an_fls_object_and_clutter_in_the_cloud() -> None:
    layout = plan(SimConfig(seed=3, frames=1))
    scene = layout.scene
    debris = np.flatnonzero(scene.debris_bodies)
    assert debris.size == 7
    assert not any(scene.bodies[k - 1].is_block for k in debris if hasattr(scene.bodies[k - 1], "is_block"))
    assert len(scene.blocks) == 4
    ping = render_ping_truth(layout, 0, instances=True)
    assert ping.object_ids is not None
    owners = set(np.unique(ping.object_ids)) - {0}
    assert len(owners & set(debris.tolist())) >= 4  # most pieces in view own pixels of the truth mask
    cloud = render_frame_cloud(layout, 0)
    assert cloud.labels is not None
    pose = layout.sonar3d_pose(layout.cloud_poses[0])
    world = np.asarray(cloud.points, dtype=np.float64) @ pose[:3, :3].T + pose[:3, 3]
    on_debris = np.zeros(world.shape[0], dtype=bool)
    for k in debris:
        on_debris |= scene.bodies[k - 1].contains(world, margin=0.01)
    labels = cloud.labels[on_debris & (world[:, 2] < scene.floor_z - 0.02)]
    assert labels.size > 5
    # Clutter, bar the odd point that noise or a mixed return moves into a piece from a neighbouring surface.
    assert np.mean(labels == PointLabel.CLUTTER) > 0.9
    assert np.mean(labels == PointLabel.OBJECT) < 0.03
    # The same seed gives the same debris; another seed, another field.
    assert plan(SimConfig(seed=3, frames=1)).scene.bodies == scene.bodies
    assert plan(SimConfig(seed=4, frames=1)).scene.bodies != scene.bodies


def test_the_statistics_module_reproduces_the_issues_real_3d_figures() -> None:
    from fls3d.io import read_dataset

    data = read_dataset(RECORDING)
    stats = cloud_statistics(data.clouds, data.sonar3d)
    assert near(stats.neighbour_jump, 0.075, 0.05)
    assert near(stats.frame_jump, 0.22, 0.05)
    assert near(stats.frame_jump_smooth, 0.09, 0.1)
    assert near(stats.isolated, 0.105, 0.1)
    assert stats.range_step_m == pytest.approx(0.00076, rel=0.05)
