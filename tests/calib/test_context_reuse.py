"""Reused frame contexts and detector masks equal fresh builds (issue 8, item 6: docs/design.md, session 7)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, FrameContext, FrameSkippedError, build_frame_context
from fls3d.calib import context as context_module
from fls3d.calib.losses import loss_vector
from fls3d.calib.parallel import FrameJob, run_frame_job, run_parallel
from fls3d.calib.weights import LossWeights
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def data() -> Dataset:
    return simulate(SimConfig(frames=2, seed=5, fan=FanGeometry(height=300)))


@pytest.fixture(autouse=True)
def _fresh_cache() -> None:
    context_module.reuse_contexts(True)
    context_module.clear_context_cache()


def _assert_same(first: FrameContext, second: FrameContext) -> None:
    """Every field of two contexts equal, arrays to the bit (the coarse maps' too)."""
    for field in dataclasses.fields(FrameContext):
        a, b = getattr(first, field.name), getattr(second, field.name)
        if field.name == "fls":
            np.testing.assert_array_equal(a.points, b.points)
            np.testing.assert_array_equal(a.filled, b.filled)
            assert a.crop == b.crop
        elif field.name == "selection":
            np.testing.assert_array_equal(a.xy, b.xy)
            assert (a.n_input, a.n_floor, a.n_range, a.floor) == (b.n_input, b.n_floor, b.n_range, b.floor)
        elif field.name == "coarse":
            assert (a is None) == (b is None)
            if a is not None:
                assert a.crop == b.crop
                assert a.n_targets == b.n_targets
                for name in ("distance_to_mask", "nearest_target", "target_centroids", "brightness"):
                    np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        elif field.name == "extractor":
            assert a.blur_px == b.blur_px
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, field.name


def test_reused_context_and_its_coarse_maps_equal_a_fresh_build(data: Dataset) -> None:
    settings = CalibrationSettings()
    frame = data.frames()[0]
    image, points = frame.ping.image, frame.cloud.points
    first = build_frame_context(image, points, data.fan, settings, index=frame.index)
    # the same inputs (other array objects, same bytes) give the kept context back
    again = build_frame_context(image.copy(), points.copy(), data.fan, settings, index=frame.index)
    assert again is first
    # the coarse maps of a reused context are those of a fresh build with coarse=True
    reused = build_frame_context(image, points, data.fan, settings, index=frame.index, coarse=True)
    fresh = build_frame_context(image, points, data.fan, settings, index=frame.index, coarse=True, reuse=False)
    assert reused.coarse is not None
    _assert_same(reused, fresh)
    theta = data.truth.calibration.as_array() if data.truth is not None else np.array([0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(loss_vector(reused, theta), loss_vector(fresh, theta))


def test_other_inputs_are_not_taken_for_the_kept_ones(data: Dataset) -> None:
    settings = CalibrationSettings()
    frame = data.frames()[0]
    image, points = frame.ping.image, frame.cloud.points
    base = build_frame_context(image, points, data.fan, settings, index=frame.index)
    wider = dataclasses.replace(settings, losses=dataclasses.replace(settings.losses, crop_margin_m=0.8))
    other = build_frame_context(image, points, data.fan, wider, index=frame.index)
    assert other.crop != base.crop
    assert build_frame_context(image, points, data.fan, settings, index=frame.index + 1).index == frame.index + 1
    # the same image with another cloud: a new context, whose detector mask came from the kept one
    fewer = points[::2]
    reused = build_frame_context(image, fewer, data.fan, settings, index=frame.index)
    fresh = build_frame_context(image, fewer, data.fan, settings, index=frame.index, reuse=False, keep=False)
    assert reused is not base
    assert reused.x.size < base.x.size
    _assert_same(reused, fresh)


def test_a_refused_frame_is_refused_again_with_the_same_reason(data: Dataset) -> None:
    settings = CalibrationSettings()
    frame = data.frames()[0]
    blank = np.zeros_like(frame.ping.image)
    reasons = []
    for _ in range(2):
        with pytest.raises(FrameSkippedError) as refused:
            build_frame_context(blank, frame.cloud.points, data.fan, settings, index=frame.index)
        reasons.append(str(refused.value))
    with pytest.raises(FrameSkippedError) as fresh:
        build_frame_context(blank, frame.cloud.points, data.fan, settings, index=frame.index, reuse=False)
    assert reasons[0] == reasons[1] == str(fresh.value)
    assert "no FLS target" in reasons[0]


def test_reuse_switched_off_keeps_nothing(data: Dataset) -> None:
    settings = CalibrationSettings()
    frame = data.frames()[0]
    context_module.reuse_contexts(False)
    try:
        first = build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index)
        second = build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index)
        assert first is not second
        _assert_same(first, second)
    finally:
        context_module.reuse_contexts(True)


def test_frame_jobs_give_the_same_results_in_workers_and_here(data: Dataset) -> None:
    settings = CalibrationSettings()
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)
    assert data.truth is not None
    start = data.truth.calibration.as_array() + np.array([0.01, 0.005, 0.005, -0.005])
    jobs = [
        FrameJob(
            index=frame.index,
            fls_index=frame.index,
            image=frame.ping.image,
            points=frame.cloud.points,
            fan=data.fan,
            settings=settings,
            start=start,
            weights=weights,
        )
        for frame in data.frames()
    ]
    here = [run_frame_job(job) for job in jobs]
    # workers: OpenCV on one thread and no reuse (calib.parallel._InWorker); the same estimates to the bit
    there = list(run_parallel(run_frame_job, iter(jobs), n_jobs=2))
    for a, b in zip(here, there, strict=True):
        assert a.status == b.status
        if a.theta is not None and b.theta is not None:
            np.testing.assert_array_equal(a.theta, b.theta)
            assert a.loss == b.loss


def test_an_equal_fan_is_the_same_fan_whether_or_not_it_has_cached_its_mask(data: Dataset) -> None:
    settings = CalibrationSettings()
    frame = data.frames()[0]
    fields = {field.name: getattr(data.fan, field.name) for field in dataclasses.fields(FanGeometry)}
    used, fresh = FanGeometry(**fields), FanGeometry(**fields)
    assert used.fan_mask.any()  # cached on the instance: an equal fan that has not been asked for it differs in state
    first = build_frame_context(frame.ping.image, frame.cloud.points, used, settings, index=frame.index)
    again = build_frame_context(frame.ping.image, frame.cloud.points, fresh, settings, index=frame.index)
    assert again is first
