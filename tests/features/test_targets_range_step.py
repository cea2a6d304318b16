"""The detector on merged range bins (``TargetSettings.range_step``, issue 8 item 6) agrees with the full grid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.features import FeatureError, TargetSettings, detect_targets, ping_background
from fls3d.features.targets import _merge_bins
from fls3d.geometry import FanGeometry
from fls3d.sim import SceneConfig, SimConfig, simulate


@pytest.mark.parametrize(("scene", "background"), [("blocks", "band"), ("wall", "structure")])
def test_two_merged_bins_give_nearly_the_full_grid_mask_on_a_600_px_fan(scene: str, background: str) -> None:
    # measured on seed 3's two frames: IoU 0.81-0.89, the masks' sizes within 3 %; the bar leaves room for other
    # renders of the same scene
    data = simulate(SimConfig(frames=1, seed=3, fan=FanGeometry(height=600), scene=SceneConfig(kind=scene)))
    full = TargetSettings(min_relative_area=0.1, background=background)  # type: ignore[arg-type]
    merged = dataclasses.replace(full, range_step=2)
    for frame in data.frames():
        mask_full, report_full = detect_targets(frame.ping.image, data.fan, full)
        mask_merged, report_merged = detect_targets(frame.ping.image, data.fan, merged)
        assert report_full.kept
        assert report_merged.kept
        union = np.count_nonzero(mask_full | mask_merged)
        assert np.count_nonzero(mask_full & mask_merged) / union >= 0.75
        assert abs(int(mask_merged.sum()) - int(mask_full.sum())) <= 0.1 * mask_full.sum()
        # areas are reported in full-resolution cells either way
        assert report_merged.patches[0].area_cells == pytest.approx(report_full.patches[0].area_cells, rel=0.25)


def test_a_pooled_background_works_on_merged_bins() -> None:
    data = simulate(SimConfig(frames=2, seed=3, fan=FanGeometry(height=300)))
    settings = TargetSettings(range_step=2)
    images = [frame.ping.image for frame in data.frames()]
    pooled = ping_background(images, data.fan, settings)
    assert pooled.profile.shape == (data.fan.height, settings.n_sectors)
    mask, report = detect_targets(images[0], data.fan, settings, background=pooled)
    assert report.kept
    assert mask.any()


def test_merge_bins_averages_whole_and_partial_cells() -> None:
    values = np.arange(10.0).reshape(5, 2)
    np.testing.assert_array_equal(_merge_bins(values, 2), [[1.0, 2.0], [5.0, 6.0], [8.0, 9.0]])
    assert _merge_bins(values, 1) is values


def test_range_step_must_be_a_positive_integer() -> None:
    with pytest.raises(FeatureError, match="range_step"):
        TargetSettings(range_step=0)
