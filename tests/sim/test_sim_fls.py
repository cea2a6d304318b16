"""The FLS renderer: fan layout, shadow geometry, beam pattern side lobes, ringing, turbidity and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.geometry import FanGeometry, make_pose
from fls3d.sim import Box, FlsDisplay, FlsSettings, Scene, SimulationError, render_fls, scan_convert

ALTITUDE = 0.6
TILT = math.radians(15.0)
BLOCK = (0.397, 0.194, 0.194)
FAN = FanGeometry()


def _sample(image: np.ndarray, range_m: np.ndarray, azimuth: np.ndarray, fan: FanGeometry = FAN) -> np.ndarray:
    """Grey values of the fan image at displayed ranges and azimuths (nearest pixel)."""
    u, v = fan.polar_to_pixel(range_m, azimuth)
    return image[np.floor(v).astype(int), np.floor(u).astype(int)].astype(np.float64)


def _one_block_scene(range_m: float) -> Scene:
    height = BLOCK[2]
    return Scene(
        floor_z=ALTITUDE,
        floor_reflectivity=0.05,
        boxes=(Box(center=(range_m, 0.0, ALTITUDE - height / 2), size=BLOCK),),
    )


def _floor_scene() -> Scene:
    return Scene(floor_z=ALTITUDE, floor_reflectivity=0.05)


def test_image_is_a_uint8_fan_with_zeros_outside() -> None:
    image = render_fls(_one_block_scene(2.0), make_pose(pitch=-TILT), rng=np.random.default_rng(0))
    assert image.dtype == np.uint8
    assert image.shape == FAN.shape
    assert not image[~FAN.fan_mask].any()
    assert np.count_nonzero(image[FAN.fan_mask]) > 0.9 * FAN.fan_mask.sum()


def test_shadow_length_matches_the_geometry() -> None:
    """A block of height hb at horizontal distance d (far edge) seen from height H hides the floor out to
    d H / (H - hb). In the paper display (horizontal range in the sensor's tilted frame) a point at horizontal
    distance x and depth z below the sensor shows at x cos(tilt) + z sin(tilt); for tilt 0 the shadow is the
    textbook d hb / (H - hb)."""
    centre = 2.2
    scene = _one_block_scene(centre)
    pose = make_pose(pitch=-TILT)
    images = [render_fls(scene, pose, rng=np.random.default_rng(seed)).astype(np.float64) for seed in range(3)]
    mean_image = np.mean(images, axis=0)
    ranges = np.arange(1.0, 5.0, 0.005)
    columns = [_sample(mean_image, ranges, np.full_like(ranges, a)) for a in np.radians(np.linspace(-0.4, 0.4, 9))]
    profile = np.convolve(np.mean(columns, axis=0), np.ones(7) / 7, mode="same")

    height = BLOCK[2]
    far_edge = centre + BLOCK[0] / 2
    shadow_end = far_edge * ALTITUDE / (ALTITUDE - height)
    expected_start = far_edge * math.cos(TILT) + (ALTITUDE - height) * math.sin(TILT)
    expected_end = shadow_end * math.cos(TILT) + ALTITUDE * math.sin(TILT)
    assert expected_end - expected_start == pytest.approx(
        math.cos(TILT) * far_edge * height / (ALTITUDE - height) + height * math.sin(TILT)
    )

    # Edges at half height: between the block's top-face echo and the shadow, between the shadow and the floor.
    top_level = np.median(profile[(ranges > centre - 0.1) & (ranges < expected_start - 0.05)])
    floor_level = np.median(profile[(ranges > expected_end + 0.1) & (ranges < expected_end + 0.6)])
    dark_level = np.median(profile[(ranges > expected_start + 0.1) & (ranges < expected_end - 0.1)])
    assert dark_level < 0.5 * floor_level < 0.2 * top_level
    start = ranges[np.argmax((ranges > centre) & (profile < 0.5 * (top_level + dark_level)))]
    end = ranges[np.argmax((ranges > start + 0.05) & (profile > 0.5 * (floor_level + dark_level)))]
    assert start == pytest.approx(expected_start, abs=0.06)
    assert end == pytest.approx(expected_end, abs=0.08)
    assert end - start == pytest.approx(expected_end - expected_start, rel=0.1)
    # The block itself is bright: its echo saturates the display.
    block_echo = profile[(ranges > centre - 0.3) & (ranges < expected_start)]
    assert block_echo.max() > 200


def test_a_thin_pole_shows_the_sinc_side_lobes() -> None:
    """Beam pattern: first null at beam_width / 0.886 from the target, first side lobe about 1.43 times that."""
    settings = FlsSettings(speckle=0.0, haze=0.0, noise_floor=0.0, particles=0.0, ringing=0.0, display_floor_grey=1.0)
    scene = Scene(floor_z=50.0, boxes=(Box(center=(3.0, 0.0, 0.0), size=(0.02, 0.02, 1.0)),))
    image = render_fls(scene, np.eye(4), settings=settings, rng=np.random.default_rng(0)).astype(np.float64)
    offsets = np.radians(np.arange(0.6, 2.5, 0.02))
    null = settings.beam_width / 0.886
    for side in (-1.0, 1.0):
        profile = _sample(image, np.full_like(offsets, 2.995), side * offsets)
        first_null = offsets[np.argmin(np.where(offsets < 1.4 * null, profile, np.inf))]
        lobe_region = (offsets > first_null) & (offsets < 2.0 * null)
        side_lobe = offsets[lobe_region][np.argmax(profile[lobe_region])]
        assert first_null == pytest.approx(null, abs=math.radians(0.25))
        assert side_lobe == pytest.approx(1.43 * null, abs=math.radians(0.3))
        lobe_grey = profile[offsets == side_lobe][0]
        assert lobe_grey > 1.2 * profile[offsets == first_null][0]
        peak = _sample(image, np.array([2.995]), np.array([0.0]))[0]
        assert peak > 2 * lobe_grey


def test_near_field_ringing_is_brighter_than_the_water_before_the_floor() -> None:
    image = render_fls(_floor_scene(), make_pose(pitch=-TILT), rng=np.random.default_rng(1))
    azimuths = np.radians(np.linspace(-50, 50, 201))
    ringing = np.mean([_sample(image, np.full_like(azimuths, r), azimuths).mean() for r in (0.03, 0.05, 0.07)])
    water = np.mean([_sample(image, np.full_like(azimuths, r), azimuths).mean() for r in (0.5, 0.6, 0.7)])
    floor = np.mean([_sample(image, np.full_like(azimuths, r), azimuths).mean() for r in (1.6, 1.8, 2.0)])
    assert ringing > 2 * water
    assert floor > 2 * water  # the floor appears only where the vertical beam reaches it


def _floor_statistics(turbidity: float) -> tuple[float, float]:
    """Speckle contrast (std / mean) on bare floor and median grey in a block's shadow."""
    image = render_fls(_one_block_scene(2.2), make_pose(pitch=-TILT), turbidity=turbidity, rng=np.random.default_rng(2))
    v, u = np.mgrid[0 : FAN.height, 0 : FAN.w]
    range_m, azimuth = FAN.pixel_to_polar(u + 0.5, v + 0.5)
    floor = (
        (range_m > 1.6) & (range_m < 2.4) & (np.abs(azimuth) > math.radians(20)) & (np.abs(azimuth) < math.radians(55))
    )
    shadow = (range_m > 2.6) & (range_m < 3.3) & (np.abs(azimuth) < math.radians(1.5))
    values = image[floor].astype(np.float64)
    return float(values.std() / values.mean()), float(np.median(image[shadow]))


def test_turbidity_raises_speckle_and_haze_monotonically() -> None:
    contrasts, shadows = zip(*(_floor_statistics(t) for t in (0.0, 1.0, 3.0)), strict=True)
    assert contrasts[0] < contrasts[1] < contrasts[2]
    assert shadows[0] < shadows[1] < shadows[2]


def test_same_stream_same_image_other_stream_other_image() -> None:
    scene = _one_block_scene(2.0)
    pose = make_pose(pitch=-TILT)
    first = render_fls(scene, pose, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(first, render_fls(scene, pose, rng=np.random.default_rng(5)))
    assert np.mean(first != render_fls(scene, pose, rng=np.random.default_rng(6))) > 0.3


def test_display_scales_stretch_the_image() -> None:
    """With s_r = 1.1 the block's bright echo moves out by 10 %."""
    scene = _one_block_scene(2.0)
    pose = make_pose(pitch=-TILT)
    ranges = np.arange(1.0, 4.0, 0.005)
    zeros = np.zeros_like(ranges)
    plain = _sample(render_fls(scene, pose, rng=np.random.default_rng(0)), ranges, zeros)
    stretched = _sample(
        render_fls(scene, pose, display=FlsDisplay(range_scale=1.1), rng=np.random.default_rng(0)), ranges, zeros
    )
    assert ranges[np.argmax(stretched)] == pytest.approx(1.1 * ranges[np.argmax(plain)], abs=0.03)


def test_bad_inputs_are_rejected() -> None:
    scene = _floor_scene()
    with pytest.raises(SimulationError, match="4 x 4"):
        render_fls(scene, np.eye(3), rng=np.random.default_rng(0))
    with pytest.raises(SimulationError, match="turbidity"):
        render_fls(scene, np.eye(4), turbidity=-1.0, rng=np.random.default_rng(0))
    with pytest.raises(SimulationError, match="polar image"):
        scan_convert(np.zeros((10, 7), dtype=np.uint8), FAN)
    with pytest.raises(SimulationError, match="Generator"):
        render_fls(scene, np.eye(4), rng=0)  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="FlsSettings"):
        render_fls(scene, np.eye(4), settings={"speckle": 1.0}, rng=np.random.default_rng(0))  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="box size"):
        Box(center=(1.0, 0.0, 0.0), size=(0.4, -0.2, 0.2))
