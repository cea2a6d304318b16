"""The four losses of paper III.C on the toy scene, and their building blocks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fls3d.calib import (
    CalibrationError,
    FrameContext,
    chamfer_loss,
    combined_loss,
    coverage_loss,
    evaluate,
    iou_loss,
    mutual_information,
)
from fls3d.geometry import Calibration


def test_every_loss_is_worse_a_few_pixels_away_from_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    truth = toy_truth.as_array()
    at_truth = np.mean([evaluate(c, truth).losses for c in toy_contexts], axis=0)
    for parameter in range(4):
        for sign in (-1.0, 1.0):
            shifted = np.mean(
                [evaluate(c, truth + sign * 6.0 * c.pixel_units() * np.eye(4)[parameter]).losses for c in toy_contexts],
                axis=0,
            )
            assert np.all(shifted >= at_truth - 1e-12), (parameter, sign, shifted, at_truth)
            assert np.sum(shifted > at_truth) >= 3


def test_evaluation_is_finite_and_bounded_far_away(toy_contexts: list[FrameContext]) -> None:
    far = np.array([1.5, 0.7, 0.8, 1.3])
    losses = evaluate(toy_contexts[0], far).losses
    assert np.isfinite(losses).all()
    truncation = toy_contexts[0].settings.losses.chamfer_truncation_m
    assert losses[0] <= 2 * truncation + 1e-12
    assert losses[2] <= 1.0
    assert losses[3] <= 1.0


def test_chamfer_matches_brute_force_on_small_sets() -> None:
    rng = np.random.default_rng(0)
    fls = rng.integers(5, 35, size=(30, 2)).astype(np.float64)
    cloud = rng.integers(5, 35, size=(25, 2)).astype(np.float64)
    image = np.full((40, 40), 255, np.uint8)
    image[fls[:, 1].astype(int), fls[:, 0].astype(int)] = 0
    import cv2

    distance = cv2.distanceTransform(image, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    expected = cKDTree(fls).query(cloud)[0].mean() + cKDTree(cloud).query(fls)[0].mean()
    value = chamfer_loss(distance, fls, cloud, origin=(0, 0), truncation_px=100.0)
    assert value == pytest.approx(expected, rel=1e-5)
    capped = chamfer_loss(distance, fls, cloud, origin=(0, 0), truncation_px=1.0)
    assert capped <= 2.0
    assert chamfer_loss(distance, fls, np.zeros((0, 2)), origin=(0, 0), truncation_px=7.0) == 14.0


def test_mutual_information_agrees_with_histogram2d() -> None:
    rng = np.random.default_rng(2)
    first = rng.integers(0, 8, 5000)
    noise = rng.integers(0, 8, 5000)
    second = np.where(rng.random(5000) < 0.7, first, noise)
    joint, _, _ = np.histogram2d(first, second, bins=8, range=[[0, 8], [0, 8]])
    p = joint / joint.sum()
    outer = p.sum(1)[:, None] * p.sum(0)[None, :]
    nz = p > 0
    expected = float(np.sum(p[nz] * np.log(p[nz] / outer[nz])))
    assert mutual_information(first, second, 8) == pytest.approx(expected, rel=1e-9)
    assert mutual_information(first, rng.integers(0, 8, 5000), 8) < 0.02
    with pytest.raises(CalibrationError, match="levels"):
        mutual_information(first, second + 8, 8)


def test_iou_and_coverage() -> None:
    fls = np.zeros((10, 10), bool)
    fls[2:6, 2:6] = True
    cloud = np.zeros((10, 10), bool)
    cloud[4:8, 2:6] = True
    assert iou_loss(fls, cloud) == pytest.approx(1 - 8 / 24)
    assert coverage_loss(fls, cloud, fls_area=16) == pytest.approx(0.5)
    assert iou_loss(fls, fls) == 0.0
    assert iou_loss(np.zeros_like(fls), np.zeros_like(fls)) == 1.0


def test_combined_loss_never_returns_a_non_finite_value() -> None:
    weights = np.full(4, 0.25)
    assert combined_loss(np.array([1.0, np.nan, 0, 0]), weights, np.ones(4), penalty=123.0) == 123.0
    assert combined_loss(np.array([1.0, 2.0, 3.0, 4.0]), weights, np.array([1.0, 2.0, 3.0, 4.0]), penalty=9) == 1.0


def test_bad_theta_is_rejected(toy_contexts: list[FrameContext]) -> None:
    with pytest.raises(CalibrationError, match="4 finite"):
        evaluate(toy_contexts[0], [0.0, 0.0, 1.0])
    with pytest.raises(CalibrationError, match="positive"):
        evaluate(toy_contexts[0], [0.0, 0.0, -1.0, 1.0])
