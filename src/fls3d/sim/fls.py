"""The FLS renderer: rays over each beam's vertical aperture -> echoes in a polar (range bin, beam) image ->
coherent beam forming (side lobes and speckle) -> display compression -> scan conversion to the fan image.

Image formation, per ping (``docs/design/sim.md`` has the derivation and the measured look):

1. Each beam casts ``elevation_rays`` rays (stratified and jittered per ping) from the FLS origin, spanning
   ``elevation_span * vfov``; the vertical beam pattern weighs them ``w = exp(-ln 2 (2 e / vfov)^2)``.
2. A ray that meets a surface carries ``E = reflectivity * cos(incidence)^k * w * d_elevation * r^g`` (Lambert-like
   backscatter over the footprint, ``r^g`` the residue of the time-varied gain) and spreads it uniformly over
   the display-range interval its footprint covers (between the midpoints to its neighbours on the same
   surface). A floor at grazing incidence therefore spreads thin and a face that looks at the sonar piles its
   echo into a few bins; shadows are simply the floor that no ray reaches.
3. Water-column particles, haze (turbidity) and receiver noise (growing with range) are added.
4. The echoes get random phases, and are convolved along the beams with the horizontal beam pattern (a sinc in
   amplitude with scaled side lobes) and along range with the pulse: ``|.|^2`` gives Rayleigh speckle whose
   mean is the sinc^2 side-lobe pattern. A speckle exponent (turbidity) sharpens or softens it.
5. Near-field ringing bands are added, the intensity is compressed to grey ``floor_grey * (I / I_floor)^gamma``
   and scan-converted with ``cv2.remap`` (map cached per fan).
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import FanGeometry
from fls3d.sim._checks import as_pose, check_render_inputs
from fls3d.sim._linalg import rows_dot
from fls3d.sim.config import FlsSettings
from fls3d.sim.errors import SimulationError
from fls3d.sim.raycast import RayHits, cast_rays
from fls3d.sim.rig import FlsDisplay
from fls3d.sim.scene import Scene

__all__ = ["FlsDisplay", "fls_ray_directions", "render_fls", "scan_convert", "speckle_exponent"]

_LN2 = math.log(2.0)
_NULLS_KEPT = 4  # side lobes kept on each side of the main lobe
_RINGING_PERIOD_M = 0.035


def speckle_exponent(settings: FlsSettings, turbidity: float) -> float:
    """Speckle exponent ``m`` at a turbidity: ``speckle * sqrt(0.5 + 0.5 turbidity)`` (1 = Rayleigh speckle)."""
    return settings.speckle * math.sqrt(0.5 + 0.5 * turbidity)


def fls_ray_directions(
    fan: FanGeometry, display: FlsDisplay, settings: FlsSettings, rng: np.random.Generator | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """Ray directions of one ping in the FLS frame.

    Args:
        fan: the fan (beams, apertures).
        display: the display model (its azimuth scale turns display azimuths into physical ones).
        settings: ray counts and the elevation span.
        rng: jitters each ray within its elevation stratum; ``None`` puts rays at the strata centres.

    Returns:
        ``(directions (M, E, 3), elevations (M, E), beam (M,))``: ``M = n_beams * rays_per_beam`` ray columns
        with ``E`` rays each, ordered by elevation (positive down, radians); ``beam`` is each column's beam.
    """
    per_beam = settings.rays_per_beam
    step = fan.hfov / fan.n_beams
    offsets = (np.arange(per_beam) + 0.5) / per_beam * step - step / 2
    display_azimuth = (fan.beam_azimuths()[:, None] + offsets[None, :]).reshape(-1)
    azimuth = display_azimuth / display.azimuth_scale
    beam = np.repeat(np.arange(fan.n_beams, dtype=np.intp), per_beam)
    span = settings.elevation_span * fan.vfov
    n_elev = settings.elevation_rays
    jitter = rng.random((azimuth.size, n_elev)) if rng is not None else np.full((azimuth.size, n_elev), 0.5)
    elevation = -span / 2 + (np.arange(n_elev)[None, :] + jitter) * (span / n_elev)
    cos_e = np.cos(elevation)
    directions = np.stack(
        [cos_e * np.cos(azimuth)[:, None], cos_e * np.sin(azimuth)[:, None], np.sin(elevation)], axis=-1
    )
    return directions, elevation, beam


def render_fls(
    scene: Scene,
    fls_pose: NDArray[np.float64],
    *,
    fan: FanGeometry | None = None,
    display: FlsDisplay | None = None,
    settings: FlsSettings | None = None,
    turbidity: float = 1.0,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    """Render one FLS ping.

    Args:
        scene: the world.
        fls_pose: ``T_world_fls`` (4 x 4): the FLS frame (FRD, x along the boresight) in the world.
        fan: image geometry (default: Oculus M750d, 600 px high, 6 m).
        display: how echoes are placed on the fan (default: the paper's model with unit scales).
        settings: image formation settings.
        turbidity: 0 = clear water, 1 = default, 3+ = very turbid.
        rng: the random stream of this ping.

    Returns:
        ``(fan.height, fan.w)`` uint8 fan image: apex at the bottom centre, starboard to the right, zeros
        outside the fan.
    """
    fan = fan or FanGeometry()
    display = display or FlsDisplay()
    settings = settings or FlsSettings()
    pose = as_pose(fls_pose)
    check_render_inputs(scene, turbidity, rng, (fan, FanGeometry), (display, FlsDisplay), (settings, FlsSettings))
    n_bins = fan.height
    bin_m = fan.range_max / n_bins
    origin = pose[:3, 3]
    rotation = pose[:3, :3]

    directions, elevation, beam = fls_ray_directions(fan, display, settings, rng)
    n_cols, n_elev, _ = directions.shape
    world_dirs = rows_dot(directions.reshape(-1, 3), rotation)
    hits = cast_rays(scene, origin, world_dirs)
    reference = _floor_reference(scene, pose, settings, bin_m)

    power = _surface_echoes(scene, origin, world_dirs, hits, elevation, beam, fan, display, settings, n_cols, n_elev)
    power += _water_column(scene, origin, rotation, fan, display, settings, turbidity, reference, rng)
    range_axis: NDArray[np.float64] = (np.arange(n_bins, dtype=np.float64) + 0.5) * bin_m
    background = settings.haze * turbidity + settings.noise_floor * (range_axis / fan.range_max) ** 2
    power += (reference * background)[:, None]

    intensity = _beamform(power, fan, settings, bin_m, speckle_exponent(settings, turbidity), rng)
    saturation = reference * (255.0 / settings.display_floor_grey) ** (1.0 / settings.display_gamma)
    intensity += _ringing(range_axis, fan.n_beams, settings, rng) * saturation
    grey = settings.display_floor_grey * np.power(np.maximum(intensity / reference, 0.0), settings.display_gamma)
    polar = np.clip(grey, 0.0, 255.0).astype(np.uint8)
    return scan_convert(polar, fan)


def _floor_reference(scene: Scene, pose: NDArray[np.float64], settings: FlsSettings, bin_m: float) -> float:
    """Mean echo per range bin of the bare floor where the boresight meets it (the display's gain point)."""
    height = max(scene.floor_z - pose[2, 3], 0.05)
    sin_dep = float(np.clip(pose[2, 0], math.sin(math.radians(3.0)), 1.0))
    distance = height / sin_dep
    # Footprint spread: E / (r d_elevation tan(incidence)) per metre, with cos(incidence) = sin(depression).
    cos_inc = sin_dep
    tan_inc = math.sqrt(max(1.0 - cos_inc**2, 1e-6)) / cos_inc
    echo = scene.floor_reflectivity * cos_inc**settings.incidence_exponent * distance**settings.range_gain_exponent
    spread: float = float(echo) / (distance * tan_inc) * bin_m
    return max(spread, 1e-12)


def _surface_echoes(
    scene: Scene,
    origin: NDArray[np.float64],
    world_dirs: NDArray[np.float64],
    hits: RayHits,
    elevation: NDArray[np.float64],
    beam: NDArray[np.intp],
    fan: FanGeometry,
    display: FlsDisplay,
    settings: FlsSettings,
    n_cols: int,
    n_elev: int,
    *,
    body_gain: NDArray[np.float64] | None = None,
    bodies: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """Splat every ray's echo over the display-range interval of its footprint: ``(n_bins, n_beams)`` power.

    ``body_gain`` ``(1 + n_bodies,)`` scales each body's echo and ``bodies`` ``(1 + n_bodies,)`` keeps only the
    echoes of the bodies marked True (both indexed by body number, the floor at 0; ``None``: all, unscaled)."""
    n_bins = fan.height
    bin_m = fan.range_max / n_bins
    d_elev = settings.elevation_span * fan.vfov / n_elev
    surface = hits.surface.reshape(n_cols, n_elev)
    distance = hits.distance.reshape(n_cols, n_elev)
    hit = surface >= 0
    slant = np.where(hit, distance, 0.0)
    horizontal = slant if display.slant_range else slant * np.cos(elevation)
    shown = display.range_scale * horizontal  # displayed range, metres

    flat_hit = hits.hit
    cos_inc = np.zeros(flat_hit.size)
    energy = np.zeros(flat_hit.size)
    if np.any(flat_hit):
        points = origin + world_dirs[flat_hit] * hits.distance[flat_hit, None]
        cos_inc[flat_hit] = np.clip(-np.einsum("ij,ij->i", world_dirs[flat_hit], hits.normal[flat_hit]), 0.0, 1.0)
        reflectivity = scene.reflectivity(hits.body[flat_hit], points)
        gain = np.maximum(shown.reshape(-1)[flat_hit], bin_m) ** settings.range_gain_exponent
        energy[flat_hit] = reflectivity * cos_inc[flat_hit] ** settings.incidence_exponent * gain
        if body_gain is not None:
            energy[flat_hit] *= body_gain[hits.body[flat_hit]]
        if bodies is not None:
            energy[flat_hit] *= bodies[hits.body[flat_hit]]
    weight = np.exp(-_LN2 * (2.0 * elevation / fan.vfov) ** 2) * d_elev
    energy = energy.reshape(n_cols, n_elev) * weight / settings.rays_per_beam

    # Footprint interval in displayed range: between the midpoints to the neighbours on the same surface; a
    # ray with one such neighbour mirrors that midpoint, a lone ray uses the local footprint r d_e tan(inc).
    same_prev = np.zeros_like(hit)
    same_prev[:, 1:] = hit[:, 1:] & (surface[:, 1:] == surface[:, :-1])
    same_next = np.zeros_like(hit)
    same_next[:, :-1] = same_prev[:, 1:]
    mid_prev = shown.copy()
    mid_prev[:, 1:] = 0.5 * (shown[:, 1:] + shown[:, :-1])
    mid_next = shown.copy()
    mid_next[:, :-1] = mid_prev[:, 1:]
    mirrored_prev = 2.0 * shown - mid_prev
    mirrored_next = 2.0 * shown - mid_next
    end_a = np.where(same_prev, mid_prev, mirrored_next)
    end_b = np.where(same_next, mid_next, mirrored_prev)
    lone = ~same_prev & ~same_next
    lone_half = _lone_half_width(shown, cos_inc.reshape(n_cols, n_elev), d_elev, bin_m)
    low = np.where(lone, shown - lone_half, np.minimum(np.minimum(end_a, end_b), shown))
    high = np.where(lone, shown + lone_half, np.maximum(np.maximum(end_a, end_b), shown))

    keep = hit & (energy > 0) & (high > 0) & (low < fan.range_max)
    columns = np.broadcast_to(beam[:, None], hit.shape)[keep]
    return _splat(low[keep] / bin_m, high[keep] / bin_m, energy[keep], columns, n_bins, fan.n_beams)


def _lone_half_width(
    shown: NDArray[np.float64], cos_inc: NDArray[np.float64], d_elev: float, bin_m: float
) -> NDArray[np.float64]:
    """Half the footprint's range extent for a ray with no neighbour on its surface: ``r d_e tan(inc) / 2``."""
    tan_inc = np.sqrt(np.maximum(1.0 - cos_inc**2, 0.0)) / np.maximum(cos_inc, 0.02)
    half: NDArray[np.float64] = np.clip(0.5 * shown * d_elev * tan_inc, 0.5 * bin_m, 0.5)
    return half


def _splat(
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    energy: NDArray[np.float64],
    beam: NDArray[np.intp],
    n_bins: int,
    n_beams: int,
) -> NDArray[np.float64]:
    """Spread each energy uniformly over ``[low, high)`` (in bins, fractional) of its beam's column."""
    # A face square to the beam has a (near) zero-width interval: give it a tiny width so that no energy is lost.
    centre = 0.5 * (low + high)
    width = np.maximum(high - low, 1e-3)
    low = centre - 0.5 * width
    high = centre + 0.5 * width
    density = energy / width
    lo = np.clip(low, 0.0, n_bins)
    hi = np.clip(high, 0.0, n_bins)
    lo_bin = np.minimum(np.floor(lo).astype(np.intp), n_bins - 1)
    hi_bin = np.floor(hi).astype(np.intp)
    one_bin = lo_bin >= hi_bin
    size = (n_bins + 1) * n_beams
    # Partial first and last bins are added directly, the full bins between them through a running sum.
    direct = np.bincount(
        lo_bin * n_beams + beam,
        weights=np.where(one_bin, density * (hi - lo), density * (lo_bin + 1 - lo)),
        minlength=size,
    )
    direct += np.bincount(
        hi_bin * n_beams + beam, weights=np.where(one_bin, 0.0, density * (hi - hi_bin)), minlength=size
    )
    span = ~one_bin
    steps = np.bincount((lo_bin[span] + 1) * n_beams + beam[span], weights=density[span], minlength=size)
    steps -= np.bincount(hi_bin[span] * n_beams + beam[span], weights=density[span], minlength=size)
    power = np.cumsum(steps.reshape(n_bins + 1, n_beams), axis=0) + direct.reshape(n_bins + 1, n_beams)
    result: NDArray[np.float64] = power[:n_bins].astype(np.float64, copy=False)
    return result


def _water_column(
    scene: Scene,
    origin: NDArray[np.float64],
    rotation: NDArray[np.float64],
    fan: FanGeometry,
    display: FlsDisplay,
    settings: FlsSettings,
    turbidity: float,
    reference: float,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Particles (fish, debris) in front of the first surface: point echoes in ``(n_bins, n_beams)``."""
    n_bins = fan.height
    power = np.zeros((n_bins, fan.n_beams))
    count = int(rng.poisson(settings.particles * turbidity))
    if count == 0:
        return power
    bin_m = fan.range_max / n_bins
    beam = rng.integers(0, fan.n_beams, count)
    shown = rng.uniform(0.3, fan.range_max, count)
    span = settings.elevation_span * fan.vfov
    elevation = rng.uniform(-span / 2, span / 2, count)
    strength = rng.lognormal(0.0, 0.7, count)
    azimuth = fan.beam_azimuths()[beam] / display.azimuth_scale
    horizontal = shown / display.range_scale
    distance = horizontal if display.slant_range else horizontal / np.cos(elevation)
    cos_e = np.cos(elevation)
    directions = np.column_stack([cos_e * np.cos(azimuth), cos_e * np.sin(azimuth), np.sin(elevation)])
    visible = distance < cast_rays(scene, origin, rows_dot(directions, rotation)).distance
    weight = np.exp(-_LN2 * (2.0 * elevation / fan.vfov) ** 2)
    # A particle echoes like a small target: particle_strength of a block face, which is ~100 floor bins.
    echo = settings.particle_strength * 100.0 * reference * weight * strength
    rows = np.minimum((shown / bin_m).astype(np.intp), n_bins - 1)
    np.add.at(power, (rows[visible], beam[visible]), echo[visible])
    return power


@lru_cache(maxsize=16)
def _beam_kernels(
    n_beams: int, hfov: float, beam_width: float, side_lobe_gain: float, pulse_bins: float
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Amplitude and power kernels along beams (sinc beam pattern) and along range (Gaussian pulse)."""
    step = hfov / n_beams
    null = beam_width / 0.886  # first null of sinc(x) at x = 1, -3 dB full width 0.886
    taps = max(1, math.ceil(_NULLS_KEPT * null / step))
    x = np.arange(-taps, taps + 1) * step / null
    amplitude = np.sinc(x)
    amplitude[np.abs(x) >= 1.0] *= side_lobe_gain
    amplitude /= math.sqrt(float(np.sum(amplitude**2)))
    sigma_amp = max(pulse_bins, 0.3) * math.sqrt(2.0)
    reach = max(1, math.ceil(3 * sigma_amp))
    pulse = np.exp(-0.5 * (np.arange(-reach, reach + 1) / sigma_amp) ** 2)
    pulse /= math.sqrt(float(np.sum(pulse**2)))
    return (
        amplitude.astype(np.float32),
        (amplitude**2).astype(np.float32),
        pulse.astype(np.float32),
        (pulse**2).astype(np.float32),
    )


def _beamform(
    power: NDArray[np.float64],
    fan: FanGeometry,
    settings: FlsSettings,
    bin_m: float,
    exponent: float,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Coherent beam forming: random-phase echoes through the beam pattern and pulse, with speckle exponent."""
    beam_amp, beam_pow, pulse_amp, pulse_pow = _beam_kernels(
        fan.n_beams, fan.hfov, settings.beam_width, settings.side_lobe_gain, settings.pulse_length_m / bin_m
    )
    power32 = power.astype(np.float32)
    mean = cv2.sepFilter2D(power32, -1, beam_pow, pulse_pow, borderType=cv2.BORDER_CONSTANT)
    if exponent == 0:
        return np.asarray(mean, dtype=np.float64)
    amplitude = np.sqrt(power32 * np.float32(0.5))
    phases = rng.standard_normal((2, *power.shape), dtype=np.float32)
    real = cv2.sepFilter2D(amplitude * phases[0], -1, beam_amp, pulse_amp, borderType=cv2.BORDER_CONSTANT)
    imag = cv2.sepFilter2D(amplitude * phases[1], -1, beam_amp, pulse_amp, borderType=cv2.BORDER_CONSTANT)
    coherent = np.asarray(real * real + imag * imag, dtype=np.float64)
    if exponent == 1:
        return coherent
    mean64 = np.maximum(np.asarray(mean, dtype=np.float64), 1e-30)
    ratio = coherent / mean64
    result: NDArray[np.float64] = mean64 * np.power(ratio, exponent) / math.gamma(1.0 + exponent)
    return result


def _ringing(
    range_axis: NDArray[np.float64], n_beams: int, settings: FlsSettings, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Near-field ringing: bright bands at constant range decaying over ``ringing_range_m``, as a fraction of
    saturation, ``(n_bins, n_beams)``."""
    if settings.ringing == 0 or settings.ringing_range_m == 0:
        return np.zeros((range_axis.size, n_beams))
    envelope = settings.ringing * np.exp(-range_axis / settings.ringing_range_m)
    bands = 0.55 + 0.45 * np.cos(2 * np.pi * range_axis / _RINGING_PERIOD_M)
    across = 1.0 + 0.25 * np.convolve(rng.standard_normal(n_beams + 15), np.ones(16) / 4.0, mode="valid")
    ringing: NDArray[np.float64] = np.outer(envelope * bands, np.clip(across, 0.3, None))
    return ringing


@lru_cache(maxsize=8)
def _scan_maps(fan: FanGeometry, n_bins: int, n_beams: int) -> tuple[NDArray[np.int16], NDArray[np.uint16]]:
    v, u = np.mgrid[0 : fan.height, 0 : fan.w].astype(np.float64)
    range_m, azimuth = fan.pixel_to_polar(u + 0.5, v + 0.5)
    map_y = (range_m / fan.range_max * n_bins - 0.5).astype(np.float32)
    map_x = ((azimuth + fan.half_fov) / fan.hfov * n_beams - 0.5).astype(np.float32)
    outside = ~fan.fan_mask
    map_x[outside] = -10.0
    map_y[outside] = -10.0
    fixed, fraction = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
    return np.asarray(fixed, dtype=np.int16), np.asarray(fraction, dtype=np.uint16)


def scan_convert(polar: NDArray[np.uint8], fan: FanGeometry) -> NDArray[np.uint8]:
    """Scan-convert a polar image to the fan.

    Args:
        polar: ``(n_bins, n_beams)`` uint8, row ``i`` covering displayed range ``[i, i+1) * range_max / n_bins``,
            column ``j`` the beam at ``fan.beam_azimuths()[j]``.
        fan: the target fan; ``n_beams`` must match the polar image's columns.

    Returns:
        ``(fan.height, fan.w)`` uint8, bilinear in range and azimuth, zeros outside the fan.
    """
    array = np.asarray(polar)
    if array.ndim != 2 or array.dtype != np.uint8 or array.shape[1] != fan.n_beams:
        raise SimulationError(
            f"polar image must be (n_bins, {fan.n_beams}) uint8, got shape {array.shape} and dtype {array.dtype}"
        )
    fixed, fraction = _scan_maps(fan, array.shape[0], array.shape[1])
    image = cv2.remap(array, fixed, fraction, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.asarray(image, dtype=np.uint8)
