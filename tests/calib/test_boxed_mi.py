"""The default objective on the points' box (calib.boxed_mi) gives the generic weighted loss's values to the bit."""

from __future__ import annotations

import dataclasses
import gc
import weakref

import cv2
import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, FrameContext, LossWeights, build_frame_context, optimize
from fls3d.calib.boxed_mi import _projection, _tiled_loss, boxed_objective
from fls3d.calib.errors import CalibrationError
from fls3d.calib.losses import weighted_loss
from fls3d.calib.optimize import frame_objective, optimize_frame
from fls3d.calib.terms import mi
from fls3d.data import Dataset
from fls3d.features.contours import _splat
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate

MI_ONLY = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)


def _frames(height: int, seed: int) -> tuple[Dataset, list[FrameContext]]:
    data = simulate(SimConfig(frames=2, seed=seed, fan=FanGeometry(height=height)))
    settings = CalibrationSettings()
    contexts = [
        build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index)
        for frame in data.frames()
    ]
    return data, contexts


@pytest.fixture(scope="module")
def small() -> tuple[Dataset, list[FrameContext]]:
    return _frames(300, 4)


def _thetas(data: Dataset, count: int) -> list[np.ndarray]:
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    rng = np.random.default_rng(11)
    near = [truth + rng.normal(0.0, [0.05, 0.02, 0.02, 0.02]) for _ in range(count)]
    # far off: most of the cloud beside the crop, and the points off the fan altogether
    return [*near, truth + np.array([0.8, 0.3, 0.2, -0.2]), np.array([0.0, 0.0, 1.0, 1.0]), truth * [1, 1, 9, 1]]


@pytest.mark.parametrize("height", [300, 800])
def test_the_boxed_objective_equals_the_weighted_loss_to_the_bit(height: int) -> None:
    # 300 px: the 5 px blur on the stride-2 grid (pyrDown); 800 px: the 7 px Gaussian blur, sampled
    data, contexts = _frames(height, 4)
    for context in contexts:
        boxed = boxed_objective(context, MI_ONLY)
        assert boxed is not None
        for theta in _thetas(data, 40):
            assert boxed(theta) == weighted_loss(context, theta, MI_ONLY)


def test_points_at_the_crop_edge_and_a_blank_raster_give_the_same_value(
    small: tuple[Dataset, list[FrameContext]],
) -> None:
    data, contexts = small
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    context = contexts[0]
    boxed = boxed_objective(context, MI_ONLY)
    assert boxed is not None
    # shifts that push the cloud across each edge of the crop (the box then ends on the crop's own border)
    for shift in np.linspace(-1.5, 1.5, 31):
        moves = (np.array([shift, 0, 0, 0]), np.array([0, shift / 3, 0, 0]), np.array([0, 0, shift / 3, 0]))
        for theta in (truth + move for move in moves):
            assert boxed(theta) == weighted_loss(context, theta, MI_ONLY)


def test_other_objectives_take_the_generic_path(small: tuple[Dataset, list[FrameContext]]) -> None:
    _, contexts = small
    context = contexts[0]
    two = LossWeights(("mi", "coverage"), np.array([0.5, 0.5]), np.array([0.05, 0.1]), np.full(2, np.nan), n_samples=0)
    assert boxed_objective(context, two) is None
    losses = context.settings.losses
    for changed in (dataclasses.replace(losses, subpixel=False), dataclasses.replace(losses, visibility="all")):
        settings = dataclasses.replace(context.settings, losses=changed)
        assert boxed_objective(dataclasses.replace(context, settings=settings), MI_ONLY) is None
    # a weight of zero on another loss keeps the boxed form
    zero = LossWeights(("mi", "coverage"), np.array([1.0, 0.0]), np.array([0.05, 0.1]), np.full(2, np.nan), n_samples=0)
    assert boxed_objective(context, zero) is not None


def test_the_per_frame_search_takes_the_same_path(
    small: tuple[Dataset, list[FrameContext]], monkeypatch: pytest.MonkeyPatch
) -> None:
    data, contexts = small
    assert data.truth is not None
    start = data.truth.calibration.as_array() + np.array([0.01, 0.005, 0.005, -0.005])
    settings = CalibrationSettings().optimizer
    boxed = [optimize_frame(context, start, MI_ONLY, settings) for context in contexts]
    assert frame_objective(contexts[0], start, MI_ONLY) == weighted_loss(contexts[0], start, MI_ONLY)
    monkeypatch.setattr(optimize, "boxed_objective", lambda context, weights: None)
    monkeypatch.setattr(optimize, "_OBJECTIVES", {})
    generic = [optimize_frame(context, start, MI_ONLY, settings) for context in contexts]
    for fast, slow in zip(boxed, generic, strict=True):
        np.testing.assert_array_equal(fast.theta, slow.theta)
        assert fast.loss == slow.loss
        assert fast.n_evaluations == slow.n_evaluations


def test_bad_thetas_are_refused_as_the_generic_path_refuses_them(small: tuple[Dataset, list[FrameContext]]) -> None:
    _, contexts = small
    context = contexts[0]
    for bad, message in (
        (np.array([0.0, np.nan, 1.0, 1.0]), "4 finite numbers"),
        (np.array([0.0, 0.0, 1.0]), "4 finite numbers"),
        (np.array([0.0, 0.0, -1.0, 1.0]), "scales must be positive"),
    ):
        with pytest.raises(CalibrationError, match=message):
            weighted_loss(context, bad, MI_ONLY)
        with pytest.raises(CalibrationError, match=message):
            frame_objective(context, bad, MI_ONLY)


def test_the_kept_objective_does_not_keep_its_context_alive() -> None:
    data = simulate(SimConfig(frames=1, seed=4, fan=FanGeometry(height=300)))
    frame = next(iter(data.frames()))
    context = build_frame_context(
        frame.ping.image,
        frame.cloud.points,
        data.fan,
        CalibrationSettings(),
        index=frame.index,
        reuse=False,
        keep=False,
    )
    assert data.truth is not None
    frame_objective(context, data.truth.calibration.as_array(), MI_ONLY)
    assert id(context) in optimize._OBJECTIVES
    alive = weakref.ref(context)
    key = id(context)
    del context
    gc.collect()
    assert alive() is None
    assert key not in optimize._OBJECTIVES


@pytest.mark.parametrize("blur_px", [3, 5, 7, 9])
def test_the_tiled_blur_gives_the_crops_bytes_at_every_grid_cell(
    small: tuple[Dataset, list[FrameContext]], blur_px: int
) -> None:
    # the Gaussian of the reached tiles only (boxed_mi._tiled_loss, the 800 px fan's path) against the Gaussian
    # of the whole cropped raster, for kernels on both sides of the 800 px fan's 7 px and clouds pushed across
    # every edge of the crop (where the tiles carry the crop's reflect-101 border)
    data, contexts = small
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    context = contexts[0]
    grid = mi.mi_grid(context)
    crop = context.crop

    def blur(raster: np.ndarray) -> np.ndarray:
        return np.asarray(cv2.GaussianBlur(raster, (blur_px, blur_px), 0), dtype=np.uint8)

    tiled = _tiled_loss(crop, grid, blur, blur_px // 2, 1.0, 0.05, 1e6)
    assert tiled is not None
    project = _projection(context)
    thetas = _thetas(data, 10)
    for shift in np.linspace(-1.5, 1.5, 13):
        moves = (np.array([shift, 0, 0, 0]), np.array([0, shift / 3, 0, 0]), np.array([0, 0, shift / 3, 0]))
        thetas += [truth + move for move in moves]
    near_edge = 0
    for theta in thetas:
        u, v = project(theta)
        raster = _splat(u - crop.col0 - 0.5, v - crop.row0 - 0.5, crop.shape)
        lit_rows, lit_cols = np.nonzero(raster)
        if lit_rows.size and min(lit_rows.min(), lit_cols.min()) <= blur_px // 2:
            near_edge += 1
        counts = mi.sampled_joint_counts(grid, blur(raster)[:: grid.stride, :: grid.stride])
        assert tiled(u, v) == -mi.information_of_counts(counts, grid.bins) / 0.05
    assert near_edge > 0  # the reflected border was exercised
