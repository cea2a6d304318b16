"""The wall path's Powell restarts of the joint refinement (``pipeline._restarted``,
``RefineSettings.structure_restarts``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationError, CalibrationSettings, FrameContext, RefineSettings
from fls3d.calib.optimize import refine_jointly
from fls3d.calib.pipeline import _restarted, contexts_units
from fls3d.calib.weights import LossWeights
from fls3d.geometry import Calibration

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


def test_restarts_go_on_from_where_powell_stopped_and_never_score_worse(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    base = CalibrationSettings()
    settings = dataclasses.replace(base, refine=dataclasses.replace(base.refine, structure_restarts=2))
    contexts = toy_contexts[:3]
    units = contexts_units(contexts)
    start = toy_truth.as_array() + units * np.array([3.0, -2.0, 2.0, 4.0])
    # a capped first search (40 evaluations) stops short, as Powell does on a rugged wall valley
    short = dataclasses.replace(settings, refine=dataclasses.replace(settings.refine, max_evals=40))
    first = refine_jointly(contexts, start, MI, short.refine, short.optimizer)
    again = _restarted(contexts, first, MI, short)
    assert again.loss < first.loss  # the restarts went on descending
    assert again.n_evaluations > first.n_evaluations  # and their evaluations are counted
    # the reported loss is the loss at the reported theta, from the same start the restarts took
    check = refine_jointly(contexts, again.theta, MI, dataclasses.replace(short.refine, max_evals=10), short.optimizer)
    assert check.loss_start == pytest.approx(again.loss)
    off = dataclasses.replace(short, refine=dataclasses.replace(short.refine, structure_restarts=0))
    assert _restarted(contexts, first, MI, off) == first


def test_the_setting_is_checked() -> None:
    with pytest.raises(CalibrationError, match="structure_restarts"):
        RefineSettings(structure_restarts=-1)
    assert RefineSettings().structure_restarts == 0  # an option: main's single search by default
