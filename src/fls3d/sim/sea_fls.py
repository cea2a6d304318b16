"""The realistic world's FLS renderer: the clean renderer's ray casting and footprint splatting, then what real
images show and the clean world lacks (``docs/design/sim.md``, "The realistic world", has the figures).

Per ping:

1. Rays and footprints as in :mod:`fls3d.sim.fls`, with a steeper backscatter law (``cos(inc)^2.5``), so the
   floor stands out of the water's noise only where the vertical aperture meets it (the seabed band); objects
   and clutter are splatted apart so that the truth mask knows which pixels they own.
2. The pulse response along range (a Gaussian main lobe and a decaying, oscillating ringing tail behind every
   echo) and the sinc^2 beam pattern across beams, as mean powers.
3. A faint multipath ghost of the objects (a surface bounce: farther, weaker, smeared), suspended clumps and
   particles in the water column, reverberation and receiver noise, bright radial streaks in the near field,
   and a fall-off of the gain towards the fan's edges.
4. Multiplicative speckle with a gamma law of ``looks`` (the sensor's averaging), part of it anchored to world
   cells so that a still scene keeps its grain from ping to ping, times a multi-scale log-normal texture (also
   world-anchored): the long tail of the image's correlation.
5. A log display, ``grey = ref_grey + grey_per_db * 10 log10(I / I_floor)``, compressed above a soft knee
   (``knee + (254 - knee) tanh((grey - knee) / (254 - knee))``: strong echoes approach but do not reach
   saturation) and clipped to 0-255: the blanked near field clips to black, as on real images. Scan conversion as in the
   clean world.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.fft import irfft, next_fast_len, rfft

from fls3d.geometry import FanGeometry
from fls3d.sim._checks import as_pose, check_render_inputs
from fls3d.sim._linalg import rows_dot
from fls3d.sim.config import FlsSettings, SeaFlsSettings
from fls3d.sim.fls import (
    _floor_reference,
    _surface_echoes,
    _water_column,
    fls_ray_directions,
    scan_convert,
)
from fls3d.sim.raycast import cast_rays
from fls3d.sim.rig import FlsDisplay
from fls3d.sim.scene import Scene

__all__ = ["SeaPing", "render_fls_sea"]

_LN2 = math.log(2.0)
# (sigma in world cells, weight) of the texture's octaves: grain-sized to metre-sized blobs, a long tail.
_TEXTURE_OCTAVES = ((6.0, 1.0), (16.0, 0.7))
_WORLD_HALF_EXTENT_M = 8.0  # the world-anchored speckle and texture cover +-8 m around the origin, then repeat


@dataclasses.dataclass(frozen=True, eq=False)
class SeaPing:
    """One realistic FLS ping and its truth.

    Attributes:
        image: ``(H, W)`` uint8 fan image.
        object_mask: ``(H, W)`` bool, True where the objects' mean echo dominates the pixel (the truth mask a
            detector is scored against; clutter, the ghost and the floor are not objects).
        object_ids: ``(H, W)`` int32 body number (see :mod:`fls3d.sim.scene`) of the object whose echo is the
            strongest in each mask pixel, 0 outside the mask; ``None`` unless asked for (it costs a channel per
            object).
    """

    image: NDArray[np.uint8]
    object_mask: NDArray[np.bool_]
    object_ids: NDArray[np.int32] | None = None


def render_fls_sea(
    scene: Scene,
    fls_pose: NDArray[np.float64],
    *,
    fan: FanGeometry | None = None,
    display: FlsDisplay | None = None,
    settings: FlsSettings | None = None,
    sea: SeaFlsSettings | None = None,
    turbidity: float = 1.0,
    rng: np.random.Generator,
    world_seed: int = 0,
    instances: bool = False,
) -> SeaPing:
    """Render one realistic FLS ping.

    Args:
        scene: the world (bodies marked ``clutter`` are drawn but left out of the object mask).
        fls_pose: ``T_world_fls`` (4 x 4), FRD, x along the boresight.
        fan: image geometry (default: Oculus M750d, 600 px high, 6 m).
        display: how echoes are placed on the fan (default: the paper's model with unit scales).
        settings: the clean renderer's ray counts, beam width and vertical pattern (its display and speckle
            settings are not used).
        sea: what the realistic world adds.
        turbidity: scales the particles, suspended clumps and noise (1 = default).
        rng: the random stream of this ping.
        world_seed: seed of the world-anchored speckle and texture (the scene's seed: same for every ping).
        instances: also return which object owns each mask pixel (``SeaPing.object_ids``).

    Returns:
        A :class:`SeaPing` (image and object mask).
    """
    fan = fan or FanGeometry()
    display = display or FlsDisplay()
    settings = settings or FlsSettings()
    sea = sea or SeaFlsSettings()
    pose = as_pose(fls_pose)
    check_render_inputs(
        scene, turbidity, rng, (fan, FanGeometry), (display, FlsDisplay), (settings, FlsSettings), (sea, SeaFlsSettings)
    )
    physics = dataclasses.replace(settings, incidence_exponent=sea.incidence_exponent)
    n_bins, n_beams = fan.height, fan.n_beams
    bin_m = fan.range_max / n_bins
    origin, rotation = pose[:3, 3], pose[:3, :3]
    directions, elevation, beam = fls_ray_directions(fan, display, physics, rng)
    n_cols, n_elev, _ = directions.shape
    world_dirs = rows_dot(directions.reshape(-1, 3), rotation)
    hits = cast_rays(scene, origin, world_dirs)
    reference = _floor_reference(scene, pose, physics, bin_m)
    (
        noise_rng,
        streak_rng,
        clump_rng,
        particle_rng,
        speckle_rng,
        facet_rng,
    ) = rng.spawn(6)

    n_bodies = 1 + len(scene.bodies)
    gain = np.full(n_bodies, 10.0 ** (sea.object_gain_db / 10.0))
    gain[0] = 1.0
    is_object = ~scene.clutter_bodies
    is_object[0] = False
    # Channel 0: floor, clutter; channel 1: the objects, or with ``instances`` one channel per object body.
    channels = np.cumsum(is_object).astype(np.intp) * is_object if instances else is_object.astype(np.intp)
    n_channels = int(channels.max()) + 1 if channels.size else 1
    echoes = _surface_echoes(
        scene,
        origin,
        world_dirs,
        hits,
        elevation,
        beam,
        fan,
        display,
        physics,
        n_cols,
        n_elev,
        body_gain=gain,
        body_channel=channels,
        ray_gain=_facets(hits.body, beam, n_elev, n_bodies, n_beams, sea, facet_rng),
    )
    if echoes.shape[1] < n_channels * n_beams:  # no ray met an object: empty object channels
        echoes = np.concatenate([echoes, np.zeros((n_bins, n_channels * n_beams - echoes.shape[1]))], axis=1)
    rest = echoes[:, :n_beams]
    per_object = [echoes[:, k * n_beams : (k + 1) * n_beams] for k in range(1, n_channels)]
    if instances and per_object:
        # The image and the mask come from the objects' summed echo blurred as one channel, exactly as without
        # instances (blurring the channels apart and summing them differs in float32 round-off); the
        # per-object channels only decide which object owns a mask pixel.
        per_object = [np.sum(per_object, axis=0), *per_object]
    range_axis = (np.arange(n_bins, dtype=np.float64) + 0.5) * bin_m
    water_settings = dataclasses.replace(physics, particles=sea.particles)
    rest += _water_column(scene, origin, rotation, fan, display, water_settings, turbidity, reference, particle_rng)
    rest += _suspended(scene, origin, rotation, fan, display, physics, sea, turbidity, reference, clump_rng)
    beam_pow = _beam_pattern(n_beams, fan.hfov, settings.beam_width, settings.side_lobe_gain)
    pulse = _pulse_response(bin_m, sea.pulse_sigma_m, sea.ringing_tail, sea.ringing_decay_m, sea.ringing_period_m)
    # Both channels go through the blur side by side, a zero gap wider than the beam kernel between them.
    gap = np.zeros((n_bins, beam_pow.size))
    pieces = [rest]
    for piece in per_object:
        pieces += [gap, piece]
    blurred = _blur(np.concatenate(pieces, axis=1), beam_pow, pulse)
    stride = n_beams + beam_pow.size
    rest_mean = blurred[:, :n_beams]
    object_means = [blurred[:, k * stride : k * stride + n_beams] for k in range(1, len(per_object) + 1)]
    if instances and object_means:
        objects_mean, object_means = object_means[0], object_means[1:]
    else:
        objects_mean = np.sum(object_means, axis=0) if object_means else np.zeros_like(rest_mean)
    rest_mean += _ghost(objects_mean, bin_m, sea)
    noise_db = sea.noise_db + sea.noise_slope_db * (range_axis / fan.range_max - 0.5)
    # The near field is blanked (the transmit pulse is still ringing): dark, but for the streaks.
    blank = np.clip(1.0 - range_axis / (sea.streak_range * fan.range_max), 0.0, 1.0)
    noise_db = noise_db + sea.near_field_db * blank
    noise = reference * 10.0 ** (noise_db / 10.0) * max(turbidity, 0.25) ** 0.5
    noise_field = noise[:, None] * (1.0 + 0.15 * noise_rng.standard_normal((1, n_beams)))
    rest_mean += np.maximum(noise_field, 0.0)
    rest_mean += _streaks(range_axis, fan, sea, reference, streak_rng)

    azimuth = fan.beam_azimuths()
    falloff = 10.0 ** (-sea.azimuth_falloff_db * (azimuth / fan.half_fov) ** 2 / 10.0)
    mean = ((objects_mean + rest_mean) * (falloff / reference)[None, :]).astype(np.float32)

    texture, persistent = _world_fields(world_seed, sea.speckle_cell_m, sea.looks)
    cells = _world_cells(pose, fan, display, sea.speckle_cell_m)
    fresh = speckle_rng.standard_gamma(sea.looks, size=(n_bins, n_beams), dtype=np.float32) / np.float32(sea.looks)
    speckle: NDArray[np.float32] = (
        np.float32(1.0 - sea.speckle_persistence) * fresh
        + np.float32(sea.speckle_persistence) * persistent.reshape(-1)[cells]
    )
    sigma_r, sigma_b = sea.speckle_blur_px
    if sigma_r > 0 or sigma_b > 0:
        smoothed = np.asarray(
            cv2.GaussianBlur(speckle, (0, 0), sigmaX=max(sigma_b, 1e-3), sigmaY=max(sigma_r, 1e-3)), dtype=np.float32
        )
        speckle = smoothed / np.float32(max(float(smoothed.mean()), 1e-12))
    # The texture is log-normal: in decibels it simply adds to the level.
    level_db = np.float32(10.0) * np.log10(np.maximum(mean * speckle, np.float32(1e-12)))
    level_db += np.float32(sea.texture_db) * texture.reshape(-1)[cells]
    grey = np.float32(sea.display_ref_grey) + np.float32(sea.display_grey_per_db) * level_db
    # A soft knee: above it the display compresses (tanh) towards 255, so that strong echoes do not saturate.
    knee = np.float32(sea.display_knee_grey)
    span = np.float32(254.0) - knee
    grey = np.where(grey > knee, knee + span * np.tanh((grey - knee) / span), grey)
    polar = np.clip(np.rint(grey), 0.0, 255.0).astype(np.uint8)
    image = scan_convert(polar, fan)

    # An echo 30 dB below the floor's is invisible whatever surrounds it (and the FFT's round-off lives there).
    dominates = objects_mean > rest_mean * 10.0 ** (sea.object_mask_db / 10.0)
    mask_polar = np.where(dominates & (objects_mean > 1e-3 * reference), np.uint8(255), np.uint8(0))
    object_mask = scan_convert(mask_polar, fan) >= 128
    object_ids = None
    if instances and not object_means:  # a scene without bodies: no pixel belongs to one
        object_ids = np.zeros(object_mask.shape, dtype=np.int32)
    elif instances:
        bodies = np.flatnonzero(is_object)  # body numbers in channel order
        owner = np.argmax(np.stack(object_means), axis=0)
        owner_polar = (owner + 1).astype(np.uint8)  # every cell gets its strongest object; the mask decides
        fixed, fraction = _nearest_maps(fan)
        owner_image = cv2.remap(owner_polar, fixed, fraction, cv2.INTER_NEAREST, borderValue=0)
        lookup = np.concatenate([[0], bodies]).astype(np.int32)
        object_ids = np.where(object_mask, lookup[np.asarray(owner_image, dtype=np.intp)], 0).astype(np.int32)
    return SeaPing(image=image, object_mask=object_mask, object_ids=object_ids)


def _nearest_maps(fan: FanGeometry) -> tuple[NDArray[np.int16], NDArray[np.uint16]]:
    """The scan-conversion maps of :func:`fls3d.sim.fls.scan_convert` (for a nearest-neighbour remap)."""
    from fls3d.sim.fls import _scan_maps

    return _scan_maps(fan, fan.height, fan.n_beams)


def _facets(
    body: NDArray[np.int32],
    beam: NDArray[np.intp],
    n_elev: int,
    n_bodies: int,
    n_beams: int,
    sea: SeaFlsSettings,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Per-ray echo gain of rough bodies: a log-normal field over (body, beam) with ``roughness_db`` standard
    deviation (unit mean), smoothed over 1.5 beams, so that a face breaks into brighter and dimmer stretches;
    1 on the floor (whose roughness is the world texture) and where nothing was hit."""
    sigma = sea.roughness_db * math.log(10.0) / 10.0
    white = rng.standard_normal((n_bodies, n_beams)).astype(np.float32)
    smooth = np.asarray(cv2.GaussianBlur(white, (0, 0), sigmaX=1.5, sigmaY=1e-3), dtype=np.float64)
    smooth /= max(float(smooth.std()), 1e-12)
    field = np.exp(smooth * sigma - 0.5 * sigma * sigma)
    ray_beam = np.repeat(beam, n_elev)
    result: NDArray[np.float64] = np.where(body > 0, field[np.clip(body, 0, n_bodies - 1), ray_beam], 1.0)
    return result


@lru_cache(maxsize=8)
def _beam_pattern(n_beams: int, hfov: float, beam_width: float, side_lobe_gain: float) -> NDArray[np.float32]:
    """Power kernel across beams: the sinc^2 pattern to its second null (the far side lobes are below the
    log display's noise)."""
    step = hfov / n_beams
    null = beam_width / 0.886
    taps = max(1, math.ceil(2 * null / step))
    x = np.arange(-taps, taps + 1) * step / null
    amplitude = np.sinc(x)
    amplitude[np.abs(x) >= 1.0] *= side_lobe_gain
    power = amplitude**2
    result: NDArray[np.float32] = (power / power.sum()).astype(np.float32)
    return result


@lru_cache(maxsize=8)
def _pulse_response(bin_m: float, sigma_m: float, tail: float, decay_m: float, period_m: float) -> NDArray[np.float32]:
    """Power kernel along range (odd length, centred): a Gaussian main lobe and, behind it (larger range, the
    kernel's upper half), a ringing tail ``tail * exp(-d / decay) * (0.5 + 0.5 cos(2 pi d / period))``; unit sum."""
    reach = max(1, math.ceil(4.0 * decay_m / bin_m), math.ceil(3.0 * sigma_m / bin_m))
    offsets = np.arange(-reach, reach + 1) * bin_m
    kernel = np.exp(-0.5 * (offsets / sigma_m) ** 2)
    behind = offsets > 0
    ringing = tail * np.exp(-offsets / decay_m) * (0.5 + 0.5 * np.cos(2.0 * np.pi * offsets / period_m))
    kernel[behind] = np.maximum(kernel[behind], ringing[behind])
    kernel /= kernel.sum()
    result: NDArray[np.float32] = kernel.astype(np.float32)
    return result


def _blur(power: NDArray[np.float64], beam_pow: NDArray[np.float32], pulse: NDArray[np.float32]) -> NDArray[np.float64]:
    """Mean power through the beam pattern (across beams) and the pulse response (along range)."""
    across = cv2.sepFilter2D(
        power.astype(np.float32), -1, beam_pow, np.ones(1, dtype=np.float32), borderType=cv2.BORDER_CONSTANT
    )
    # The long ringing tail makes a direct convolution along range slow; through the FFT it costs ~10 ms.
    n_bins = power.shape[0]
    reach = (pulse.size - 1) // 2
    size = next_fast_len(n_bins + pulse.size - 1, real=True)
    spectrum = rfft(np.asarray(across, dtype=np.float32), n=size, axis=0) * rfft(pulse, n=size)[:, None]
    full = irfft(spectrum, n=size, axis=0)
    result: NDArray[np.float64] = np.maximum(full[reach : reach + n_bins], 0.0).astype(np.float64)
    return result


def _ghost(objects_mean: NDArray[np.float64], bin_m: float, sea: SeaFlsSettings) -> NDArray[np.float64]:
    """The objects' multipath ghost: ``ghost_db`` weaker, ``ghost_delay_m`` farther, smeared over 10 cm."""
    shift = round(sea.ghost_delay_m / bin_m)
    ghost = np.zeros_like(objects_mean)
    if shift <= 0 or shift >= objects_mean.shape[0]:
        return ghost
    ghost[shift:] = objects_mean[:-shift] * 10.0 ** (sea.ghost_db / 10.0)
    sigma = max(0.1 / bin_m, 0.5)
    smeared = cv2.GaussianBlur(ghost.astype(np.float32), (0, 0), sigmaX=1.5, sigmaY=sigma)
    return np.asarray(smeared, dtype=np.float64)


def _suspended(
    scene: Scene,
    origin: NDArray[np.float64],
    rotation: NDArray[np.float64],
    fan: FanGeometry,
    display: FlsDisplay,
    settings: FlsSettings,
    sea: SeaFlsSettings,
    turbidity: float,
    reference: float,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Suspended clumps (fish, weed): 10-40 scatterers spread over ~10 cm in range and ~1.5 deg, in front of
    the first surface along their beam."""
    n_bins, n_beams = fan.height, fan.n_beams
    power = np.zeros((n_bins, n_beams))
    count = int(rng.poisson(sea.suspended_clumps * turbidity))
    if count == 0:
        return power
    bin_m = fan.range_max / n_bins
    span = settings.elevation_span * fan.vfov
    beam_step = fan.hfov / n_beams
    for _ in range(count):
        centre_range = rng.uniform(0.8, 0.9 * fan.range_max)
        centre_beam = rng.uniform(0, n_beams)
        elevation = rng.uniform(-span / 3, span / 3)
        n = int(rng.integers(10, 41))
        shown = centre_range + rng.standard_normal(n) * 0.06
        beams = np.clip(centre_beam + rng.standard_normal(n) * math.radians(0.8) / beam_step, 0, n_beams - 1)
        beam_index = beams.astype(np.intp)
        azimuth = fan.beam_azimuths()[beam_index] / display.azimuth_scale
        horizontal = shown / display.range_scale
        distance = horizontal if display.slant_range else horizontal / math.cos(elevation)
        direction = np.column_stack(
            [
                math.cos(elevation) * np.cos(azimuth),
                math.cos(elevation) * np.sin(azimuth),
                np.full(n, math.sin(elevation)),
            ]
        )
        visible = distance < cast_rays(scene, origin, rows_dot(direction, rotation)).distance
        weight = math.exp(-_LN2 * (2.0 * elevation / fan.vfov) ** 2)
        echo = reference * 10.0 ** (sea.suspended_db / 10.0) * weight * rng.lognormal(0.0, 0.5, n)
        rows = np.clip((shown / bin_m).astype(np.intp), 0, n_bins - 1)
        np.add.at(power, (rows[visible], beam_index[visible]), echo[visible])
    return power


def _streaks(
    range_axis: NDArray[np.float64],
    fan: FanGeometry,
    sea: SeaFlsSettings,
    reference: float,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Bright radial streaks in the near field: a few beams (1-4 wide) bright from the apex, fading over
    ``streak_range`` of the display range (cross-talk and the transducer's own ringing on real sensors)."""
    n_beams = fan.n_beams
    streaks = np.zeros((range_axis.size, n_beams))
    count = int(rng.poisson(sea.streaks))
    if count == 0:
        return streaks
    reach = sea.streak_range * fan.range_max
    profile = np.exp(-range_axis / (0.45 * reach)) * (range_axis < reach)
    columns = np.arange(n_beams)
    across = np.zeros(n_beams)
    for _ in range(count):
        centre = rng.uniform(0, n_beams)
        width = rng.uniform(1.0, 4.0)
        across += rng.lognormal(0.0, 0.6) * np.exp(-0.5 * ((columns - centre) / width) ** 2)
    streaks += np.outer(profile, across) * reference * 10.0 ** (sea.streak_db / 10.0)
    return streaks


@lru_cache(maxsize=4)
def _world_fields(seed: int, cell_m: float, looks: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """World-anchored fields over +-8 m at ``cell_m`` cells: a unit-variance multi-scale texture (the octaves of
    ``_TEXTURE_OCTAVES``: a long-tailed correlation) and a unit-mean gamma speckle of ``looks``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(97,)))
    n = math.ceil(2 * _WORLD_HALF_EXTENT_M / cell_m)
    texture = np.zeros((n, n), dtype=np.float32)
    coarse_rng, speckle_rng = rng.spawn(2)
    for sigma, weight in _TEXTURE_OCTAVES:
        # Each octave is drawn on a grid coarse enough for its scale and resized: cheap at any size.
        step = max(1, int(sigma // 2))
        small = coarse_rng.standard_normal((n // step + 2, n // step + 2)).astype(np.float32)
        small = np.asarray(cv2.GaussianBlur(small, (0, 0), sigmaX=max(sigma / step, 0.5)), dtype=np.float32)
        octave = np.asarray(cv2.resize(small, (n, n), interpolation=cv2.INTER_LINEAR), dtype=np.float32)
        texture += np.float32(weight) / np.float32(max(float(octave.std()), 1e-12)) * octave
    texture /= np.float32(max(float(texture.std()), 1e-12))
    speckle = speckle_rng.gamma(looks, 1.0 / looks, size=(n, n)).astype(np.float32)
    return texture, speckle


def _world_cells(pose: NDArray[np.float64], fan: FanGeometry, display: FlsDisplay, cell_m: float) -> NDArray[np.intp]:
    """``(n_bins, n_beams)`` flat index of the world cell each polar cell looks at (its footprint on a
    horizontal plane: the ping's horizontal range and azimuth from the FLS's position and heading)."""
    n_bins = fan.height
    bin_m = fan.range_max / n_bins
    horizontal = (np.arange(n_bins) + 0.5) * bin_m / display.range_scale
    azimuth = fan.beam_azimuths() / display.azimuth_scale
    heading = math.atan2(pose[1, 0], pose[0, 0])
    angle = heading + azimuth
    x = pose[0, 3] + np.outer(horizontal, np.cos(angle))
    y = pose[1, 3] + np.outer(horizontal, np.sin(angle))
    n = math.ceil(2 * _WORLD_HALF_EXTENT_M / cell_m)
    # Beyond +-8 m (a display range past ~7 m) the fields repeat (every n cells, >= 16 m): clipping there
    # smeared the edge cells into stripes a detector takes for targets (docs/design/calib.md, session 10).
    # Inside +-8 m floor-then-wrap gives the indices the clipping gave, bit for bit.
    ix = np.floor((x + _WORLD_HALF_EXTENT_M) / cell_m).astype(np.intp) % n
    iy = np.floor((y + _WORLD_HALF_EXTENT_M) / cell_m).astype(np.intp) % n
    cells: NDArray[np.intp] = ix * n + iy
    return cells
