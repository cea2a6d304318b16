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
network learns "an object stands proud of the floor" rather than "an object is a cinder block".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.data import PointLabel
from fls3d.segment.errors import SegmentError
from fls3d.segment.evaluate import frame_inputs

__all__ = ["TRAINING_SEED_BASE", "SimulatedSettings", "random_layout", "simulated_clouds"]

TRAINING_SEED_BASE = 1_000_000
"""Simulator seeds of training recordings start here; held-out recordings must use smaller seeds."""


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
        inputs: which inputs of each frame become training clouds (``raw``, ``sor``, ``fls``).
        extra_boxes: the most boxes of random size added to a layout (0 to this many, uniform).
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
    extra_boxes: int = 3

    def __post_init__(self) -> None:
        if not (isinstance(self.frames, int) and self.frames >= 1):
            raise SegmentError(f"frames per recording must be an integer >= 1, got {self.frames!r}")
        if not (isinstance(self.extra_boxes, int) and self.extra_boxes >= 0):
            raise SegmentError(f"extra_boxes must be an integer >= 0, got {self.extra_boxes!r}")
        if not (isinstance(self.n_blocks, int) and self.n_blocks >= 1):
            raise SegmentError(f"n_blocks must be an integer >= 1, got {self.n_blocks!r}")
        for name in ("field_range", "altitude", "tilt", "turbidity", "working_range"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
                raise SegmentError(f"{name} must be (min, max) with 0 <= min <= max, got {getattr(self, name)}")
        if not self.inputs or not set(self.inputs) <= {"raw", "sor", "fls"}:
            raise SegmentError(f"inputs must be a non-empty subset of raw, sor, fls, got {self.inputs}")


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
            kind = int(rng.integers(0, 3))
            if kind == 0:  # a crate or a step
                length, width, height = rng.uniform(0.2, 0.8), rng.uniform(0.15, 0.5), rng.uniform(0.1, 0.45)
            elif kind == 1:  # long and thin, lying like a pipe or a beam
                length, width = rng.uniform(0.8, 2.0), rng.uniform(0.1, 0.3)
                height = width * rng.uniform(0.8, 1.2)
            else:  # squat, like a boulder or a tyre
                length, width, height = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.15, 0.4)
            yaw = rng.uniform(-math.pi, math.pi)
            boxes.append(
                (float(candidate[0]), float(candidate[1]), float(length), float(width), float(height), float(yaw))
            )
    return blocks, boxes


def simulated_clouds(
    recordings: int,
    *,
    seed: int = 0,
    settings: SimulatedSettings | None = None,
    on_recording: Callable[[int], None] | None = None,
) -> list[tuple[NDArray[np.float32], NDArray[np.uint8]]]:
    """Training clouds ``(points (N, 3) float32 FRD metres, labels (N,) uint8)`` from ``recordings`` recordings.

    Every frame of every recording gives one cloud per name in ``settings.inputs`` (empty inputs are skipped).
    Recording ``r`` depends on ``seed`` and ``r`` only.

    Raises:
        SegmentError: when ``recordings`` is not a positive integer or ``seed`` is negative.
    """
    from fls3d.sim import BlockPlacement, BoxSpec, RigConfig, SceneConfig, SimConfig, simulate

    if not (isinstance(recordings, int) and recordings >= 1):
        raise SegmentError(f"the number of training recordings must be an integer >= 1, got {recordings!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise SegmentError(f"seed must be an integer >= 0, got {seed!r}")
    settings = settings or SimulatedSettings()
    clouds: list[tuple[NDArray[np.float32], NDArray[np.uint8]]] = []
    for r in range(recordings):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(7, r))))
        layout, extra = random_layout(settings, rng)
        blocks = tuple(BlockPlacement(*placement) for placement in layout)
        boxes = tuple(BoxSpec(x, y, length, width, height, yaw=yaw) for x, y, length, width, height, yaw in extra)
        config = SimConfig(
            seed=TRAINING_SEED_BASE + 1000 * seed + r,
            frames=settings.frames,
            turbidity=float(rng.uniform(*settings.turbidity)),
            scene=SceneConfig(blocks=blocks, extra_boxes=boxes, kind="blocks"),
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
            for name in settings.inputs:
                keep = inputs.keep[name]
                if keep.sum() >= 16:
                    clouds.append((points[keep], labels[keep]))
        if on_recording is not None:
            on_recording(r + 1)
    return clouds
