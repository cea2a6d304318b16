"""The wall path: the coarse stage's range-profile term on a wall whose echo fills the fan beyond its face, and the
interval along the wall's valley."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.calib import CalibrationSettings, build_frame_context, cheap_score
from fls3d.calib.coarse import edge_profile, front_points
from fls3d.calib.context import shows_structure
from fls3d.calib.pipeline import _joint_interval, _valley_interval
from fls3d.geometry import Calibration, FanGeometry, project_points

FAN = FanGeometry(height=240, n_beams=256)
THETA = Calibration(dy=0.1, psi=math.radians(3.0), s_r=1.02, s_alpha=0.98)


def _wall(rng: np.random.Generator) -> NDArray[np.float32]:
    """A pier wall at a 15 deg slant 3 m ahead, with three fenders (half cylinders of 0.2 m), FRD metres."""
    y = rng.uniform(-3.5, 3.5, 5000)
    x = 3.0 + math.tan(math.radians(15.0)) * y
    parts = [np.column_stack([x, y])]
    for along in (-1.3, 0.2, 1.9):
        angle = rng.uniform(math.pi / 2, 3 * math.pi / 2, 400)
        centre = np.array([3.0 + math.tan(math.radians(15.0)) * along, along])
        parts.append(centre + 0.2 * np.column_stack([np.cos(angle), np.sin(angle)]))
    xy = np.vstack(parts)
    z = rng.uniform(-0.3, 0.3, xy.shape[0])
    return np.column_stack([xy + rng.normal(0, 0.005, xy.shape), z]).astype(np.float32)


def _image(points: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.uint8]:
    """Speckle, and from the face (the nearest projected point of each beam) to the fan's edge the wall's echo
    at 2x the background: the parts above and below the horizontal plane lie at longer range."""
    projection = project_points(points, THETA, FAN)
    face = np.full(FAN.n_beams, np.inf)
    beam = np.clip(((projection.azimuth + FAN.half_fov) / FAN.hfov * FAN.n_beams).astype(int), 0, FAN.n_beams - 1)
    np.minimum.at(face, beam[projection.inside], projection.range_m[projection.inside])
    rows, cols = np.mgrid[0 : FAN.height, 0 : FAN.w]
    r, a = FAN.pixel_to_polar(cols + 0.5, rows + 0.5)
    pixel_beam = np.clip(((a + FAN.half_fov) / FAN.hfov * FAN.n_beams).astype(int), 0, FAN.n_beams - 1)
    behind = r >= face[pixel_beam]
    speckle = cv2.GaussianBlur(rng.gamma(9.0, 1 / 9.0, FAN.shape).astype(np.float32), (0, 0), 0.7)
    image = np.clip(60.0 * speckle * np.where(behind, 2.0, 1.0), 1, 250).astype(np.uint8)
    image[~FAN.fan_mask] = 0
    return image


def test_the_range_profile_holds_the_cloud_to_the_face_where_the_mask_lets_it_sink_into_the_echo() -> None:
    rng = np.random.default_rng(4)
    settings = CalibrationSettings()
    contexts = []
    for _ in range(2):
        points = _wall(rng)
        contexts.append(build_frame_context(_image(points, rng), points, FAN, settings, coarse=True))
    truth = THETA.as_array()
    # Pushed 6 % into the wall's echo: every point still lands in the mask.
    slid = truth + np.array([0.0, 0.0, 0.06, 0.0])
    thetas = np.stack([truth, slid])
    coarse = settings.coarse

    def score(edge_weight: float) -> NDArray[np.float64]:
        return cheap_score(
            contexts,
            thetas,
            n_points=coarse.n_points,
            truncation_m=coarse.truncation_m,
            targets=False,
            edge_weight=edge_weight,
            edge_points=coarse.edge_points,
        )

    mask_only = score(0.0)
    with_edge = score(1.0)
    edge = with_edge - mask_only
    assert mask_only[1] <= mask_only[0] + 0.05  # the mask distance barely tells them apart
    assert edge[0] < 0.5 * edge[1]
    assert with_edge[0] < with_edge[1]
    # The leading edge the term compares with is the face's range in every bin the wall reaches.
    maps = contexts[0].coarse
    assert maps is not None
    profile = edge_profile(maps, FAN)
    assert np.isfinite(profile).sum() > 60


def _strays(rng: np.random.Generator, runs: int) -> NDArray[np.float32]:
    """Spurious returns in front of the wall, as the realistic 3D-15 gives them: short runs (2-6 points) of
    neighbouring beams sharing one range, 0.3-2.5 m out."""
    parts = []
    for _ in range(runs):
        rng_m = rng.uniform(0.3, 2.5)
        azimuth = rng.uniform(-0.7, 0.7) + 0.012 * np.arange(rng.integers(2, 7))
        parts.append(np.column_stack([rng_m * np.cos(azimuth), rng_m * np.sin(azimuth), np.zeros(azimuth.size)]))
    return np.vstack(parts).astype(np.float32)


def test_front_points_drop_the_isolated_returns_and_keep_the_surface() -> None:
    rng = np.random.default_rng(7)
    wall = _wall(rng)
    strays = _strays(rng, 60)
    points = np.vstack([wall, strays])
    context = build_frame_context(_image(wall, rng), points, FAN, CalibrationSettings(), coarse=True)
    keep = front_points(context)
    near = np.hypot(context.x, context.y) < 2.6  # the strays; the wall starts at 2.1 m (its port end)
    surface = ~near
    assert keep[surface].mean() > 0.97
    assert keep[near & (np.hypot(context.x, context.y) < 2.0)].mean() < 0.1
    assert front_points(context) is keep  # computed once per context


def test_the_range_profile_ignores_strays_in_front_of_the_wall() -> None:
    """A third of the 1-degree bins had a stray as the cloud's nearest point on the realistic wall; with them
    the term preferred a theta 0.7 m along the wall. Here a slide of 0.3 m (s_r taking up the slant) must still
    cost more than the truth."""
    rng = np.random.default_rng(11)
    settings = CalibrationSettings()
    contexts = []
    for _ in range(2):
        wall = _wall(rng)
        points = np.vstack([wall, _strays(rng, 50)])
        contexts.append(build_frame_context(_image(wall, rng), points, FAN, settings, coarse=True))
    truth = THETA.as_array()
    thetas = np.stack([truth, truth + np.array([0.3, 0.0, -0.025, 0.0])])
    coarse = settings.coarse
    base = {"n_points": coarse.n_points, "truncation_m": coarse.truncation_m, "targets": False}
    edge = cheap_score(contexts, thetas, **base, edge_weight=1.0, edge_points=coarse.edge_points) - cheap_score(
        contexts, thetas, **base
    )
    assert edge[0] < edge[1] - 0.1


def test_the_valley_interval_reaches_as_far_beyond_the_estimate_as_the_median_lies_before_it() -> None:
    median_interval = np.array([[0.06, 0.08], [0.0, 0.01], [0.99, 1.01], [0.98, 1.02]])
    shift = np.array([-0.05, 0.004, 0.0, -0.01])  # the joint estimate moved from the median by this
    joint = _joint_interval(median_interval, shift)
    valley = _valley_interval(joint, shift)
    estimate = median_interval.mean(axis=1) + shift
    # centred on the estimate, half-width the median's half-width plus the disagreement
    half = 0.5 * (median_interval[:, 1] - median_interval[:, 0]) + np.abs(shift)
    np.testing.assert_allclose(valley[:, 0], estimate - half, atol=1e-12)
    np.testing.assert_allclose(valley[:, 1], estimate + half, atol=1e-12)
    assert np.all(valley[:, 0] <= joint[:, 0])
    assert np.all(valley[:, 1] >= joint[:, 1])


def test_a_wall_without_floor_takes_the_structure_path_and_a_floor_does_not() -> None:
    rng = np.random.default_rng(3)
    wall = _wall(rng)
    settings = CalibrationSettings()
    assert shows_structure(build_frame_context(_image(wall, rng), wall, FAN, settings))
    floor = np.column_stack([rng.uniform(0.5, 5.0, 6000), rng.uniform(-3.0, 3.0, 6000), np.full(6000, 1.2)])
    on_floor = np.vstack([wall, floor.astype(np.float32)])
    assert not shows_structure(build_frame_context(_image(wall, rng), on_floor, FAN, settings))
