"""What users hand the target detector (issue 10, session 11): float and uint16 images, a black border."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from real_like import real_like_image

from fls3d.features import FeatureError, detect_targets, ping_background, target_mask
from fls3d.features.target_input import blank_border, mirror_fill
from fls3d.geometry import FanGeometry

FAN = FanGeometry(height=300, n_beams=128)


def test_float_and_uint16_images_give_the_uint8_mask() -> None:
    sample = real_like_image(FAN, 5)
    reference = target_mask(sample.image, FAN)
    assert reference.any()
    as_float = target_mask(sample.image.astype(np.float64) / 255.0, FAN)
    as_uint16 = target_mask(sample.image.astype(np.uint16) * 257, FAN)
    # the same ratios to float32 rounding: at most a handful of boundary pixels may differ
    assert np.count_nonzero(as_float ^ reference) <= 0.01 * reference.sum()
    assert np.count_nonzero(as_uint16 ^ reference) <= 0.01 * reference.sum()
    # a float image in other linear units (raw intensity in the thousands) is the same image
    assert np.count_nonzero(target_mask(sample.image.astype(np.float32) * 40.0, FAN) ^ reference) <= 0.01 * (
        reference.sum()
    )


@pytest.mark.parametrize("unit", [1e37, 1e-40])
def test_float_images_at_extreme_linear_scales_give_the_uint8_mask(unit: float) -> None:
    # checked and scaled in float64: a float32 cast first refused 1e37 as "infinite" and blanked 1e-40 to NaN
    sample = real_like_image(FAN, 5)
    reference = target_mask(sample.image, FAN)
    extreme = target_mask(sample.image.astype(np.float64) * unit, FAN)
    assert np.count_nonzero(extreme ^ reference) <= 0.01 * reference.sum()


def test_float_images_in_db_or_with_nan_are_refused_with_a_reason() -> None:
    sample = real_like_image(FAN, 5).image.astype(np.float64) / 255.0
    with pytest.raises(FeatureError, match="dB"):
        target_mask(20 * np.log10(np.maximum(sample, 1e-3)), FAN)
    broken = sample.copy()
    broken[FAN.fan_mask.nonzero()[0][0], FAN.fan_mask.nonzero()[1][0]] = np.nan
    with pytest.raises(FeatureError, match="NaN"):
        target_mask(broken, FAN)
    with pytest.raises(FeatureError, match="shape"):
        target_mask(np.zeros((10, 10), np.float32), FAN)


def _with_border(image: np.ndarray, width_px: int) -> tuple[np.ndarray, np.ndarray]:
    size = 2 * width_px + 1
    inner = cv2.erode(FAN.fan_mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
    return np.where(inner, image, 0).astype(np.uint8), FAN.fan_mask & ~inner


def test_a_black_border_inside_the_fan_is_not_a_target() -> None:
    # Without the border handling, the lit half of every edge beam stood thousands of times above its half-black
    # beam's median: large false patches along both sides of the fan (benchmarks/detector_realike.py: 0.89 ->
    # 0.62 of the mask on targets).
    for seed in (1, 2, 3):
        sample = real_like_image(FAN, seed)
        bordered, border = _with_border(sample.image, 4)
        mask, report = detect_targets(bordered, FAN)
        assert blank_border(bordered, FAN, near_field_fraction=0.1) is not None
        beside = cv2.dilate(border.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert not (
            mask
            & beside
            & ~cv2.dilate(((sample.objects > 0) | sample.wall).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        ).any()
        assert report.contrast < 3.0  # real objects are ~1.7x: no patch of absurd contrast
        on_target = (mask & ((sample.objects > 0) | sample.wall)).sum() / max(1, mask.sum())
        assert on_target >= 0.6


def test_a_fan_without_a_border_is_not_changed() -> None:
    # scattered dropouts (0.85 % of the real fans' pixels are zero) are not a border
    sample = real_like_image(FAN, 4)
    assert np.count_nonzero(sample.image[FAN.fan_mask] == 0) > 0
    assert blank_border(sample.image, FAN, near_field_fraction=0.1) is None


def test_mirror_fill_continues_the_echo_into_the_blank_cells() -> None:
    polar = np.arange(1, 41, dtype=np.float32).reshape(5, 8)
    blank = np.zeros((5, 8), dtype=bool)
    blank[:, :2] = True
    blank[:, -1] = True
    blank[4] = True
    filled = mirror_fill(polar, blank)
    np.testing.assert_array_equal(filled[0], [4, 3, 3, 4, 5, 6, 7, 7])
    np.testing.assert_array_equal(filled[4], filled[3])
    np.testing.assert_array_equal(filled[~blank], polar[~blank])


def test_ping_background_takes_float_images_and_names_a_bad_one() -> None:
    samples = [real_like_image(FAN, seed).image for seed in range(3)]
    reference = ping_background(samples, FAN)
    pooled = ping_background([image.astype(np.float32) / 255.0 for image in samples], FAN)
    np.testing.assert_allclose(pooled.profile, reference.profile, rtol=1e-4)
    with pytest.raises(FeatureError, match=r"FLS image 1: .*dB"):
        ping_background([samples[0].astype(np.float32), samples[1].astype(np.float32) - 300.0], FAN)
