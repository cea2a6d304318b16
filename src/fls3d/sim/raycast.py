"""Vectorised ray casting against the scene: ray/plane for the floor, slab test for each box, quadrics for the
cylinders and spheres, nearest hit wins.

All rays of one call share an origin (a sensor), which lets each box be culled with one dot product per ray:
only rays inside the cone that holds the box's bounding sphere go through the slab test. Occlusion between
objects is exact because every candidate hit is compared with the nearest one found so far.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.sim._linalg import rows_dot
from fls3d.sim.errors import SimulationError
from fls3d.sim.scene import FACES_PER_BOX, SURFACES_PER_CYLINDER, Scene

__all__ = ["RayHits", "cast_rays"]

_EPSILON = 1e-9


@dataclass(frozen=True, eq=False)
class RayHits:
    """The first surface each ray meets.

    Attributes:
        distance: ``(N,)`` distance along the (unit) ray in metres, ``inf`` where nothing was hit.
        surface: ``(N,)`` int32 surface number (see :mod:`fls3d.sim.scene`): -1 none, 0 floor, ``1 + 6 k + f``.
        normal: ``(N, 3)`` unit world normal of the surface hit, facing the ray (zeros where nothing was hit).
        body_index: ``(N,)`` body of each hit when the scene has cylinders or spheres (``None``: boxes only).
    """

    distance: NDArray[np.float64]
    surface: NDArray[np.int32]
    normal: NDArray[np.float64]
    body_index: NDArray[np.int32] | None = None

    @property
    def body(self) -> NDArray[np.int32]:
        """``(N,)`` body hit: -1 none, 0 floor, ``k + 1`` body ``k`` (see :mod:`fls3d.sim.scene`)."""
        if self.body_index is not None:
            return self.body_index
        body: NDArray[np.int32] = np.where(self.surface > 0, (self.surface - 1) // FACES_PER_BOX + 1, self.surface)
        return body.astype(np.int32, copy=False)

    @property
    def hit(self) -> NDArray[np.bool_]:
        """``(N,)`` True where the ray met a surface."""
        hit: NDArray[np.bool_] = self.surface >= 0
        return hit


def cast_rays(scene: Scene, origin: ArrayLike, directions: ArrayLike) -> RayHits:
    """Cast rays from one origin into the scene.

    Args:
        scene: the world.
        origin: ``(3,)`` ray origin in the world frame, metres (above the floor, outside every box).
        directions: ``(N, 3)`` unit ray directions in the world frame.

    Returns:
        The nearest hit of each ray (:class:`RayHits`).
    """
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    d = np.asarray(directions, dtype=np.float64)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise SimulationError(f"ray origin must be 3 finite coordinates in metres, got {np.asarray(origin)!r}")
    if d.ndim != 2 or d.shape[1] != 3:
        raise SimulationError(f"ray directions must be an (N, 3) array, got shape {d.shape}")
    n = d.shape[0]
    distance = np.full(n, np.inf)
    surface = np.full(n, -1, dtype=np.int32)
    normal = np.zeros((n, 3))
    if n == 0:
        return RayHits(distance, surface, normal)

    # Floor: the plane z = floor_z, seen from above (rays going down, +z).
    if o[2] < scene.floor_z:
        down = d[:, 2] > _EPSILON
        t_floor = (scene.floor_z - o[2]) / d[down, 2]
        distance[down] = t_floor
        surface[down] = 0
        normal[down] = (0.0, 0.0, -1.0)

    centres, rotations, halves = scene.box_arrays
    if centres.shape[0] > 0:
        _cast_boxes(o, d, centres, rotations, halves, distance, surface, normal)
    if not scene.cylinders and not scene.spheres:
        return RayHits(distance, surface, normal)
    first = 1 + FACES_PER_BOX * len(scene.boxes)
    for i, cylinder in enumerate(scene.cylinders):
        candidates = _cone_candidates(o, d, np.asarray(cylinder.center), cylinder.bounding_radius)
        if candidates.size == 0:
            continue
        t, part, part_normal = _cylinder(
            o, d[candidates], cylinder.center, cylinder.axis, cylinder.radius, cylinder.length
        )
        nearer = t < distance[candidates]
        idx = candidates[nearer]
        distance[idx] = t[nearer]
        surface[idx] = first + SURFACES_PER_CYLINDER * i + part[nearer]
        normal[idx] = part_normal[nearer]
    first += SURFACES_PER_CYLINDER * len(scene.cylinders)
    for i, sphere in enumerate(scene.spheres):
        candidates = _cone_candidates(o, d, np.asarray(sphere.center), sphere.radius)
        if candidates.size == 0:
            continue
        t, sphere_normal = _sphere(o, d[candidates], np.asarray(sphere.center), sphere.radius)
        nearer = t < distance[candidates]
        idx = candidates[nearer]
        distance[idx] = t[nearer]
        surface[idx] = first + i
        normal[idx] = sphere_normal[nearer]
    return RayHits(distance, surface, normal, body_index=scene.body_of_surface(surface))


def _cone_candidates(
    o: NDArray[np.float64], d: NDArray[np.float64], centre: NDArray[np.float64], radius: float
) -> NDArray[np.intp]:
    """Indices of the rays inside the cone from ``o`` that holds the sphere ``(centre, radius)``."""
    to_centre = centre - o
    distance = float(np.linalg.norm(to_centre))
    if distance <= radius:
        return np.arange(d.shape[0])
    cos_limit = math.sqrt(1.0 - (radius / distance) ** 2)
    return np.flatnonzero(rows_dot(d, (to_centre / distance)[None, :])[:, 0] >= cos_limit - 1e-12)


def _sphere(
    o: NDArray[np.float64], d: NDArray[np.float64], centre: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ray/sphere entry distance (inf on a miss) and outward world normal."""
    rel = o - centre
    b = rows_dot(d, rel[None, :])[:, 0]
    c = float(rel @ rel) - radius * radius
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    t = -b - root
    hit = (disc >= 0) & (t > _EPSILON)
    t = np.where(hit, t, np.inf)
    points = o + d * np.where(hit, t, 0.0)[:, None]
    sphere_normal = (points - centre) / radius
    return t, sphere_normal


def _cylinder(
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    centre: tuple[float, float, float],
    axis: tuple[float, float, float],
    radius: float,
    length: float,
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.float64]]:
    """Ray/capped-cylinder entry distance (inf on a miss), part (0 side, 1 + cap, 2 - cap) and world normal."""
    a = np.asarray(axis)
    rel = o - np.asarray(centre)
    rel_along = float(rel @ a)
    rel_perp = rel - rel_along * a
    d_along = rows_dot(d, a[None, :])[:, 0]
    d_perp = d - d_along[:, None] * a
    qa = np.einsum("ij,ij->i", d_perp, d_perp)
    qb = rows_dot(d_perp, rel_perp[None, :])[:, 0]
    qc = float(rel_perp @ rel_perp) - radius * radius
    disc = qb * qb - qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-qb - np.sqrt(np.maximum(disc, 0.0))) / qa
    along_side = rel_along + t_side * d_along
    side_ok = (disc >= 0) & (qa > _EPSILON) & (t_side > _EPSILON) & (np.abs(along_side) <= length / 2)
    t_side = np.where(side_ok, t_side, np.inf)
    half = length / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plus = (half - rel_along) / d_along
        t_minus = (-half - rel_along) / d_along
    best_t = t_side
    part = np.zeros(d.shape[0], dtype=np.int32)
    for cap, t_cap, facing in ((1, t_plus, d_along < 0), (2, t_minus, d_along > 0)):
        at = rel_perp + np.where(np.isfinite(t_cap), t_cap, 0.0)[:, None] * d_perp
        ok = facing & (t_cap > _EPSILON) & (np.einsum("ij,ij->i", at, at) <= radius * radius) & (t_cap < best_t)
        best_t = np.where(ok, t_cap, best_t)
        part = np.where(ok, cap, part).astype(np.int32)
    points_perp = rel_perp + np.where(np.isfinite(best_t), best_t, 0.0)[:, None] * d_perp
    side_normal = points_perp / radius
    cap_normal = np.where((part == 1)[:, None], a, -a)
    cyl_normal = np.where((part == 0)[:, None], side_normal, cap_normal)
    return best_t, part, cyl_normal


def _cast_boxes(
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    centres: NDArray[np.float64],
    rotations: NDArray[np.float64],
    halves: NDArray[np.float64],
    distance: NDArray[np.float64],
    surface: NDArray[np.int32],
    normal: NDArray[np.float64],
) -> None:
    """Nearest hits against the boxes, updating ``distance``, ``surface`` and ``normal`` in place."""
    n = d.shape[0]
    to_centre = centres - o
    centre_distance = np.linalg.norm(to_centre, axis=1)
    radius = np.linalg.norm(halves, axis=1)
    outside = centre_distance > radius
    cos_limit = np.zeros(centres.shape[0])
    cos_limit[outside] = np.sqrt(1.0 - (radius[outside] / centre_distance[outside]) ** 2)
    alignment = rows_dot(d, to_centre / np.maximum(centre_distance, _EPSILON)[:, None])  # (N, B)
    for k in range(centres.shape[0]):
        candidates = np.flatnonzero(alignment[:, k] >= cos_limit[k] - 1e-12) if outside[k] else np.arange(n)
        if candidates.size == 0:
            continue
        t, face, face_normal = _slab(o, d[candidates], centres[k], rotations[k], halves[k])
        nearer = t < distance[candidates]
        idx = candidates[nearer]
        distance[idx] = t[nearer]
        surface[idx] = 1 + FACES_PER_BOX * k + face[nearer]
        normal[idx] = face_normal[nearer]


def _slab(
    origin: NDArray[np.float64],
    directions: NDArray[np.float64],
    centre: NDArray[np.float64],
    rotation: NDArray[np.float64],
    half: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.float64]]:
    """Ray/oriented-box intersection: entry distance (inf on a miss), face number and world normal."""
    local_origin = rotation.T @ (origin - centre)
    local_dir = rows_dot(directions, rotation.T)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / local_dir
        t1 = (-half - local_origin) * inverse
        t2 = (half - local_origin) * inverse
    near = np.minimum(t1, t2)
    far = np.maximum(t1, t2)
    axis = np.argmax(near, axis=1)
    rows = np.arange(directions.shape[0])
    t_enter = near[rows, axis]
    t_exit = far.min(axis=1)
    hit = (t_enter <= t_exit) & (t_enter > _EPSILON)
    t = np.where(hit, t_enter, np.inf)
    # Entering through the + face means travelling in the - direction of that axis.
    moving_negative = local_dir[rows, axis] < 0
    face = (2 * axis + np.where(moving_negative, 0, 1)).astype(np.int32)
    sign = np.where(moving_negative, 1.0, -1.0)
    face_normal = rotation[:, axis].T * sign[:, None]
    return t, face, face_normal
