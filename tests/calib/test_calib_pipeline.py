"""The dataset-level driver on the toy scene: accuracy, determinism across workers, resume, time offset."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from toy_scene import toy_dataset

from fls3d.calib import CalibrationError, FrameResult, calibrate_dataset, frame_key, run_parallel
from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import Calibration, FanGeometry
from fls3d.io.native import read_native, write_native


def _error_px(result_theta: np.ndarray, truth: Calibration, fan: FanGeometry) -> np.ndarray:
    ppm = fan.pixels_per_metre
    lever = ppm * 3.2
    return (result_theta - truth.as_array()) * np.array([ppm, lever, lever, lever * 0.5])


def test_toy_calibration_from_identity_is_accurate_and_resumable(toy_data: Dataset, toy_truth: Calibration) -> None:
    recorded: list[FrameResult] = []
    result = calibrate_dataset(toy_data, on_result=recorded.append)
    error = _error_px(result.calibration.as_array(), toy_truth, toy_data.fan)
    assert np.all(np.abs(error) < 2.0), error
    assert result.frames_total == 8
    assert result.frames_used >= 6
    assert len(recorded) == 8
    # Each frame's result carries the run key digested with the frame's own data (resume per frame).
    keys = {frame.index: frame_key(result.key, frame) for frame in toy_data.frames()}
    assert all(r.key == keys[r.index] for r in recorded)
    assert result.loss_final < result.loss_start
    assert np.all(result.interval95[:, 0] <= result.calibration.as_array() + 1e-12)
    document = result.to_dict()
    assert set(document["params"]) == {"dy", "psi", "radius_scale", "az_scale"}

    again: list[FrameResult] = []
    resumed = calibrate_dataset(toy_data, known_results=recorded[:5], on_result=again.append)
    assert len(again) == 3
    np.testing.assert_array_equal(resumed.calibration.as_array(), result.calibration.as_array())
    stale = [FrameResult(**{**r.__dict__, "key": "other"}) for r in recorded]
    fresh: list[FrameResult] = []
    calibrate_dataset(toy_data, known_results=stale, on_result=fresh.append, frames=slice(0, 4))
    assert len(fresh) == 4


def _without_seconds(record: object) -> object:
    if isinstance(record, dict):
        return {key: _without_seconds(value) for key, value in record.items() if key != "seconds"}
    if isinstance(record, list):
        return [_without_seconds(value) for value in record]
    return record


def test_results_do_not_depend_on_the_number_of_workers(toy_data: Dataset, tmp_path: Path) -> None:
    # the two-job run reads its recording lazily: its setup checks (a thread of this process) read frames while
    # the per-frame stage's jobs are read, and the held-out check runs here while the joint refinement runs in a
    # worker; the one-job run does every stage in turn in this process
    write_native(toy_data, tmp_path / "toy")
    one = calibrate_dataset(read_native(tmp_path / "toy"), frames=slice(0, 4), n_jobs=1)
    two = calibrate_dataset(read_native(tmp_path / "toy", lazy=True), frames=slice(0, 4), n_jobs=2)
    np.testing.assert_array_equal(one.calibration.as_array(), two.calibration.as_array())
    assert [r.result.theta.tolist() for r in one.frames if r.result.theta is not None] == [
        r.result.theta.tolist() for r in two.frames if r.result.theta is not None
    ]
    np.testing.assert_array_equal(one.interval95, two.interval95)
    assert one.checks is not None
    assert two.checks is not None
    assert dataclasses.replace(one.checks, seconds=0.0) == dataclasses.replace(two.checks, seconds=0.0)
    # as plain JSON: a figure that was not measured is NaN, and NaN never equals itself
    assert one.verdict is not None
    assert two.verdict is not None
    assert one.verdict.to_dict() == two.verdict.to_dict()
    assert one.joint is not None
    assert two.joint is not None
    np.testing.assert_array_equal(one.joint.theta, two.joint.theta)
    assert (one.joint.loss, one.joint.n_evaluations) == (two.joint.loss, two.joint.n_evaluations)
    # the whole of calibration.json and of every frame's record but the wall times
    assert _without_seconds(one.to_dict()) == _without_seconds(two.to_dict())
    assert [_without_seconds(r.result.to_dict()) for r in one.frames] == [
        _without_seconds(r.result.to_dict()) for r in two.frames
    ]


def test_a_start_within_half_a_metre_and_fifteen_degrees_converges() -> None:
    truth = Calibration(dy=-0.35, psi=math.radians(11.0), s_r=0.95, s_alpha=1.05)
    data = toy_dataset(6, truth, fan=FanGeometry(height=300), seed=4)
    result = calibrate_dataset(data, start=Calibration(dy=0.1, psi=math.radians(-3.0)))
    error = _error_px(result.calibration.as_array(), truth, data.fan)
    assert np.all(np.abs(error) < 4.0), error


def test_time_offset_is_recovered() -> None:
    truth = Calibration(dy=0.05, psi=math.radians(2.0), s_r=1.02, s_alpha=0.98)
    data = toy_dataset(10, truth, fan=FanGeometry(height=300), seed=6, time_offset_s=0.4, speed=0.06)
    result = calibrate_dataset(data, time_offset="auto", frames=slice(2, 10))
    assert result.time_offset is not None
    assert result.time_offset_s == pytest.approx(0.4, abs=0.1)
    assert not result.time_offset.at_edge


def test_no_target_anywhere_is_a_clear_error() -> None:
    fan = FanGeometry(height=120)
    rng = np.random.default_rng(0)
    pings = [FlsPing(stamp_ns=k, image=np.zeros(fan.shape, np.uint8)) for k in range(3)]
    clouds = [Cloud(stamp_ns=k, points=rng.uniform(1, 4, size=(50, 3)).astype(np.float32)) for k in range(3)]
    with pytest.raises(CalibrationError, match="no usable frame among 3: no FLS target"):
        calibrate_dataset(Dataset(fan=fan, pings=pings, clouds=clouds))
    with pytest.raises(CalibrationError, match="no FLS images"):
        calibrate_dataset(Dataset(fan=fan, pings=[], clouds=clouds))
    with pytest.raises(CalibrationError, match="outside the search bounds"):
        calibrate_dataset(Dataset(fan=fan, pings=pings, clouds=clouds), start=Calibration(dy=5.0))
    with pytest.raises(CalibrationError, match="at least 1"):
        list(run_parallel(abs, [1], n_jobs=0))
