"""Contours of FLS images and projected clouds (paper III.B)."""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np
import pytest

from fls3d.features import (
    CloudContourSettings,
    Crop,
    FeatureError,
    FlsContourSettings,
    MaskSettings,
    bright_mask,
    cloud_contours,
    fls_contours,
    odd_kernel_px,
    rasterize_points,
    splat_weighted,
)
from fls3d.geometry import FanGeometry


def _blocks_image(fan: FanGeometry, *, seed: int = 0, value: int = 220) -> np.ndarray:
    """Two 0.4 x 0.2 m rectangles at fixed physical places, on speckle."""
    rng = np.random.default_rng(seed)
    image = np.clip(rng.rayleigh(15.0, size=fan.shape), 0, 255).astype(np.uint8)
    ppm = fan.pixels_per_metre
    for centre_range, azimuth in ((2.5, -0.3), (3.5, 0.2)):
        u, v = fan.polar_to_pixel(centre_range, azimuth)
        box = ((float(u), float(v)), (0.4 * ppm, 0.2 * ppm), 20.0)
        corners = cv2.boxPoints(box)
        cv2.fillPoly(image, [np.round((corners - 0.5) * 8).astype(np.int32)], value, shift=3)
    image[~fan.fan_mask] = 0
    return image


def test_fls_contours_find_each_block_with_its_area_at_any_fan_size() -> None:
    settings = FlsContourSettings(detector="percentile", mask=MaskSettings(method="gamma", gamma=0.5))
    for height in (200, 400):
        fan = FanGeometry(height=height)
        found = fls_contours(_blocks_image(fan), fan, settings)
        assert len(found) == 2
        areas_m2 = found.areas_px / fan.pixels_per_metre**2
        np.testing.assert_allclose(areas_m2, 0.08, rtol=0.2)
        assert found.filled.sum() >= found.areas_px.sum()


def test_minimum_area_is_physical() -> None:
    fan = FanGeometry(height=300)
    image = _blocks_image(fan)
    mask_settings = MaskSettings(method="gamma", gamma=0.5, min_area_m2=0.0)
    kept = fls_contours(image, fan, FlsContourSettings(detector="percentile", mask=mask_settings, min_area_m2=0.05))
    dropped = fls_contours(image, fan, FlsContourSettings(detector="percentile", mask=mask_settings, min_area_m2=0.1))
    assert len(kept) == 2
    assert dropped.empty


def test_crop_gives_the_same_contours_in_full_image_coordinates() -> None:
    fan = FanGeometry(height=300)
    image = _blocks_image(fan)
    settings = FlsContourSettings(detector="percentile", mask=MaskSettings(method="gamma", gamma=0.5))
    whole = fls_contours(image, fan, settings)
    crop = Crop.around(whole.filled, margin_px=5)
    assert crop is not None
    part = fls_contours(image, fan, settings, crop=crop)
    np.testing.assert_array_equal(np.sort(whole.points, axis=0), np.sort(part.points, axis=0))
    assert part.filled.shape == crop.shape


def test_saturated_image_still_has_a_mask() -> None:
    fan = FanGeometry(height=200)
    image = _blocks_image(fan, value=255)
    image[100:130, 180:210] = 255
    assert np.percentile(image[fan.fan_mask], 99.5) == 255
    assert bright_mask(image, fan).any()


def test_cloud_contours_outline_a_dense_patch_and_drop_lone_points() -> None:
    fan = FanGeometry(height=300)
    rng = np.random.default_rng(1)
    u0, v0 = fan.polar_to_pixel(3.0, 0.1)
    patch = np.column_stack([rng.uniform(-10, 10, 400) + u0, rng.uniform(-5, 5, 400) + v0])
    lone = np.array([[u0 + 60.0, v0 - 40.0]])
    points = np.concatenate([patch, lone])
    for subpixel in (False, True):
        raster = rasterize_points(points[:, 0], points[:, 1], Crop.full(fan), subpixel=subpixel)
        assert raster.any()
    found = cloud_contours(points[:, 0], points[:, 1], fan)
    assert len(found.contours) == 1
    area_m2 = found.contours.areas_px[0] / fan.pixels_per_metre**2
    assert 0.6 * 0.08 < area_m2 < 2.0 * 0.08
    assert found.blurred.shape == fan.shape


def test_subpixel_raster_moves_with_subpixel_shifts() -> None:
    crop = Crop(0, 0, 20, 20)
    first = rasterize_points([5.2], [5.2], crop, subpixel=True).astype(int)
    second = rasterize_points([5.7], [5.2], crop, subpixel=True).astype(int)
    assert not np.array_equal(first, second)
    assert abs(first.sum() - 255) <= 4
    paper = rasterize_points([5.2, 5.7], [5.2, 5.2], crop)
    assert paper.sum() == 255
    assert paper[5, 5] == 255


def test_kernel_sizes_follow_the_fan_scale() -> None:
    assert odd_kernel_px(0.05, FanGeometry(height=600)) == 5
    assert odd_kernel_px(0.05, FanGeometry(height=1200)) == 11
    assert odd_kernel_px(0.05, FanGeometry(height=100)) == 3
    assert odd_kernel_px(0.05, FanGeometry(height=600, range_max=3.0)) == 11


def test_bad_input_raises_feature_errors() -> None:
    fan = FanGeometry(height=100)
    with pytest.raises(FeatureError, match="shape"):
        fls_contours(np.zeros((10, 10), np.uint8), fan)
    with pytest.raises(FeatureError, match="same length"):
        rasterize_points([1.0, 2.0], [1.0], Crop.full(fan))
    with pytest.raises(FeatureError, match="Canny"):
        CloudContourSettings(canny_low=50, canny_high=10)
    with pytest.raises(FeatureError, match="positive"):
        odd_kernel_px(-1.0, fan)
    with pytest.raises(FeatureError, match="crop"):
        fls_contours(np.zeros(fan.shape, np.uint8), fan, crop=Crop(0, 0, 1000, 10))
    assert not math.isnan(fan.pixels_per_metre)


def _splat_whole_histogram(u: np.ndarray, v: np.ndarray, crop: Crop) -> np.ndarray:
    """The former sub-pixel raster: one bincount over the whole padded crop, scaled and saturated everywhere."""
    height, width = crop.shape
    cols, rows = u - crop.col0 - 0.5, v - crop.row0 - 0.5
    keep = (cols >= -1) & (cols < width) & (rows >= -1) & (rows < height)
    cols, rows = cols[keep], rows[keep]
    col0, row0 = np.floor(cols), np.floor(rows)
    fc, fr = cols - col0, rows - row0
    padded_width = width + 2
    flat = (row0.astype(np.intp) + 1) * padded_width + col0.astype(np.intp) + 1
    index = np.concatenate([flat, flat + 1, flat + padded_width, flat + padded_width + 1])
    weight = np.concatenate([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr])
    total = np.bincount(index, weights=weight, minlength=(height + 2) * padded_width) * 255.0
    return np.minimum(total, 255.0).reshape(height + 2, padded_width)[1:-1, 1:-1].astype(np.uint8)


def test_subpixel_raster_is_bit_identical_to_the_whole_histogram_form() -> None:
    rng = np.random.default_rng(11)
    # a crop, a larger one and a smaller one: the buffer is reused across sizes (a prefix of the largest)
    for crop, count in itertools.product(
        (Crop(row0=20, col0=35, height=90, width=130), Crop(row0=0, col0=0, height=200, width=260), Crop(3, 4, 7, 9)),
        (0, 1, 50, 4000),
    ):
        # points inside, on the edges and outside the crop; many share a pixel (saturation)
        u = rng.uniform(crop.col0 - 5, crop.col0 + crop.width + 5, count)
        v = rng.uniform(crop.row0 - 5, crop.row0 + crop.height + 5, count)
        u[: count // 4] = np.round(u[: count // 4])  # exactly on pixel corners
        for _ in range(2):  # the reused buffer is left zeroed between calls
            raster = rasterize_points(u, v, crop, subpixel=True)
            np.testing.assert_array_equal(raster, _splat_whole_histogram(u, v, crop))
            assert raster.flags.c_contiguous
            assert raster.shape == crop.shape


def _weighted_splat_whole_histogram(
    cols: np.ndarray, rows: np.ndarray, weight: np.ndarray, shape: tuple[int, int]
) -> np.ndarray:
    """The former weighted splat of ``mi_psf``: one weighted bincount over the whole padded raster."""
    height, width = shape
    keep = (cols >= -1) & (cols < width) & (rows >= -1) & (rows < height)
    cols, rows, weight = cols[keep], rows[keep], weight[keep]
    col0, row0 = np.floor(cols), np.floor(rows)
    fc, fr = cols - col0, rows - row0
    padded_width = width + 2
    flat = (row0.astype(np.intp) + 1) * padded_width + col0.astype(np.intp) + 1
    index = np.concatenate([flat, flat + 1, flat + padded_width, flat + padded_width + 1])
    share = np.concatenate([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr]) * np.tile(weight, 4)
    total = np.bincount(index, weights=share, minlength=(height + 2) * padded_width)
    np.multiply(total, 255.0, out=total)
    np.minimum(total, 255.0, out=total)
    return total.reshape(height + 2, padded_width)[1:-1, 1:-1].astype(np.uint8)


def test_weighted_splat_is_bit_identical_to_the_whole_histogram_form() -> None:
    rng = np.random.default_rng(12)
    for shape, count in itertools.product(((90, 130), (200, 260), (7, 9)), (0, 1, 60, 5000)):
        cols = rng.uniform(-4, shape[1] + 4, count)
        rows = rng.uniform(-4, shape[0] + 4, count)
        cols[: count // 4] = np.round(cols[: count // 4])  # on pixel corners
        weight = rng.uniform(0.0, 1.2, count)
        weight[: count // 5] = 0.0  # zero weights (a tail of power 0) touch pixels without adding
        for _ in range(2):  # the reused buffer is left zeroed between calls
            raster = splat_weighted(cols, rows, weight, shape)
            assert raster.shape == shape
            if count == 0:  # the former form failed here (numpy's empty weighted bincount is int64)
                assert not raster.any()
                continue
            np.testing.assert_array_equal(raster, _weighted_splat_whole_histogram(cols, rows, weight, shape))
        # weight 1 everywhere is the plain sub-pixel raster
        np.testing.assert_array_equal(
            splat_weighted(cols, rows, np.ones(count), shape),
            rasterize_points(cols + 0.5, rows + 0.5, Crop(0, 0, *shape), subpixel=True),
        )
