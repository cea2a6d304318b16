"""``mi_psf``: the projected cloud drawn with the pulse's range tail, and the interval's image-formation term."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationError, CalibrationSettings, FrameContext
from fls3d.calib.losses import loss_inputs
from fls3d.calib.pipeline import _image_formation_interval, _joint_interval
from fls3d.calib.registry import LOSSES
from fls3d.calib.settings import LossSettings
from fls3d.calib.terms import mi_psf
from fls3d.calib.weights import LossWeights
from fls3d.features import rasterize_points
from fls3d.geometry import Calibration


def test_without_a_tail_the_raster_is_the_plain_splat(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    inputs = loss_inputs(toy_contexts[0], toy_truth.as_array())
    plain = rasterize_points(inputs.u, inputs.v, toy_contexts[0].crop, subpixel=True)
    np.testing.assert_allclose(mi_psf.tail_raster(inputs, 0.0).astype(int), plain.astype(int), atol=1)


def test_the_tail_lies_behind_the_points_in_range(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    context = toy_contexts[0]
    inputs = loss_inputs(context, toy_truth.as_array())
    plain = mi_psf.tail_raster(inputs, 0.0).astype(np.float64)
    tailed = mi_psf.tail_raster(inputs, 0.5).astype(np.float64)
    added = tailed - plain
    assert np.all(added >= -1)  # only adds
    assert added.sum() > 0.2 * plain.sum()
    rows, cols = np.indices(plain.shape)
    fan = context.fan
    radius = np.hypot(cols + context.crop.col0 + 0.5 - fan.w / 2, rows + context.crop.row0 + 0.5 - fan.height)
    # the added density sits farther from the apex than the points' own
    assert np.average(radius, weights=added.clip(0)) > np.average(radius, weights=plain) + 2.0


def test_mi_psf_is_registered_and_finite(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    assert LOSSES["mi_psf"] is mi_psf.SPEC
    value = mi_psf.SPEC.compute(loss_inputs(toy_contexts[0], toy_truth.as_array()))
    assert np.isfinite(value)
    assert value < 0  # minus a positive mutual information at the truth


def test_tail_settings_are_validated() -> None:
    with pytest.raises(CalibrationError, match="psf_tail_power"):
        LossSettings(psf_tail_power=-0.1)
    with pytest.raises(CalibrationError, match="psf_tail_steps"):
        LossSettings(psf_tail_steps=0)


def test_joint_interval_is_the_union_of_both() -> None:
    interval = np.array([[0.0, 1.0], [2.0, 3.0], [-1.0, 1.0], [0.5, 0.6]])
    shift = np.array([0.5, -0.5, 0.0, 1.0])
    union = _joint_interval(interval, shift)
    np.testing.assert_allclose(union, [[0.0, 1.5], [1.5, 3.0], [-1.0, 1.0], [0.5, 1.6]])


def test_image_formation_term_widens_and_can_be_switched_off(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    settings = CalibrationSettings()
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    theta = toy_truth.as_array()
    interval = np.stack([theta - 1e-4, theta + 1e-4], axis=1)
    quick = dataclasses.replace(settings, psf_check=dataclasses.replace(settings.psf_check, n_frames=2, max_evals=20))
    wide = _image_formation_interval(toy_contexts, theta, interval, weights, quick)
    assert np.all(wide[:, 0] <= interval[:, 0])
    assert np.all(wide[:, 1] >= interval[:, 1])
    off = dataclasses.replace(settings, psf_check=dataclasses.replace(settings.psf_check, n_frames=0))
    np.testing.assert_array_equal(_image_formation_interval(toy_contexts, theta, interval, weights, off), interval)
