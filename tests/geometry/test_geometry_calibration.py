"""The paper's theta model: identity, mirror symmetry, scale changes, inverse, TOML table."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fls3d.geometry import Calibration, FanGeometry, GeometryError, project_points

FAN = FanGeometry(height=600)
thetas = st.builds(
    Calibration,
    dy=st.floats(-0.6, 0.6),
    psi=st.floats(-0.3, 0.3),
    s_r=st.floats(0.85, 1.15),
    s_alpha=st.floats(0.85, 1.15),
)
clouds = arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)), elements=st.floats(-5.0, 5.0))


def test_identity_projects_with_plain_polar_geometry() -> None:
    points = np.array([[2.0, 0.0, 0.4], [3.0, 1.0, -0.2], [1.0, -1.0, 0.0]])
    projection = Calibration.identity().project(points, FAN)
    r = np.hypot(points[:, 0], points[:, 1])
    a = np.arctan2(points[:, 1], points[:, 0])
    np.testing.assert_allclose(projection.u, FAN.w / 2 + 100.0 * r * np.sin(a))
    np.testing.assert_allclose(projection.v, 600 - 100.0 * r * np.cos(a))
    assert projection.inside.all()


def test_formula_matches_architecture_for_a_known_point() -> None:
    theta = Calibration(dy=-0.2645, psi=-0.0004, s_r=1.0294, s_alpha=1.0304)
    x, y = 2.0, 0.5
    x_f = math.cos(theta.psi) * x - math.sin(theta.psi) * y
    y_f = math.sin(theta.psi) * x + math.cos(theta.psi) * y + theta.dy
    r_px = 600 * theta.s_r * math.hypot(x_f, y_f) / 6.0
    alpha = math.atan2(y_f, x_f)
    projection = theta.project([[x, y, 9.0]], FAN)
    assert projection.u[0] == pytest.approx(FAN.w / 2 + r_px * math.sin(theta.s_alpha * alpha))
    assert projection.v[0] == pytest.approx(600 - r_px * math.cos(theta.s_alpha * alpha))


@given(cloud=clouds)
def test_z_is_ignored(cloud: np.ndarray) -> None:
    shifted = cloud.copy()
    shifted[:, 2] += 3.0
    theta = Calibration(0.1, 0.05, 1.02, 0.98)
    np.testing.assert_array_equal(theta.project(cloud, FAN).uv, theta.project(shifted, FAN).uv)


@given(cloud=clouds, s_r=st.floats(0.85, 1.15), s_alpha=st.floats(0.85, 1.15))
def test_mirroring_y_mirrors_u_about_the_centre(cloud: np.ndarray, s_r: float, s_alpha: float) -> None:
    theta = Calibration(0.0, 0.0, s_r, s_alpha)
    mirrored = cloud * np.array([1.0, -1.0, 1.0])
    a = theta.project(cloud, FAN)
    b = theta.project(mirrored, FAN)
    finite = np.abs(cloud[:, 1]) > 1e-9  # atan2 at exactly +-pi is not mirrored
    np.testing.assert_allclose((a.u - FAN.w / 2)[finite], -(b.u - FAN.w / 2)[finite], atol=1e-9)
    np.testing.assert_allclose(a.v[finite], b.v[finite], atol=1e-9)


@given(cloud=clouds, s_r=st.floats(0.5, 2.0))
def test_range_scale_scales_the_pixel_radius_only(cloud: np.ndarray, s_r: float) -> None:
    base = Calibration.identity().project(cloud, FAN)
    scaled = Calibration(s_r=s_r).project(cloud, FAN)
    centre = np.array([FAN.w / 2, FAN.height])
    np.testing.assert_allclose(scaled.uv - centre, s_r * (base.uv - centre), atol=1e-9)
    np.testing.assert_allclose(scaled.range_m, s_r * base.range_m)


@given(cloud=clouds, s_alpha=st.floats(0.5, 1.5))
def test_azimuth_scale_scales_the_displayed_azimuth_only(cloud: np.ndarray, s_alpha: float) -> None:
    base = Calibration.identity().project(cloud, FAN)
    scaled = Calibration(s_alpha=s_alpha).project(cloud, FAN)
    np.testing.assert_allclose(scaled.azimuth, s_alpha * base.azimuth)
    np.testing.assert_allclose(scaled.range_m, base.range_m)


@settings(max_examples=200)
@given(theta=thetas, cloud=clouds)
def test_unproject_inverts_project(theta: Calibration, cloud: np.ndarray) -> None:
    projection = theta.project(cloud, FAN)
    keep = projection.inside & (projection.range_m > 1e-3)
    x, y = theta.unproject(projection.u[keep], projection.v[keep], FAN)
    np.testing.assert_allclose(x, cloud[keep, 0], atol=1e-7)
    np.testing.assert_allclose(y, cloud[keep, 1], atol=1e-7)


def test_inside_marks_fan_aperture_and_range_crop() -> None:
    points = np.array([[2.0, 0.0, 0], [7.0, 0.0, 0], [0.1, 2.0, 0], [-1.0, 0.0, 0], [1.0, 0.0, 0]])
    inside = Calibration.identity().project(points, FAN, range_crop=(1.5, 5.0)).inside
    assert inside.tolist() == [True, False, False, False, False]


def test_non_finite_points_are_never_inside() -> None:
    points = np.array([[np.nan, 0.0, 0.0], [2.0, np.inf, 0.0], [2.0, 0.0, 0.0]])
    assert Calibration.identity().project(points, FAN).inside.tolist() == [False, False, True]


@given(theta=thetas)
def test_toml_round_trip_is_exact(theta: Calibration) -> None:
    assert Calibration.from_toml(theta.to_toml()) == theta


def test_toml_uses_the_authors_table_and_keys() -> None:
    text = Calibration(-0.2645, -0.0004, 1.0294, 1.0304).to_toml()
    assert text.splitlines() == [
        "[calibration_params]",
        "dy = -0.2645",
        "psi = -0.0004",
        "radius_scale = 1.0294",
        "az_scale = 1.0304",
    ]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[calibration_params]\ndy = 0.1\npsi = 0.0\nradius_scale = 1.0\n", "lacks az_scale"),
        ("[calibration_params]\ndy = nan\npsi = 0.0\nradius_scale = 1.0\naz_scale = 1.0\n", "dy must be a finite"),
        ("[other]\ndy = 0.1\n", r"no \[calibration_params\]"),
        ("[calibration_params\n", "not valid TOML"),
        ("[calibration_params]\ndy = 0\npsi = 0\nradius_scale = -1.0\naz_scale = 1.0\n", "positive"),
    ],
)
def test_bad_toml_is_refused_with_the_source_named(text: str, message: str) -> None:
    with pytest.raises(GeometryError, match=message) as caught:
        Calibration.from_toml(text, source="calib.toml")
    assert "calib.toml" in str(caught.value)


def test_bad_points_give_a_precise_error() -> None:
    with pytest.raises(GeometryError, match=r"points must be an \(N, 2\+\) array"):
        project_points(np.zeros(5), Calibration(), FAN)
    with pytest.raises(GeometryError, match="theta must hold 4 values"):
        project_points(np.zeros((2, 3)), [0.0, 1.0], FAN)
