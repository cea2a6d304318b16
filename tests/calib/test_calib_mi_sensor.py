"""``mi_sensor``: the projected cloud drawn through the sensor's point-spread function (beam and pulse)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib import CalibrationError, FrameContext
from fls3d.calib.losses import loss_inputs
from fls3d.calib.settings import LossSettings
from fls3d.calib.terms import mi_sensor
from fls3d.geometry import Calibration


def _with_losses(context: FrameContext, **changes: object) -> FrameContext:
    settings = dataclasses.replace(context.settings, losses=dataclasses.replace(context.settings.losses, **changes))
    return dataclasses.replace(context, settings=settings)


def _one_point(context: FrameContext) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A point in the middle of the crop: ``(u, v, range px, azimuth)``."""
    crop, fan = context.crop, context.fan
    u = np.array([crop.col0 + crop.shape[1] / 2.0])
    v = np.array([crop.row0 + crop.shape[0] / 2.0])
    return (
        u,
        v,
        float(np.hypot(u[0] - fan.w / 2, fan.height - v[0])),
        float(np.arctan2(u[0] - fan.w / 2, fan.height - v[0])),
    )


def _polar_profile(context: FrameContext, raster: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.indices(raster.shape)
    fan, crop = context.fan, context.crop
    du = cols + crop.col0 + 0.5 - fan.w / 2
    dv = fan.height - (rows + crop.row0 + 0.5)
    return np.hypot(du, dv), np.arctan2(du, dv), raster.astype(np.float64)


def test_a_point_is_drawn_with_the_pulse_response_behind_it(toy_contexts: list[FrameContext]) -> None:
    context = _with_losses(toy_contexts[0], psf_tail_power=0.3, psf_tail_decay_m=0.1)
    u, v, range_px, _ = _one_point(context)
    density = mi_sensor.psf_density(context, u, v)
    radius, _, value = _polar_profile(context, density)
    assert value.sum() == pytest.approx(255.0, rel=0.05)  # the point's whole weight, spread
    before = value[radius < range_px - 3].sum()
    assert before < 0.02 * value.sum()  # causal: nothing in front of the echo beyond the cells' own width
    # the density's mean lies behind the point by the response's mean delay (0.3 exp(-d / 10 cm) per cell)
    cell_px = 2.0
    decay_cells = 0.1 * context.fan.pixels_per_metre / cell_px
    kernel = mi_sensor.range_response(0.3, decay_cells)
    reach = kernel.size // 2
    delay_px = float(np.sum(np.arange(-reach, reach + 1) * kernel)) * cell_px
    assert delay_px > 2.0
    mean_delay = float(np.average(radius, weights=value)) - range_px
    assert mean_delay == pytest.approx(delay_px, rel=0.15, abs=0.5)
    # and without a tail it is the point's own range
    plain = _with_losses(context, psf_tail_power=0.0)
    radius, _, value = _polar_profile(plain, mi_sensor.psf_density(plain, u, v))
    assert abs(float(np.average(radius, weights=value)) - range_px) < 0.5


def test_without_a_tail_a_point_spreads_across_azimuth_by_the_beam_width(toy_contexts: list[FrameContext]) -> None:
    narrow = _with_losses(toy_contexts[0], psf_tail_power=0.0, psf_beam_width=math.radians(0.5))
    wide = _with_losses(toy_contexts[0], psf_tail_power=0.0, psf_beam_width=math.radians(3.0))
    u, v, range_px, azimuth = _one_point(narrow)
    spreads = []
    for context in (narrow, wide):
        radius, angle, value = _polar_profile(context, mi_sensor.psf_density(context, u, v))
        assert value[np.abs(radius - range_px) > 4].sum() < 1e-3 * value.sum()  # no tail: the echo stays at its range
        spreads.append(math.sqrt(np.average((angle - azimuth) ** 2, weights=value)))
    # the -3 dB width is 2.355 sigma; the 3 deg beam's spread is close to its sigma, the narrow one's much smaller
    assert spreads[1] == pytest.approx(math.radians(3.0) / 2.355, rel=0.25)
    assert spreads[0] < 0.4 * spreads[1]


def test_mi_sensor_is_finite_and_best_near_the_truth(toy_contexts: list[FrameContext], toy_truth: Calibration) -> None:
    context = toy_contexts[0]
    truth = toy_truth.as_array()
    at_truth = mi_sensor.SPEC.compute(loss_inputs(context, truth))
    off = truth + np.array([0.15, 0.0, 0.0, 0.0])
    assert np.isfinite(at_truth)
    assert at_truth < 0
    assert at_truth < mi_sensor.SPEC.compute(loss_inputs(context, off))


def test_beam_width_is_validated() -> None:
    with pytest.raises(CalibrationError, match="psf_beam_width"):
        LossSettings(psf_beam_width=0.0)
