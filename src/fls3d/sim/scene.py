"""The simulated world: a floor plane and boxes (cinder blocks and others), with their acoustic reflectivity.

World frame: FRD-like and fixed to the ground, x along the vehicle's initial heading, y to starboard, z down;
its origin is the 3D sonar's position at time 0, so the floor is the plane ``z = altitude``.

Surfaces are numbered for the ray caster: ``-1`` no hit, ``0`` the floor, ``1 + 6 k + f`` face ``f`` of box
``k`` (``f = 2 axis + (0 for the + face, 1 for the - face)``, the axes being the box's own x, y, z). A *body* is
``-1``, ``0`` (floor) or ``k + 1`` (box ``k``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import rotation_rpy
from fls3d.sim._linalg import rows_dot_vector
from fls3d.sim.config import BoxSpec, SceneConfig
from fls3d.sim.errors import SimulationError

__all__ = ["Box", "Scene", "default_scene"]

FACES_PER_BOX = 6

# The floor's reflectivity pattern: a few plane waves (sand ripples plus patches) drawn once per scene.
_TEXTURE_WAVES = 6


@dataclass(frozen=True)
class Box:
    """An oriented box in the world.

    Attributes:
        center: ``(x, y, z)`` of the box centre in the world, metres.
        size: extents along the box's own x, y, z axes, metres.
        yaw: heading of the box's x axis in the world, radians (boxes stay level).
        reflectivity: acoustic reflectivity of its surface.
        is_block: True for a cinder block of the field (False for other boxes).
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    reflectivity: float = 1.0
    is_block: bool = True

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64).reshape(-1)
        size = np.asarray(self.size, dtype=np.float64).reshape(-1)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise SimulationError(f"box center must be 3 finite coordinates in metres, got {self.center!r}")
        if size.shape != (3,) or not np.all(np.isfinite(size)) or not np.all(size > 0):
            raise SimulationError(f"box size must be 3 positive lengths in metres, got {self.size!r}")
        if not (math.isfinite(self.yaw) and math.isfinite(self.reflectivity) and self.reflectivity >= 0):
            raise SimulationError(f"box yaw must be finite and reflectivity >= 0, got {self.yaw}, {self.reflectivity}")
        object.__setattr__(self, "center", (float(center[0]), float(center[1]), float(center[2])))
        object.__setattr__(self, "size", (float(size[0]), float(size[1]), float(size[2])))

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``3 x 3`` rotation whose columns are the box's axes in the world."""
        return rotation_rpy(0.0, 0.0, self.yaw)

    @property
    def half_size(self) -> NDArray[np.float64]:
        """Half extents ``(3,)`` in metres."""
        return 0.5 * np.asarray(self.size, dtype=np.float64)

    def corners(self) -> NDArray[np.float64]:
        """The eight corners ``(8, 3)`` in the world, metres."""
        signs = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)], dtype=np.float64)
        local = signs * self.half_size
        world: NDArray[np.float64] = local @ self.rotation.T + np.asarray(self.center)
        return world

    def top_corners(self) -> NDArray[np.float64]:
        """The four corners ``(4, 3)`` of the top face (smallest world z) in the world, in polygon order."""
        hx, hy, hz = self.half_size
        local = np.array([[hx, hy, -hz], [hx, -hy, -hz], [-hx, -hy, -hz], [-hx, hy, -hz]])
        world: NDArray[np.float64] = local @ self.rotation.T + np.asarray(self.center)
        return world

    def contains(self, points: NDArray[np.float64], *, margin: float = 0.0) -> NDArray[np.bool_]:
        """``(N,)`` True where world ``points`` ``(N, 3)`` lie inside the box grown by ``margin`` metres."""
        local = (points - np.asarray(self.center)) @ self.rotation
        inside: NDArray[np.bool_] = np.all(np.abs(local) <= self.half_size + margin, axis=1)
        return inside


@dataclass(frozen=True, eq=False)
class Scene:
    """The floor and the boxes, in the world frame (see the module docstring).

    Attributes:
        floor_z: world z of the floor plane (the floor lies below, at larger z), metres.
        floor_reflectivity: mean reflectivity of the floor.
        floor_texture: relative amplitude of the floor's reflectivity pattern.
        boxes: the boxes; the cinder blocks have ``is_block``.
        texture_waves: ``(K, 4)`` plane waves of the floor pattern: wavenumbers ``kx, ky`` (rad/m), phase
            (rad), relative weight.
    """

    floor_z: float
    floor_reflectivity: float = 0.2
    floor_texture: float = 0.0
    boxes: tuple[Box, ...] = ()
    texture_waves: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))

    def __post_init__(self) -> None:
        if not math.isfinite(self.floor_z):
            raise SimulationError(f"scene floor_z must be finite, got {self.floor_z}")
        waves = np.asarray(self.texture_waves, dtype=np.float64)
        if waves.ndim != 2 or waves.shape[1] != 4:
            raise SimulationError(f"scene texture_waves must be (K, 4), got shape {waves.shape}")
        object.__setattr__(self, "texture_waves", waves)
        if not all(isinstance(box, Box) for box in self.boxes):
            raise SimulationError("scene boxes must all be fls3d.sim.Box instances")
        object.__setattr__(self, "boxes", tuple(self.boxes))

    @property
    def blocks(self) -> tuple[Box, ...]:
        """The cinder blocks (boxes with ``is_block``), in scene order."""
        return tuple(box for box in self.boxes if box.is_block)

    @cached_property
    def box_arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(centres (B, 3), rotations (B, 3, 3), half sizes (B, 3))`` for the ray caster."""
        if not self.boxes:
            return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
        centres = np.array([box.center for box in self.boxes], dtype=np.float64)
        rotations = np.stack([box.rotation for box in self.boxes])
        halves = np.stack([box.half_size for box in self.boxes])
        return centres, rotations, halves

    @cached_property
    def box_reflectivities(self) -> NDArray[np.float64]:
        """``(B,)`` reflectivity of each box."""
        return np.array([box.reflectivity for box in self.boxes], dtype=np.float64)

    def reflectivity(self, body: NDArray[np.integer], points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Reflectivity ``(N,)`` of the surfaces hit: ``body`` ``(N,)`` as in the module docstring, ``points``
        ``(N, 3)`` the world hit points (the floor's pattern depends on position). 0 where nothing was hit."""
        result = np.zeros(body.shape, dtype=np.float64)
        on_floor = body == 0
        if np.any(on_floor):
            result[on_floor] = self.floor_reflectivity * self.floor_pattern(points[on_floor, 0], points[on_floor, 1])
        on_box = body > 0
        if np.any(on_box):
            result[on_box] = self.box_reflectivities[body[on_box] - 1]
        return result

    def floor_pattern(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Relative floor reflectivity at world ``(x, y)`` (mean 1, within ``1 +- floor_texture``)."""
        if self.floor_texture == 0 or self.texture_waves.shape[0] == 0:
            return np.ones_like(x)
        kx, ky, phase, weight = self.texture_waves.T
        waves = rows_dot_vector(
            np.sin(np.multiply.outer(x, kx) + np.multiply.outer(y, ky) + phase), weight / weight.sum()
        )
        pattern: NDArray[np.float64] = 1.0 + self.floor_texture * waves
        return pattern


def default_scene(config: SceneConfig | None = None, *, altitude: float = 0.6, seed: int = 0) -> Scene:
    """Build the world of a :class:`~fls3d.sim.SceneConfig`.

    Args:
        config: the scene settings (default: four cinder blocks 1.75-2.8 m ahead).
        altitude: height of the 3D sonar above the floor at time 0, metres; the floor is ``z = altitude``.
        seed: seed of the floor's reflectivity pattern (int >= 0).

    Returns:
        A :class:`Scene` with the blocks resting on the floor (in ``config.blocks`` order) followed by the
        extra boxes.
    """
    config = config or SceneConfig()
    if not isinstance(config, SceneConfig):
        raise SimulationError(f"default_scene needs a SceneConfig, got {type(config).__name__}")
    if not (math.isfinite(altitude) and altitude > 0):
        raise SimulationError(f"altitude must be > 0 metres, got {altitude}")
    if not (isinstance(seed, int) and seed >= 0):
        raise SimulationError(f"scene seed must be an int >= 0, got {seed!r}")
    length, width, height = config.block_size
    boxes = [
        Box(
            center=(p.range_m * math.cos(p.azimuth), p.range_m * math.sin(p.azimuth), altitude - height / 2),
            size=(length, width, height),
            yaw=p.yaw,
            reflectivity=config.block_reflectivity,
            is_block=True,
        )
        for p in config.blocks
    ]
    boxes += [_extra_box(spec, altitude) for spec in config.extra_boxes]
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(99,)))
    # Ripples with 0.1-0.3 m wavelength plus patches of 1-3 m, at random headings.
    wavelengths = np.concatenate(
        [rng.uniform(0.1, 0.3, _TEXTURE_WAVES // 2), rng.uniform(1.0, 3.0, _TEXTURE_WAVES // 2)]
    )
    headings = rng.uniform(0, np.pi, _TEXTURE_WAVES)
    k = 2 * np.pi / wavelengths
    waves = np.column_stack(
        [
            k * np.cos(headings),
            k * np.sin(headings),
            rng.uniform(0, 2 * np.pi, _TEXTURE_WAVES),
            rng.uniform(0.5, 1.0, _TEXTURE_WAVES),
        ]
    )
    return Scene(
        floor_z=altitude,
        floor_reflectivity=config.floor_reflectivity,
        floor_texture=config.floor_texture,
        boxes=tuple(boxes),
        texture_waves=waves,
    )


def _extra_box(spec: BoxSpec, altitude: float) -> Box:
    z = altitude - spec.elevation - spec.height / 2
    return Box(
        center=(spec.x, spec.y, z),
        size=(spec.length, spec.width, spec.height),
        yaw=spec.yaw,
        reflectivity=spec.reflectivity,
        is_block=False,
    )
