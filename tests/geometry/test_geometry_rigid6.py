"""The full model (rigid6) against brute-force ray geometry, the paper's special case and the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fls3d.geometry import (
    Calibration,
    FanGeometry,
    GeometryError,
    MountPose,
    Rigid6,
    calibration_from_rigid6,
    fit_theta,
    project_points,
    rigid6_from_calibration,
    rigid6_from_theta,
    theta_in_plane,
)

FAN = FanGeometry(height=400, range_max=6.0)

poses = st.builds(
    MountPose,
    x=st.floats(-0.5, 0.5),
    y=st.floats(-0.5, 0.5),
    z=st.floats(-0.4, 0.4),
    roll=st.floats(-0.2, 0.2),
    pitch=st.floats(-0.5, 0.5),
    yaw=st.floats(-0.3, 0.3),
)
models = st.builds(Rigid6, pose=poses, s_r=st.floats(0.9, 1.1), s_alpha=st.floats(0.9, 1.1))


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``vector`` about the unit ``axis``."""
    return (
        vector * math.cos(angle)
        + np.cross(axis, vector) * math.sin(angle)
        + axis * np.dot(axis, vector) * (1 - math.cos(angle))
    )


def _fls_axes(pose: MountPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The FLS forward, starboard and down axes in the 3D-sonar frame, built by turning the basis vectors about
    their own current axes: yaw about z, then pitch about the new y, then roll about the newest x."""
    forward, starboard, down = np.eye(3)
    forward, starboard = _rotate(forward, down, pose.yaw), _rotate(starboard, down, pose.yaw)
    forward, down = _rotate(forward, starboard, pose.pitch), _rotate(down, starboard, pose.pitch)
    starboard, down = _rotate(starboard, forward, pose.roll), _rotate(down, forward, pose.roll)
    return forward, starboard, down


def _brute_force(model: Rigid6, point: np.ndarray) -> tuple[float, float, float, float, float]:
    """Pixel, slant range and elevation of one point by dot products with the FLS axes."""
    forward, starboard, down = _fls_axes(model.pose)
    ray = point - np.array([model.pose.x, model.pose.y, model.pose.z])
    slant = float(np.linalg.norm(ray))
    azimuth = math.atan2(float(ray @ starboard), float(ray @ forward))
    elevation = math.asin(float(ray @ down) / slant)
    u, v = FAN.polar_to_pixel(model.s_r * slant, model.s_alpha * azimuth)
    return float(u), float(v), model.s_r * slant, azimuth, elevation


@given(
    model=models,
    point=st.tuples(st.floats(0.5, 5.0), st.floats(-3.0, 3.0), st.floats(-1.5, 1.5)),
)
def test_projection_matches_brute_force_rays(model: Rigid6, point: tuple[float, float, float]) -> None:
    p = np.array(point)
    u, v, slant, azimuth, elevation = _brute_force(model, p)
    projection = model.project(p[None, :], FAN)
    assert projection.u[0] == pytest.approx(u, abs=1e-6)
    assert projection.v[0] == pytest.approx(v, abs=1e-6)
    assert projection.range_m[0] == pytest.approx(slant, abs=1e-9)
    assert projection.elevation is not None
    assert projection.elevation[0] == pytest.approx(elevation, abs=1e-9)
    expected_inside = (
        abs(elevation) <= FAN.vfov / 2
        and slant < FAN.range_max
        and abs(model.s_alpha * azimuth) <= FAN.half_fov
        and 0 <= u < FAN.w
        and 0 <= v < FAN.height
    )
    assert bool(projection.inside[0]) == expected_inside


@given(
    model=models,
    pixel=st.tuples(st.floats(0.1, 0.9), st.floats(-0.8, 0.8)),
    elevation_fraction=st.floats(-0.99, 0.99),
)
def test_rays_of_the_aperture_come_back_to_their_pixel(
    model: Rigid6, pixel: tuple[float, float], elevation_fraction: float
) -> None:
    display_range = pixel[0] * FAN.range_max
    display_azimuth = pixel[1] * FAN.half_fov
    u, v = FAN.polar_to_pixel(display_range, display_azimuth)
    elevation = elevation_fraction * FAN.vfov / 2
    point = model.unproject(u, v, elevation, FAN)
    # The same point by walking along the brute-force ray from the FLS origin.
    forward, starboard, down = _fls_axes(model.pose)
    alpha, r = display_azimuth / model.s_alpha, display_range / model.s_r
    direction = math.cos(elevation) * (math.cos(alpha) * forward + math.sin(alpha) * starboard)
    direction += math.sin(elevation) * down
    walked = np.array([model.pose.x, model.pose.y, model.pose.z]) + r * direction
    np.testing.assert_allclose(point, walked, atol=1e-9)
    projection = model.project(point.reshape(1, 3), FAN)
    assert projection.u[0] == pytest.approx(float(u), abs=1e-6)
    assert projection.v[0] == pytest.approx(float(v), abs=1e-6)
    assert bool(projection.inside[0]) == bool(FAN.contains_pixel(u, v))


@given(model=models, sign=st.sampled_from([-1.0, 1.0]), excess=st.floats(0.01, 0.5))
def test_points_outside_the_vertical_aperture_are_not_imaged(model: Rigid6, sign: float, excess: float) -> None:
    u, v = FAN.polar_to_pixel(3.0, 0.2)
    point = model.unproject(u, v, sign * (FAN.vfov / 2 + excess), FAN)
    projection = model.project(point.reshape(1, 3), FAN)
    assert not projection.inside[0]
    assert projection.u[0] == pytest.approx(float(u), abs=1e-6)  # drawn there if the aperture were wider


def test_positive_pitch_raises_the_nose_and_positive_yaw_turns_to_starboard() -> None:
    up = Rigid6(pose=MountPose(pitch=0.2))
    ahead = np.array([[3.0, 0.0, 0.0]])
    assert up.project(ahead, FAN).elevation[0] == pytest.approx(0.2)  # type: ignore[index]  # level point looks down
    right = Rigid6(pose=MountPose(yaw=0.1))
    assert right.project(ahead, FAN).azimuth[0] == pytest.approx(-0.1)


@given(
    dy=st.floats(-0.4, 0.4),
    psi=st.floats(-0.3, 0.3),
    s_r=st.floats(0.9, 1.1),
    s_alpha=st.floats(0.9, 1.1),
)
def test_the_paper_model_is_the_special_case_in_the_plane(dy: float, psi: float, s_r: float, s_alpha: float) -> None:
    theta = Calibration(dy, psi, s_r, s_alpha)
    model = rigid6_from_theta(theta)
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0.5, 5.0, 50), rng.uniform(-3.0, 3.0, 50), np.zeros(50)])
    paper = project_points(points, theta, FAN)
    full = model.project(points, FAN)
    np.testing.assert_allclose(full.u, paper.u, atol=1e-9)
    np.testing.assert_allclose(full.v, paper.v, atol=1e-9)
    np.testing.assert_array_equal(full.inside, paper.inside)
    back = theta_in_plane(model)
    np.testing.assert_allclose(back.as_array(), theta.as_array(), atol=1e-12)


@given(theta_dy=st.floats(-0.4, 0.4), theta_psi=st.floats(-0.3, 0.3), mount=poses)
def test_a_full_pose_from_theta_and_a_mount_keeps_both(theta_dy: float, theta_psi: float, mount: MountPose) -> None:
    theta = Calibration(theta_dy, theta_psi, 1.02, 0.98)
    model = rigid6_from_theta(theta, mount)
    kept = (model.pose.x, model.pose.z, model.pose.roll, model.pose.pitch)
    assert kept == (mount.x, mount.z, mount.roll, mount.pitch)
    assert model.pose.yaw == pytest.approx(-theta_psi)
    np.testing.assert_allclose(theta_in_plane(model).as_array(), theta.as_array(), atol=1e-12)


def _scene_points() -> np.ndarray:
    rng = np.random.default_rng(3)
    n = 400
    return np.column_stack([rng.uniform(1.5, 4.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(0.4, 0.8, n)])


def test_best_theta_fit_is_exact_for_the_special_case_and_bounded_otherwise() -> None:
    theta = Calibration(0.25, math.radians(4.0), 1.0, 1.0)
    flat = _scene_points()
    flat[:, 2] = 0.0
    fitted, residual = fit_theta(rigid6_from_theta(theta), flat, FAN, initial=Calibration())
    np.testing.assert_allclose(fitted.as_array(), theta.as_array(), atol=1e-6)
    assert residual.max() < 1e-4
    # A mount 15 cm lower and pitched 5 degrees: the best theta leaves pixel-level residuals, which the
    # in-plane part alone exceeds.
    mount = MountPose(x=0.05, z=0.15, pitch=math.radians(5.0))
    model = rigid6_from_theta(theta, mount)
    points = _scene_points()
    fitted, residual = fit_theta(model, points, FAN)
    inside = model.project(points, FAN).inside
    plain = project_points(points[inside], theta_in_plane(model), FAN)
    truth = model.project(points[inside], FAN)
    plain_error = np.hypot(plain.u - truth.u, plain.v - truth.v)
    assert 0.05 < residual.mean() < plain_error.mean()


def test_calibration_carries_the_model_name() -> None:
    model = Rigid6(pose=MountPose(x=0.05, y=-0.25, z=0.1, pitch=0.05, yaw=-0.07), s_r=1.01, s_alpha=0.99)
    calibration = calibration_from_rigid6(model)
    assert calibration.model == "rigid6"
    assert rigid6_from_calibration(calibration) == model
    points = _scene_points()
    np.testing.assert_array_equal(calibration.project(points, FAN).u, model.project(points, FAN).u)
    assert Calibration().model == "paper"
    with pytest.raises(GeometryError, match="rigid6"):
        Calibration(model="rigid6")
    with pytest.raises(GeometryError, match="model"):
        Calibration(model="pinhole")


@given(pose=poses)
def test_mount_pose_matrix_round_trips(pose: MountPose) -> None:
    back = MountPose.from_matrix(pose.matrix())
    np.testing.assert_allclose(back.as_array(), pose.as_array(), atol=1e-12)
    again = MountPose.from_sonar3d_to_fls(pose.sonar3d_to_fls())
    np.testing.assert_allclose(again.as_array(), pose.as_array(), atol=1e-12)
    assert MountPose.from_dict(pose.to_dict()) == pose


def test_bad_mounts_are_refused_with_the_component_named() -> None:
    with pytest.raises(GeometryError, match="pitch"):
        MountPose(pitch=2.0)
    with pytest.raises(GeometryError, match="z"):
        MountPose(z=float("nan"))
    with pytest.raises(GeometryError, match="lacks yaw"):
        MountPose.from_dict({"x": 0, "y": 0, "z": 0, "roll": 0, "pitch": 0})
    with pytest.raises(GeometryError, match="s_r"):
        Rigid6(s_r=0.0)
