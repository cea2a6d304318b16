"""The verdict's checks scale with what the data shows (docs/design.md, "Verdicts on setups and mistakes, session 11"):
the Table II mask keeps the same square metres on a larger fan, the wrong-theta shifts follow the targets' range
rather than the display range, and an FLS image flipped in range is named."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from verdict_cases import judge_checks

from fls3d.calib import CalibrationSettings, calibrate_dataset
from fls3d.calib import checks as checks_module
from fls3d.calib.checks import (
    REFERENCE_FAN_AREA_M2,
    TARGET_SCALE_FACTOR,
    MirrorCheck,
    Overlap,
    SetupChecks,
    check_scale_m,
    overlap_at,
    range_flipped_image,
    target_contrast,
    whole_target_percentile,
)
from fls3d.calib.context import build_frame_context
from fls3d.data import Dataset
from fls3d.features import WHOLE_TARGET_PERCENTILE
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate

NAN = math.nan


def test_the_whole_target_mask_keeps_its_square_metres_on_a_larger_fan() -> None:
    default = FanGeometry()
    assert 0.5 * default.range_max**2 * default.hfov == pytest.approx(REFERENCE_FAN_AREA_M2)
    # the default fan, and any fan no larger, keep Table II's own percentile exactly
    assert whole_target_percentile(default) == WHOLE_TARGET_PERCENTILE
    assert whole_target_percentile(FanGeometry(height=300, width=544)) == WHOLE_TARGET_PERCENTILE
    assert whole_target_percentile(FanGeometry(hfov=math.radians(70.0))) == WHOLE_TARGET_PERCENTILE
    # a 10 m fan holds (10 / 6)^2 the square metres: the share kept shrinks by as much
    share = 100.0 - whole_target_percentile(FanGeometry(range_max=10.0))
    assert share == pytest.approx((100.0 - WHOLE_TARGET_PERCENTILE) * 0.36)
    # ... and no less on larger fans, where broken runs were not measured enough (WHOLE_TARGET_MIN_SHARE)
    for far in (20.0, 30.0):
        assert 100.0 - whole_target_percentile(FanGeometry(range_max=far)) == pytest.approx(share)


def test_the_check_scale_follows_targets_much_nearer_than_the_display_range() -> None:
    assert check_scale_m(6.0, [2.24, 2.3, 2.5]) == 6.0  # the nearest default-fan targets measured: unchanged
    assert check_scale_m(30.0, [2.0, 3.0, 4.0]) == pytest.approx(TARGET_SCALE_FACTOR * 3.0)
    assert check_scale_m(20.0, [math.nan, 4.0, 0.0, 4.0]) == pytest.approx(TARGET_SCALE_FACTOR * 4.0)
    assert check_scale_m(20.0, []) == 20.0
    with pytest.raises(Exception, match="range_max_m"):
        check_scale_m(0.0, [3.0])


@pytest.fixture(scope="module")
def far_display() -> Dataset:
    # the clean world's blocks (2-4 m ahead) on a 12 m display: the fan holds 4x the default's square metres
    return simulate(SimConfig(frames=4, seed=4, world="clean", fan=FanGeometry(height=300, range_max=12.0)))


def test_on_a_long_display_range_the_overlap_counts_the_targets_and_shifts_at_their_scale(
    far_display: Dataset, monkeypatch: pytest.MonkeyPatch
) -> None:
    frames = list(far_display.frames())
    assert far_display.truth is not None
    truth = far_display.truth.calibration.as_array()
    settings = CalibrationSettings()
    overlap = overlap_at(far_display, frames, truth, settings)
    assert overlap.whole_percentile == pytest.approx(whole_target_percentile(far_display.fan))
    assert overlap.whole_percentile > WHOLE_TARGET_PERCENTILE
    # the shifts follow the targets: three times their median range, well under the 12 m display
    assert overlap.scale_m < 0.75 * far_display.fan.range_max
    assert overlap.target_contrast > 2.0
    # the default fan's share of this fan is mostly floor and clutter: the exact calibration covers less of it
    monkeypatch.setattr(checks_module, "whole_target_percentile", lambda fan: WHOLE_TARGET_PERCENTILE)
    as_share = overlap_at(far_display, frames, truth, settings, scale_m=far_display.fan.range_max)
    assert as_share.whole_percentile == WHOLE_TARGET_PERCENTILE
    assert as_share.scale_m == far_display.fan.range_max
    assert overlap.coverage > as_share.coverage + 0.05, (overlap.coverage, as_share.coverage)


def test_target_contrast_shifts_are_shares_of_the_scale_given() -> None:
    data = simulate(SimConfig(frames=2, seed=4, world="clean", fan=FanGeometry(height=300, width=544)))
    settings = CalibrationSettings()
    contexts = [
        build_frame_context(f.ping.image, f.cloud.points, data.fan, settings, index=f.index, coarse=True)
        for f in data.frames()
    ]
    truth = data.truth.calibration.as_array()  # type: ignore[union-attr]
    default = target_contrast(contexts, truth)
    assert target_contrast(contexts, truth, scale_m=data.fan.range_max) == default
    # shifts of a hundredth of the range land on the same targets: the contrast falls towards 1
    assert target_contrast(contexts, truth, scale_m=0.01 * data.fan.range_max) < default


def test_an_image_flipped_in_range_shows_the_far_samples_near_the_apex() -> None:
    fan = FanGeometry(height=200, width=360)
    image = np.zeros(fan.shape, dtype=np.uint8)
    u, v = fan.polar_to_pixel(np.array([1.0]), np.array([0.3]))
    image[int(v[0]) - 2 : int(v[0]) + 3, int(u[0]) - 2 : int(u[0]) + 3] = 255
    flipped = range_flipped_image(image, fan)
    rows, cols = np.nonzero(flipped)
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    assert np.median(r) == pytest.approx(fan.range_max - 1.0, abs=0.1)
    assert np.median(a) == pytest.approx(0.3, abs=0.03)
    assert not flipped[~fan.fan_mask].any()


def _judge(mirror: MirrorCheck) -> tuple[str, tuple[str, ...]]:
    checks = SetupChecks(control=None, mirror=mirror, range_scale=None, offset=None, seconds=0.0)
    verdict = judge_checks(
        checks,
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        overlap=Overlap(coverage=0.3, iou=0.2, n_frames=8, target_coverage=0.2, target_contrast=1.6),
    )
    return verdict.status, verdict.reasons


def _mirror(**changes: float) -> MirrorCheck:
    values = {
        "score": 1.0,
        "ratio": 1.4,
        "convention_score": 1.0,
        "convention_ratio": 1.4,
        "median_z_m": 0.4,
        "base_score": 1.0,
        "rangeflip_ratio": 1.5,
        "rangeflip_contrast": NAN,
    }
    values.update(changes)
    return MirrorCheck(**values)  # type: ignore[arg-type]


def test_an_image_flipped_in_range_is_named_with_its_cause() -> None:
    status, reasons = _judge(_mirror(rangeflip_ratio=0.7, rangeflip_contrast=9.0))
    assert status == "fail"
    assert "flipped in range" in reasons[0], reasons
    assert "sample" in reasons[0]


def test_the_range_flip_beats_a_mirror_and_a_convention_that_fit_less_specifically() -> None:
    # realistic rangeflip seed 201 (benchmarks/accuracy_verdict.py): the mirrored image and the other convention
    # scored better than the run's setup too, alike (6.0 / 5.3), which used to name --fls-mirror by the clouds' height
    figures = {
        "ratio": 0.919,
        "contrast": 6.041,
        "convention_ratio": 0.971,
        "convention_contrast": 5.319,
        "rangeflip_ratio": 0.359,
        "rangeflip_contrast": 10.268,
    }
    status, reasons = _judge(_mirror(**figures))
    assert status == "fail"
    assert "flipped in range" in reasons[0], reasons
    assert "--fls-mirror" not in reasons[0]
    assert "--cloud-frame" not in reasons[0]


def test_a_range_flip_that_scores_better_without_covering_the_targets_names_nothing() -> None:
    status, reasons = _judge(_mirror(rangeflip_ratio=0.9, rangeflip_contrast=1.5))
    assert status == "pass", reasons


def test_the_other_convention_names_a_3d_sonar_mounted_upside_down() -> None:
    status, reasons = _judge(_mirror(convention_ratio=0.76, convention_contrast=15.3, median_z_m=-0.4))
    assert status == "fail"
    assert "--cloud-frame" in reasons[0]
    assert "upside down" in reasons[0], reasons


def test_a_recording_whose_images_are_flipped_in_range_fails_naming_the_sample_order() -> None:
    data = simulate(SimConfig(frames=10, seed=4, world="clean", fan=FanGeometry(height=300, width=544)))
    pings = [dataclasses.replace(p, image=range_flipped_image(p.image, data.fan)) for p in data.pings]
    settings = CalibrationSettings()
    light = dataclasses.replace(  # as tests/calib/test_calib_verdict.py: a few seconds a calibration
        settings,
        refine=dataclasses.replace(settings.refine, n_frames=4, max_evals=60),
        consolidation=dataclasses.replace(settings.consolidation, held_out_frames=5, n_bootstrap=200),
    )
    result = calibrate_dataset(dataclasses.replace(data, pings=pings, truth=None), settings=light)
    assert result.verdict is not None
    assert result.verdict.status == "fail"
    assert "flipped in range" in result.verdict.reasons[0], result.verdict.reasons


def test_a_shorter_check_scale_adds_a_slide_but_never_hides_one() -> None:
    from fls3d.calib.pipeline import _slide_shifts, worst_slide_ratio

    per_scale = len(_slide_shifts(6.0))
    # depth 1 (result 1.0, far shifts 2.0); the ratio is what the nearer side keeps of it: (2.0 - min) / 1
    sharp = np.array([1.9, 1.8, *[2.0] * (per_scale - 2)])  # 0.2: a sharp minimum
    flat = np.array([1.2, 1.1, *[2.0] * (per_scale - 2)])  # 0.9: sliding sideways costs next to nothing
    # clouds of another recording on a 20 m fan: flat at the display range's shift, sharp at the targets' scale
    assert worst_slide_ratio(1.0, np.concatenate([flat, sharp]), n_scales=2) == pytest.approx(0.9)
    assert worst_slide_ratio(1.0, np.concatenate([sharp, flat]), n_scales=2) == pytest.approx(0.9)
    assert worst_slide_ratio(1.0, sharp, n_scales=1) == pytest.approx(0.2)
    # a scale whose far shifts are no higher than the result says nothing; none at all is NaN
    assert worst_slide_ratio(1.0, np.concatenate([sharp, np.full(per_scale, 0.5)]), n_scales=2) == pytest.approx(0.2)
    assert math.isnan(worst_slide_ratio(1.0, np.full(per_scale, 0.5), n_scales=1))
