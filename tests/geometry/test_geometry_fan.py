"""FanGeometry: size rules, pixel <-> polar round trips, and the fan mask."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fls3d.geometry import FanGeometry, GeometryError


def test_default_is_an_oculus_m750d_fan_that_fits_its_image() -> None:
    fan = FanGeometry()
    assert fan.shape == (600, 1088)
    assert math.isclose(fan.pixels_per_metre, 100.0)
    # The fan's widest point (range_max at +-65 deg) fits inside the image width.
    u, _ = fan.polar_to_pixel(fan.range_max, [-fan.half_fov, fan.half_fov])
    assert u.min() >= 0
    assert u.max() <= fan.w


@given(
    r=st.floats(0.0, 5.999),
    a=st.floats(-math.radians(65), math.radians(65)),
    height=st.integers(50, 1200),
    range_max=st.floats(1.0, 50.0),
)
def test_polar_pixel_round_trip(r: float, a: float, height: int, range_max: float) -> None:
    fan = FanGeometry(height=height, range_max=range_max)
    r = r / 6.0 * range_max
    u, v = fan.polar_to_pixel(r, a)
    r2, a2 = fan.pixel_to_polar(u, v)
    assert r2 == pytest.approx(r, abs=1e-9 * range_max)
    if r > 1e-6:
        assert a2 == pytest.approx(a, abs=1e-7)


def test_apex_is_bottom_centre_and_starboard_is_right() -> None:
    fan = FanGeometry(height=100)
    u, v = fan.polar_to_pixel(0.0, 0.3)
    assert (float(u), float(v)) == (fan.w / 2, 100.0)
    u_star, _ = fan.polar_to_pixel(3.0, 0.3)
    u_port, _ = fan.polar_to_pixel(3.0, -0.3)
    assert u_star > fan.w / 2 > u_port
    _, v_far = fan.polar_to_pixel(5.0, 0.0)
    assert v_far < 100 / 2  # range grows upwards


def test_fan_mask_area_matches_the_sector_area() -> None:
    fan = FanGeometry(height=400)
    expected = 0.5 * fan.hfov * fan.height**2
    assert fan.fan_mask.sum() == pytest.approx(expected, rel=0.01)
    assert not fan.fan_mask.flags.writeable


def test_contains_pixel_rejects_outside_image_and_outside_aperture() -> None:
    fan = FanGeometry(height=100)
    inside = fan.contains_pixel([fan.w / 2, fan.w / 2, -1.0, 0.5], [50.0, 101.0, 50.0, 99.0])
    assert inside.tolist() == [True, False, False, False]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"height": 1},
        {"range_max": 0.0},
        {"range_max": float("nan")},
        {"hfov": 0.0},
        {"n_beams": 1},
        {"range_min": 7.0},
        {"width": 1},
    ],
)
def test_invalid_fans_are_refused_with_a_named_parameter(kwargs: dict[str, float]) -> None:
    with pytest.raises(GeometryError, match=next(iter(kwargs)).split("_")[0]):
        FanGeometry(**kwargs)  # type: ignore[arg-type]


def test_beam_azimuths_span_the_aperture_symmetrically() -> None:
    fan = FanGeometry(n_beams=512)
    beams = fan.beam_azimuths()
    assert beams.shape == (512,)
    assert np.all(np.diff(beams) > 0)
    assert beams[0] == pytest.approx(-beams[-1])
    assert beams[-1] < fan.half_fov
