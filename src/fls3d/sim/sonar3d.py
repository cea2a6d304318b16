"""The 3D-sonar renderer: one range return per pixel of a ``width x height`` range image, plus the sonar's
characteristic dirt (range noise growing with range, dropout patches, clutter clumps beside strong targets,
side-lobe arcs, water-column returns, far outliers), every point labelled.

Pixel grid (Water Linked 3D-15 style, 3D-sonar frame FRD): column ``j`` looks at azimuth
``-hfov/2 + (j + 0.5) hfov / width`` (positive to starboard), row ``i`` at elevation
``-vfov/2 + (i + 0.5) vfov / height`` (positive down, row 0 at the top); the direction of ``(azimuth, e)`` is
``(cos e cos azimuth, cos e sin azimuth, sin e)``. A returned point lies on its pixel's centre direction.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.data import Cloud, PointLabel, Sonar3DInfo
from fls3d.sim._checks import as_pose, check_render_inputs
from fls3d.sim._linalg import rows_dot
from fls3d.sim.config import SeaCloudSettings, Sonar3DSettings
from fls3d.sim.errors import SimulationError
from fls3d.sim.raycast import cast_rays
from fls3d.sim.scene import Scene

__all__ = ["pixel_directions", "point_pixels", "range_sigma", "render_cloud", "surface_returns"]


def range_sigma(settings: Sonar3DSettings, range_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Standard deviation of the range noise, ``a + b * range`` metres."""
    sigma: NDArray[np.float64] = settings.range_noise_a + settings.range_noise_b * np.asarray(range_m)
    return sigma


@lru_cache(maxsize=8)
def _directions(info: Sonar3DInfo, subrays: int) -> NDArray[np.float64]:
    col_step = info.hfov / info.width
    row_step = info.vfov / info.height
    sub = (np.arange(subrays) + 0.5) / subrays - 0.5
    azimuth = -info.hfov / 2 + (np.arange(info.width)[:, None] + 0.5 + sub[None, :]) * col_step  # (W, s)
    elevation = -info.vfov / 2 + (np.arange(info.height)[:, None] + 0.5 + sub[None, :]) * row_step  # (H, s)
    el = elevation[:, None, :, None]  # (H, 1, s, 1)
    az = azimuth[None, :, None, :]  # (1, W, 1, s)
    cos_e = np.cos(el)
    directions = np.stack(np.broadcast_arrays(cos_e * np.cos(az), cos_e * np.sin(az), np.sin(el)), axis=-1)
    result = directions.reshape(info.height, info.width, subrays * subrays, 3).copy()
    result.setflags(write=False)
    return result


def pixel_directions(info: Sonar3DInfo, *, subrays: int = 1) -> NDArray[np.float64]:
    """Unit ray directions in the 3D-sonar frame, ``(height, width, subrays**2, 3)``; ``subrays=1`` gives the
    pixel centres (see the module docstring for the grid)."""
    if not (isinstance(subrays, int) and subrays >= 1):
        raise SimulationError(f"subrays must be an int >= 1, got {subrays!r}")
    return _directions(info, subrays)


def point_pixels(
    points: NDArray[np.floating], info: Sonar3DInfo
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """The pixel each 3D-sonar-frame point ``(N, 3)`` lies in: ``(rows, cols, inside)``; rows and cols are
    clipped to the image where ``inside`` is False (outside the field of view)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SimulationError(f"points must be an (N, 3) array, got shape {p.shape}")
    azimuth = np.arctan2(p[:, 1], p[:, 0])
    elevation = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
    col_f = (azimuth + info.hfov / 2) / (info.hfov / info.width)
    row_f = (elevation + info.vfov / 2) / (info.vfov / info.height)
    inside = (col_f >= 0) & (col_f < info.width) & (row_f >= 0) & (row_f < info.height)
    cols = np.clip(np.floor(col_f), 0, info.width - 1).astype(np.intp)
    rows = np.clip(np.floor(row_f), 0, info.height - 1).astype(np.intp)
    return rows, cols, inside


def surface_returns(
    scene: Scene,
    sonar3d_pose: NDArray[np.float64],
    *,
    info: Sonar3DInfo,
    settings: Sonar3DSettings,
) -> tuple[NDArray[np.int32], NDArray[np.float64], NDArray[np.float64]]:
    """The noiseless strongest surface return of every pixel.

    Each pixel is sampled by ``settings.subrays ** 2`` rays; the body whose rays sum the largest strength
    (``reflectivity * cos(incidence) * exp(-attenuation * range)``) wins, and its range is the mean range of
    those rays (the echo's centroid).

    Returns:
        ``(body, range_m, strength)``, each ``(height, width)``: body -1 none, 0 floor, ``k + 1`` box ``k``;
        range in metres (inf where none); strength per pixel (0 where none). Detection limits and dropouts are
        not applied.
    """
    pose = as_pose(sonar3d_pose)
    directions = _directions(info, settings.subrays)
    n_sub = directions.shape[2]
    world_dirs = rows_dot(directions.reshape(-1, 3), pose[:3, :3])
    hits = cast_rays(scene, pose[:3, 3], world_dirs)
    body = hits.body
    strength = np.zeros(body.size)
    hit = hits.hit
    if np.any(hit):
        points = pose[:3, 3] + world_dirs[hit] * hits.distance[hit, None]
        cos_inc = np.clip(-np.einsum("ij,ij->i", world_dirs[hit], hits.normal[hit]), 0.0, 1.0)
        reflectivity = scene.reflectivity(body[hit], points)
        strength[hit] = reflectivity * cos_inc * np.exp(-settings.attenuation_per_m * hits.distance[hit])
    body_p = body.reshape(-1, n_sub)
    strength_p = strength.reshape(-1, n_sub)
    distance_p = np.where(hit, hits.distance, 0.0).reshape(-1, n_sub)
    same = body_p[:, :, None] == body_p[:, None, :]  # (P, candidate, ray)
    totals = np.einsum("pcr,pr->pc", same, strength_p)
    best = np.argmax(totals, axis=1)
    rows = np.arange(body_p.shape[0])
    winner = body_p[rows, best]
    members = same[rows, best]
    count = members.sum(axis=1)
    mean_range = np.where(winner >= 0, (distance_p * members).sum(axis=1) / np.maximum(count, 1), np.inf)
    shape = (info.height, info.width)
    return (
        winner.reshape(shape).astype(np.int32),
        mean_range.reshape(shape),
        (totals[rows, best] / n_sub).reshape(shape),
    )


def render_cloud(
    scene: Scene,
    sonar3d_pose: NDArray[np.float64],
    *,
    info: Sonar3DInfo | None = None,
    settings: Sonar3DSettings | None = None,
    turbidity: float = 1.0,
    rng: np.random.Generator,
    stamp_ns: int = 0,
    sea: SeaCloudSettings | None = None,
) -> Cloud:
    """Render one 3D-sonar cloud.

    Args:
        scene: the world.
        sonar3d_pose: ``T_world_sonar3d`` (4 x 4): the 3D-sonar frame (FRD) in the world.
        info: field of view, range image size and range limits (default: Water Linked 3D-15).
        settings: point formation settings.
        turbidity: 0 = clear water (no clutter, water-column returns or dropouts), 1 = default, 3+ = very turbid.
        rng: the random stream of this cloud.
        stamp_ns: the cloud's stamp (int nanoseconds, 3D-sonar clock).
        sea: the realistic world's range effects (mixed returns on range edges, flicker to another echo,
            spurious isolated returns, returns from noise in pixels with no echo, range quantisation), applied
            after the range noise; ``None``: none. Flickering, spurious and noise returns are labelled
            ``OUTLIER``.

    Returns:
        A :class:`~fls3d.io.Cloud` in the 3D-sonar frame: float32 points ``(N, 3)`` and intensity ``(N,)``,
        uint8 :class:`~fls3d.io.PointLabel` labels, in random order.
    """
    info = info or Sonar3DInfo()
    settings = settings or Sonar3DSettings()
    pose = as_pose(sonar3d_pose)
    check_render_inputs(scene, turbidity, rng, (info, Sonar3DInfo), (settings, Sonar3DSettings))
    body, true_range, strength = surface_returns(scene, pose, info=info, settings=settings)
    centres = _directions(info, 1)[:, :, 0, :]
    # Streams per effect, so that changing one knob leaves the other effects' draws unchanged.
    noise_rng, dropout_rng, clutter_rng, water_rng, order_rng, fading_rng = rng.spawn(6)

    fading = _smooth_field(info, settings.fading_patch_px, fading_rng) * (settings.fading_db / 10.0)
    detected = (body >= 0) & (strength * np.power(10.0, fading) >= settings.min_strength)
    detected &= (true_range >= info.range_min) & (true_range <= info.range_max)
    detected &= ~_dropout_patches(info, settings, turbidity, dropout_rng)
    rows, cols = np.nonzero(detected)
    measured = true_range[rows, cols] + noise_rng.standard_normal(rows.size) * range_sigma(
        settings, true_range[rows, cols]
    )
    hit_body = body[rows, cols]
    surface_labels = np.where(hit_body > 0, PointLabel.OBJECT, PointLabel.SEAFLOOR)
    # Bodies marked clutter (a piling) are real echoes but not objects of the ground truth; nor, for the paper's
    # block-against-the-rest labelling, is floor debris (it is an object of the FLS truth mask).
    not_objects = scene.clutter_bodies | scene.debris_bodies
    surface_labels = np.where(not_objects[hit_body], PointLabel.CLUTTER, surface_labels)
    if sea is not None:
        sea_rng, empty_rng = rng.spawn(2)
        measured, wrong = _sea_ranges(measured, rows, cols, info, sea, sea_rng)
        surface_labels = np.where(wrong, PointLabel.OUTLIER, surface_labels)
        # Pixels with no echo still report one now and then: the detector locks onto noise at a random range.
        empty_rows, empty_cols = np.nonzero(~detected & (empty_rng.random(detected.shape) < sea.empty_returns))
        noise_range = empty_rng.uniform(info.range_min + 0.3, min(10.0, info.range_max), empty_rows.size)
        if sea.range_step_m > 0:
            noise_range = np.round(noise_range / sea.range_step_m) * sea.range_step_m
        rows = np.concatenate([rows, empty_rows])
        cols = np.concatenate([cols, empty_cols])
        measured = np.concatenate([measured, noise_range])
        surface_labels = np.concatenate([surface_labels, np.full(empty_rows.size, PointLabel.OUTLIER)])
        strength = strength.copy()
        strength[empty_rows, empty_cols] = 0.01
    parts_points = [centres[rows, cols] * measured[:, None]]
    parts_labels = [surface_labels.astype(np.uint8)]
    surface_intensity = strength[rows, cols] * (1.0 + 0.25 * noise_rng.standard_normal(rows.size))
    parts_intensity = [np.maximum(surface_intensity, 0.002)]

    for extra_points, extra_labels, extra_intensity in (
        _clutter(scene, pose, body, true_range, detected, info, settings, turbidity, clutter_rng),
        _water_column(true_range, info, settings, turbidity, water_rng),
    ):
        parts_points.append(extra_points)
        parts_labels.append(extra_labels)
        parts_intensity.append(extra_intensity)

    all_points = np.concatenate(parts_points).astype(np.float32)
    all_labels = np.concatenate(parts_labels).astype(np.uint8)
    all_intensity = np.concatenate(parts_intensity).astype(np.float32)
    order = order_rng.permutation(all_points.shape[0])
    return Cloud(
        stamp_ns=int(stamp_ns),
        points=all_points[order],
        intensity=all_intensity[order],
        labels=all_labels[order],
        source="sim",
    )


def _sea_ranges(
    measured: NDArray[np.float64],
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    info: Sonar3DInfo,
    sea: SeaCloudSettings,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The realistic world's range effects on the detected pixels' ranges ``(N,)``.

    1. Mixed returns: a pixel beside a range step (a horizontal neighbour more than 0.3 m away) reports, with
       probability ``edge_mix``, a range between both sides (uniform weight).
    2. Flicker: ``flicker`` of the pixels, in patches of ``flicker_patch_px``, report another echo along their
       beam, ``flicker_extent_m`` farther (two thirds) or nearer (log-uniform, shared within a patch), drawn
       afresh every cloud.
    3. Spurious returns: about ``isolated`` of the pixels, in horizontal runs of 2-6 pixels sharing one range,
       report a water-column echo in front of the surface or, for ``isolated_far`` of the runs, a late echo
       0.5-6 m beyond it.
    4. Every range is quantised to ``range_step_m``.

    Returns the new ranges and a mask of the pixels whose range is wrong (flicker or spurious).
    """
    edge_rng, flicker_rng, isolated_rng = rng.spawn(3)
    result = measured.copy()
    image = np.full((info.height, info.width), np.nan)
    image[rows, cols] = measured
    left = np.full_like(image, np.nan)
    left[:, 1:] = image[:, :-1]
    right = np.full_like(image, np.nan)
    right[:, :-1] = image[:, 1:]
    with np.errstate(invalid="ignore"):
        step_left = np.abs(left - image) > 0.3
        step_right = np.abs(right - image) > 0.3
    other = np.where(step_left, left, np.where(step_right, right, np.nan))[rows, cols]
    on_edge = np.isfinite(other) & (edge_rng.random(rows.size) < sea.edge_mix)
    weight = edge_rng.random(rows.size)
    result = np.where(on_edge, weight * result + (1.0 - weight) * np.nan_to_num(other), result)

    # Flicker comes in patches (a region switches to another echo together), so that it shows far more between
    # clouds than between neighbours, as on the real recording.
    low, high = sea.flicker_extent_m
    patch_field = _smooth_field(info, sea.flicker_patch_px, flicker_rng)
    flicker_map = (
        patch_field > np.quantile(patch_field, 1.0 - sea.flicker) if sea.flicker > 0 else patch_field < -np.inf
    )
    size_field = _smooth_field(info, 2.0 * sea.flicker_patch_px, flicker_rng)
    share = np.clip(0.5 * (1.0 + np.tanh(0.8 * size_field)), 0.0, 1.0)  # ~uniform in [0, 1]
    size_map = np.exp(np.log(low) + share * (np.log(high) - np.log(low)))
    sign_map = np.where(_smooth_field(info, 2.0 * sea.flicker_patch_px, flicker_rng) > 0.0, 1.0, -1.0)
    flicker = flicker_map[rows, cols]
    flickered = np.maximum(result + (sign_map * size_map)[rows, cols], info.range_min + 0.05)
    result = np.where(flicker, flickered, result)

    # Spurious returns come in short horizontal runs (2-6 pixels at one range: a side lobe or a multipath arc),
    # so they stand out from the rows above and below more than from their neighbours in the row.
    mean_run = 4.0
    seeds = isolated_rng.random((info.height, info.width)) < sea.isolated / mean_run
    seed_rows, seed_cols = np.nonzero(seeds)
    lengths = isolated_rng.integers(2, 7, seed_rows.size)
    far = isolated_rng.random(seed_rows.size) < sea.isolated_far
    fraction = isolated_rng.random(seed_rows.size)
    extra = isolated_rng.uniform(0.5, 6.0, seed_rows.size)
    index = np.full((info.height, info.width), -1, dtype=np.intp)
    index[rows, cols] = np.arange(rows.size)
    run_of = np.full(rows.size, -1, dtype=np.intp)
    for offset in range(6):
        active = lengths > offset
        r, c = seed_rows[active], seed_cols[active] + offset
        inside = c < info.width
        hit = index[r[inside], c[inside]]
        run_of[hit[hit >= 0]] = np.flatnonzero(active)[inside][hit >= 0]
    spurious = run_of >= 0
    # A run takes the range its seed pixel (or its first pixel with an echo) gives: in front of it, or beyond.
    base = np.full(seed_rows.size, np.nan)
    base[run_of[spurious][::-1]] = result[spurious][::-1]
    near_range = info.range_min + fraction * np.maximum(base - 0.4 - info.range_min, 0.0)
    run_range = np.where(far, base + extra, near_range)
    if run_range.size:  # no spurious run at all (``isolated`` 0) leaves the ranges as they are
        result = np.where(spurious, run_range[np.maximum(run_of, 0)], result)
    result = result + np.where(spurious, isolated_rng.standard_normal(rows.size) * 0.01, 0.0)
    result = np.clip(result, info.range_min, info.range_max)
    if sea.range_step_m > 0:
        result = np.round(result / sea.range_step_m) * sea.range_step_m
    wrong: NDArray[np.bool_] = flicker | spurious
    return result, wrong


def _dropout_patches(
    info: Sonar3DInfo, settings: Sonar3DSettings, turbidity: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """``(height, width)`` True on dropped pixels: a smoothed random field cut at the quantile that drops
    ``min(0.9, dropout_fraction * turbidity)`` of all pixels, so the losses come in patches."""
    fraction = min(0.9, settings.dropout_fraction * turbidity)
    smooth = _smooth_field(info, settings.dropout_patch_px, rng)
    if fraction <= 0:
        return np.zeros((info.height, info.width), dtype=bool)
    cut = np.quantile(smooth, 1.0 - fraction)
    dropped: NDArray[np.bool_] = smooth > cut
    return dropped


def _smooth_field(info: Sonar3DInfo, correlation_px: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """``(height, width)`` Gaussian random field with unit standard deviation and the given correlation length."""
    white = rng.standard_normal((info.height, info.width)).astype(np.float32)
    smooth = np.asarray(
        cv2.GaussianBlur(white, (0, 0), correlation_px, borderType=cv2.BORDER_REFLECT), dtype=np.float64
    )
    spread = float(smooth.std())
    result: NDArray[np.float64] = smooth / spread if spread > 0 else smooth
    return result


def _snap(
    points: NDArray[np.float64], info: Sonar3DInfo
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
    """Move points onto their pixel's centre direction, keeping their range; also returns inside and pixel."""
    rows, cols, inside = point_pixels(points, info)
    distance = np.linalg.norm(points, axis=1)
    inside &= (distance >= info.range_min) & (distance <= info.range_max)
    snapped = _directions(info, 1)[rows, cols, 0, :] * distance[:, None]
    return snapped, inside, rows, cols


def _clutter(
    scene: Scene,
    pose: NDArray[np.float64],
    body: NDArray[np.int32],
    true_range: NDArray[np.float64],
    detected: NDArray[np.bool_],
    info: Sonar3DInfo,
    settings: Sonar3DSettings,
    turbidity: float,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.float64]]:
    """Clutter beside strong targets: clumps in the water around each visible box, and side-lobe arcs (points
    at a box's range a few pixels beside it in azimuth)."""
    rotation, origin = pose[:3, :3], pose[:3, 3]
    world: list[NDArray[np.float64]] = []
    arcs: list[NDArray[np.float64]] = []
    low, high = settings.clutter_offset_m
    for k, box in enumerate(scene.boxes):
        if box.debris:  # debris lies low on the floor: no clumps around it (and the others keep their draws)
            continue
        rows, cols = np.nonzero((body == k + 1) & detected)
        if rows.size < 3:
            continue
        reach = 0.5 * math.hypot(box.size[0], box.size[1])
        for _ in range(int(rng.poisson(settings.clutter_clumps * turbidity))):
            heading = rng.uniform(0, 2 * np.pi)
            distance = reach + rng.uniform(low, high)
            centre = np.array(box.center) + distance * np.array([math.cos(heading), math.sin(heading), 0.0])
            centre[2] = scene.floor_z - rng.uniform(0.03, 0.45)
            n = 1 + int(rng.poisson(max(settings.clutter_points - 1.0, 0.0)))
            clump = centre + rng.standard_normal((n, 3)) * settings.clutter_spread_m
            below = clump[:, 2] > scene.floor_z
            clump[below, 2] = 2 * scene.floor_z - clump[below, 2]
            world.append(clump)
        for _ in range(int(rng.poisson(settings.side_lobe_arcs * turbidity))):
            pick = int(rng.integers(rows.size))
            row, col = rows[pick], cols[pick]
            in_row = cols[rows == row]
            side = 1 if rng.random() < 0.5 else -1
            edge = in_row.max() if side > 0 else in_row.min()
            start = edge + side * int(rng.integers(2, 5))
            arc_cols = start + side * np.arange(int(rng.integers(3, 11)))
            arc_cols = arc_cols[(arc_cols >= 0) & (arc_cols < info.width) & (rng.random(arc_cols.size) < 0.75)]
            arc_range = true_range[row, col] + rng.standard_normal(arc_cols.size) * 0.02
            arcs.append(_directions(info, 1)[row, arc_cols, 0, :] * arc_range[:, None])
    clumps = (np.concatenate(world) - origin) @ rotation if world else np.zeros((0, 3))
    raw = np.concatenate([clumps, *arcs]) if arcs else clumps
    snapped, inside, _, _ = _snap(raw, info)
    points = snapped[inside]
    distance = np.linalg.norm(points, axis=1)
    relative_noise = rng.standard_normal(distance.size) * range_sigma(settings, distance) / np.maximum(distance, 1e-9)
    points *= (1.0 + relative_noise)[:, None]
    # Clutter is water-borne: whatever snapping and noise pushed into a box or below the floor is not returned.
    points_world = points @ rotation.T + origin
    solid = points_world[:, 2] > scene.floor_z
    for box in scene.boxes:
        solid |= box.contains(points_world)
    points = points[~solid]
    labels = np.full(points.shape[0], PointLabel.CLUTTER, dtype=np.uint8)
    intensity = np.asarray(rng.uniform(0.02, 0.3, points.shape[0]), dtype=np.float64)
    return points, labels, intensity


def _water_column(
    true_range: NDArray[np.float64],
    info: Sonar3DInfo,
    settings: Sonar3DSettings,
    turbidity: float,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.float64]]:
    """Isolated returns from the water column (in front of the first surface) and a few far outliers."""
    directions = _directions(info, 1)[:, :, 0, :]
    n_water = int(rng.poisson(settings.water_column_points * turbidity))
    n_outliers = int(rng.poisson(settings.outliers))
    rows = rng.integers(0, info.height, n_water + n_outliers)
    cols = rng.integers(0, info.width, n_water + n_outliers)
    near = max(info.range_min, 0.3)
    limit = np.minimum(true_range[rows[:n_water], cols[:n_water]], 8.0)
    water_range = near + rng.random(n_water) * np.maximum(limit - near, 0.0)
    outlier_range = rng.uniform(0.5 * info.range_max, info.range_max, n_outliers)
    distance = np.concatenate([water_range, outlier_range])
    points = directions[rows, cols] * distance[:, None]
    labels = np.concatenate(
        [
            np.full(n_water, PointLabel.WATER_COLUMN, dtype=np.uint8),
            np.full(n_outliers, PointLabel.OUTLIER, dtype=np.uint8),
        ]
    )
    intensity = np.concatenate([rng.uniform(0.01, 0.1, n_water), rng.uniform(0.01, 0.3, n_outliers)])
    return points, labels, intensity
