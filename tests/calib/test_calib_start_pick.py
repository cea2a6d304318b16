"""The per-frame start on a fan narrower than the 3D sonar's view (docs/design/calib.md, "Narrow fans, session
10"): the coarse score's brightness term prefers squeezing the cloud into a 70 deg fan, and the start is chosen
among the coarse basins by the joint weighted loss instead; on the default fan nothing changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.calib.coarse import coarse_search
from fls3d.calib.pipeline import _probe_contexts
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.start_pick import NARROW_FAN_SHARE, beside_fan_share, pick_start
from fls3d.data import Dataset
from fls3d.sim import SceneConfig, SimConfig, simulate, with_setup

SETTINGS = CalibrationSettings()
IDENTITY = np.array([0.0, 0.0, 1.0, 1.0])


def _error(theta: np.ndarray, data: Dataset) -> tuple[float, float]:
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    return abs(theta[0] - truth[0]) * 100.0, abs(math.degrees(theta[1] - truth[1]))


@pytest.fixture(scope="module")
def narrow() -> Dataset:
    base = SimConfig(seed=0, frames=6, world="realistic", scene=SceneConfig(kind="blocks"))
    config, _ = with_setup(base, hfov_deg=70.0, beams=256)
    return simulate(config)


def test_the_default_fan_holds_the_cloud_and_the_start_is_untouched() -> None:
    data = simulate(SimConfig(seed=3, frames=3, world="clean"))
    contexts, _ = _probe_contexts(data.frames(), data, SETTINGS, 3, coarse=True)
    assert beside_fan_share(contexts) == 0.0
    coarse = coarse_search(contexts, IDENTITY, SETTINGS.coarse, SETTINGS.optimizer)
    assert coarse.candidates.shape[1] == 4
    assert coarse.candidates.shape[0] >= 1
    assert np.array_equal(coarse.candidates[0], coarse.theta)
    assert pick_start(contexts, contexts, coarse, start=IDENTITY, settings=SETTINGS) is coarse


def test_on_a_70_degree_fan_the_start_is_chosen_in_the_true_basin(narrow: Dataset) -> None:
    contexts, _ = _probe_contexts(narrow.frames(), narrow, SETTINGS, SETTINGS.coarse.n_frames, coarse=True)
    coarse_contexts = contexts[: SETTINGS.coarse.n_frames]
    assert beside_fan_share(coarse_contexts) > NARROW_FAN_SHARE
    coarse = coarse_search(coarse_contexts, IDENTITY, SETTINGS.coarse, SETTINGS.optimizer)
    # the coarse score alone squeezes the cloud into the fan: a wrong basin, decimetres and degrees off
    dy_cm, psi_deg = _error(coarse.theta, narrow)
    assert dy_cm > 8.0 or psi_deg > 3.0
    picked = pick_start(coarse_contexts, contexts, coarse, start=IDENTITY, settings=SETTINGS)
    assert picked is not coarse
    assert picked.candidates.shape[0] > coarse.candidates.shape[0]
    dy_cm, psi_deg = _error(picked.theta, narrow)
    assert dy_cm < 3.0
    assert psi_deg < 1.0
    # CoarseResult's contract holds for the pick: theta is the first candidate, its score the cheap score there
    np.testing.assert_array_equal(picked.candidates[0], picked.theta)
    assert picked.candidate_scores.shape == (picked.candidates.shape[0],)
    assert np.all(np.isfinite(picked.candidate_scores))
    assert picked.score == picked.candidate_scores[0] != coarse.score
