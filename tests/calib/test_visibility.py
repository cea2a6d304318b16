"""The visibility weights (fls3d.calib.visibility): normals, incidence law, back faces, and the loss hook."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib import CalibrationError, FrameContext
from fls3d.calib.losses import loss_inputs
from fls3d.calib.settings import LossSettings
from fls3d.calib.visibility import (
    SurfaceSamples,
    fls_origin,
    incidence_cosine,
    surface_normals,
    surface_samples,
    visibility_weights,
)
from fls3d.features import rasterize_points
from fls3d.geometry import Calibration, inside_fan, project_xy


def _plane_x(distance: float, ys: np.ndarray, zs: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Points of the plane ``x = distance`` (a wall facing the sonar) on the grid ``ys x zs``."""
    y, z = np.meshgrid(ys, zs, indexing="ij")
    x = np.full(y.shape, distance) + np.random.default_rng(seed).normal(0.0, noise, y.shape)
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def test_normals_of_a_noisy_wall_face_the_sonar() -> None:
    points = _plane_x(3.0, np.linspace(-1.5, 1.5, 61), np.linspace(-0.4, 0.4, 17), noise=0.005)
    normals = surface_normals(points, neighbours=12)
    # the wall's normal is -x (towards the sonar at the origin), to within a few degrees on 5 mm noise
    assert np.median(normals[:, 0]) < -0.99
    assert np.all(normals[:, 0] < 0)


def test_face_on_and_grazing_points_get_the_laws_weights() -> None:
    # the wall x = 3 seen from the origin: at y = 0 face-on, at y = 3 at 45 degrees, at y = 5.2 at 60 degrees
    points = _plane_x(3.0, np.linspace(-6.0, 6.0, 241), np.linspace(-0.1, 0.1, 5))
    samples = surface_samples(points, neighbours=12)
    identity = np.array([0.0, 0.0, 1.0, 1.0])
    weight = visibility_weights(samples, identity, exponent=2.0, vfov=None, area=False)
    expected = (3.0 / np.linalg.norm(points, axis=1)) ** 2  # cos(i)^2 with cos(i) = 3 / distance
    np.testing.assert_allclose(weight, expected, atol=1e-6)
    face_on = np.argmin(np.abs(points[:, 1]) + np.abs(points[:, 2]))
    grazing = np.argmin(np.abs(points[:, 1] - 3.0) + np.abs(points[:, 2]))
    assert weight[face_on] == pytest.approx(1.0, abs=1e-6)
    assert weight[grazing] == pytest.approx(0.5, abs=1e-3)
    # the area a 3D-15 pixel covers grows as 1 / cos of its own incidence (capped at 4)
    np.testing.assert_allclose(samples.area, np.minimum(np.linalg.norm(points, axis=1) / 3.0, 4.0), rtol=1e-5)


def test_the_vertical_beam_halves_the_weight_at_its_edge() -> None:
    points = np.array([[3.0, 0.0, 0.0], [3.0, 0.0, 3.0 * math.tan(math.radians(10.0))]])
    samples = SurfaceSamples(xyz=points, normals=np.tile([-1.0, 0.0, 0.0], (2, 1)), area=np.ones(2))
    weight = visibility_weights(
        samples, np.array([0.0, 0.0, 1.0, 1.0]), exponent=0.0, vfov=math.radians(20.0), area=False
    )
    # a 20-degree beam is at -3 dB 10 degrees off its axis
    assert weight[0] == pytest.approx(1.0)
    assert weight[1] == pytest.approx(0.5, rel=1e-9)


def test_a_box_face_turned_away_from_the_fls_is_dropped() -> None:
    # a block 3 m ahead, 0.5 m to starboard: the 3D sonar at the origin sees its front (x = 2.75) and its port
    # side (y = 0.25, facing -y); the FLS 1 m to starboard of the 3D sonar sees the front, not the port side
    grid = np.linspace(-0.2, 0.2, 9)
    front = np.array([[2.75, 0.5 + a, b] for a in grid for b in grid])
    side = np.array([[3.0 + a, 0.25, b] for a in grid for b in grid])
    points = np.vstack([front, side])
    samples = surface_samples(points, neighbours=8)
    is_side = np.arange(points.shape[0]) >= front.shape[0]
    # away from the block's edge (where a point's neighbours hold both faces) the normals are the faces'
    interior = np.where(is_side, points[:, 0] >= 2.9, points[:, 1] >= 0.4)
    assert np.all(samples.normals[is_side & interior, 1] < -0.99)
    assert np.all(samples.normals[~is_side & interior, 0] < -0.99)
    starboard = np.array([-1.0, 0.0, 1.0, 1.0])  # d_y = -1: the FLS's origin is at y = +1 in the 3D sonar's frame
    assert fls_origin(starboard) == pytest.approx((0.0, 1.0))
    weight = visibility_weights(samples, starboard, exponent=2.0, vfov=None)
    assert np.all(weight[is_side & interior] == 0.0)
    assert np.all(weight[is_side] < 0.1)  # the edge row, whose normals lean towards the front face
    assert np.all(weight[~is_side] > 0.3)
    # with both sonars at one place both faces are heard
    together = visibility_weights(samples, np.array([0.0, 0.0, 1.0, 1.0]), exponent=2.0, vfov=None)
    assert np.all(together > 0.0)


def test_fls_origin_projects_to_the_fan_apex() -> None:
    theta = np.array([0.23, math.radians(-7.0), 1.0, 1.0])
    x0, y0 = fls_origin(theta)
    psi, dy = theta[1], theta[0]
    assert math.cos(psi) * x0 - math.sin(psi) * y0 == pytest.approx(0.0, abs=1e-12)
    assert math.sin(psi) * x0 + math.cos(psi) * y0 + dy == pytest.approx(0.0, abs=1e-12)
    cosine = incidence_cosine(
        surface_samples(_plane_x(3.0, np.linspace(-1, 1, 21), np.linspace(-0.1, 0.1, 3))), (x0, y0, 0.0)
    )
    assert np.all(cosine > 0.8)


def test_bad_inputs_get_clear_errors() -> None:
    with pytest.raises(CalibrationError, match=r"\(N, 3\)"):
        surface_normals(np.zeros((5, 2)))
    with pytest.raises(CalibrationError, match="neighbours"):
        surface_normals(np.zeros((5, 3)), neighbours=2)
    samples = surface_samples(_plane_x(3.0, np.linspace(-1, 1, 5), np.linspace(-0.1, 0.1, 3)))
    with pytest.raises(CalibrationError, match="exponent"):
        visibility_weights(samples, np.zeros(4), exponent=-1.0, vfov=None)


def test_the_weighted_raster_is_the_plain_one_where_every_weight_is_one_and_loses_culled_points(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    context = toy_contexts[0].without_coarse()
    theta = toy_truth.as_array()
    losses = context.settings.losses
    flat = dataclasses.replace(
        losses, visibility="all", visibility_exponent=0.0, visibility_beam=False, visibility_area=False
    )
    flat_context = dataclasses.replace(context, settings=dataclasses.replace(context.settings, losses=flat))
    plain = loss_inputs(context, theta)
    weighted = loss_inputs(flat_context, theta)
    # exponent 0, no beam, no area: every point the FLS faces weighs 1, the others 0, so the raster is the plain
    # raster of the points it faces
    samples = surface_samples(np.column_stack([context.x, context.y, context.selection.z]))
    x0, y0 = fls_origin(theta)
    faced = incidence_cosine(samples, (x0, y0, 0.0)) > 0
    u, v, display_range, display_azimuth = project_xy(context.x, context.y, theta, context.fan)
    inside = inside_fan(u, v, display_range, display_azimuth, context.fan)
    expected = rasterize_points(u[inside & faced], v[inside & faced], context.crop, subpixel=True)
    np.testing.assert_array_equal(weighted.raster, expected)
    assert weighted.u.size == np.count_nonzero(inside & faced)
    assert 0.5 * plain.u.size <= weighted.u.size <= plain.u.size
    # the law's weights change the drawn density, and the drawn points are a subset of the plain ones
    lambert = dataclasses.replace(
        context, settings=dataclasses.replace(context.settings, losses=dataclasses.replace(losses, visibility="all"))
    )
    drawn = loss_inputs(lambert, theta)
    assert not np.array_equal(drawn.raster, plain.raster)
    assert set(np.round(drawn.u, 9)) <= set(np.round(u, 9))
    assert np.isfinite(drawn.v).all()


def test_visibility_settings_are_validated() -> None:
    with pytest.raises(CalibrationError, match="visibility must be one of"):
        LossSettings(visibility="on")
    with pytest.raises(CalibrationError, match="visibility_exponent"):
        LossSettings(visibility_exponent=float("nan"))
    with pytest.raises(CalibrationError, match="visibility_neighbours"):
        LossSettings(visibility_neighbours=2)
    with pytest.raises(CalibrationError, match="visibility_gain"):
        LossSettings(visibility_gain=0.0)
    with pytest.raises(CalibrationError, match="visibility_fls_height_m"):
        LossSettings(visibility_fls_height_m=float("inf"))
    assert LossSettings().visibility == "off"


def test_the_floor_mode_weighs_only_frames_whose_floor_was_removed(
    toy_contexts: list[FrameContext], toy_truth: Calibration
) -> None:
    theta = toy_truth.as_array()
    for context in toy_contexts[:2]:
        base = context.without_coarse()
        rasters = {}
        for mode in ("off", "floor", "all"):
            losses = dataclasses.replace(base.settings.losses, visibility=mode)
            changed = dataclasses.replace(base, settings=dataclasses.replace(base.settings, losses=losses))
            rasters[mode] = loss_inputs(changed, theta).raster
        same_as = "all" if context.selection.floor is not None else "off"
        np.testing.assert_array_equal(rasters["floor"], rasters[same_as])
        assert not np.array_equal(rasters["off"], rasters["all"])
