"""The simulated world: a floor plane, boxes (cinder blocks and others), cylinders (pipes, pilings, a tyre) and
spheres (boulders), each with its acoustic reflectivity.

World frame: FRD-like and fixed to the ground, x along the vehicle's initial heading, y to starboard, z down;
its origin is the 3D sonar's position at time 0, so the floor is the plane ``z = altitude``.

Surfaces are numbered for the ray caster: ``-1`` no hit, ``0`` the floor, ``1 + 6 k + f`` face ``f`` of box
``k`` (``f = 2 axis + (0 for the + face, 1 for the - face)``, the axes being the box's own x, y, z); after the
``B`` boxes' faces come ``1 + 6 B + 3 i + p`` for cylinder ``i`` (``p`` 0 side, 1 the + cap, 2 the - cap) and then
``1 + 6 B + 3 C + s`` for sphere ``s``. A *body* is ``-1``, ``0`` (floor), ``k + 1`` (box ``k``),
``B + 1 + i`` (cylinder ``i``) or ``B + C + 1 + s`` (sphere ``s``). Bodies marked ``clutter`` (a piling, a
wall that is not the target) are drawn by both sonars but are not objects of the ground truth.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import rotation_rpy
from fls3d.sim._linalg import rows_dot_vector
from fls3d.sim.config import DEFAULT_PILING_XY, BlockPlacement, BoxSpec, SceneConfig
from fls3d.sim.errors import SimulationError

__all__ = ["DEBRIS_PER_SCENE", "Box", "Cylinder", "Scene", "Sphere", "default_scene"]

FACES_PER_BOX = 6
SURFACES_PER_CYLINDER = 3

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
        clutter: True for a structure that is not an object of the ground truth (a piling, a pier).
        debris: True for a piece of floor debris (see :data:`DEBRIS_PER_SCENE`): an object of the FLS truth
            mask, labelled ``CLUTTER`` in the 3D cloud (the paper's labelling is block against the rest).
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    reflectivity: float = 1.0
    is_block: bool = True
    clutter: bool = False
    debris: bool = False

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


@dataclass(frozen=True)
class Cylinder:
    """A finite solid cylinder with flat caps (a pipe, a piling; a tyre lying flat is a squat one).

    Attributes:
        center: ``(x, y, z)`` of the axis' midpoint in the world, metres.
        axis: ``(3,)`` direction of the axis in the world (normalised on construction).
        radius: radius, metres.
        length: length along the axis, metres.
        reflectivity: acoustic reflectivity of its surface.
        clutter: True for a structure that is not an object of the ground truth.
        debris: True for a piece of floor debris (a pipe stub; see :class:`Box`).
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float
    reflectivity: float = 1.0
    clutter: bool = False
    debris: bool = False

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64).reshape(-1)
        axis = np.asarray(self.axis, dtype=np.float64).reshape(-1)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise SimulationError(f"cylinder center must be 3 finite coordinates in metres, got {self.center!r}")
        norm = float(np.linalg.norm(axis)) if axis.shape == (3,) and np.all(np.isfinite(axis)) else 0.0
        if norm == 0.0:
            raise SimulationError(f"cylinder axis must be a finite non-zero 3-vector, got {self.axis!r}")
        for name in ("radius", "length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SimulationError(f"cylinder {name} must be > 0 metres, got {value}")
        if not (math.isfinite(self.reflectivity) and self.reflectivity >= 0):
            raise SimulationError(f"cylinder reflectivity must be >= 0, got {self.reflectivity}")
        unit = axis / norm
        object.__setattr__(self, "center", (float(center[0]), float(center[1]), float(center[2])))
        object.__setattr__(self, "axis", (float(unit[0]), float(unit[1]), float(unit[2])))

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere around the centre that holds the cylinder, metres."""
        return math.hypot(self.radius, self.length / 2)

    def contains(self, points: NDArray[np.float64], *, margin: float = 0.0) -> NDArray[np.bool_]:
        """``(N,)`` True where world ``points`` ``(N, 3)`` lie inside the cylinder grown by ``margin`` metres."""
        rel = points - np.asarray(self.center)
        along = rows_dot_vector(rel, np.asarray(self.axis))
        radial = np.linalg.norm(rel - along[:, None] * np.asarray(self.axis), axis=1)
        inside: NDArray[np.bool_] = (np.abs(along) <= self.length / 2 + margin) & (radial <= self.radius + margin)
        return inside


@dataclass(frozen=True)
class Sphere:
    """A sphere (a boulder; partly buried when its centre lies less than its radius above the floor).

    Attributes:
        center: ``(x, y, z)`` in the world, metres.
        radius: metres.
        reflectivity: acoustic reflectivity of its surface.
        clutter: True for a body that is not an object of the ground truth.
        debris: True for a piece of floor debris (a stone; see :class:`Box`).
    """

    center: tuple[float, float, float]
    radius: float
    reflectivity: float = 1.0
    clutter: bool = False
    debris: bool = False

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64).reshape(-1)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise SimulationError(f"sphere center must be 3 finite coordinates in metres, got {self.center!r}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise SimulationError(f"sphere radius must be > 0 metres, got {self.radius}")
        if not (math.isfinite(self.reflectivity) and self.reflectivity >= 0):
            raise SimulationError(f"sphere reflectivity must be >= 0, got {self.reflectivity}")
        object.__setattr__(self, "center", (float(center[0]), float(center[1]), float(center[2])))

    def contains(self, points: NDArray[np.float64], *, margin: float = 0.0) -> NDArray[np.bool_]:
        """``(N,)`` True where world ``points`` ``(N, 3)`` lie inside the sphere grown by ``margin`` metres."""
        inside: NDArray[np.bool_] = np.linalg.norm(points - np.asarray(self.center), axis=1) <= self.radius + margin
        return inside


@dataclass(frozen=True, eq=False)
class Scene:
    """The floor and the boxes, in the world frame (see the module docstring).

    Attributes:
        floor_z: world z of the floor plane (the floor lies below, at larger z), metres.
        floor_reflectivity: mean reflectivity of the floor.
        floor_texture: relative amplitude of the floor's reflectivity pattern.
        boxes: the boxes; the cinder blocks have ``is_block``.
        cylinders: the cylinders (pipes, pilings, a tyre).
        spheres: the spheres (boulders).
        texture_waves: ``(K, 4)`` plane waves of the floor pattern: wavenumbers ``kx, ky`` (rad/m), phase
            (rad), relative weight.
    """

    floor_z: float
    floor_reflectivity: float = 0.2
    floor_texture: float = 0.0
    boxes: tuple[Box, ...] = ()
    texture_waves: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    cylinders: tuple[Cylinder, ...] = ()
    spheres: tuple[Sphere, ...] = ()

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
        if not all(isinstance(c, Cylinder) for c in self.cylinders):
            raise SimulationError("scene cylinders must all be fls3d.sim.Cylinder instances")
        if not all(isinstance(c, Sphere) for c in self.spheres):
            raise SimulationError("scene spheres must all be fls3d.sim.Sphere instances")
        object.__setattr__(self, "cylinders", tuple(self.cylinders))
        object.__setattr__(self, "spheres", tuple(self.spheres))

    @property
    def bodies(self) -> tuple[Box | Cylinder | Sphere, ...]:
        """Every body in body order: body ``k + 1`` is ``bodies[k]`` (boxes, then cylinders, then spheres)."""
        return (*self.boxes, *self.cylinders, *self.spheres)

    @cached_property
    def clutter_bodies(self) -> NDArray[np.bool_]:
        """``(1 + n_bodies,)`` True at the body numbers of clutter (index 0, the floor, is False)."""
        return np.array([False, *(body.clutter for body in self.bodies)], dtype=bool)

    @cached_property
    def debris_bodies(self) -> NDArray[np.bool_]:
        """``(1 + n_bodies,)`` True at the body numbers of floor debris (objects of the FLS truth mask, clutter
        in the 3D cloud's labels; index 0, the floor, is False)."""
        return np.array([False, *(body.debris for body in self.bodies)], dtype=bool)

    def body_of_surface(self, surface: NDArray[np.integer]) -> NDArray[np.int32]:
        """Body numbers ``(N,)`` of surface numbers ``(N,)`` (see the module docstring)."""
        n_box_faces = FACES_PER_BOX * len(self.boxes)
        n_cyl_faces = SURFACES_PER_CYLINDER * len(self.cylinders)
        s = np.asarray(surface)
        body = np.where(s > 0, (s - 1) // FACES_PER_BOX + 1, s)
        on_cylinder = (s > n_box_faces) & (s <= n_box_faces + n_cyl_faces)
        body = np.where(on_cylinder, len(self.boxes) + 1 + (s - 1 - n_box_faces) // SURFACES_PER_CYLINDER, body)
        on_sphere = s > n_box_faces + n_cyl_faces
        body = np.where(
            on_sphere, len(self.boxes) + len(self.cylinders) + 1 + (s - 1 - n_box_faces - n_cyl_faces), body
        )
        result: NDArray[np.int32] = body.astype(np.int32, copy=False)
        return result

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
        """``(n_bodies,)`` reflectivity of each body (boxes first, then cylinders and spheres)."""
        return np.array([body.reflectivity for body in self.bodies], dtype=np.float64)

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


def default_scene(
    config: SceneConfig | None = None, *, altitude: float = 0.6, seed: int = 0, realistic: bool = False
) -> Scene:
    """Build the world of a :class:`~fls3d.sim.SceneConfig`.

    Args:
        config: the scene settings (default: four cinder blocks 1.75-2.8 m ahead); ``config.kind`` picks the
            layout: ``blocks`` (the paper's field), ``mixed`` (pipes, a tyre, boulders and blocks 1-5 m ahead) or
            ``wall`` (a pier wall with protruding fenders, pipes and ledges 3-4 m ahead, no floor in view).
        altitude: height of the 3D sonar above the floor at time 0, metres; the floor is ``z = altitude``
            (``wall`` puts the floor 25 m down instead, out of both sonars' reach).
        seed: seed of the floor's reflectivity pattern and, when ``realistic``, of the per-object reflectivity.
        realistic: the realistic world: each object gets its own reflectivity (log-normal, 0.35-1.0 of
            concrete's, drawn from the seed), unlabelled clutter stands in the scene (a piling beside the
            ``blocks`` and ``mixed`` fields, marked ``clutter``) and debris lies on the floor (``config.debris``
            pieces, by default :data:`DEBRIS_PER_SCENE`, marked ``debris``).

    Returns:
        A :class:`Scene`: the blocks resting on the floor (in ``config.blocks`` order for ``blocks``), then the
        extra boxes, then the scene's cylinders and spheres (in each kind, the realistic world's clutter and
        then its debris come last).
    """
    config = config or SceneConfig()
    if not isinstance(config, SceneConfig):
        raise SimulationError(f"default_scene needs a SceneConfig, got {type(config).__name__}")
    if not (math.isfinite(altitude) and altitude > 0):
        raise SimulationError(f"altitude must be > 0 metres, got {altitude}")
    if not (isinstance(seed, int) and seed >= 0):
        raise SimulationError(f"scene seed must be an int >= 0, got {seed!r}")
    floor_z = WALL_FLOOR_DEPTH_M if config.kind == "wall" else altitude
    length, width, height = config.block_size
    placements = config.blocks if config.kind == "blocks" else (MIXED_BLOCKS if config.kind == "mixed" else ())
    boxes = [
        Box(
            center=(p.range_m * math.cos(p.azimuth), p.range_m * math.sin(p.azimuth), floor_z - height / 2),
            size=(length, width, height),
            yaw=p.yaw,
            reflectivity=config.block_reflectivity,
            is_block=True,
        )
        for p in placements
    ]
    boxes += [_extra_box(spec, floor_z) for spec in config.extra_boxes]
    cylinders: list[Cylinder] = []
    spheres: list[Sphere] = []
    if config.kind == "mixed":
        cylinders, spheres = _mixed_shapes(floor_z)
    elif config.kind == "wall":
        wall_boxes, cylinders = _wall_shapes()
        boxes += wall_boxes
    if realistic:
        boxes, cylinders, spheres = _realistic_bodies(boxes, cylinders, spheres, config, floor_z, seed)
    if config.distance_scale is not None and config.distance_scale != 1.0:
        scale = config.distance_scale
        boxes = [_farther(body, scale) for body in boxes]
        cylinders = [_farther(body, scale) for body in cylinders]
        spheres = [_farther(body, scale) for body in spheres]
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
        floor_z=floor_z,
        floor_reflectivity=config.floor_reflectivity,
        floor_texture=config.floor_texture,
        boxes=tuple(boxes),
        texture_waves=waves,
        cylinders=tuple(cylinders),
        spheres=tuple(spheres),
    )


WALL_FLOOR_DEPTH_M = 25.0
"""Floor depth of the ``wall`` scene: beyond the 3D sonar's 15 m and the FLS's 6 m, so neither sees a floor."""

MIXED_BLOCKS = (
    BlockPlacement(2.6, math.radians(24.0), math.radians(30.0)),
    BlockPlacement(4.3, math.radians(-14.0), math.radians(-60.0)),
)
"""The two cinder blocks of the ``mixed`` scene (range, bearing, yaw)."""


def _mixed_shapes(floor_z: float) -> tuple[list[Cylinder], list[Sphere]]:
    """Pipes lying on the floor, a tyre lying flat and boulders half buried, 1-5 m ahead."""

    def lying(x: float, y: float, radius: float, length: float, yaw_deg: float) -> Cylinder:
        yaw = math.radians(yaw_deg)
        return Cylinder((x, y, floor_z - radius), (math.cos(yaw), math.sin(yaw), 0.0), radius, length)

    cylinders = [
        lying(2.0, -0.9, 0.10, 1.4, 25.0),
        lying(3.6, 0.55, 0.075, 1.0, 75.0),
        lying(4.7, -1.9, 0.15, 1.6, -10.0),
        # A tyre lying flat: a squat cylinder of its outer radius (its hole is not modelled).
        Cylinder((3.0, -0.15, floor_z - 0.11), (0.0, 0.0, 1.0), 0.33, 0.22),
    ]
    spheres = [
        Sphere((1.35, 0.45, floor_z - 0.08), 0.2),
        Sphere((3.9, 2.3, floor_z - 0.12), 0.32),
        Sphere((2.4, -2.0, floor_z - 0.05), 0.25),
    ]
    return cylinders, spheres


def _wall_shapes() -> tuple[list[Box], list[Cylinder]]:
    """A pier wall 3.4-4.4 m ahead at a 15 deg slant, with fenders, a vertical pipe and a ledge on its face."""
    yaw = math.radians(15.0)
    along = np.array([-math.sin(yaw), math.cos(yaw), 0.0])  # the wall's length direction (mostly starboard)
    normal = np.array([-math.cos(yaw), -math.sin(yaw), 0.0])  # its face, towards the vehicle
    face_centre = np.array([3.8, 0.2, 0.0])
    thickness = 0.6
    centre = face_centre - normal * thickness / 2
    wall = Box(center=tuple(centre), size=(thickness, 14.0, 10.0), yaw=yaw, reflectivity=0.7, is_block=False)
    ledge_centre = face_centre + normal * 0.2 + along * 1.2 + np.array([0.0, 0.0, 0.35])
    ledge = Box(center=tuple(ledge_centre), size=(0.4, 1.5, 0.25), yaw=yaw, reflectivity=1.0, is_block=False)
    fenders = [
        Cylinder(tuple(face_centre + normal * 0.22 + along * offset + np.array([0.0, 0.0, 0.1])), (0, 0, 1), 0.2, 1.2)
        for offset in (-1.6, 0.4, 2.6)
    ]
    pipe = Cylinder(tuple(face_centre + normal * 0.12 + along * -0.6), (0.0, 0.0, 1.0), 0.1, 6.0, reflectivity=0.9)
    return [wall, ledge], [*fenders, pipe]


def _realistic_bodies(
    boxes: list[Box],
    cylinders: list[Cylinder],
    spheres: list[Sphere],
    config: SceneConfig,
    floor_z: float,
    seed: int,
) -> tuple[list[Box], list[Cylinder], list[Sphere]]:
    """Per-object reflectivity (log-normal around 0.6 of concrete's, clipped to 0.35-1) and unlabelled clutter."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(98,)))
    n = len(boxes) + len(cylinders) + len(spheres)
    factors = np.clip(rng.lognormal(math.log(0.6), 0.35, n), 0.35, 1.0)
    boxes = [
        dataclasses.replace(b, reflectivity=b.reflectivity * float(f)) for b, f in zip(boxes, factors, strict=False)
    ]
    rest = factors[len(boxes) :]
    cylinders = [
        dataclasses.replace(c, reflectivity=c.reflectivity * float(f)) for c, f in zip(cylinders, rest, strict=False)
    ]
    rest = rest[len(cylinders) :]
    spheres = [
        dataclasses.replace(b, reflectivity=b.reflectivity * float(f)) for b, f in zip(spheres, rest, strict=False)
    ]
    if config.kind != "wall":
        # Pilings (by default one, 4.8 m out to port): bright, tall, and not objects of the ground truth.
        pilings = (DEFAULT_PILING_XY,) if config.clutter_pilings is None else config.clutter_pilings
        for x, y in pilings:
            cylinders.append(
                Cylinder(
                    (x, y, floor_z - 3.0), (0.0, 0.0, 1.0), 0.1, 6.0, reflectivity=PILING_REFLECTIVITY, clutter=True
                )
            )
    # Unlabelled boxes come last and keep their own reflectivity, so they change no other body's draw.
    boxes += [dataclasses.replace(_extra_box(spec, floor_z), clutter=True) for spec in config.clutter_boxes]
    count = DEBRIS_PER_SCENE[config.kind] if config.debris is None else config.debris
    if count > 0:
        # Debris comes last of each kind of body and draws from its own stream: the bodies above keep theirs.
        stones, fragments, stubs = _debris(count, (*boxes, *cylinders, *spheres), floor_z, seed)
        boxes += fragments
        cylinders += stubs
        spheres += stones
    return boxes, cylinders, spheres


PILING_REFLECTIVITY = 0.03
"""Reflectivity of the realistic world's unlabelled pilings (concrete's is 1)."""

DEBRIS_PER_SCENE = {"blocks": 7, "mixed": 0, "wall": 0}
"""Pieces of floor debris the realistic world scatters per scene kind when ``SceneConfig.debris`` is ``None``:
the real images behind issue 10's statistics show debris on a floor, and a field floor is never bare; the
``mixed`` scene is itself debris and the ``wall`` scene has no floor in view."""

_DEBRIS_RANGE_M = (1.4, 4.3)
_DEBRIS_BEARING_RAD = math.radians(50.0)
_SOFT_DEBRIS_EVERY = 3
_SOFT_DEBRIS_REFLECTIVITY = (0.02, 0.06)
_HARD_DEBRIS_MEDIAN = 0.6
_HARD_DEBRIS_REFLECTIVITY = (0.35, 1.0)


def _debris(
    count: int, bodies: tuple[Box | Cylinder | Sphere, ...], floor_z: float, seed: int
) -> tuple[list[Sphere], list[Box], list[Cylinder]]:
    """``count`` pieces of debris on the floor 1.4-4.3 m ahead within +-50 deg of the initial heading, clear of
    the other bodies and of each other, drawn from the scene seed's stream ``(96,)`` (deterministic per seed).

    Piece ``i`` lies in the ``i``-th of ``count`` rings of equal area (stratified, so that every seed spreads
    its debris from near to far instead of clumping it). Every third piece, starting with the nearest, is
    *soft*: wood or plastic (a plank, a crate, a bucket: a box 20-40 x 10-25 x 20-35 cm) that reflects hardly
    more than the floor (0.03-0.08 of concrete's), so its weak ringing tail cannot fill its shadow. The others
    are *hard*, with the objects' reflectivity (concrete's times a log-normal factor, 0.35-1): stones (spheres
    of 5-12 cm radius, half buried), brick and concrete fragments (boxes 10-25 x 6-15 x 5-14 cm) and pipe
    stubs (cylinders of 2.5-5 cm radius and 15-45 cm lying on the floor), all at random headings."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(96,)))
    taken = [(_footprint_centre(b), _footprint_radius(b) + 0.25) for b in bodies]
    stones: list[Sphere] = []
    fragments: list[Box] = []
    stubs: list[Cylinder] = []
    near2, far2 = _DEBRIS_RANGE_M[0] ** 2, _DEBRIS_RANGE_M[1] ** 2
    for i in range(count):
        ring = (near2 + (far2 - near2) * i / count, near2 + (far2 - near2) * (i + 1) / count)
        for _ in range(50):
            body = _debris_piece(rng, ring, soft=i % _SOFT_DEBRIS_EVERY == 0, floor_z=floor_z)
            xy = _footprint_centre(body)
            reach = _footprint_radius(body)
            if all(np.hypot(*(xy - centre)) >= reach + margin for centre, margin in taken):
                break
        else:
            continue  # no room in this ring
        taken.append((xy, reach + 0.15))
        if isinstance(body, Sphere):
            stones.append(body)
        elif isinstance(body, Box):
            fragments.append(body)
        else:
            stubs.append(body)
    return stones, fragments, stubs


def _debris_piece(
    rng: np.random.Generator, ring: tuple[float, float], *, soft: bool, floor_z: float
) -> Box | Cylinder | Sphere:
    """One piece of debris (see :func:`_debris`) at a random point of the ring ``ring`` (squared ranges, m²)."""
    r = math.sqrt(rng.uniform(*ring))
    bearing = rng.uniform(-_DEBRIS_BEARING_RAD, _DEBRIS_BEARING_RAD)
    x, y = r * math.cos(bearing), r * math.sin(bearing)
    kind = rng.uniform()
    size = rng.uniform(0.0, 1.0, 3)
    yaw = rng.uniform(0.0, math.pi)
    hard = float(np.clip(rng.lognormal(math.log(_HARD_DEBRIS_MEDIAN), 0.35), *_HARD_DEBRIS_REFLECTIVITY))
    if soft:
        length, width, height = 0.20 + 0.20 * size[0], 0.10 + 0.15 * size[1], 0.20 + 0.15 * size[2]
        reflectivity = float(rng.uniform(*_SOFT_DEBRIS_REFLECTIVITY))
        return Box((x, y, floor_z - height / 2), (length, width, height), yaw, reflectivity, False, debris=True)
    if kind < 0.4:
        radius = 0.05 + 0.07 * size[0]
        return Sphere((x, y, floor_z - 0.5 * radius), radius, hard, debris=True)
    if kind < 0.8:
        length, width, height = 0.10 + 0.15 * size[0], 0.06 + 0.09 * size[1], 0.05 + 0.09 * size[2]
        return Box((x, y, floor_z - height / 2), (length, width, height), yaw, hard, False, debris=True)
    radius, length = 0.025 + 0.025 * size[0], 0.15 + 0.30 * size[1]
    axis = (math.cos(yaw), math.sin(yaw), 0.0)
    return Cylinder((x, y, floor_z - radius), axis, radius, length, hard, debris=True)


def _footprint_centre(body: Box | Cylinder | Sphere) -> NDArray[np.float64]:
    return np.asarray(body.center[:2], dtype=np.float64)


def _footprint_radius(body: Box | Cylinder | Sphere) -> float:
    """Radius of a horizontal circle around the body's centre that holds its footprint, metres."""
    if isinstance(body, Box):
        return 0.5 * math.hypot(body.size[0], body.size[1])
    if isinstance(body, Cylinder):
        return body.bounding_radius
    return body.radius


_Body = typing.TypeVar("_Body", Box, Cylinder, Sphere)


def _farther(body: _Body, scale: float) -> _Body:
    """``body`` with its horizontal position from the origin multiplied by ``scale`` (size and depth kept)."""
    x, y, z = body.center
    return dataclasses.replace(body, center=(x * scale, y * scale, z))


def _extra_box(spec: BoxSpec, altitude: float) -> Box:
    z = altitude - spec.elevation - spec.height / 2
    return Box(
        center=(spec.x, spec.y, z),
        size=(spec.length, spec.width, spec.height),
        yaw=spec.yaw,
        reflectivity=spec.reflectivity,
        is_block=False,
    )
