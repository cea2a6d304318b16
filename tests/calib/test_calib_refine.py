"""The mutual-information fast path, the joint refinement and the honest interval."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.calib import (
    PAPER_LOSSES,
    CalibrationSettings,
    ConsolidationSettings,
    FrameContext,
    LossWeights,
    RefineSettings,
    WeightSettings,
    combined_loss,
    consolidate,
    estimate_weights,
    loss_vector,
    refine_jointly,
)
from fls3d.calib.losses import weighted_loss
from fls3d.geometry import Calibration


@pytest.mark.parametrize("weights", [(0.0, 1.0, 0.0, 0.0), (0.3, 0.4, 0.2, 0.1), (0.0, 0.5, 0.0, 0.5)])
def test_weighted_loss_equals_the_full_combination(
    toy_contexts: list[FrameContext], toy_truth: Calibration, weights: tuple[float, float, float, float]
) -> None:
    context = toy_contexts[0]
    w = np.array(weights)
    scales = np.array([0.01, 0.05, 0.1, 0.1])
    loss_weights = LossWeights(PAPER_LOSSES, w, scales, np.full(4, np.nan), n_samples=0)
    for step in (0.0, 0.01, 0.03):
        theta = toy_truth.as_array() + np.array([step, -step / 4, step / 2, -step / 3])
        full = combined_loss(loss_vector(context, theta)[: len(PAPER_LOSSES)], w, scales, penalty=1e3)
        assert weighted_loss(context, theta, loss_weights) == pytest.approx(full, rel=1e-12, abs=1e-12)


def test_joint_refinement_moves_a_biased_start_towards_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    settings = CalibrationSettings()
    weights = estimate_weights(toy_contexts[:2], toy_truth.as_array(), WeightSettings(n_perturbations=12))
    units = toy_contexts[0].pixel_units()
    start = toy_truth.as_array() + units * np.array([3.0, -3.0, 2.0, 3.0])
    joint = refine_jointly(toy_contexts, start, weights, RefineSettings(max_evals=120), settings.optimizer)
    assert joint.n_frames == len(toy_contexts)
    assert joint.loss < joint.loss_start
    before = np.abs((start - toy_truth.as_array()) / units)
    after = np.abs((joint.theta - toy_truth.as_array()) / units)
    assert after.sum() < 0.6 * before.sum(), (before, after)


def test_joint_refinement_keeps_the_start_without_frames() -> None:
    start = np.array([0.1, 0.0, 1.0, 1.0])
    joint = refine_jointly([], start, LossWeights.equal(), RefineSettings(), CalibrationSettings().optimizer)
    np.testing.assert_array_equal(joint.theta, start)
    assert joint.n_frames == 0


def test_interval_is_at_least_the_single_frame_range() -> None:
    rng = np.random.default_rng(4)
    estimates = np.array([0.1, 0.02, 1.03, 0.97]) + rng.normal(0, [0.01, 0.004, 0.003, 0.006], size=(60, 4))
    result = consolidate(estimates, ConsolidationSettings(n_bootstrap=500))
    half = (result.interval95[:, 1] - result.interval95[:, 0]) / 2
    np.testing.assert_array_less(1.959 * result.spread - 1e-12, half + 1e-12)
    narrower = consolidate(estimates, ConsolidationSettings(n_bootstrap=500, independent_views=4.0))
    narrow_width = narrower.interval95[:, 1] - narrower.interval95[:, 0]
    assert np.all(narrow_width < result.interval95[:, 1] - result.interval95[:, 0])


def test_lag_uncertainty_follows_target_speed(toy_contexts: list[FrameContext]) -> None:
    from fls3d.calib.timeoffset import lag_uncertainty, target_speed

    stamps = [i * 200_000_000 for i in range(len(toy_contexts))]
    centres = np.array([c.target_centre for c in toy_contexts])
    path = np.sum(np.hypot(*np.diff(centres, axis=0).T))
    assert target_speed(toy_contexts, stamps) == pytest.approx(path / (stamps[-1] / 1e9))
    assert target_speed(toy_contexts[:1], stamps[:1]) == 0.0
    assert lag_uncertainty(0.1, 0.01) == pytest.approx(0.196, rel=1e-3)
    assert lag_uncertainty(0.2, 0.01) == pytest.approx(lag_uncertainty(0.1, 0.01) / 2)
    assert lag_uncertainty(0.0, 0.01) == float("inf")
