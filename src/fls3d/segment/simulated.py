"""Training clouds from the simulator's realistic world, on seeds and block layouts no evaluation uses.

The synthetic clouds of section IV.A (:mod:`fls3d.segment.synthetic`) hold blocks, a floor and Gaussian noise
around the blocks. The realistic world's clouds (:mod:`fls3d.sim`, the default world and the one every accuracy
claim is measured in) hold more: noise returns at random ranges in pixels with no echo (about 15 % of a raw
crop), flicker to another echo along the beam, isolated spurious returns, mixed ranges on range edges, a bright
unlabelled piling, range quantisation and dropouts. A network that never saw them calls almost everything a block
(``docs/design/segment.md``, "Training on simulated recordings"). This module draws recordings of that world
whose layouts and seeds are disjoint from every held-out recording, and turns each frame into the three inputs
the network is evaluated on (the raw crop, the SOR-filtered crop and the FLS-filtered crop, under the
recording's true calibration), each with its per-point truth labels (object 1, everything else 0).

Disjointness: recording ``r`` of seed ``s`` is simulated with the simulator seed
``TRAINING_SEED_BASE + 1000 s + r`` (held-out recordings use seeds below ``TRAINING_SEED_BASE``), always in the
``blocks`` scene with four blocks at random positions and yaws (never the default field, never the ``mixed``
scene, whose pipes, tyre and boulders the network therefore never sees), at a random altitude, tilt and turbidity.
Up to ``extra_boxes`` boxes of random size and kind (crates 0.2-0.8 m long, pipe-like beams 0.8-2 m long and
0.1-0.3 m thick, squat boxes 0.3-0.7 m wide) stand among the blocks; the simulator labels them object, so the
network learns "an object stands proud of the floor" rather than "an object is a cinder block". The ``mixed``
scene's cylinders (pipes, tyre) and spheres (boulders) never appear in training; only these box-shaped
stand-ins do.

Clutter (unlabelled structures) moves too: 0 to ``clutter_pilings`` pilings and 0 to ``clutter_boxes`` slabs of
quay wall at random places in view, never within ``held_out_clearance`` of a clutter position a held-out
recording uses (:data:`HELD_OUT_CLUTTER_XY`: the simulator's default piling, which every default ``blocks`` and
``mixed`` recording holds, and the clutter of the benchmark's moved layout), so no evaluation shows clutter where
training had any.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.data import PointLabel
from fls3d.segment.errors import SegmentError
from fls3d.segment.evaluate import frame_inputs

__all__ = [
    "HELD_OUT_BLOCKS",
    "HELD_OUT_CLUTTER_XY",
    "HELD_OUT_PILINGS",
    "HELD_OUT_SLABS",
    "TRAINING_SEED_BASE",
    "VALIDATION_BLOCKS",
    "VALIDATION_CLUTTER_XY",
    "VALIDATION_PILINGS",
    "VALIDATION_SLABS",
    "SimulatedSettings",
    "random_clutter",
    "random_layout",
    "simulated_clouds",
    "simulated_inputs",
]

TRAINING_SEED_BASE = 1_000_000
"""Simulator seeds of training recordings start here; held-out recordings must use smaller seeds."""

HELD_OUT_BLOCKS: tuple[tuple[float, float, float], ...] = (
    (2.0, 0.35, 0.0),
    (2.55, 0.22, 1.57),
    (3.3, -0.09, 0.79),
    (3.65, -0.38, -0.52),
)
"""The benchmark's held-out ``blocks`` recording with another arrangement (fixed before any result was seen):
blocks ``(range m, bearing rad, yaw rad)`` in a staggered line 2-3.7 m out, unlike the default field."""
HELD_OUT_PILINGS: tuple[tuple[float, float], ...] = ((2.6, -1.4),)
"""The pilings ``(x, y)`` (world, metres) of that recording."""
HELD_OUT_SLABS: tuple[tuple[float, float, float, float, float, float], ...] = ((4.6, 1.8, 2.0, 0.4, 0.6, 0.52),)
"""Its unlabelled slab of quay wall ``(x, y, length, width, height, yaw)`` (world, metres, radians)."""

HELD_OUT_CLUTTER_XY: tuple[tuple[float, float], ...] = (
    (4.3, -2.5),  # fls3d.sim.DEFAULT_PILING_XY: every default blocks and mixed recording
    *HELD_OUT_PILINGS,
    *((slab[0], slab[1]) for slab in HELD_OUT_SLABS),
)
"""World ``(x, y)`` of every clutter body of a held-out recording; training clutter keeps clear of them."""

VALIDATION_BLOCKS: tuple[tuple[float, float, float], ...] = (
    (2.3, -0.1, 0.3),
    (2.75, 0.3, -1.1),
    (3.1, 0.05, 1.9),
    (3.5, 0.42, 0.6),
)
"""A development recording of session 5 with a moved layout and unseen clutter, in the spirit of the held-out moved
layout but not it: the design is judged on it so that the held-out set stays held out."""
VALIDATION_PILINGS: tuple[tuple[float, float], ...] = ((3.0, -0.45),)
"""Its piling, 0.6-0.75 m from two blocks."""
VALIDATION_SLABS: tuple[tuple[float, float, float, float, float, float], ...] = ((4.4, -1.2, 1.6, 0.35, 0.5, 0.3),)
"""Its slab of quay wall ``(x, y, length, width, height, yaw)``."""
VALIDATION_CLUTTER_XY: tuple[tuple[float, float], ...] = (
    *VALIDATION_PILINGS,
    *((slab[0], slab[1]) for slab in VALIDATION_SLABS),
)
"""World ``(x, y)`` of the development recording's clutter; training clutter keeps clear of these too."""


@dataclass(frozen=True)
class SimulatedSettings:
    """How the training recordings are drawn (lengths in metres, angles in radians).

    Attributes:
        frames: clouds per recording (consecutive clouds of one recording are alike: prefer more recordings).
        n_blocks: blocks per layout.
        field_range: range of the field centre ahead of the sensor, ``(min, max)``.
        field_bearing: half-width of the field centre's bearing.
        field_spread: half-size of the square in which block centres are drawn around the field centre.
        altitude: sensor height above the floor, ``(min, max)``.
        tilt: sensor pitch down, ``(min, max)``.
        turbidity: the simulator's turbidity, ``(min, max)`` (uniform).
        working_range: displayed range of the crop, ``(min, max)`` (the FLS working range).
        inputs: which inputs of each frame become training clouds (``raw``, ``sor``, ``fls``, and
            ``fls_jitter``: the FLS-filtered crop under the true calibration perturbed by ``calibration_jitter``, as
            an estimated calibration leaves it).
        calibration_jitter: standard deviations of ``(d_y m, psi rad, s_r, s_alpha)`` for ``fls_jitter``.
        extra_boxes: the most boxes of random size added to a layout (0 to this many, uniform).
        debris: pieces of floor debris (the simulator's own generator: soft planks, crates and buckets as high
            as a block or higher, hard stones, fragments and pipe stubs; labelled clutter) per recording, ``(min,
            max)`` (uniform integers); the simulator's own default is 7 per ``blocks`` scene. Session 9 measured
            14-28 on the development recordings and kept 7-14 (``docs/design/segment.md``, "Session 9").
        clutter_pilings: the most unlabelled pilings at random places (0 to this many).
        clutter_boxes: the most unlabelled slabs of quay wall at random places (0 to this many).
        held_out_clearance: training clutter stays this far from every :data:`HELD_OUT_CLUTTER_XY`.
    """

    frames: int = 3
    n_blocks: int = 4
    field_range: tuple[float, float] = (1.5, 4.0)
    field_bearing: float = 0.4
    field_spread: float = 0.9
    altitude: tuple[float, float] = (0.5, 0.7)
    tilt: tuple[float, float] = (math.radians(12.0), math.radians(18.0))
    turbidity: tuple[float, float] = (0.0, 3.0)
    working_range: tuple[float, float] = (0.0, 6.0)
    inputs: tuple[str, ...] = ("raw", "sor", "fls")
    calibration_jitter: tuple[float, float, float, float] = (0.02, math.radians(0.5), 0.01, 0.01)
    extra_boxes: int = 3
    debris: tuple[int, int] = (7, 14)
    clutter_pilings: int = 2
    clutter_boxes: int = 1
    held_out_clearance: float = 1.0

    def __post_init__(self) -> None:
        for name in ("clutter_pilings", "clutter_boxes"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise SegmentError(f"{name} must be an integer >= 0, got {value!r}")
        if not (math.isfinite(self.held_out_clearance) and self.held_out_clearance >= 0):
            raise SegmentError(f"held_out_clearance must be >= 0 metres, got {self.held_out_clearance}")
        if not (isinstance(self.frames, int) and self.frames >= 1):
            raise SegmentError(f"frames per recording must be an integer >= 1, got {self.frames!r}")
        if not (isinstance(self.extra_boxes, int) and self.extra_boxes >= 0):
            raise SegmentError(f"extra_boxes must be an integer >= 0, got {self.extra_boxes!r}")
        low, high = self.debris
        if not (isinstance(low, int) and isinstance(high, int) and 0 <= low <= high <= 200):
            raise SegmentError(f"debris must be (min, max) integers with 0 <= min <= max <= 200, got {self.debris}")
        if not (isinstance(self.n_blocks, int) and self.n_blocks >= 1):
            raise SegmentError(f"n_blocks must be an integer >= 1, got {self.n_blocks!r}")
        for name in ("field_range", "altitude", "tilt", "turbidity", "working_range"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
                raise SegmentError(f"{name} must be (min, max) with 0 <= min <= max, got {getattr(self, name)}")
        if not self.inputs or not set(self.inputs) <= {"raw", "sor", "fls", "fls_jitter"}:
            raise SegmentError(f"inputs must be a non-empty subset of raw, sor, fls, fls_jitter, got {self.inputs}")
        if len(self.calibration_jitter) != 4 or not all(math.isfinite(v) and v >= 0 for v in self.calibration_jitter):
            raise SegmentError(f"calibration_jitter must be 4 standard deviations >= 0, got {self.calibration_jitter}")


def random_layout(
    settings: SimulatedSettings, rng: np.random.Generator
) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float, float, float, float]]]:
    """A random field: ``n_blocks`` blocks ``(range, azimuth, yaw)`` around a random field centre, at least
    0.48 m apart, and 0 to ``extra_boxes`` boxes ``(x, y, length, width, height, yaw)`` (metres, radians) at least
    0.7 m from every block and each other."""
    field_range = float(rng.uniform(*settings.field_range))
    bearing = float(rng.uniform(-settings.field_bearing, settings.field_bearing))
    centre = np.array([field_range * math.cos(bearing), field_range * math.sin(bearing)])
    placed: list[NDArray[np.float64]] = []
    for _ in range(200 * settings.n_blocks):
        if len(placed) == settings.n_blocks:
            break
        candidate = centre + rng.uniform(-settings.field_spread, settings.field_spread, size=2)
        if candidate[0] > 0.8 and all(np.hypot(*(candidate - other)) > 0.48 for other in placed):
            placed.append(candidate)
    blocks = [
        (float(np.hypot(*xy)), float(math.atan2(xy[1], xy[0])), float(rng.uniform(-math.pi, math.pi))) for xy in placed
    ]
    boxes: list[tuple[float, float, float, float, float, float]] = []
    wanted = int(rng.integers(0, settings.extra_boxes + 1))
    for _ in range(200):
        if len(boxes) == wanted:
            break
        candidate = centre + rng.uniform(-1.3 * settings.field_spread, 1.3 * settings.field_spread, size=2)
        if candidate[0] > 1.0 and all(np.hypot(*(candidate - other)) > 0.7 for other in placed):
            placed.append(candidate)
            # Every kind is kept clear of the floor debris's sizes (which the simulator labels CLUTTER: stones
            # <= 0.24 m across, fragments <= 0.25 x 0.15 x 0.14 m, pipe stubs <= 0.45 m long and 0.1 m thick):
            # a labelled box of debris size would teach the network that debris is an object.
            kind = int(rng.integers(0, 3))
            if kind == 0:  # a crate or a step
                length, width, height = rng.uniform(0.5, 0.8), rng.uniform(0.3, 0.5), rng.uniform(0.15, 0.45)
            elif kind == 1:  # long and thin, lying like a pipe or a beam
                length, width = rng.uniform(0.8, 2.0), rng.uniform(0.15, 0.3)
                height = width * rng.uniform(0.9, 1.1)
            else:  # squat, like a boulder or a tyre
                length, width, height = rng.uniform(0.4, 0.7), rng.uniform(0.4, 0.7), rng.uniform(0.15, 0.4)
            yaw = rng.uniform(-math.pi, math.pi)
            boxes.append(
                (float(candidate[0]), float(candidate[1]), float(length), float(width), float(height), float(yaw))
            )
    return blocks, boxes


def random_clutter(
    settings: SimulatedSettings,
    occupied: list[tuple[float, float]],
    rng: np.random.Generator,
) -> tuple[list[tuple[float, float]], list[tuple[float, float, float, float, float, float]]]:
    """Unlabelled clutter for one training recording: pilings ``(x, y)`` and slabs ``(x, y, length, width,
    height, yaw)`` (world frame, metres, radians), 1-5.8 m out within +-0.9 rad, at least 0.7 m from every
    ``occupied`` position and each other, and ``held_out_clearance`` from every :data:`HELD_OUT_CLUTTER_XY` and
    :data:`VALIDATION_CLUTTER_XY`."""
    taken = [np.asarray(xy, dtype=np.float64) for xy in occupied]
    held_out = [np.asarray(xy, dtype=np.float64) for xy in (*HELD_OUT_CLUTTER_XY, *VALIDATION_CLUTTER_XY)]

    def draw(clearance: float) -> NDArray[np.float64] | None:
        for _ in range(200):
            distance, bearing = rng.uniform(1.0, 5.8), rng.uniform(-0.9, 0.9)
            candidate = np.array([distance * math.cos(bearing), distance * math.sin(bearing)])
            if all(np.hypot(*(candidate - other)) > clearance for other in taken) and all(
                np.hypot(*(candidate - other)) > settings.held_out_clearance for other in held_out
            ):
                taken.append(candidate)
                return candidate
        return None

    pilings: list[tuple[float, float]] = []
    for _ in range(int(rng.integers(0, settings.clutter_pilings + 1))):
        found = draw(0.7)
        if found is not None:
            pilings.append((float(found[0]), float(found[1])))
    slabs: list[tuple[float, float, float, float, float, float]] = []
    for _ in range(int(rng.integers(0, settings.clutter_boxes + 1))):
        found = draw(1.2)
        if found is not None:
            length, width, height = rng.uniform(0.8, 2.5), rng.uniform(0.2, 0.5), rng.uniform(0.3, 1.0)
            yaw = rng.uniform(-math.pi, math.pi)
            slabs.append((float(found[0]), float(found[1]), float(length), float(width), float(height), float(yaw)))
    return pilings, slabs


def simulated_clouds(
    recordings: int,
    *,
    seed: int = 0,
    settings: SimulatedSettings | None = None,
    on_recording: Callable[[int], None] | None = None,
) -> list[tuple[NDArray[np.float32], NDArray[np.uint8]]]:
    """Training clouds ``(points (N, 3) float32 FRD metres, labels (N,) uint8)`` from ``recordings`` recordings.

    Every frame of every recording gives one cloud per name in ``settings.inputs`` (empty inputs are skipped).
    Recording ``r`` depends on ``seed`` and ``r`` only. :func:`simulated_inputs` gives the same clouds, in the
    same order, with the input kind of each.

    Raises:
        SegmentError: when ``recordings`` is not a positive integer or ``seed`` is negative.
    """
    return [
        (points, labels)
        for points, labels, _ in simulated_inputs(recordings, seed=seed, settings=settings, on_recording=on_recording)
    ]


def simulated_inputs(
    recordings: int,
    *,
    seed: int = 0,
    settings: SimulatedSettings | None = None,
    on_recording: Callable[[int], None] | None = None,
) -> list[tuple[NDArray[np.float32], NDArray[np.uint8], str]]:
    """:func:`simulated_clouds` with each cloud's input kind: ``(points, labels, kind)``, ``kind`` one of
    ``settings.inputs`` (``raw``, ``sor``, ``fls``, ``fls_jitter``), so a decision threshold can be chosen per
    kind on the validation split (:func:`fls3d.segment.train.train_pointnet`'s ``kinds``).

    Raises:
        SegmentError: when ``recordings`` is not a positive integer or ``seed`` is negative.
    """
    from fls3d.sim import BlockPlacement, BoxSpec, RigConfig, SceneConfig, SimConfig, simulate

    if not (isinstance(recordings, int) and recordings >= 1):
        raise SegmentError(f"the number of training recordings must be an integer >= 1, got {recordings!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise SegmentError(f"seed must be an integer >= 0, got {seed!r}")
    settings = settings or SimulatedSettings()
    clouds: list[tuple[NDArray[np.float32], NDArray[np.uint8], str]] = []
    for r in range(recordings):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(7, r))))
        layout, extra = random_layout(settings, rng)
        blocks = tuple(BlockPlacement(*placement) for placement in layout)
        boxes = tuple(BoxSpec(x, y, length, width, height, yaw=yaw) for x, y, length, width, height, yaw in extra)
        occupied = [(r * math.cos(a), r * math.sin(a)) for r, a, _ in layout] + [(b[0], b[1]) for b in extra]
        pilings, slabs = random_clutter(settings, occupied, rng)
        clutter = tuple(BoxSpec(x, y, length, width, height, yaw=yaw) for x, y, length, width, height, yaw in slabs)
        debris = int(rng.integers(settings.debris[0], settings.debris[1] + 1))
        config = SimConfig(
            seed=TRAINING_SEED_BASE + 1000 * seed + r,
            frames=settings.frames,
            turbidity=float(rng.uniform(*settings.turbidity)),
            scene=SceneConfig(
                blocks=blocks,
                extra_boxes=boxes,
                kind="blocks",
                clutter_pilings=tuple(pilings),
                clutter_boxes=clutter,
                debris=debris,
            ),
            rig=RigConfig(altitude=float(rng.uniform(*settings.altitude)), tilt=float(rng.uniform(*settings.tilt))),
            corner_labels=0,
            world="realistic",
        )
        data = simulate(config)
        assert data.truth is not None
        for frame in data.frames(time_offset_s=data.truth.time_offset_s):
            points = np.asarray(frame.cloud.points, dtype=np.float32)
            if frame.cloud.labels is None:
                raise SegmentError("the simulator returned a cloud without labels")
            labels = (frame.cloud.labels == PointLabel.OBJECT).astype(np.uint8)
            inputs = frame_inputs(
                points,
                frame.ping.image,
                fan=data.fan,
                calibration=data.truth.calibration,
                working_range=settings.working_range,
            )
            if "fls_jitter" in settings.inputs:
                truth = data.truth.calibration
                dy, psi, s_r, s_alpha = rng.normal(0.0, 1.0, 4) * np.asarray(settings.calibration_jitter)
                jittered = dataclasses.replace(
                    truth,
                    dy=truth.dy + float(dy),
                    psi=truth.psi + float(psi),
                    s_r=truth.s_r + float(s_r),
                    s_alpha=truth.s_alpha + float(s_alpha),
                )
                inputs.keep["fls_jitter"] = frame_inputs(
                    points, frame.ping.image, fan=data.fan, calibration=jittered, working_range=settings.working_range
                ).keep["fls"]
            for name in settings.inputs:
                keep = inputs.keep[name]
                if keep.sum() >= 16:
                    clouds.append((points[keep], labels[keep], name))
        if on_recording is not None:
            on_recording(r + 1)
    return clouds
