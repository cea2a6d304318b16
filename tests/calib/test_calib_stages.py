"""Weights, coarse stage, per-frame Powell, consolidation, point selection and loss profiles."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from toy_scene import render_frame

from fls3d.calib import (
    CalibrationError,
    CalibrationSettings,
    CloudSelectionSettings,
    ConsolidationSettings,
    FrameContext,
    FrameSkippedError,
    LossWeights,
    WeightSettings,
    build_frame_context,
    coarse_search,
    consolidate,
    estimate_weights,
    frame_objective,
    loss_profile,
    optimize_frame,
    select_points,
)
from fls3d.geometry import Calibration, FanGeometry


def test_weights_are_normalised_deterministic_and_positive_for_growing_losses(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    settings = WeightSettings(n_perturbations=12, n_frames=2, seed=5)
    first = estimate_weights(toy_contexts[:2], toy_truth.as_array(), settings)
    second = estimate_weights(toy_contexts[:2], toy_truth.as_array(), settings)
    np.testing.assert_array_equal(first.weights, second.weights)
    assert first.weights.sum() == pytest.approx(1.0)
    assert np.all(first.weights >= 0)
    assert np.all(first.scales > 0)
    assert np.nanmin(first.rho) > 0, "every loss should grow away from the truth on the toy scene"
    fixed = estimate_weights(
        toy_contexts[:1], toy_truth.as_array(), WeightSettings(n_perturbations=6, fixed={"chamfer": 1, "coverage": 1})
    )
    np.testing.assert_allclose(fixed.weights, [0.5, 0, 0, 0.5, 0, 0])
    assert LossWeights.from_dict(first.to_dict()).weights.tolist() == first.weights.tolist()


def test_coarse_stage_finds_the_basin_from_identity(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    settings = CalibrationSettings()
    result = coarse_search(toy_contexts[::2], np.array([0.0, 0.0, 1.0, 1.0]), settings.coarse, settings.optimizer)
    error_px = (result.theta - toy_truth.as_array()) / toy_contexts[0].pixel_units()
    assert np.all(np.abs(error_px) < 3.0), error_px
    assert result.score < result.start_score


def test_powell_improves_the_loss_and_stays_near_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    settings = CalibrationSettings()
    context = toy_contexts[1]
    weights = estimate_weights(toy_contexts[:2], toy_truth.as_array(), WeightSettings(n_perturbations=12))
    start = toy_truth.as_array() + context.search_basis() @ np.array([2.0, -2.0, 2.0, 1.0])
    # from this start exactly (the default jitters each frame's start; tests/calib/test_calib_start.py)
    optimizer = dataclasses.replace(settings.optimizer, start_jitter_px=0.0)
    estimate = optimize_frame(context, start, weights, optimizer)
    assert estimate.loss <= estimate.loss_start
    assert estimate.loss == pytest.approx(frame_objective(context, estimate.theta, weights))
    assert 10 <= estimate.n_evaluations <= settings.optimizer.max_evals + 10
    error_px = (estimate.theta - toy_truth.as_array()) / context.pixel_units()
    assert np.all(np.abs(error_px) < 4.0), error_px


def test_consolidation_rejects_outliers_and_brackets_the_median() -> None:
    rng = np.random.default_rng(0)
    truth = np.array([0.1, 0.02, 1.03, 0.97])
    estimates = truth + rng.normal(0, [0.005, 0.001, 0.002, 0.003], size=(40, 4))
    estimates[3] += [0.3, 0, 0, 0]
    estimates[17] += [0, 0.2, 0, 0]
    result = consolidate(estimates, ConsolidationSettings(n_bootstrap=500, seed=1))
    assert not result.inliers[3]
    assert not result.inliers[17]
    assert result.n_inliers == 38
    assert "dy" in result.reasons[3]
    assert "psi" in result.reasons[17]
    assert np.all(result.interval95[:, 0] <= result.theta)
    assert np.all(result.theta <= result.interval95[:, 1])
    assert np.all(np.abs(result.theta - truth) <= [0.004, 0.001, 0.002, 0.003])
    again = consolidate(estimates, ConsolidationSettings(n_bootstrap=500, seed=1))
    np.testing.assert_array_equal(result.interval95, again.interval95)
    with pytest.raises(CalibrationError, match="non-empty"):
        consolidate(np.zeros((0, 4)), ConsolidationSettings())


def test_floor_is_removed_but_blocks_are_kept() -> None:
    fan = FanGeometry(height=300)
    frame = render_frame(Calibration(), fan, np.random.default_rng(0), floor=True)
    selected = select_points(frame.points, CloudSelectionSettings(), range_max_default=6.0)
    assert selected.floor is not None
    assert selected.n_floor >= 2400
    assert selected.xy.shape[0] >= 1000
    no_floor = render_frame(Calibration(), fan, np.random.default_rng(0), floor=False)
    kept = select_points(no_floor.points, CloudSelectionSettings(), range_max_default=6.0)
    assert kept.floor is None
    assert kept.n_floor == 0
    with pytest.raises(CalibrationError, match=r"\(N, 3\)"):
        select_points(np.zeros((5, 2)), CloudSelectionSettings(), range_max_default=6.0)


def test_frame_without_target_is_skipped_with_a_reason() -> None:
    fan = FanGeometry(height=200)
    empty = np.zeros(fan.shape, np.uint8)
    points = np.random.default_rng(0).uniform(1, 4, size=(100, 3))
    with pytest.raises(FrameSkippedError, match="no FLS target"):
        build_frame_context(empty, points, fan, CalibrationSettings())


def test_loss_profile_is_lowest_near_the_truth(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    weights = LossWeights.equal()
    offsets = np.linspace(-0.1, 0.1, 11)
    profile = loss_profile(toy_contexts[:3], toy_truth.as_array(), weights, parameter="dy", offsets=offsets)
    assert abs(profile.best_offset) <= 0.04
    assert profile.combined[0] > profile.combined[5]
    assert profile.combined[-1] > profile.combined[5]
    psi = loss_profile(toy_contexts[:3], toy_truth.as_array(), weights, parameter=1, offsets=np.radians([-3, 0, 3]))
    assert psi.parameter == "psi"
    assert psi.combined[1] < min(psi.combined[0], psi.combined[2])
    with pytest.raises(CalibrationError, match="parameter"):
        loss_profile(toy_contexts[:1], toy_truth.as_array(), weights, parameter="x", offsets=[0.0])
    assert math.isfinite(profile.losses.sum())
