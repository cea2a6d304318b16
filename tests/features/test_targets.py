"""The FLS target detector on images with the real-sonar statistics of issue 10 (tests/features/real_like.py)."""

from __future__ import annotations

import numpy as np
import pytest
from real_like import real_like_image

from fls3d.features import (
    FeatureError,
    TargetSettings,
    bright_mask,
    detect_targets,
    ping_background,
    target_mask,
)
from fls3d.geometry import FanGeometry

FAN = FanGeometry(height=300, n_beams=192)


def _object_scores(mask: np.ndarray, objects: np.ndarray, wall: np.ndarray) -> tuple[float, float]:
    precision = float((mask & ((objects > 0) | wall)).sum() / max(1, mask.sum()))
    labels = range(1, int(objects.max()) + 1)
    touched = float(np.mean([(mask & (objects == k)).any() for k in labels]))
    return precision, touched


def test_real_statistics_meet_the_real_image_bars() -> None:
    # The bars of issue 10 on 99 real ARIS images: targets on >= 80 % of images, >= 60 % of the mask on objects
    # or the wall, >= 40 % of the objects touched. The percentile mask found nothing on the real images.
    found, precisions, touched = 0, [], []
    for seed in range(8):
        sample = real_like_image(FAN, seed)
        mask, report = detect_targets(sample.image, FAN)
        assert mask.shape == FAN.shape
        assert mask.dtype == bool
        assert not (mask & ~FAN.fan_mask).any()
        found += report.kept
        if report.kept:
            precision, share = _object_scores(mask, sample.objects, sample.wall)
            precisions.append(precision)
            touched.append(share)
            assert report.n_patches >= 1
            assert 0 < report.largest_share <= 1
            assert report.contrast >= TargetSettings().min_contrast
    assert found >= 7
    assert np.mean(precisions) >= 0.8
    assert np.mean(touched) >= 0.8


def test_the_global_percentile_misses_what_the_detector_finds() -> None:
    sample = real_like_image(FAN, 3)
    objects = sample.objects > 0
    detector = target_mask(sample.image, FAN)
    percentile = bright_mask(sample.image, FAN)
    assert (detector & objects).sum() > 3 * (percentile & objects).sum()


def test_nothing_stands_out_gives_an_empty_mask_and_a_reason() -> None:
    # Speckle, a bright seabed band (peak / median 1.9), the fan-edge fall-off and near-field streaks, no object.
    for seed in range(4):
        sample = real_like_image(FAN, 100 + seed, n_objects=0, wall=False)
        mask, report = detect_targets(sample.image, FAN)
        assert not mask.any()
        assert not report.kept
        assert report.reason.startswith("refused")
    blank = np.zeros(FAN.shape, dtype=np.uint8)
    mask, report = detect_targets(blank, FAN)
    assert not mask.any()
    assert "blank" in report.reason


def test_minimum_area_is_in_resolution_cells_at_any_image_size() -> None:
    # A bright patch of 10 x 10 resolution cells (bins x beams) is kept and one of 6 x 6 is dropped
    # (min 80 cells), whatever the pixel size of the fan.
    for height in (200, 400):
        fan = FanGeometry(height=height, n_beams=160)
        rng = np.random.default_rng(height)
        bin_m = fan.range_max / fan.height
        step = fan.hfov / fan.n_beams
        rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
        r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
        b, j = r / bin_m, (a + fan.half_fov) / step
        image = (60 * rng.gamma(9.0, 1 / 9.0, size=fan.shape)).astype(np.float64)
        big = (np.abs(b - 0.5 * fan.height) < 5) & (np.abs(j - 50) < 5)
        small = (np.abs(b - 0.5 * fan.height) < 3) & (np.abs(j - 110) < 3)
        image[big | small] *= 2.5
        image = np.clip(image, 0, 250).astype(np.uint8)
        image[~fan.fan_mask] = 0
        mask, report = detect_targets(image, fan)
        assert report.kept
        assert (mask & big).sum() > 0.8 * big.sum()
        assert not (mask & small).any()
        assert report.n_patches == 1
        assert 80 <= report.patches[0].area_cells <= 200


def test_ping_background_is_per_ring_and_keeps_a_still_target() -> None:
    samples = [real_like_image(FAN, seed) for seed in range(4)]
    background = ping_background([s.image for s in samples], FAN)
    assert background.profile.shape == (FAN.height, TargetSettings().n_sectors)
    assert background.n_pings == 4
    # A target that does not move between pings is still found with the pooled background.
    sample = samples[0]
    mask = target_mask(sample.image, FAN, background=background)
    precision, touched = _object_scores(mask, sample.objects, sample.wall)
    assert precision >= 0.8
    assert touched >= 0.8
    with pytest.raises(FeatureError, match="ping background has shape"):
        target_mask(sample.image, FAN, TargetSettings(n_sectors=3), background=background)
    with pytest.raises(FeatureError, match="at least one FLS image"):
        ping_background([np.zeros(FAN.shape, np.uint8)], FAN)


def test_bad_input_and_settings_are_named() -> None:
    with pytest.raises(FeatureError, match="shape"):
        target_mask(np.zeros((10, 10), np.uint8), FAN)
    with pytest.raises(FeatureError, match="uint8, uint16 or float"):
        target_mask(np.zeros(FAN.shape, np.int32), FAN)
    with pytest.raises(FeatureError, match="seed_sigma"):
        TargetSettings(seed_sigma=1.0, grow_sigma=2.0)
    with pytest.raises(FeatureError, match="min_contrast"):
        TargetSettings(min_contrast=0.9)
    with pytest.raises(FeatureError, match="smooth_cells"):
        TargetSettings(smooth_cells=(0, 3))
    with pytest.raises(FeatureError, match="near_field_fraction"):
        TargetSettings(near_field_fraction=1.0)
