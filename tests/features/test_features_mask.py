"""The FLS bright mask: both thresholds, the in-fan restriction, minimum areas in square metres."""

import numpy as np
import pytest

from fls3d.features import FeatureError, MaskSettings, bright_mask, threshold_value
from fls3d.geometry import FanGeometry


def fan_image(fan: FanGeometry, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = (rng.rayleigh(20, size=fan.shape)).clip(0, 255).astype(np.uint8)
    image[~fan.fan_mask] = 0
    return image


def test_gamma_threshold_is_a_fraction_of_the_maximum() -> None:
    fan = FanGeometry(height=200)
    image = fan_image(fan)
    image[100:120, 150:190] = 200
    settings = MaskSettings(method="gamma", gamma=0.6, min_area_m2=0.0)
    assert threshold_value(image, fan, settings) == pytest.approx(0.6 * 200)
    mask = bright_mask(image, fan, settings)
    assert mask[100:120, 150:190].all()
    assert mask.sum() == 20 * 40 + int((image > 120).sum() - 20 * 40)


def test_percentile_threshold_uses_only_in_fan_pixels() -> None:
    fan = FanGeometry(height=200)
    image = fan_image(fan)
    tau = threshold_value(image, fan, MaskSettings(percentile=90.0))
    assert tau == pytest.approx(np.percentile(image[fan.fan_mask], 90.0))
    mask = bright_mask(image, fan, MaskSettings(percentile=90.0, min_area_m2=0.0))
    assert not (mask & ~fan.fan_mask).any()
    assert 0.05 < mask.sum() / fan.fan_mask.sum() < 0.11


def test_minimum_area_follows_pixels_per_metre() -> None:
    # The same 0.3 m x 0.2 m bright block survives a 0.01 m^2 minimum at any image scale,
    # and a 0.1 m x 0.05 m speck is dropped at any scale.
    for height in (150, 300, 600):
        fan = FanGeometry(height=height)
        ppm = fan.pixels_per_metre
        image = np.zeros(fan.shape, dtype=np.uint8)
        row, col = height // 2, fan.w // 2
        image[row : row + round(0.2 * ppm), col : col + round(0.3 * ppm)] = 250
        image[row : row + round(0.05 * ppm), col - round(0.5 * ppm) : col - round(0.4 * ppm)] = 250
        mask = bright_mask(image, fan, MaskSettings(method="gamma", gamma=0.5, min_area_m2=0.01))
        assert mask.sum() == round(0.2 * ppm) * round(0.3 * ppm)


def test_range_crop_clears_the_mask_outside_the_band() -> None:
    fan = FanGeometry(height=200)
    image = np.full(fan.shape, 200, dtype=np.uint8)
    mask = bright_mask(image, fan, MaskSettings(method="gamma", gamma=0.5, min_area_m2=0, range_crop=(2.0, 4.0)))
    rows = np.flatnonzero(mask[:, fan.w // 2])
    assert rows.min() + 0.5 == pytest.approx(200 - 4.0 * fan.pixels_per_metre, abs=1)
    assert rows.max() + 0.5 == pytest.approx(200 - 2.0 * fan.pixels_per_metre, abs=1)


def test_bgr_input_and_bad_input() -> None:
    fan = FanGeometry(height=100)
    image = fan_image(fan)
    bgr = np.repeat(image[:, :, None], 3, axis=2)
    np.testing.assert_array_equal(bright_mask(bgr, fan), bright_mask(image, fan))
    with pytest.raises(FeatureError, match="uint8"):
        bright_mask(image.astype(np.float32), fan)
    with pytest.raises(FeatureError, match="shape"):
        bright_mask(image[:50], fan)
    with pytest.raises(FeatureError, match="percentile"):
        MaskSettings(percentile=120.0)
