"""The joint refinement as a worker job (issue 8, item 6): the same estimate and interval as in this process."""

from __future__ import annotations

import dataclasses

import numpy as np

from fls3d.calib import CalibrationSettings, LossWeights, consolidate
from fls3d.calib.context import build_frame_context
from fls3d.calib.pipeline import _refine, _refine_job, _run_refine_job, _usable_positions
from fls3d.calib.settings import RefineSettings
from fls3d.data import Dataset
from fls3d.geometry import Calibration


def _quick(settings: CalibrationSettings) -> CalibrationSettings:
    refine = RefineSettings(n_frames=3, max_evals=30)
    return dataclasses.replace(settings, refine=refine, psf_check=dataclasses.replace(refine, n_frames=2, max_evals=12))


def test_the_worker_job_refines_exactly_as_this_process(toy_data: Dataset, toy_truth: Calibration) -> None:
    settings = _quick(CalibrationSettings())
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)
    start = toy_truth.as_array() + np.array([0.01, 0.004, 0.004, -0.004])
    estimates = start[None, :] + np.array([[0.0], [0.002], [-0.002]])
    consolidated = consolidate(estimates, settings.consolidation, units=np.full(4, 1e-3))
    frames = toy_data.frames()
    job = _refine_job(frames, toy_data, settings, weights, consolidated, estimates)
    positions = _usable_positions(len(frames), settings.refine.n_frames)
    assert list(job.indices) == [frames[p].index for p in positions]
    contexts = [
        build_frame_context(frames[p].ping.image, frames[p].cloud.points, toy_data.fan, settings, index=frames[p].index)
        for p in positions
    ]
    here = _refine(contexts, consolidated, estimates, weights, settings)
    there = _run_refine_job(job)
    assert there is not None
    np.testing.assert_array_equal(there[0].theta, here[0].theta)
    assert (there[0].loss, there[0].n_evaluations) == (here[0].loss, here[0].n_evaluations)
    np.testing.assert_array_equal(there[1].interval95, here[1].interval95)
    np.testing.assert_array_equal(there[1].theta, here[0].theta)
    assert not np.array_equal(there[1].interval95, consolidated.interval95)  # the refinement widened it


def test_a_frame_without_target_sends_the_refinement_back(toy_data: Dataset, toy_truth: Calibration) -> None:
    settings = _quick(CalibrationSettings())
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)
    estimates = np.tile(toy_truth.as_array(), (3, 1))
    consolidated = consolidate(estimates, settings.consolidation, units=np.full(4, 1e-3))
    job = _refine_job(toy_data.frames(), toy_data, settings, weights, consolidated, estimates)
    blank = dataclasses.replace(job, images=(np.zeros_like(job.images[0]), *job.images[1:]))
    assert _run_refine_job(blank) is None
