"""``CloudContourExtractor.blur_sampled`` is the blurred raster sampled on the grid, to the bit (issue 8, item 6)."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.features import CloudContourExtractor
from fls3d.geometry import FanGeometry


@pytest.mark.parametrize("height", [300, 600, 800])
@pytest.mark.parametrize("stride", [1, 2, 3])
def test_blur_sampled_equals_the_sampled_blur(height: int, stride: int) -> None:
    extractor = CloudContourExtractor(FanGeometry(height=height))
    rng = np.random.default_rng(height + stride)
    for trial in range(40):
        rows, cols = (int(n) for n in rng.integers(1, 160, 2))
        raster = np.zeros((rows, cols), dtype=np.uint8)
        count = int(rng.integers(1, rows * cols // 8 + 2))
        raster.flat[rng.integers(0, raster.size, count)] = rng.integers(1, 256, count)
        if trial % 5 == 0:  # dense, and touching every border
            raster = rng.integers(0, 256, (rows, cols)).astype(np.uint8)
        expected = extractor.blur(raster)[::stride, ::stride]
        sampled = extractor.blur_sampled(raster, stride)
        assert sampled.dtype == np.uint8
        assert sampled.shape == expected.shape
        np.testing.assert_array_equal(sampled, expected)


def test_the_default_fan_takes_the_decimating_path() -> None:
    # the 600 px Oculus fan: 5 px kernel, and the mutual information's default stride 2 (the pyrDown path)
    assert CloudContourExtractor(FanGeometry(height=600)).blur_px == 5
