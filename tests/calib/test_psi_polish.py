"""The joint refinement's last polish along psi (``pipeline._psi_polish``, ``RefineSettings.psi_polish_px``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.typing import NDArray

from fls3d.calib import CalibrationError, CalibrationSettings, FrameContext, RefineSettings
from fls3d.calib.consolidate import consolidate
from fls3d.calib.optimize import frame_objective
from fls3d.calib.pipeline import _psi_polish, _refine, contexts_units
from fls3d.calib.weights import LossWeights
from fls3d.geometry import Calibration

BOUNDS = (np.array([-1.0, -1.0, 0.5, 0.5]), np.array([1.0, 1.0, 2.0, 2.0]))
CENTRE = np.array([0.1, 0.02, 1.0, 1.0])
PSI_PX = 0.003  # rad a pixel
MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


def _rugged_plateau(centre_psi: float, curvature: float = 1.0):
    """A shallow parabola in psi (pixel units) with a sub-pixel ripple whose dips are deeper than the
    parabola's fall over half a pixel: a local search stops in the dip nearest its start."""

    def loss(theta: NDArray[np.float64]) -> float:
        z = (theta[1] - centre_psi) / PSI_PX
        others = theta[[0, 2, 3]] - CENTRE[[0, 2, 3]]
        return curvature * 0.05 * z**2 + 0.04 * math.sin(9.0 * z) + float(others @ others)

    return loss


def test_the_plateau_centre_not_the_ripple_where_the_search_stopped() -> None:
    loss = _rugged_plateau(centre_psi=0.02)
    start = CENTRE.copy()
    start[1] = 0.02 + 0.7 * PSI_PX  # where a local search stopped, 0.7 px off the centre
    moved, value = _psi_polish(loss, start, 1.5 * PSI_PX, BOUNDS)
    assert abs(moved[1] - 0.02) < 0.2 * PSI_PX
    assert np.array_equal(moved[[0, 2, 3]], start[[0, 2, 3]])  # psi alone moves
    assert value == loss(moved)


def test_the_move_stays_inside_the_span() -> None:
    loss = _rugged_plateau(centre_psi=0.02 - 10 * PSI_PX)
    moved, _ = _psi_polish(loss, CENTRE.copy(), PSI_PX, BOUNDS)
    assert moved[1] == pytest.approx(0.02 - PSI_PX)


def test_a_parabola_that_opens_downwards_moves_nothing() -> None:
    loss = _rugged_plateau(centre_psi=0.02, curvature=-1.0)
    start = CENTRE.copy()
    start[1] += 0.3 * PSI_PX
    moved, value = _psi_polish(loss, start, PSI_PX, BOUNDS)
    assert np.array_equal(moved, start)
    assert math.isnan(value)


def test_on_real_frames_the_polish_moves_psi_back_towards_the_truth(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    truth = toy_truth.as_array()
    units = contexts_units(toy_contexts)
    start = truth.copy()
    start[1] += 0.8 * units[1]

    def mean_loss(theta: NDArray[np.float64]) -> float:
        return float(np.mean([frame_objective(context, theta, MI) for context in toy_contexts]))

    moved, value = _psi_polish(mean_loss, start, 1.5 * units[1], BOUNDS)
    assert math.isfinite(value)
    assert abs(moved[1] - truth[1]) < 0.4 * abs(start[1] - truth[1])


def test_the_setting_is_checked() -> None:
    with pytest.raises(CalibrationError, match="psi_polish_px"):
        RefineSettings(psi_polish_px=-1.0)
    with pytest.raises(CalibrationError, match="psi_polish_px"):
        RefineSettings(psi_polish_px=math.nan)
    assert RefineSettings(psi_polish_px=0.0).psi_polish_px == 0.0


def test_the_joint_refinement_polishes_psi_by_default_and_widens_the_interval_to_match(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    truth = toy_truth.as_array()
    units = contexts_units(toy_contexts)
    rng = np.random.default_rng(5)
    estimates = truth + units * rng.normal(0.0, 0.5, (8, 4)) + np.array([0.0, 0.8, 0.0, 0.0]) * units
    # without the image-formation check, whose joint search from each estimate widens the interval differently
    base = CalibrationSettings()
    settings = dataclasses.replace(base, psf_check=dataclasses.replace(base.psf_check, n_frames=0))
    consolidated = consolidate(estimates, settings.consolidation, units=units)
    polished, after = _refine(toy_contexts[:4], consolidated, estimates, MI, settings)
    off = dataclasses.replace(settings, refine=dataclasses.replace(settings.refine, psi_polish_px=0.0))
    plain, before = _refine(toy_contexts[:4], consolidated, estimates, MI, off)
    assert np.array_equal(polished.theta[[0, 2, 3]], plain.theta[[0, 2, 3]])  # psi alone moves
    assert abs(polished.theta[1] - plain.theta[1]) <= units[1] * settings.refine.psi_polish_px + 1e-12
    # the interval holds both estimates' intervals: the polish's step is part of what is uncertain
    step = polished.theta[1] - plain.theta[1]
    assert step != 0.0  # on by default: psi moved
    assert after.interval95[1, 0] <= min(before.interval95[1, 0], before.interval95[1, 0] + step)
    assert after.interval95[1, 1] >= max(before.interval95[1, 1], before.interval95[1, 1] + step)
