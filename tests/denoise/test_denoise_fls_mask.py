"""The FLS-mask filter against a per-point reference, with margins and the range crop."""

import numpy as np
import pytest

from fls3d.denoise import DenoiseError, dilate_mask, fls_mask_keep
from fls3d.geometry import Calibration, FanGeometry

FAN = FanGeometry(height=200)
THETA = Calibration(dy=-0.2, psi=0.05, s_r=1.03, s_alpha=0.97)


def reference_keep(points: np.ndarray, mask: np.ndarray) -> np.ndarray:
    projection = THETA.project(points, FAN)
    keep = np.zeros(len(points), dtype=bool)
    for i in range(len(points)):
        col, row = int(np.floor(projection.u[i])), int(np.floor(projection.v[i]))
        if 0 <= row < FAN.height and 0 <= col < FAN.w:
            keep[i] = mask[row, col]
    return keep


def test_filter_matches_a_per_point_lookup() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform([-1, -4, -1], [7, 4, 1], size=(5000, 3)).astype(np.float32)
    mask = np.zeros(FAN.shape, dtype=bool)
    mask[60:120, 100:260] = True
    mask[20:40, 200:330] = True
    keep = fls_mask_keep(points, mask, FAN, THETA)
    assert 100 < keep.sum() < 4900
    np.testing.assert_array_equal(keep, reference_keep(points.astype(np.float64), mask))


def test_margin_keeps_points_just_outside_the_mask() -> None:
    mask = np.zeros(FAN.shape, dtype=bool)
    mask[100:110, 100:110] = True
    # A point that lands 3 px to the right of the mask's edge.
    x, y = THETA.unproject(np.array([112.5]), np.array([105.5]), FAN)
    point = np.array([[x[0], y[0], 0.0]])
    assert not fls_mask_keep(point, mask, FAN, THETA)[0]
    assert not fls_mask_keep(point, mask, FAN, THETA, margin_px=2)[0]
    assert fls_mask_keep(point, mask, FAN, THETA, margin_px=4)[0]
    assert dilate_mask(mask, 4).sum() > mask.sum()


def test_range_crop_and_non_finite_points() -> None:
    mask = np.ones(FAN.shape, dtype=bool)
    points = np.array([[1.0, 0.2, 0.0], [3.0, 0.2, 0.0], [np.nan, 0.0, 0.0], [np.inf, 1.0, 0.0]])
    keep = fls_mask_keep(points, mask, FAN, THETA, range_crop=(2.0, 5.0))
    assert keep.tolist() == [False, True, False, False]


def test_bad_input_is_refused() -> None:
    mask = np.zeros(FAN.shape, dtype=bool)
    with pytest.raises(DenoiseError, match="fan's shape"):
        fls_mask_keep(np.zeros((2, 3)), mask[:10], FAN, THETA)
    with pytest.raises(DenoiseError, match="margin"):
        fls_mask_keep(np.zeros((2, 3)), mask, FAN, THETA, margin_px=-1)
    with pytest.raises(DenoiseError, match=r"\(N, 3\)"):
        fls_mask_keep(np.zeros(3), mask, FAN, THETA)
