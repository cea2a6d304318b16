"""The detector's fast paths give their straightforward forms' values to the bit (issue 8, item 6): the row median is
``np.median(..., axis=1)``, the patches' mask and contrasts are the whole label image's."""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
import pytest

from fls3d.features import as_grey
from fls3d.features.targets import (
    TargetSettings,
    _estimate_background,
    _grids,
    _level,
    _patches,
    _ring_sigma,
    _row_median,
    _smoothed_polar,
)
from fls3d.geometry import FanGeometry
from fls3d.sim import SceneConfig, SimConfig, simulate


@pytest.mark.parametrize("width", [1, 2, 3, 128, 129, 512, 683])
def test_row_median_equals_numpys(width: int) -> None:
    rng = np.random.default_rng(width)
    values = rng.gamma(2.0, size=(37, width)) * rng.random((37, 1))
    values[::5] = np.round(values[::5], 1)  # ties, as in a blank or quantised image
    values[3] = 1.0  # a constant row
    np.testing.assert_array_equal(_row_median(values), np.median(values, axis=1))
    # a strided view (a sector of the rings) gives the same as a copy
    view = values[:, ::2]
    np.testing.assert_array_equal(_row_median(view), np.median(view, axis=1))


@pytest.mark.parametrize(("height", "scene"), [(300, "blocks"), (600, "wall"), (600, "mixed")])
def test_patches_give_the_whole_grid_forms_mask_and_contrasts(
    height: int, scene: Literal["blocks", "mixed", "wall"]
) -> None:
    # _patches sums each patch's contrast over its own cells and draws the kept patches in their boxes; the
    # straightforward form sums over the whole label image (np.bincount of every cell) and looks every cell's
    # label up (kept[labels]): the same mask and the same patch contrasts, to the bit
    data = simulate(
        SimConfig(frames=2, seed=5, world="realistic", scene=SceneConfig(kind=scene), fan=FanGeometry(height=height))
    )
    settings = TargetSettings()
    fan = data.fan
    for frame in data.frames():
        grids = _grids(fan, 1)
        smoothed = _smoothed_polar(as_grey(frame.ping.image), grids, settings)
        level = _level(smoothed, grids.valid)
        contrast = smoothed / np.maximum(_estimate_background(smoothed, fan, settings, settings, level=level), 1e-6)
        score = (contrast - 1.0) / _ring_sigma(contrast, settings)[:, None]
        score[~grids.valid] = 0.0
        polar, patches, _ = _patches(score, contrast, grids, fan, settings)
        assert patches
        # the straightforward form
        near = round(settings.near_field_fraction * score.shape[0])
        grow = score > settings.grow_sigma
        grow[:near] = False
        rows, beams = settings.close_cells
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (beams, rows))
        grown = np.asarray(cv2.morphologyEx(grow.view(np.uint8), cv2.MORPH_CLOSE, kernel), dtype=np.uint8)
        grown[:near] = 0
        count, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
        labels = labels.astype(np.intp)
        sums = np.bincount(labels.reshape(-1), weights=contrast.reshape(-1), minlength=count)
        means = sums / np.maximum(stats[:, cv2.CC_STAT_AREA], 1)
        # the keep rule, restated: seeded, large enough, bright enough, and not a sliver beside the largest kept
        areas = stats[:, cv2.CC_STAT_AREA]
        seeded = np.zeros(count, dtype=bool)
        seeded[np.unique(labels[(score > settings.seed_sigma) & grow & (grown > 0)])] = True
        kept = seeded & (areas >= settings.min_area_cells) & (means >= settings.min_contrast)
        kept[0] = False
        if settings.min_relative_area > 0 and kept.any():
            kept &= areas >= settings.min_relative_area * areas[kept].max()
        np.testing.assert_array_equal(polar, kept[labels])
        assert sorted(patch.contrast for patch in patches) == sorted(means[kept].tolist())
