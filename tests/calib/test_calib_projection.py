"""One projection: the grid search, the losses and project_points all use fls3d.geometry's, with one fan test."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fls3d.calib import FrameContext
from fls3d.calib.coarse import _project_block
from fls3d.calib.losses import project_inside
from fls3d.geometry import FanGeometry, ThetaBlock, inside_fan, project_many, project_points, project_xy

FAN = FanGeometry(height=300, range_min=0.3)
RNG = np.random.default_rng(11)
# Points around and beyond the fan (behind the sonar, past the range, outside the aperture), and a grid of thetas
# that repeats poses and azimuth scales so the factoring of ThetaBlock is exercised.
POINTS = RNG.uniform([-2.0, -8.0], [9.0, 8.0], size=(400, 2))
THETAS = np.array(
    [
        [dy, psi, s_r, s_alpha]
        for dy in (-0.3, 0.1)
        for psi in (math.radians(-8.0), 0.0, math.radians(5.0))
        for s_r in (0.9, 1.1)
        for s_alpha in (0.95, 1.05)
    ]
)


def _formula(theta: np.ndarray, fan: FanGeometry) -> tuple[np.ndarray, ...]:
    dy, psi, s_r, s_alpha = theta
    x, y = POINTS[:, 0], POINTS[:, 1]
    x_f = math.cos(psi) * x - math.sin(psi) * y
    y_f = math.sin(psi) * x + math.cos(psi) * y + dy
    r_px = fan.height * s_r * np.hypot(x_f, y_f) / fan.range_max
    alpha = np.arctan2(y_f, x_f)
    return fan.w / 2 + r_px * np.sin(s_alpha * alpha), fan.height - r_px * np.cos(s_alpha * alpha)


def test_project_xy_is_the_one_theta_case_of_project_many() -> None:
    x, y = POINTS[:, 0], POINTS[:, 1]
    many = project_many(x, y, THETAS, FAN)
    assert all(array.shape == (THETAS.shape[0], POINTS.shape[0]) for array in many)
    for row, theta in enumerate(THETAS):
        single = project_xy(x, y, theta, FAN)
        for from_many, from_single in zip(many, single, strict=True):
            np.testing.assert_array_equal(from_many[row], from_single)
        u, v = _formula(theta, FAN)
        np.testing.assert_allclose(single[0], u, atol=1e-9)
        np.testing.assert_allclose(single[1], v, atol=1e-9)


def test_float32_stays_float32_and_agrees_with_float64() -> None:
    x32, y32 = POINTS[:, 0].astype(np.float32), POINTS[:, 1].astype(np.float32)
    u32, v32, _, _ = project_many(x32, y32, ThetaBlock.of(THETAS), FAN)
    u64, v64, _, _ = project_many(POINTS[:, 0], POINTS[:, 1], THETAS, FAN)
    assert u32.dtype == np.float32
    assert v32.dtype == np.float32
    np.testing.assert_allclose(u32, u64, atol=2e-3)
    np.testing.assert_allclose(v32, v64, atol=2e-3)


def test_every_use_applies_the_same_fan_test(toy_contexts: list[FrameContext]) -> None:
    # the frame's own points, plus points around and beyond its fan
    base = toy_contexts[0]
    x = np.concatenate([base.x, POINTS[:, 0]])
    y = np.concatenate([base.y, POINTS[:, 1]])
    context = dataclasses.replace(base, x=x, y=y)
    fan = context.fan
    for theta in THETAS:
        u, v, display_range, display_azimuth = project_xy(x, y, theta, fan)
        inside = inside_fan(u, v, display_range, display_azimuth, fan)
        assert 0 < np.count_nonzero(inside) < inside.size
        checked = project_points(np.column_stack([x, y]), theta, fan)
        np.testing.assert_array_equal(checked.inside, inside)
        kept_u, kept_v = project_inside(context, theta)
        np.testing.assert_array_equal(kept_u, u[inside])
        np.testing.assert_array_equal(kept_v, v[inside])
    # The grid search projects in float32 and keeps a one-pixel border for its bilinear lookup.
    x32, y32 = x.astype(np.float32), y.astype(np.float32)
    u_grid, v_grid, inside_grid = _project_block(x32, y32, ThetaBlock.of(THETAS), context)
    u, v, display_range, display_azimuth = project_many(x, y, THETAS, fan)
    with_border = inside_fan(u, v, display_range, display_azimuth, fan, border_px=1.0)
    np.testing.assert_allclose(u_grid, u, atol=2e-3)
    np.testing.assert_allclose(v_grid, v, atol=2e-3)
    # float32 may flip a point lying within a rounding error of the fan's edge, nothing more
    assert np.count_nonzero(inside_grid != with_border) <= 2
    assert np.count_nonzero(with_border & ~inside_fan(u, v, display_range, display_azimuth, fan)) == 0
    # the image bounds are part of the test: a fan narrower than the aperture cuts points off at the sides
    narrow = FanGeometry(height=300, width=200)
    u, v, display_range, display_azimuth = project_xy(POINTS[:, 0], POINTS[:, 1], THETAS[0], narrow)
    polar = narrow.contains_polar(display_range, display_azimuth)
    inside = inside_fan(u, v, display_range, display_azimuth, narrow)
    assert np.count_nonzero(polar & ~inside) > 0
    assert ((u[inside] >= 0) & (u[inside] < 200)).all()
