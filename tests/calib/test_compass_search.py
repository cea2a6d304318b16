"""The opt-in compass search of the per-frame stage (``OptimizerSettings.search = "compass"``; issue 8, item 6)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from fls3d.calib import CalibrationError, FrameContext, LossWeights, OptimizerSettings
from fls3d.calib.optimize import _compass_search, optimize_frame
from fls3d.geometry import Calibration


def _bowl(centre: np.ndarray, calls: list[np.ndarray]) -> Callable[[np.ndarray], float]:
    def objective(z: np.ndarray) -> float:
        calls.append(z.copy())
        return float(np.sum((z - centre) ** 2 * np.array([1.0, 2.0, 0.5, 3.0])))

    return objective


def test_compass_search_finds_a_bowls_minimum_to_the_step_it_stops_at() -> None:
    centre = np.array([1.3, -0.7, 2.1, 0.2])
    calls: list[np.ndarray] = []
    settings = OptimizerSettings(search="compass", max_evals=200)
    objective = _bowl(centre, calls)
    start = np.zeros(4)
    z, loss, converged = _compass_search(objective, start, objective(start), settings, evaluations_used=1)
    assert converged
    # the last step size is below xtol_px / 2 = 0.15: every coordinate within one step of the minimum
    assert np.all(np.abs(z - centre) <= settings.xtol_px / 2 + 1e-12), z
    assert loss == pytest.approx(objective(z))
    assert len(calls) <= settings.max_evals + 1


def test_compass_search_stays_in_the_box_and_within_its_budget() -> None:
    centre = np.array([9.0, 0.0, -9.0, 0.0])  # outside the 4 px box
    calls: list[np.ndarray] = []
    settings = OptimizerSettings(search="compass", max_evals=25)
    objective = _bowl(centre, calls)
    start = np.zeros(4)
    z, _, converged = _compass_search(objective, start, objective(start), settings, evaluations_used=5)
    assert not converged  # the budget ran out
    assert len(calls) - 1 <= settings.max_evals - 5
    assert all(np.all(np.abs(call) <= settings.box_px) for call in calls)
    # pushed towards the box's edge, on the minimum's side
    assert z[0] > 3.0
    assert z[2] < -3.0


def test_optimize_frame_with_the_compass_search(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), 0)
    powell = OptimizerSettings(max_evals=70)
    compass = dataclasses.replace(powell, search="compass", max_evals=70)
    context = toy_contexts[1]
    start = toy_truth.as_array() + context.pixel_units() * np.array([2.0, -1.5, 1.0, 1.0])
    estimate = optimize_frame(context, start, weights, compass)
    again = optimize_frame(context, start, weights, compass)
    np.testing.assert_array_equal(estimate.theta, again.theta)  # deterministic
    assert estimate.n_evaluations <= compass.max_evals
    assert estimate.loss <= estimate.loss_start
    z = np.linalg.solve(context.search_basis(), estimate.theta - start)
    assert np.all(np.abs(z) <= compass.box_px + 1e-9)
    # with Powell's budget, as good as Powell's optimum of this frame to within a small share of the loss's depth
    # (with 40 evaluations it got 45 % of the depth on this toy frame: what 40 costs is measured on the accuracy
    # benchmark, docs/benchmarks.md)
    reference = optimize_frame(context, start, weights, powell)
    depth = abs(reference.loss_start - reference.loss)
    assert estimate.loss <= reference.loss + 0.25 * depth, (estimate.loss, reference.loss, depth)


def test_an_unknown_search_is_refused() -> None:
    with pytest.raises(CalibrationError, match="search"):
        OptimizerSettings(search="newton")
