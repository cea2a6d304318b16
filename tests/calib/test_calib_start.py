"""The per-frame start: the coarse score's brightness term, the bridge and the jittered per-frame starts."""

from __future__ import annotations

import dataclasses

import numpy as np

from fls3d.calib import CalibrationSettings, FrameContext, cheap_score, optimize_frame
from fls3d.calib.pipeline import _bridge
from fls3d.calib.settings import OptimizerSettings
from fls3d.calib.weights import LossWeights
from fls3d.geometry import Calibration


def test_brightness_credit_ranks_the_fan_and_prefers_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    maps = toy_contexts[0].coarse
    assert maps is not None
    assert maps.brightness is not None
    fan = toy_contexts[0].fan
    assert maps.brightness.shape == fan.shape
    inside = maps.brightness[fan.fan_mask]
    assert np.median(inside) <= 1  # the median pixel gets no credit
    assert inside.max() >= 250  # the brightest gets nearly all
    assert not maps.brightness[~fan.fan_mask].any()
    truth = toy_truth.as_array()
    shifted = truth + np.array([[0.0, 0.0, 0.0, 0.0], [0.15, 0.0, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0], [0, 0, 0.08, 0]])
    only_mask = cheap_score(toy_contexts[:3], shifted, n_points=160, truncation_m=0.3, targets=False)
    with_light = cheap_score(
        toy_contexts[:3], shifted, n_points=160, truncation_m=0.3, targets=False, brightness_weight=3
    )
    lit = with_light - only_mask  # the brightness term alone, three frames
    assert np.all(lit >= 0)
    assert np.all(lit <= 9.0 + 1e-9)
    assert int(np.argmin(lit)) == 0, lit


def test_jittered_starts_are_deterministic_per_frame_and_inside_the_box(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), 0)
    plain = OptimizerSettings(max_evals=12, start_jitter_px=0.0)
    jittered = dataclasses.replace(plain, start_jitter_px=2.0)
    start = toy_truth.as_array()
    context = toy_contexts[1]
    first = optimize_frame(context, start, weights, jittered)
    again = optimize_frame(context, start, weights, jittered)
    np.testing.assert_array_equal(first.theta, again.theta)
    unjittered = optimize_frame(context, start, weights, plain)
    assert not np.array_equal(first.theta, unjittered.theta)
    other = optimize_frame(toy_contexts[2], start, weights, jittered)
    z = np.linalg.solve(context.search_basis(), first.theta - start)
    assert np.all(np.abs(z) <= plain.box_px + 1e-9)
    assert other.n_evaluations > 0


def test_the_bridge_brings_a_biased_coarse_theta_near_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    settings = CalibrationSettings()
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), 0)
    units = toy_contexts[0].pixel_units()
    truth = toy_truth.as_array()
    biased = truth + units * np.array([10.0, -8.0, 6.0, 4.0])
    bridged = _bridge(toy_contexts, biased, weights, settings)
    before = np.abs((biased - truth) / units).sum()
    after = np.abs((bridged - truth) / units).sum()
    assert after < 0.4 * before, (before, after)
    off = dataclasses.replace(settings, bridge=dataclasses.replace(settings.bridge, n_frames=0))
    np.testing.assert_array_equal(_bridge(toy_contexts, biased, weights, off), biased)
