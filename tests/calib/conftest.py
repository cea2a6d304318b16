"""Shared fixtures of the calibration tests: a small toy recording with a known theta."""

from __future__ import annotations

import math

import pytest
from toy_scene import toy_dataset

from fls3d.calib import CalibrationSettings, FrameContext, build_frame_context
from fls3d.data import Dataset
from fls3d.geometry import Calibration, FanGeometry

TOY_TRUTH = Calibration(dy=0.12, psi=math.radians(-6.0), s_r=1.04, s_alpha=0.96)


@pytest.fixture(scope="session")
def toy_truth() -> Calibration:
    return TOY_TRUTH


@pytest.fixture(scope="session")
def toy_data() -> Dataset:
    return toy_dataset(8, TOY_TRUTH, fan=FanGeometry(height=300), seed=3)


@pytest.fixture(scope="session")
def toy_contexts(toy_data: Dataset) -> list[FrameContext]:
    settings = CalibrationSettings()
    return [
        build_frame_context(
            frame.ping.image, frame.cloud.points, toy_data.fan, settings, index=frame.index, coarse=True
        )
        for frame in toy_data.frames()
    ]
