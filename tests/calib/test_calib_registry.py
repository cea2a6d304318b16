"""Losses keyed by name: a toy loss added with one registry line takes part everywhere, with its weight."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import (
    LOSSES,
    PAPER_LOSSES,
    CalibrationError,
    FrameContext,
    LossInputs,
    LossSpec,
    LossWeights,
    WeightSettings,
    combined_loss,
    estimate_weights,
    evaluate,
    frame_objective,
    loss_names,
    loss_profile,
)
from fls3d.geometry import Calibration


def _toy(inputs: LossInputs) -> float:
    """Mean row of the projected points, metres from the apex: a loss that pulls the cloud towards the sonar."""
    return float(np.mean(inputs.context.fan.height - inputs.v)) / inputs.context.fan.pixels_per_metre


TOY = LossSpec(name="toy_range", compute=_toy, unit="m", description="mean displayed range (test only)")


@pytest.fixture
def toy_registered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(LOSSES, TOY.name, TOY)  # the one registry line


def test_the_paper_losses_are_registered_in_order() -> None:
    assert loss_names()[: len(PAPER_LOSSES)] == PAPER_LOSSES
    assert loss_names()[len(PAPER_LOSSES) :] == ("leading_edge", "mi_psf")


@pytest.mark.usefixtures("toy_registered")
def test_a_toy_loss_is_evaluated_weighted_and_changes_the_objective(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    context = toy_contexts[0]
    theta = toy_truth.as_array()
    evaluation = evaluate(context, theta)
    assert evaluation.names == (*PAPER_LOSSES, "leading_edge", "mi_psf", "toy_range")
    assert evaluation.losses.shape == (7,)
    expected = np.mean(context.fan.height - evaluation.v) / context.fan.pixels_per_metre
    assert evaluation.by_name()["toy_range"] == pytest.approx(expected)

    # weights sized by the registry, the toy weighted: a loss past the paper's four with weight must count
    # (no MI-only shortcut)
    weights = estimate_weights([context], theta, WeightSettings(n_perturbations=6, fixed={"mi": 1.0, "toy_range": 1.0}))
    assert weights.names == evaluation.names
    np.testing.assert_allclose(weights.weights, [0, 0.5, 0, 0, 0, 0, 0.5])
    mi_only = dataclasses.replace(weights, weights=np.array([0, 1.0, 0, 0, 0, 0, 0]))
    with_toy = frame_objective(context, theta, weights)
    without = frame_objective(context, theta, mi_only)
    assert with_toy != pytest.approx(without)
    full = combined_loss(evaluation.losses, weights.weights, weights.scales, penalty=1e3)
    assert with_toy == pytest.approx(full, rel=1e-12)

    # moving the cloud away from the sonar raises the toy loss, and so the objective
    farther = theta + np.array([0.0, 0.0, 0.05, 0.0])
    assert evaluate(context, farther).by_name()["toy_range"] > evaluation.by_name()["toy_range"]
    assert frame_objective(context, farther, weights) - frame_objective(context, farther, mi_only) > (
        with_toy - without
    )

    # profiles and weight tables carry the toy by name
    profile = loss_profile([context], theta, weights, parameter="s_r", offsets=[-0.02, 0.0, 0.02])
    assert profile.names[-1] == "toy_range"
    assert np.all(np.diff(profile.column("toy_range")) > 0)
    restored = LossWeights.from_dict(weights.to_dict())
    assert restored.names == weights.names
    np.testing.assert_array_equal(restored.weights, weights.weights)


def test_weights_of_unknown_losses_are_refused() -> None:
    with pytest.raises(CalibrationError, match="unknown loss 'nope'"):
        WeightSettings(fixed={"nope": 1.0})
    with pytest.raises(CalibrationError, match="3 values for 4 losses"):
        LossWeights(PAPER_LOSSES, np.ones(3), np.ones(4), np.ones(4), n_samples=0)


def test_weights_from_another_registry_align_by_name() -> None:
    weights = LossWeights(("mi", "chamfer"), np.array([0.75, 0.25]), np.array([2.0, 3.0]), np.full(2, np.nan), 0)
    aligned, scales = weights.aligned(PAPER_LOSSES)
    np.testing.assert_array_equal(aligned, [0.25, 0.75, 0.0, 0.0])
    np.testing.assert_array_equal(scales, [3.0, 2.0, 1.0, 1.0])
