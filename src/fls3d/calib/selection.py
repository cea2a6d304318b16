"""Which 3D-sonar points take part in the calibration: range limits and optional seafloor removal.

The FLS bright mask holds the targets (blocks), not the seafloor, while the 3D sonar returns the seafloor
everywhere; left in, the floor fills the projected raster and its contour is the edge of the floor, not the
blocks. So the floor is found by a robust plane fit (RANSAC, seeded, then least squares on the inliers) and
points close to it are dropped. The fit is trusted only when the plane carries a good share of the points and
lies below the sonar, so a cloud without floor keeps all its points: on a wall, pier or ship hull (the real Water
Linked recording: no floor plane in any cloud) the structure itself is the target, the FLS detector finds it as
what stands out of the background, and the objective compares the two. Nothing downstream needs a floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.calib.errors import CalibrationError
from fls3d.calib.settings import CloudSelectionSettings

__all__ = ["SelectedCloud", "face_plane_distance", "fit_floor_plane", "select_points"]

_RANSAC_ITERATIONS = 48
_MAX_FLOOR_TILT = math.radians(60.0)
_MAX_BELOW_FRACTION = 0.05
# An isolated return's k-th neighbour lies farther than both of these (docs/design/calib.md, session 6).
_ISOLATION_MIN_M = 0.1
_ISOLATION_MEDIAN_FACTOR = 3.0
# The structure's face plane (``CloudSelectionSettings.face_front_keep``): RANSAC inliers within this distance,
# trusted only when the plane holds at least this share of the points (a curved hull may hold none).
_FACE_RANSAC_ITERATIONS = 200
_FACE_INLIER_M = 0.02
_FACE_MIN_FRACTION = 0.3


@dataclass(frozen=True)
class SelectedCloud:
    """The points kept for the calibration.

    Attributes:
        xy: ``(N, 2)`` float64 horizontal coordinates in the 3D-sonar frame (FRD), metres.
        n_input: points given.
        n_floor: points dropped as seafloor.
        n_range: points dropped by the range limits or as non-finite.
        floor: the fitted floor plane ``(n_x, n_y, n_z, d)`` with ``n . p + d = height above floor`` (unit
            normal pointing up, i.e. towards -z in FRD), or ``None`` when no floor was removed.
        z: ``(N,)`` float64 z of the kept points (FRD, metres), for the full model (``fls3d.calib.rigid6``).
        n_aperture: points dropped as outside the FLS's vertical aperture (``CloudSelectionSettings.elevation_margin``).
        n_isolated: points dropped as isolated returns above a removed floor
            (``CloudSelectionSettings.isolation_neighbours``).
    """

    xy: NDArray[np.float64]
    n_input: int
    n_floor: int
    n_range: int
    floor: tuple[float, float, float, float] | None
    z: NDArray[np.float64] | None = None
    n_aperture: int = 0
    n_isolated: int = 0


def _plane_hypotheses(
    points: NDArray[np.float64], *, seed: int, iterations: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """RANSAC's candidate planes through ``points`` (``(N, 3)``, N >= 3): ``(sample, normals, anchors)``.

    ``sample`` is ``points`` or, above 3000 points, 3000 of them drawn with ``seed``; ``normals`` the ``(M, 3)``
    unit normals of the ``iterations`` random triples of the sample that span a plane (M <= iterations, in draw
    order) and ``anchors`` each triple's first point.
    """
    count = points.shape[0]
    rng = np.random.default_rng(seed)
    sample = points if count <= 3000 else points[rng.choice(count, 3000, replace=False)]
    triples = rng.integers(0, sample.shape[0], size=(iterations, 3))
    a, b, c = sample[triples[:, 0]], sample[triples[:, 1]], sample[triples[:, 2]]
    normals = np.cross(b - a, c - a)
    lengths = np.linalg.norm(normals, axis=1)
    valid = lengths > 1e-9
    return sample, normals[valid] / lengths[valid, None], a[valid]


def fit_floor_plane(
    points: NDArray[np.float64], *, inlier_m: float, min_fraction: float, seed: int = 0
) -> tuple[float, float, float, float] | None:
    """Robust plane through the dominant, roughly horizontal surface of ``points`` (``(N, 3)`` FRD, metres).

    Returns ``(n_x, n_y, n_z, d)`` with a unit normal pointing up (``n_z < 0`` in FRD) such that ``n . p + d`` is
    the height of ``p`` above the plane, or ``None`` if no plane within 60 degrees of horizontal holds at least
    ``min_fraction`` of the points with at most 5 % of the points below it and the sonar (the origin) above it
    (a flat hull bottom over the sonar is not a floor).
    """
    count = points.shape[0]
    if count < 30:
        return None
    sample, normals, a = _plane_hypotheses(points, seed=seed, iterations=_RANSAC_ITERATIONS)
    level = np.abs(normals[:, 2]) >= math.cos(_MAX_FLOOR_TILT)
    if not level.any():
        return None
    normals, a = normals[level], a[level]
    normals[normals[:, 2] > 0] *= -1.0
    offsets = -np.einsum("ij,ij->i", normals, a)
    heights = sample @ normals.T + offsets
    inliers = (np.abs(heights) < inlier_m).sum(axis=0)
    # The floor is the lowest dominant surface: a plane through the block tops has the blocks' sides and the
    # floor below it, so planes with more than a few per cent of the points below them are not the floor.
    below = (heights < -3.0 * inlier_m).sum(axis=0)
    inliers[below > _MAX_BELOW_FRACTION * sample.shape[0]] = 0
    # A floor lies below the sonar: a flat hull bottom or a ceiling above it is structure, not floor.
    inliers[offsets <= inlier_m] = 0
    best = int(np.argmax(inliers))
    if inliers[best] < min_fraction * sample.shape[0]:
        return None
    mask = np.abs(points @ normals[best] + offsets[best]) < inlier_m
    centre = points[mask].mean(axis=0)
    _, _, vt = np.linalg.svd(points[mask] - centre, full_matrices=False)
    normal = vt[2] if vt[2, 2] < 0 else -vt[2]
    if abs(normal[2]) < math.cos(_MAX_FLOOR_TILT):
        return None
    d = -float(normal @ centre)
    if d <= inlier_m:
        return None
    return (float(normal[0]), float(normal[1]), float(normal[2]), d)


def _inside_fls_beam(xyz: NDArray[np.float64], half_width: float, *, on_floor: bool) -> NDArray[np.bool_]:
    """``(N,)`` True for the points within ``half_width`` radians of elevation of the FLS beam's assumed centre.

    With a floor removed, or floor removal switched off (``on_floor``), the beam is centred on the median
    elevation of the points left (the objects both sonars look at), not on the 3D sonar's horizontal plane: the
    FLS may be pitched differently from the 3D sonar (the paper's model, which drops z, cannot tell), and a gate
    about the plane would then cut the targets. Where a floor was looked for and none found (a wall, pier or
    hull) the points span the 3D sonar's whole vertical aperture and their median follows how far the structure
    reaches up or down, not where the FLS looks; the gate is then centred on the 3D sonar's axis, the paper
    model's shared tilt (measured on the wall scene: docs/design/calib.md, "Issue 10 objective, session 4" and
    "Walls and hulls").
    """
    elevation = np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))
    centre = float(np.median(elevation)) if on_floor else 0.0
    inside: NDArray[np.bool_] = np.abs(elevation - centre) <= half_width
    return inside


def select_points(
    points: ArrayLike,
    settings: CloudSelectionSettings,
    *,
    range_max_default: float,
    fls_half_aperture: float | None = None,
) -> SelectedCloud:
    """Keep the points that can show the targets.

    Args:
        points: ``(N, 3)`` 3D-sonar points (FRD, metres).
        settings: range limits, floor removal, the FLS aperture and subsampling.
        range_max_default: the horizontal range limit in metres when ``settings.range_max_m`` is ``None``.
        fls_half_aperture: half the FLS's vertical aperture (radians, ``fan.vfov / 2``); with
            ``settings.elevation_margin``, points farther than both in elevation from the median elevation of
            the points left after the floor removal (without a floor: from the 3D sonar's axis) are dropped (counted in
            ``n_aperture``). ``None``: no gate.

    Returns:
        The kept horizontal coordinates and the counts of what was dropped.
    """
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] < 3 or not np.issubdtype(array.dtype, np.number):
        raise CalibrationError(f"cloud points must be a numeric (N, 3) array in metres, got shape {array.shape}")
    xyz = array[:, :3].astype(np.float64, copy=False)
    n_input = xyz.shape[0]
    range_max = settings.range_max_m if settings.range_max_m is not None else range_max_default
    horizontal = np.hypot(xyz[:, 0], xyz[:, 1])
    keep = np.isfinite(xyz).all(axis=1) & (horizontal >= settings.range_min_m) & (horizontal <= range_max)
    xyz = xyz[keep]
    n_range = n_input - xyz.shape[0]
    floor = None
    n_floor = 0
    if settings.floor == "auto":
        floor = fit_floor_plane(xyz, inlier_m=settings.floor_inlier_m, min_fraction=settings.floor_min_fraction)
        if floor is not None:
            height = xyz @ np.asarray(floor[:3]) + floor[3]
            above = height > settings.floor_clearance_m
            n_floor = int(xyz.shape[0] - above.sum())
            xyz = xyz[above]
    n_isolated = 0
    if floor is not None and settings.isolation_neighbours > 0:
        surface = _on_surface(xyz, settings.isolation_neighbours)
        n_isolated = int(xyz.shape[0] - surface.sum())
        xyz = xyz[surface]
    n_aperture = 0
    if fls_half_aperture is not None and settings.elevation_margin is not None and xyz.shape[0]:
        inside = _inside_fls_beam(
            xyz, fls_half_aperture + settings.elevation_margin, on_floor=floor is not None or settings.floor == "none"
        )
        n_aperture = int(xyz.shape[0] - inside.sum())
        xyz = xyz[inside]
    if settings.floor == "auto" and floor is None and settings.face_front_keep < 1.0:
        xyz = _thin_in_front_of_face(xyz, settings.face_front_keep, settings.face_band_m)
    if xyz.shape[0] > settings.max_points:
        xyz = xyz[:: math.ceil(xyz.shape[0] / settings.max_points)]
    return SelectedCloud(
        xy=np.ascontiguousarray(xyz[:, :2]),
        n_input=n_input,
        n_floor=n_floor,
        n_range=n_range,
        floor=floor,
        z=np.ascontiguousarray(xyz[:, 2]),
        n_aperture=n_aperture,
        n_isolated=n_isolated,
    )


def _on_surface(xyz: NDArray[np.float64], neighbours: int) -> NDArray[np.bool_]:
    """``(N,)`` True for the points of ``xyz`` (``(N, 3)`` metres) that are not isolated returns.

    With the floor removed, what is left is the targets (blocks, debris, a piling) and the returns that belong to
    no surface the FLS can show: spurious echoes and floor pixels whose range flickered to another echo, which
    float above the floor along the 3D sonar's beams (the realistic 3D-15 leaves about 30 % of the points above
    the floor as such returns on the blocks scene; the real recording has 10.5 % isolated points). A point on a
    target has its ``neighbours``-th nearest neighbour within a few centimetres; an isolated one has not within
    ``max(0.1 m, 3 x`` the median of that distance). Keeps every point when fewer than half would remain (a
    cloud too sparse to tell) or when there are too few points to count neighbours.
    """
    keep = np.ones(xyz.shape[0], dtype=bool)
    if xyz.shape[0] <= 2 * neighbours:
        return keep
    distance, _ = cKDTree(xyz).query(xyz, k=neighbours + 1)
    kth = distance[:, -1]
    limit = max(_ISOLATION_MIN_M, _ISOLATION_MEDIAN_FACTOR * float(np.median(kth)))
    surface: NDArray[np.bool_] = kth <= limit
    return surface if surface.mean() >= 0.5 else keep


def face_plane_distance(xyz: NDArray[np.float64], *, seed: int = 0) -> NDArray[np.float64] | None:
    """``(N,)`` signed distance in metres of each point of ``xyz`` (``(N, 3)`` FRD) from the dominant plane of the
    cloud, negative on the side of the 3D sonar (the origin), or ``None`` when no plane holds at least 30 % of the
    points within 2 cm (or there are fewer than 30 points).

    The plane is found by RANSAC (seeded: deterministic) and refined by least squares on its inliers. On a wall or
    pier it is the face; what stands out towards the sonar (fenders, pipes, a ledge) has negative distances.
    """
    count = xyz.shape[0]
    if count < 30:
        return None
    sample, normals, a = _plane_hypotheses(xyz, seed=seed, iterations=_FACE_RANSAC_ITERATIONS)
    if not normals.shape[0]:
        return None
    offsets = -np.einsum("ij,ij->i", normals, a)
    inliers = (np.abs(sample @ normals.T + offsets) < _FACE_INLIER_M).sum(axis=0)
    best = int(np.argmax(inliers))
    if inliers[best] < _FACE_MIN_FRACTION * sample.shape[0]:
        return None
    mask = np.abs(xyz @ normals[best] + offsets[best]) < _FACE_INLIER_M
    centre = xyz[mask].mean(axis=0)
    _, _, vt = np.linalg.svd(xyz[mask] - centre, full_matrices=False)
    normal = vt[2] if vt[2] @ centre >= 0 else -vt[2]
    distance: NDArray[np.float64] = (xyz - centre) @ normal
    return distance


def _thin_in_front_of_face(xyz: NDArray[np.float64], keep_share: float, band_m: float) -> NDArray[np.float64]:
    """``xyz`` with only ``keep_share`` of the points more than ``band_m`` in front of the face plane kept (every
    point's turn in order); unchanged where no face plane is found."""
    distance = face_plane_distance(xyz)
    if distance is None:
        return xyz
    front = distance < -band_m
    turn = np.cumsum(front)
    kept_front = np.floor(turn * keep_share) > np.floor((turn - 1) * keep_share)
    keep = ~front | kept_front
    thinned: NDArray[np.float64] = xyz[keep]
    return thinned
