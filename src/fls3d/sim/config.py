"""Settings of the simulator: one frozen dataclass tree, JSON-compatible through ``to_dict`` / ``from_dict``.

Every length is in metres, every angle in radians, every rate in hertz. The defaults describe the paper's
experiment as closely as the paper lets us: four cinder blocks 1.5-3 m ahead of a BlueROV2 flying 0.6 m above a
sandy floor, an Oculus M750d (:class:`~fls3d.geometry.FanGeometry` defaults) and a Water Linked 3D-15
(:class:`~fls3d.io.Sonar3DInfo` defaults) tilted 15 deg down, and the authors' own solution as the true theta.

``turbidity`` (0 = clear water, 1 = default, 3+ = very turbid) scales the speckle, the haze, the clutter, the
water-column returns and the dropouts together; see ``docs/design/sim.md`` for the exact laws.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from fls3d.data import Sonar3DInfo
from fls3d.errors import Fls3dError
from fls3d.geometry import Calibration, FanGeometry, MountPose
from fls3d.sim.errors import SimulationError

__all__ = [
    "CINDER_BLOCK_SIZE",
    "DEFAULT_BLOCKS",
    "DEFAULT_PILING_XY",
    "EPOCH_NS",
    "PAPER_THETA",
    "BlockPlacement",
    "BoxSpec",
    "FlsSettings",
    "GeometryMode",
    "RigConfig",
    "SceneConfig",
    "SceneKind",
    "SeaCloudSettings",
    "SeaFlsSettings",
    "SimConfig",
    "Sonar3DSettings",
    "TimingConfig",
    "TrajectoryConfig",
    "World",
    "random_theta",
]

GeometryMode = Literal["paper", "physical"]
World = Literal["clean", "realistic"]
"""``clean``: the first simulator's world, kept bit for bit; ``realistic``: tuned to measured real-sonar statistics."""
SceneKind = Literal["blocks", "mixed", "wall"]
"""``blocks``: the paper's four cinder blocks; ``mixed``: pipes, a tyre, boulders and blocks; ``wall``: a pier wall."""

PAPER_THETA = Calibration(dy=-0.2645, psi=-0.0004, s_r=1.0294, s_alpha=1.0304)
"""The authors' published solution ``[d_y, psi, s_r, s_alpha]`` (paper, section IV-A)."""

CINDER_BLOCK_SIZE = (0.397, 0.194, 0.194)
"""Length, width and height of a cinder block in metres."""

EPOCH_NS = 1_767_225_600 * 1_000_000_000
"""2026-01-01T00:00:00Z in nanoseconds since the Unix epoch: the first simulated acquisition time."""

_STREAM_THETA = 4  # seed stream of SimConfig.with_random_theta (generate.py uses streams 0-3)


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise SimulationError(message)


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class BlockPlacement:
    """Where one cinder block rests on the floor, relative to the 3D sonar's position and heading at time 0.

    Attributes:
        range_m: horizontal distance from the 3D sonar to the block centre, metres.
        azimuth: bearing of the block centre, radians, positive to starboard.
        yaw: heading of the block's long axis in the world (0 = along the vehicle's initial heading), radians.
    """

    range_m: float
    azimuth: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _check(_finite(self.range_m) and self.range_m > 0, f"block range_m must be > 0 metres, got {self.range_m}")
        _check(
            _finite(self.azimuth) and abs(self.azimuth) < math.pi,
            f"block azimuth must be in (-pi, pi) rad, got {self.azimuth}",
        )
        _check(_finite(self.yaw), f"block yaw must be a finite angle in radians, got {self.yaw}")


DEFAULT_PILING_XY = (4.3, -2.5)
"""World ``(x, y)`` of the realistic world's default unlabelled piling, metres (4.8 m out to port)."""

DEFAULT_BLOCKS = (
    BlockPlacement(1.75, math.radians(-30.0), math.radians(10.0)),
    BlockPlacement(2.1, math.radians(9.0), math.radians(-25.0)),
    BlockPlacement(2.8, math.radians(-9.0), math.radians(40.0)),
    BlockPlacement(2.45, math.radians(30.0), math.radians(75.0)),
)
"""The default field: four separated blocks 1.75-2.8 m ahead, spread over -30..+30 deg, with varied yaw."""


@dataclass(frozen=True)
class BoxSpec:
    """Another box in the scene (a crate, a step), in world coordinates.

    Attributes:
        x, y: centre of the box footprint in the world (x along the vehicle's initial heading), metres.
        length, width, height: extents along the box's own x, y, z axes, metres.
        yaw: heading of the box's x axis in the world, radians.
        reflectivity: acoustic reflectivity (concrete 1.0, sand about 0.2).
        elevation: height of the box's bottom above the floor, metres (0 = resting on the floor).
    """

    x: float
    y: float
    length: float
    width: float
    height: float
    yaw: float = 0.0
    reflectivity: float = 1.0
    elevation: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw", "elevation"):
            _check(_finite(getattr(self, name)), f"box {name} must be finite, got {getattr(self, name)}")
        for name in ("length", "width", "height"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, f"box {name} must be > 0 metres, got {value}")
        _check(
            _finite(self.reflectivity) and self.reflectivity >= 0,
            f"box reflectivity must be >= 0, got {self.reflectivity}",
        )


@dataclass(frozen=True)
class SceneConfig:
    """The scene: a floor plane, the cinder-block field and optional other boxes.

    Attributes:
        blocks: the cinder blocks (see :class:`BlockPlacement`).
        block_size: length, width, height of a block, metres.
        block_reflectivity: reflectivity of concrete (the floor's is far lower).
        floor_reflectivity: mean reflectivity of the sandy floor.
        floor_texture: relative amplitude of the floor's reflectivity pattern (ripples, patches), 0 = uniform.
        extra_boxes: other boxes, in world coordinates.
        kind: the layout (see :data:`SceneKind`); ``blocks`` uses ``blocks``, the others have their own bodies.
        clutter_pilings: realistic world only: world ``(x, y)`` in metres of the unlabelled pilings that stand
            beside a ``blocks`` or ``mixed`` field; ``None`` (default) is the one piling at
            :data:`DEFAULT_PILING_XY`, ``()`` none.
        clutter_boxes: realistic world only: boxes drawn by both sonars but labelled clutter, not object (a slab
            of quay wall, a sunken plate), placed like ``extra_boxes``.
        debris: realistic world only: how many pieces of debris (stones, brick fragments, pipe stubs, and a
            soft plank, crate or bucket every third piece) lie on the floor 1.4-4.3 m ahead, placed from the seed
            clear of the other bodies; ``None`` (default) is the scene kind's default
            (``fls3d.sim.scene.DEBRIS_PER_SCENE``: 7 for ``blocks``, 0 otherwise), ``0`` none. Debris is an
            object of the FLS truth mask and ``CLUTTER`` in the cloud's labels (not a block).
        distance_scale: multiplies the horizontal position of every body (blocks, the ``mixed`` and ``wall``
            shapes, pilings, debris, extra and clutter boxes) measured from the 3D sonar's starting point, so the
            same layout stands farther away for a longer display range; the bodies keep their size. ``None``
            (default) is 1 and is left out of ``to_dict``. Scale ``RigConfig.altitude`` by the same factor to
            keep every grazing angle (``fls3d simulate --scene-scale`` does both).
    """

    blocks: tuple[BlockPlacement, ...] = DEFAULT_BLOCKS
    block_size: tuple[float, float, float] = CINDER_BLOCK_SIZE
    block_reflectivity: float = 1.0
    floor_reflectivity: float = 0.05
    floor_texture: float = 0.35
    extra_boxes: tuple[BoxSpec, ...] = ()
    kind: SceneKind = "blocks"
    clutter_pilings: tuple[tuple[float, float], ...] | None = None
    clutter_boxes: tuple[BoxSpec, ...] = ()
    debris: int | None = None
    distance_scale: float | None = None

    def __post_init__(self) -> None:
        _check(
            self.distance_scale is None or (_finite(self.distance_scale) and 0.1 <= self.distance_scale <= 20),
            f"scene distance_scale must be None or a factor in [0.1, 20], got {self.distance_scale!r}",
        )
        _check(
            self.debris is None
            or (isinstance(self.debris, int) and not isinstance(self.debris, bool) and 0 <= self.debris <= 200),
            f"debris must be None or a count in 0-200, got {self.debris!r}",
        )
        _check(
            self.clutter_pilings is None
            or all(len(xy) == 2 and all(_finite(v) for v in xy) for xy in self.clutter_pilings),
            f"clutter_pilings must be (x, y) pairs of finite metres, got {self.clutter_pilings}",
        )
        _check(self.kind in ("blocks", "mixed", "wall"), f"scene kind must be blocks, mixed or wall, got {self.kind!r}")
        _check(
            len(self.block_size) == 3 and all(_finite(s) and s > 0 for s in self.block_size),
            f"block_size must be three positive lengths in metres, got {self.block_size}",
        )
        _check(
            _finite(self.block_reflectivity) and self.block_reflectivity >= 0,
            f"block_reflectivity must be >= 0, got {self.block_reflectivity}",
        )
        _check(
            _finite(self.floor_reflectivity) and self.floor_reflectivity >= 0,
            f"floor_reflectivity must be >= 0, got {self.floor_reflectivity}",
        )
        _check(
            _finite(self.floor_texture) and 0 <= self.floor_texture < 1,
            f"floor_texture must lie in [0, 1), got {self.floor_texture}",
        )


@dataclass(frozen=True)
class RigConfig:
    """How the two sonars sit on the vehicle.

    The vehicle frame is level FRD; the 3D sonar sits at its origin, ``altitude`` above the floor, pitched down
    by ``tilt``. In ``paper`` geometry the FLS frame is the 3D-sonar frame turned by ``psi`` about its z axis and
    shifted by ``d_y`` (theta), so it shares the 3D sonar's tilt and height. In ``physical`` geometry the FLS
    is further displaced by ``physical_dz`` along the 3D sonar's z axis and rotated by ``physical_roll`` and
    ``physical_pitch`` (applied in the FLS frame, after theta's yaw).

    Attributes:
        altitude: height of the 3D sonar above the floor, metres.
        tilt: downward pitch of the 3D sonar (and, in paper geometry, of the FLS), radians.
        physical_dz: extra FLS offset along the 3D sonar's z axis (down), metres, physical geometry only.
        physical_roll: extra FLS roll, radians, physical geometry only.
        physical_pitch: extra FLS pitch (positive raises the nose), radians, physical geometry only.
        mount: physical geometry only: the whole FLS pose relative to the 3D sonar
            (:class:`~fls3d.geometry.MountPose`, ``fls3d simulate --mount``); when given it replaces theta's
            ``d_y`` and ``psi`` and the three ``physical_*`` numbers, and theta gives only the display scales.
    """

    altitude: float = 0.6
    tilt: float = math.radians(15.0)
    physical_dz: float = 0.08
    physical_roll: float = 0.0
    physical_pitch: float = math.radians(-3.0)
    mount: MountPose | None = None

    def __post_init__(self) -> None:
        _check(_finite(self.altitude) and self.altitude > 0, f"rig altitude must be > 0 metres, got {self.altitude}")
        _check(
            _finite(self.tilt) and abs(self.tilt) < math.pi / 2,
            f"rig tilt must lie in (-pi/2, pi/2) rad, got {self.tilt}",
        )
        _check(_finite(self.physical_dz), f"rig physical_dz must be finite, got {self.physical_dz}")
        for name in ("physical_roll", "physical_pitch"):
            value = getattr(self, name)
            _check(
                _finite(value) and abs(value) < math.pi / 2, f"rig {name} must lie in (-pi/2, pi/2) rad, got {value}"
            )
        _check(
            self.mount is None or isinstance(self.mount, MountPose),
            f"rig mount must be a MountPose or None, got {type(self.mount).__name__}",
        )


@dataclass(frozen=True)
class TrajectoryConfig:
    """Slow drift of the vehicle in x, y and yaw: two sinusoids per axis with seeded periods and phases.

    Each axis is ``amplitude * (0.7 (sin(w1 t + p1) - sin p1) + 0.3 (sin(w2 t + p2) - sin p2))``, so the vehicle
    starts at the world origin and never wanders more than twice the amplitude.

    Attributes:
        drift_x, drift_y: amplitudes in metres.
        drift_yaw: amplitude in radians.
        period_s: the range ``(min, max)`` the periods are drawn from, seconds.
    """

    drift_x: float = 0.25
    drift_y: float = 0.15
    drift_yaw: float = math.radians(3.0)
    period_s: tuple[float, float] = (20.0, 60.0)

    def __post_init__(self) -> None:
        for name in ("drift_x", "drift_y", "drift_yaw"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"trajectory {name} must be >= 0, got {value}")
        low, high = self.period_s
        _check(
            _finite(low) and _finite(high) and 0 < low <= high,
            f"trajectory period_s must be (min, max) seconds with 0 < min <= max, got {self.period_s}",
        )

    @classmethod
    def static(cls) -> TrajectoryConfig:
        """A vehicle that does not move."""
        return cls(drift_x=0.0, drift_y=0.0, drift_yaw=0.0)

    @classmethod
    def lively(cls) -> TrajectoryConfig:
        """A vehicle that moves enough for a time offset to show: +-0.35 m surge, +-0.25 m sway and +-8 deg yaw
        with 3-8 s periods (yaw rate up to ~15 deg/s, speed up to ~0.7 m/s), instead of the slow drift."""
        return cls(drift_x=0.35, drift_y=0.25, drift_yaw=math.radians(8.0), period_s=(3.0, 8.0))


@dataclass(frozen=True)
class TimingConfig:
    """Acquisition rates and clock.

    Attributes:
        fls_rate_hz: FLS ping rate.
        sonar3d_rate_hz: 3D-sonar cloud rate.
        epoch_ns: true time of the first acquisition, int nanoseconds since the Unix epoch.
        jitter_s: standard deviation of each acquisition time around its nominal slot, seconds (clipped to a
            quarter of the period so the streams stay sorted).
    """

    fls_rate_hz: float = 10.0
    sonar3d_rate_hz: float = 5.0
    epoch_ns: int = EPOCH_NS
    jitter_s: float = 0.002

    def __post_init__(self) -> None:
        for name in ("fls_rate_hz", "sonar3d_rate_hz"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, f"timing {name} must be > 0 Hz, got {value}")
        _check(
            isinstance(self.epoch_ns, int) and not isinstance(self.epoch_ns, bool),
            f"timing epoch_ns must be an int, got {self.epoch_ns!r}",
        )
        _check(
            _finite(self.jitter_s) and self.jitter_s >= 0, f"timing jitter_s must be >= 0 seconds, got {self.jitter_s}"
        )


@dataclass(frozen=True)
class FlsSettings:
    """Image formation of the FLS renderer (see ``docs/design/sim.md`` for the model).

    Attributes:
        elevation_rays: rays per beam across the vertical aperture.
        elevation_span: height of the ray fan as a multiple of the fan's ``vfov`` (rays beyond the -3 dB
            aperture carry the beam pattern's tail).
        rays_per_beam: rays across the width of each beam.
        beam_width: horizontal -3 dB beam width, radians (the beam pattern is a sinc in amplitude).
        side_lobe_gain: amplitude of the beam pattern's side lobes relative to an unweighted aperture's (-13 dB).
        pulse_length_m: range resolution (Gaussian range blur, one sigma), metres.
        incidence_exponent: backscatter ~ cos(incidence) ** exponent per unit of footprint.
        range_gain_exponent: residue of the time-varied gain: intensity multiplied by range ** exponent.
        speckle: speckle strength at turbidity 1 (1 = fully developed Rayleigh speckle).
        haze: background backscatter of the water column at turbidity 1, relative to the floor's mean echo.
        noise_floor: receiver noise at the far end of the display range, relative to the floor's mean echo.
        particles: mean number of water-column particles (fish, debris) per ping at turbidity 1.
        particle_strength: echo of one particle relative to a block's front face.
        ringing: amplitude of the near-field ringing bands, as a fraction of saturation.
        ringing_range_m: range over which the ringing decays, metres.
        display_gamma: exponent of the display's intensity compression (grey ~ intensity ** gamma).
        display_floor_grey: grey level of the floor's mean echo on the display (0-255).
    """

    elevation_rays: int = 80
    elevation_span: float = 1.6
    rays_per_beam: int = 1
    beam_width: float = math.radians(1.0)
    side_lobe_gain: float = 1.0
    pulse_length_m: float = 0.012
    incidence_exponent: float = 1.0
    range_gain_exponent: float = 1.0
    speckle: float = 1.0
    haze: float = 0.04
    noise_floor: float = 0.04
    particles: float = 25.0
    particle_strength: float = 0.15
    ringing: float = 0.8
    ringing_range_m: float = 0.12
    display_gamma: float = 0.45
    display_floor_grey: float = 70.0

    def __post_init__(self) -> None:
        _check(
            isinstance(self.elevation_rays, int) and self.elevation_rays >= 4,
            f"fls elevation_rays must be an int >= 4, got {self.elevation_rays}",
        )
        _check(
            isinstance(self.rays_per_beam, int) and self.rays_per_beam >= 1,
            f"fls rays_per_beam must be an int >= 1, got {self.rays_per_beam}",
        )
        _check(
            _finite(self.elevation_span) and 0.5 <= self.elevation_span <= 4,
            f"fls elevation_span must lie in [0.5, 4], got {self.elevation_span}",
        )
        _check(
            _finite(self.beam_width) and 0 < self.beam_width < math.radians(30),
            f"fls beam_width must lie in (0, 30 deg) as radians, got {self.beam_width}",
        )
        _check(
            _finite(self.pulse_length_m) and self.pulse_length_m >= 0,
            f"fls pulse_length_m must be >= 0, got {self.pulse_length_m}",
        )
        _check(
            _finite(self.display_gamma) and 0 < self.display_gamma <= 2,
            f"fls display_gamma must lie in (0, 2], got {self.display_gamma}",
        )
        _check(
            _finite(self.display_floor_grey) and 0 < self.display_floor_grey < 255,
            f"fls display_floor_grey must lie in (0, 255), got {self.display_floor_grey}",
        )
        for name in (
            "side_lobe_gain",
            "incidence_exponent",
            "speckle",
            "haze",
            "noise_floor",
            "particles",
            "particle_strength",
            "ringing",
            "ringing_range_m",
        ):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"fls {name} must be a finite number >= 0, got {value}")
        _check(
            _finite(self.range_gain_exponent), f"fls range_gain_exponent must be finite, got {self.range_gain_exponent}"
        )


@dataclass(frozen=True)
class Sonar3DSettings:
    """Point formation of the 3D-sonar renderer (see ``docs/design/sim.md``).

    Attributes:
        subrays: each pixel is sampled by ``subrays x subrays`` rays; the strongest surface wins the pixel.
        range_noise_a, range_noise_b: range noise sigma = a + b * range, metres (a) and metres per metre (b).
        dropout_fraction: fraction of pixels lost in dropout patches at turbidity 1.
        dropout_patch_px: correlation length of the dropout patches, pixels.
        min_strength: weakest surface echo (reflectivity * cos(incidence) * attenuation) that is detected.
        fading_db: standard deviation of a spatially correlated fading of the echo strength (decibels), which
            makes weak returns (the far floor) come and go in patches.
        fading_patch_px: correlation length of the fading, pixels.
        attenuation_per_m: two-way attenuation of the detection strength, 1/metre.
        clutter_clumps: mean number of clutter clumps per visible block at turbidity 1.
        clutter_points: mean number of points per clump.
        clutter_spread_m: spread (one sigma) of the points of a clump, metres.
        clutter_offset_m: ``(min, max)`` horizontal distance of a clump's centre from its block, metres.
        side_lobe_arcs: mean number of side-lobe arcs (points at a block's range beside it) per block at
            turbidity 1.
        water_column_points: mean number of isolated water-column returns per cloud at turbidity 1.
        outliers: mean number of far outliers per cloud.
    """

    subrays: int = 2
    range_noise_a: float = 0.01
    range_noise_b: float = 0.01
    dropout_fraction: float = 0.12
    dropout_patch_px: float = 3.0
    min_strength: float = 0.006
    fading_db: float = 4.0
    fading_patch_px: float = 1.5
    attenuation_per_m: float = 0.05
    clutter_clumps: float = 3.0
    clutter_points: float = 10.0
    clutter_spread_m: float = 0.05
    clutter_offset_m: tuple[float, float] = (0.25, 0.7)
    side_lobe_arcs: float = 1.5
    water_column_points: float = 30.0
    outliers: float = 3.0

    def __post_init__(self) -> None:
        _check(
            isinstance(self.subrays, int) and 1 <= self.subrays <= 4,
            f"sonar3d subrays must be an int in [1, 4], got {self.subrays}",
        )
        _check(
            _finite(self.dropout_fraction) and 0 <= self.dropout_fraction < 1,
            f"sonar3d dropout_fraction must lie in [0, 1), got {self.dropout_fraction}",
        )
        _check(
            _finite(self.dropout_patch_px) and self.dropout_patch_px > 0,
            f"sonar3d dropout_patch_px must be > 0, got {self.dropout_patch_px}",
        )
        low, high = self.clutter_offset_m
        _check(
            _finite(low) and _finite(high) and 0 <= low <= high,
            f"sonar3d clutter_offset_m must be (min, max) metres with 0 <= min <= max, got {self.clutter_offset_m}",
        )
        _check(
            _finite(self.fading_patch_px) and self.fading_patch_px > 0,
            f"sonar3d fading_patch_px must be > 0, got {self.fading_patch_px}",
        )
        for name in (
            "range_noise_a",
            "range_noise_b",
            "min_strength",
            "fading_db",
            "attenuation_per_m",
            "clutter_clumps",
            "clutter_points",
            "clutter_spread_m",
            "side_lobe_arcs",
            "water_column_points",
            "outliers",
        ):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"sonar3d {name} must be a finite number >= 0, got {value}")


@dataclass(frozen=True)
class SeaFlsSettings:
    """What the realistic world adds to the FLS image (``docs/design/sim.md``, "The realistic world").

    Powers are in decibels relative to the floor's mean echo at the boresight (the display's gain point).

    Attributes:
        incidence_exponent: backscatter ~ cos(incidence) ** exponent (Lambert's law is 2; higher ends the seabed
            band sooner).
        object_gain_db: echo of the objects (and clutter bodies) relative to their reflectivity's, dB.
        roughness_db: spread of the bodies' echo from ray to ray (rough facets, log-normal, unit mean), dB.
        noise_db: water-column reverberation and receiver noise, dB, at mid range.
        noise_slope_db: change of the noise from the apex to the far end of the display, dB.
        near_field_db: change of the noise at the apex (blanking), fading to 0 at ``streak_range``, dB.
        display_grey_per_db: grey levels per dB of the log display.
        display_ref_grey: grey level of the reference echo (0 dB).
        display_knee_grey: above this grey level the display compresses softly towards 254 (no saturation).
        looks: shape of the speckle's gamma law (1 = Rayleigh; the sensor's averaging makes it larger).
        speckle_persistence: share of the speckle anchored to the world (a static scene keeps it from ping to ping).
        speckle_cell_m: size of the world cells the persistent speckle is drawn on, metres.
        speckle_blur_px: Gaussian blur of the speckle along ``(range bins, beams)``, one sigma.
        texture_db: standard deviation of the long-tailed multi-scale texture (world-anchored), dB.
        pulse_sigma_m: main lobe of the pulse response (Gaussian, one sigma), metres.
        ringing_tail: power of the pulse response's tail relative to its peak.
        ringing_decay_m: decay length of the tail, metres.
        ringing_period_m: period of the tail's oscillation, metres.
        azimuth_falloff_db: loss at the fan's edges relative to its centre (quadratic in azimuth), dB.
        streaks: mean number of bright radial streaks in the near field per ping.
        streak_db: brightness of a streak at the apex, dB.
        streak_range: share of the display range the streaks reach (they fade over it).
        suspended_clumps: mean number of suspended clumps (fish, weed) per ping.
        suspended_db: echo of one clump's scatterer, dB.
        particles: mean number of isolated water-column particles per ping.
        ghost_db: the multipath ghost of the objects (a surface bounce), dB relative to the objects' echo.
        ghost_delay_m: extra range of the ghost, metres.
        fls_lift_m: the FLS sits this far above the 3D sonar (along its -z): a parallax that changes what each
            sonar sees of a block but not the paper's 4-parameter model, which drops z.
        object_mask_db: a pixel belongs to the truth mask of the objects where their mean echo exceeds the rest
            (floor, clutter, noise) by this many dB.
    """

    incidence_exponent: float = 3.5
    object_gain_db: float = -17.0
    roughness_db: float = 2.0
    noise_db: float = -6.5
    noise_slope_db: float = 4.0
    near_field_db: float = -120.0
    display_grey_per_db: float = 8.0
    display_ref_grey: float = 118.0
    display_knee_grey: float = 190.0
    looks: float = 1.5
    speckle_persistence: float = 0.3
    speckle_cell_m: float = 0.012
    speckle_blur_px: tuple[float, float] = (0.5, 0.0)
    texture_db: float = 2.6
    pulse_sigma_m: float = 0.008
    ringing_tail: float = 0.2
    ringing_decay_m: float = 0.12
    ringing_period_m: float = 0.045
    azimuth_falloff_db: float = 1.8
    streaks: float = 10.0
    streak_db: float = 6.0
    streak_range: float = 0.1
    suspended_clumps: float = 2.0
    suspended_db: float = -2.0
    particles: float = 15.0
    ghost_db: float = -14.0
    ghost_delay_m: float = 0.9
    fls_lift_m: float = 0.1
    object_mask_db: float = -6.0

    def __post_init__(self) -> None:
        for name in (
            "incidence_exponent",
            "display_grey_per_db",
            "looks",
            "speckle_cell_m",
            "pulse_sigma_m",
            "ringing_decay_m",
            "ringing_period_m",
        ):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, f"sea_fls {name} must be > 0, got {value}")
        for name in (
            "texture_db",
            "roughness_db",
            "ringing_tail",
            "azimuth_falloff_db",
            "streaks",
            "suspended_clumps",
            "particles",
        ):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"sea_fls {name} must be >= 0, got {value}")
        for name in (
            "object_gain_db",
            "noise_db",
            "noise_slope_db",
            "near_field_db",
            "display_ref_grey",
            "display_knee_grey",
            "streak_db",
            "suspended_db",
            "ghost_db",
            "ghost_delay_m",
            "fls_lift_m",
            "object_mask_db",
        ):
            _check(_finite(getattr(self, name)), f"sea_fls {name} must be finite, got {getattr(self, name)}")
        _check(
            _finite(self.speckle_persistence) and 0 <= self.speckle_persistence <= 1,
            f"sea_fls speckle_persistence must lie in [0, 1], got {self.speckle_persistence}",
        )
        _check(
            _finite(self.streak_range) and 0 < self.streak_range <= 1,
            f"sea_fls streak_range must lie in (0, 1], got {self.streak_range}",
        )
        _check(
            len(self.speckle_blur_px) == 2 and all(_finite(b) and b >= 0 for b in self.speckle_blur_px),
            f"sea_fls speckle_blur_px must be two sigmas >= 0, got {self.speckle_blur_px}",
        )


@dataclass(frozen=True)
class SeaCloudSettings:
    """What the realistic world changes in the 3D-sonar cloud (``docs/design/sim.md``, "The realistic world").

    Attributes:
        range_noise_m: range noise on a smooth surface (replaces ``cloud.range_noise_a/b``), metres.
        range_step_m: the sensor's range quantisation step, metres.
        flicker: share of surface pixels per cloud whose return jumps to another echo along the beam.
        flicker_extent_m: ``(min, max)`` of the jump, metres (farther or nearer, log-uniform).
        flicker_patch_px: correlation length of the flickering patches, pixels.
        edge_mix: share of the pixels on a range discontinuity that report a mixed range between both sides.
        isolated: share of the detected pixels that report a spurious range (a water-column or side-lobe echo).
        isolated_far: share of the spurious returns placed beyond the surface (the rest are in front of it).
        dropout_fraction: share of the pixels lost (replaces ``cloud.dropout_fraction``).
        empty_returns: share of the pixels without an echo that report one anyway, at a random range (noise).
    """

    range_noise_m: float = 0.005
    range_step_m: float = 0.00076
    flicker: float = 0.06
    flicker_extent_m: tuple[float, float] = (0.35, 2.5)
    flicker_patch_px: float = 2.0
    edge_mix: float = 0.5
    isolated: float = 0.06
    isolated_far: float = 0.2
    dropout_fraction: float = 0.08
    empty_returns: float = 0.05

    def __post_init__(self) -> None:
        for name in ("range_noise_m", "range_step_m"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"sea_cloud {name} must be >= 0 metres, got {value}")
        _check(
            _finite(self.flicker_patch_px) and self.flicker_patch_px > 0,
            f"sea_cloud flicker_patch_px must be > 0, got {self.flicker_patch_px}",
        )
        for name in ("flicker", "edge_mix", "isolated", "isolated_far", "dropout_fraction", "empty_returns"):
            value = getattr(self, name)
            _check(_finite(value) and 0 <= value < 1, f"sea_cloud {name} must lie in [0, 1), got {value}")
        low, high = self.flicker_extent_m
        _check(
            _finite(low) and _finite(high) and 0 < low <= high,
            f"sea_cloud flicker_extent_m must be (min, max) metres with 0 < min <= max, got {self.flicker_extent_m}",
        )


@dataclass(frozen=True)
class SimConfig:
    """Everything :func:`fls3d.sim.simulate` needs; equal configs give bit-identical datasets.

    Attributes:
        seed: root of every random stream (int >= 0).
        frames: number of 3D-sonar clouds; the FLS pings cover the same period at their own rate.
        turbidity: 0 = clear water, 1 = default, 3+ = very turbid (scales speckle, haze, clutter, dropouts).
        theta: the true calibration (exact in paper geometry; the display scales in physical geometry).
        time_offset_s: true clock offset; a cloud acquired at true time ``t`` is stamped ``t - time_offset_s``,
            so adding it to the 3D-sonar stamps reaches the FLS clock (fls3d.data.pairing convention).
        geometry_mode: ``"paper"`` (the FLS display obeys theta exactly) or ``"physical"`` (slant range and a
            6-DoF mount; theta is then only the best 4-parameter approximation).
        fan: the FLS image geometry.
        sonar3d: the 3D sonar's field of view, range image size and range limits.
        scene, rig, trajectory, timing: see their classes.
        fls, cloud: image and point formation settings of the two sensors.
        corner_labels: number of frames that get a :class:`~fls3d.io.CornerLabel` (spread evenly).
        corner_block: index of the block whose top-face corners are labelled.
        world: ``realistic`` (default: tuned to real-sonar statistics, ``sea_fls`` and ``sea_cloud`` apply) or
            ``clean`` (the first simulator's world, bit for bit; ``sea_*`` are ignored).
        sea_fls, sea_cloud: what the realistic world adds to each sensor.
    """

    seed: int = 0
    frames: int = 20
    turbidity: float = 1.0
    theta: Calibration = PAPER_THETA
    time_offset_s: float = 0.0
    geometry_mode: GeometryMode = "paper"
    fan: FanGeometry = field(default_factory=FanGeometry)
    sonar3d: Sonar3DInfo = field(default_factory=Sonar3DInfo)
    scene: SceneConfig = field(default_factory=SceneConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    fls: FlsSettings = field(default_factory=FlsSettings)
    cloud: Sonar3DSettings = field(default_factory=Sonar3DSettings)
    corner_labels: int = 10
    corner_block: int = 0
    world: World = "realistic"
    sea_fls: SeaFlsSettings = field(default_factory=SeaFlsSettings)
    sea_cloud: SeaCloudSettings = field(default_factory=SeaCloudSettings)

    def __post_init__(self) -> None:
        _check(self.world in ("clean", "realistic"), f"world must be 'clean' or 'realistic', got {self.world!r}")
        _check(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
            f"seed must be an int >= 0, got {self.seed!r}",
        )
        _check(
            isinstance(self.frames, int) and not isinstance(self.frames, bool) and self.frames >= 1,
            f"frames must be an int >= 1, got {self.frames!r}",
        )
        _check(
            _finite(self.turbidity) and self.turbidity >= 0,
            f"turbidity must be a finite number >= 0, got {self.turbidity}",
        )
        _check(
            _finite(self.time_offset_s), f"time_offset_s must be a finite number of seconds, got {self.time_offset_s}"
        )
        _check(
            self.geometry_mode in ("paper", "physical"),
            f"geometry_mode must be 'paper' or 'physical', got {self.geometry_mode!r}",
        )
        _check(isinstance(self.theta, Calibration), f"theta must be a Calibration, got {type(self.theta).__name__}")
        _check(
            self.rig.mount is None or self.geometry_mode == "physical",
            "a rig mount (--mount) needs the physical geometry (--geometry physical)",
        )
        _check(isinstance(self.fan, FanGeometry), f"fan must be a FanGeometry, got {type(self.fan).__name__}")
        _check(
            isinstance(self.sonar3d, Sonar3DInfo), f"sonar3d must be a Sonar3DInfo, got {type(self.sonar3d).__name__}"
        )
        info = self.sonar3d
        _check(
            0 < info.hfov < math.pi and 0 < info.vfov < math.pi,
            f"sonar3d hfov and vfov must lie in (0, pi) rad, got {info.hfov}, {info.vfov}",
        )
        _check(
            info.width >= 2 and info.height >= 2,
            f"sonar3d range image must be at least 2 x 2, got {info.width} x {info.height}",
        )
        _check(
            0 <= info.range_min < info.range_max,
            f"sonar3d needs 0 <= range_min < range_max, got {info.range_min}, {info.range_max}",
        )
        _check(
            isinstance(self.corner_labels, int) and self.corner_labels >= 0,
            f"corner_labels must be an int >= 0, got {self.corner_labels!r}",
        )
        n_blocks = len(self.scene.blocks) if self.scene.kind == "blocks" else 2 if self.scene.kind == "mixed" else 0
        _check(
            self.corner_labels == 0 or n_blocks == 0 or 0 <= self.corner_block < n_blocks,
            f"corner_block must index one of the {n_blocks} blocks, got {self.corner_block}",
        )

    @property
    def n_pings(self) -> int:
        """Number of FLS pings: those that cover the period of the ``frames`` clouds at the FLS rate."""
        return max(1, round(self.frames * self.timing.fls_rate_hz / self.timing.sonar3d_rate_hz))

    def with_random_theta(
        self,
        *,
        dy_max: float = 0.5,
        psi_max: float = math.radians(15.0),
        scale_range: tuple[float, float] = (0.9, 1.1),
    ) -> SimConfig:
        """A copy whose true theta is drawn from the seed (its own stream) with :func:`random_theta`."""
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(self.seed, spawn_key=(_STREAM_THETA,))))
        theta = random_theta(rng, dy_max=dy_max, psi_max=psi_max, scale_range=scale_range)
        return dataclasses.replace(self, theta=theta)

    def to_dict(self) -> dict[str, Any]:
        """All settings as a JSON-compatible dict (angles in radians, lengths in metres)."""
        result = _to_json(self)
        assert isinstance(result, dict)
        return result

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SimConfig:
        """Rebuild a config from :meth:`to_dict` output; missing keys take their defaults, unknown keys fail."""
        config = _from_json(cls, data, "settings")
        assert isinstance(config, SimConfig)
        return config


def random_theta(
    rng: np.random.Generator,
    *,
    dy_max: float = 0.5,
    psi_max: float = math.radians(15.0),
    scale_range: tuple[float, float] = (0.9, 1.1),
) -> Calibration:
    """Draw a true theta uniformly: ``d_y`` in ``[-dy_max, dy_max]`` m, ``psi`` in ``[-psi_max, psi_max]`` rad,
    both scales in ``scale_range``."""
    low, high = scale_range
    if not (_finite(dy_max) and dy_max >= 0 and _finite(psi_max) and 0 <= psi_max < math.pi / 2):
        raise SimulationError(f"random_theta needs dy_max >= 0 m and psi_max in [0, pi/2) rad, got {dy_max}, {psi_max}")
    if not (_finite(low) and _finite(high) and 0 < low <= high):
        raise SimulationError(f"random_theta scale_range must be (min, max) with 0 < min <= max, got {scale_range}")
    dy, psi, s_r, s_alpha = rng.uniform([-dy_max, -psi_max, low, low], [dy_max, psi_max, high, high])
    return Calibration(dy=float(dy), psi=float(psi), s_r=float(s_r), s_alpha=float(s_alpha))


# --- JSON conversion ---------------------------------------------------------------------------------------


def _to_json(value: Any) -> Any:
    if isinstance(value, Calibration) and value.model == "paper":  # a paper theta: its four numbers only
        return {"dy": value.dy, "psi": value.psi, "s_r": value.s_r, "s_alpha": value.s_alpha}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # An unset optional setting (None by default) is left out: TOML has no null, and from_dict restores it.
        return {
            f.name: _to_json(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not (getattr(value, f.name) is None and f.default is None)
        }
    if isinstance(value, tuple | list):
        return [_to_json(item) for item in value]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def _from_json(hint: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(hint)
    if origin is Literal:
        if value not in typing.get_args(hint):
            raise SimulationError(f"{path} must be one of {typing.get_args(hint)}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        (non_none,) = (option for option in options if option is not type(None))
        return _from_json(non_none, value, path)
    if origin is tuple:
        return _tuple_from_json(hint, value, path)
    if hint is bool:
        if not isinstance(value, bool):
            raise SimulationError(f"{path} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SimulationError(f"{path} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SimulationError(f"{path} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise SimulationError(f"{path} must be a string, got {value!r}")
        return value
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _dataclass_from_json(hint, value, path)
    raise SimulationError(f"{path}: cannot read a value of type {hint!r}")


def _tuple_from_json(hint: Any, value: Any, path: str) -> tuple[Any, ...]:
    if not isinstance(value, list | tuple):
        raise SimulationError(f"{path} must be a list, got {value!r}")
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_from_json(args[0], item, f"{path}[{i}]") for i, item in enumerate(value))
    if len(value) != len(args):
        raise SimulationError(f"{path} must hold {len(args)} values, got {len(value)}")
    return tuple(_from_json(arg, item, f"{path}[{i}]") for i, (arg, item) in enumerate(zip(args, value, strict=True)))


def _dataclass_from_json(cls: type, value: Any, path: str) -> Any:
    if not isinstance(value, dict):
        raise SimulationError(f"{path} must be a table of settings, got {value!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(value) - names)
    if unknown:
        raise SimulationError(f"{path}: unknown setting(s) {', '.join(unknown)}")
    kwargs = {name: _from_json(hints[name], item, f"{path}.{name}") for name, item in value.items()}
    try:
        return cls(**kwargs)
    except SimulationError as error:
        raise SimulationError(f"{path}: {error}") from error
    except Fls3dError as error:
        raise SimulationError(f"{path}: {error}") from error
