"""The negative control: informative only when the clouds move between the swapped frames, and then it tells a
true pairing from FLS images paired with the wrong clouds.

Small clean-world recordings (7 clouds, a small fan) keep this to a few seconds; the thresholds were measured
by ``benchmarks/accuracy_verdict.py`` in both worlds (docs/design.md, "A verdict on every calibration").
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings
from fls3d.calib.checks import ControlResult, cloud_distance, negative_control, setup_check_settings
from fls3d.calib.context import build_frame_context
from fls3d.calib.verdict import VerdictThresholds
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate
from fls3d.sim.config import TimingConfig, TrajectoryConfig

FAN = FanGeometry(height=240, width=436)


def _config(seed: int, trajectory: TrajectoryConfig, **changes: object) -> SimConfig:
    # one ping per cloud, 2 per second: 3.5 s of motion for 7 renders
    timing = TimingConfig(fls_rate_hz=2.0, sonar3d_rate_hz=2.0)
    config = SimConfig(frames=7, seed=seed, world="clean", fan=FAN, trajectory=trajectory, timing=timing)
    return dataclasses.replace(config, **changes)  # type: ignore[arg-type]


def _control(data: Dataset) -> ControlResult:
    settings = setup_check_settings(CalibrationSettings())
    frames = [data.frames()[i] for i in range(6)]
    contexts = [
        build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index, coarse=True)
        for frame in frames
    ]
    light = dataclasses.replace(settings, coarse=dataclasses.replace(settings.coarse, n_candidates=1, n_points=100))
    result = negative_control(data, frames, contexts, np.array([0.0, 0.0, 1.0, 1.0]), None, light)  # type: ignore[arg-type]
    assert result is not None
    return result


@pytest.fixture(scope="module")
def lively() -> Dataset:
    return simulate(_config(6, TrajectoryConfig.lively()))


def test_a_lively_true_pairing_is_informative_and_fits_clearly_better(lively: Dataset) -> None:
    control = _control(lively)
    assert control.informative, control
    assert control.ratio < VerdictThresholds().control_warn, control


def test_clouds_shifted_by_several_frames_are_caught(lively: Dataset) -> None:
    clouds = [
        dataclasses.replace(cloud, points=lively.clouds[(k + 3) % len(lively.clouds)].points)
        for k, cloud in enumerate(lively.clouds)
    ]
    control = _control(dataclasses.replace(lively, clouds=clouds, truth=None))
    assert control.informative, control
    assert control.ratio > VerdictThresholds().control_fail, control


def test_a_vehicle_that_does_not_move_leaves_the_control_uninformative() -> None:
    control = _control(simulate(_config(6, TrajectoryConfig.static())))
    assert not control.informative, control
    assert control.motion_m < 0.01, control


def test_cloud_distance() -> None:
    grid = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), axis=-1).reshape(-1, 2) * 0.1
    assert cloud_distance(grid, grid) == 0.0
    assert cloud_distance(grid, grid + np.array([0.02, 0.0])) == pytest.approx(0.02, abs=1e-9)
    assert cloud_distance(grid, grid + np.array([5.0, 0.0]), cap_m=0.3) == pytest.approx(0.3)
    assert cloud_distance(grid, np.zeros((0, 2))) == 0.3
