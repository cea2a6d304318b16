"""The coarse global stage: a vectorised cheap score over a grid of thetas, then a local refinement.

Powell is local and the contour losses are flat far from the optimum, so the per-frame optimisation starts from
the result of this stage, which is joint over several frames (the targets move between frames while theta does
not, which removes most ambiguities). The cheap score of a theta on one frame is, in units of the truncation
distance ``t``:

* the mean over (a subsample of) the selected cloud points of ``min(D(p), t) / t``, where ``D`` is the
  distance map to the FLS mask (0 inside; points outside the fan count ``t``), and
* the share of FLS targets (connected blobs of the mask) left uncovered: each point credits the target nearest
  to it with ``max(0, 1 - D(p) / t)`` and a target counts as covered from 3 credits on. Every target counts, so
  theta cannot score well by putting the cloud on a subset of the targets (a cloud shifted by one block
  spacing covers three blocks of four and scores worse than the true theta, which covers all), and
* the mean offset (truncated, in units of ``t``) between each FLS target's centroid and the credit-weighted
  centroid of the points credited to it. Unlike the two distance terms, which are flat while the points stay
  inside the targets, this one has a sharp minimum; it keeps the grid from sliding along the ``d_y``/``psi``
  valley (a yaw about the sonar that a sideways shift undoes).

* (``CoarseSettings.brightness_weight`` times) one minus the mean brightness credit of the points: the rank of
  the smoothed FLS grey among the fan's pixels, ``max(0, 2 rank - 1)^2``. It reads the image, not the detector's
  mask, so the seabed band, texture patches and echo tails that the mask keeps in the realistic world, and the
  structure it drops, weigh less.

* (``CoarseSettings.edge_weight`` times, on frames whose cloud has no floor) the range-profile term: per
  1-degree azimuth bin, the truncated range difference between the cloud's nearest projected point and the FLS
  mask's leading edge (:func:`edge_profile`). A wall's or hull's echo fills the fan beyond its face, so the mask
  terms are flat along the structure and into its echo; the face's profile across azimuth (its slant, fenders,
  pipes) is what pins it.

All terms are gathers from per-frame images, evaluated for many thetas at once: a 4-D grid (coarse in
``s_alpha``), then three levels of finer 4-D grids (5 values per parameter)
around the best distinct cells.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import minimum_filter1d
from scipy.spatial import cKDTree

from fls3d.calib.context import CoarseMaps, FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.settings import CoarseSettings, OptimizerSettings
from fls3d.geometry import FanGeometry, ThetaBlock, inside_fan, project_many

__all__ = [
    "CoarseResult",
    "cheap_score",
    "coarse_search",
    "edge_profile",
    "front_points",
    "refine_cheap",
    "spans_structure",
    "theta_bounds",
]

_CHUNK_ELEMENTS = 1_500_000
_EXPECTED_HITS = 3.0
_REFINE_LEVELS = (1.0, 0.4, 0.16)
_EDGE_BIN_DEG = 1.0
_EDGE_MIN_SPAN = 0.4
# The FLS mask's leading edge in a bin is the nearest surface within the beam pattern's reach (main lobe, side
# lobes of a bright structure, the detector's gap closing), not within the bin: on a wall seen obliquely the near
# part leaks into the neighbouring bins. The cloud's profile gets the same running minimum over this many bins
# either side. Measured on the wall at the truth (6 frames of random seed 103): the median gap cloud - FLS was
# +0.08 to +0.16 m with no spread, -0.13 to +0.03 m with 2 bins, and the mean truncated cost lowest there.
_EDGE_SPREAD_BINS = 1
# Isolated points (the 3D sonar's speckle-like outliers, suspended returns) are dropped from the range-profile
# term's points: a point counts as surface when its _FRONT_NEIGHBOURS-th nearest neighbour in the horizontal plane
# lies within max(_FRONT_RADIUS_M, _FRONT_MEDIAN_FACTOR x that distance's median over the cloud).
_FRONT_NEIGHBOURS = 12
_FRONT_RADIUS_M = 0.1
_FRONT_MEDIAN_FACTOR = 3.0


@dataclass(frozen=True)
class CoarseResult:
    """Outcome of :func:`coarse_search`.

    Attributes:
        theta: ``(4,)`` best theta ``[d_y m, psi rad, s_r, s_alpha]``.
        score: its cheap score (lower is better; 0 = every point on a target and every target covered).
        start_score: the cheap score of the start.
        n_grid: thetas scored on the grid.
        n_frames: frames the score was summed over.
        candidates: ``(K, 4)`` the refined distinct candidates (the basins the stage found), best cheap score
            first; ``theta`` is the first unless the start scored better than all of them.
        candidate_scores: ``(K,)`` their cheap scores.
    """

    theta: NDArray[np.float64]
    score: float
    start_score: float
    n_grid: int
    n_frames: int
    candidates: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.zeros((0, 4)))
    candidate_scores: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.zeros(0))


def theta_bounds(settings: OptimizerSettings) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(lower, upper)`` ``(4,)`` bounds of theta for the whole problem."""
    lower = np.array([-settings.dy_max_m, -settings.psi_max, settings.scale_min, settings.scale_min])
    upper = np.array([settings.dy_max_m, settings.psi_max, settings.scale_max, settings.scale_max])
    return lower, upper


def _sample(values: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    if values.shape[0] <= count:
        return values
    return values[np.linspace(0, values.shape[0] - 1, count).round().astype(np.intp)]


def _project_block(
    x: NDArray[np.float32], y: NDArray[np.float32], block: ThetaBlock, context: FrameContext
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_]]:
    """``(T, n)`` pixel coordinates and inside flags of ``n`` points under the ``T`` thetas of ``block``.

    The border of one pixel keeps the bilinear lookup's right and lower neighbours in the image.
    """
    u, v, display_range, display_azimuth = project_many(x, y, block, context.fan)
    return u, v, inside_fan(u, v, display_range, display_azimuth, context.fan, border_px=1.0)


def _terms(
    context: FrameContext,
    x: NDArray[np.float32],
    y: NDArray[np.float32],
    block: ThetaBlock,
    *,
    truncation_px: float,
    bilinear: bool,
    targets: bool,
    brightness_weight: float = 0.0,
    edge_weight: float = 0.0,
    edge_points: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None,
) -> NDArray[np.float64]:
    maps = _maps(context)
    u, v, inside = _project_block(x, y, block, context)
    edge = None
    if edge_weight > 0 and edge_points is not None:
        edge_u, edge_v, edge_range, edge_azimuth = project_many(edge_points[0], edge_points[1], block, context.fan)
        edge_inside = inside_fan(edge_u, edge_v, edge_range, edge_azimuth, context.fan, border_px=1.0)
        edge = _edge_term(
            context,
            maps,
            edge_range,
            edge_azimuth,
            edge_inside,
            truncation_m=truncation_px / context.fan.pixels_per_metre,
        )
    if brightness_weight > 0:
        whole_u, whole_v, whole_inside = u.astype(np.intp), v.astype(np.intp), inside.copy()
    # Lookups in the maps' box; a point outside it lies farther than the truncation from every target, so it
    # scores as on a full-image map: capped distance, no credit.
    box = maps.crop
    u = u - np.float32(box.col0)
    v = v - np.float32(box.row0)
    inside &= (u >= 0) & (u < box.width - 1) & (v >= 0) & (v < box.height - 1)
    u = np.where(inside, u, 0.0)
    v = np.where(inside, v, 0.0)
    distance = maps.distance_to_mask
    if bilinear:
        u0 = np.floor(u - 0.5)
        v0 = np.floor(v - 0.5)
        fu, fv = u - 0.5 - u0, v - 0.5 - v0
        cols = np.clip(u0.astype(np.intp), 0, box.width - 2)
        rows = np.clip(v0.astype(np.intp), 0, box.height - 2)
        top = distance[rows, cols] * (1 - fu) + distance[rows, cols + 1] * fu
        bottom = distance[rows + 1, cols] * (1 - fu) + distance[rows + 1, cols + 1] * fu
        sampled = top * (1 - fv) + bottom * fv
    else:
        sampled = distance[v.astype(np.intp), u.astype(np.intp)]
    capped = np.where(inside, np.minimum(sampled, truncation_px), truncation_px)
    result: NDArray[np.float64] = capped.mean(axis=1, dtype=np.float64) / truncation_px
    if targets:
        result += _target_term(maps, u, v, inside, truncation_px=truncation_px)
    if brightness_weight > 0 and maps.brightness is not None:
        # the whole fan's map, in full-image pixels (``inside_fan`` kept the points a pixel inside the image)
        lit = maps.brightness[
            np.clip(whole_v, 0, maps.brightness.shape[0] - 1), np.clip(whole_u, 0, maps.brightness.shape[1] - 1)
        ]
        credit = np.where(whole_inside, lit, 0).mean(axis=1, dtype=np.float64) / 255.0
        result += brightness_weight * (1.0 - credit)
    if edge is not None:
        result += edge_weight * edge
    return result


# Leading-edge profiles of the frames' FLS masks, by CoarseMaps identity (the maps live only during the stage).
# (CoarseMaps holds arrays, so it is not hashable: keyed by id, with a weak reference that tells a reused id.)
_EDGE_PROFILES: dict[int, tuple[weakref.ref[CoarseMaps], NDArray[np.float64]]] = {}


def _edge_bins(fan: FanGeometry) -> int:
    return max(8, round(math.degrees(fan.hfov) / _EDGE_BIN_DEG))


def edge_profile(maps: CoarseMaps, fan: FanGeometry) -> NDArray[np.float64]:
    """``(B,)`` displayed range in metres of the FLS mask's leading (nearest) edge in each azimuth bin of
    ``_EDGE_BIN_DEG`` across the fan; NaN in bins the mask does not reach.

    A surface's echo starts at the range where the pulse first meets it and extends outwards (the ringing tail,
    and on a wall or hull the parts above and below the horizontal plane, which lie at longer slant range), so
    the near edge of the mask in each beam is where the structure's horizontal cross-section lies, which is
    what the 3D sonar's points project to.
    """
    cached = _EDGE_PROFILES.get(id(maps))
    if cached is not None and cached[0]() is maps:
        return cached[1]
    rows, cols = np.nonzero(maps.distance_to_mask <= 0.0)
    rng, azimuth = fan.pixel_to_polar(cols + maps.crop.col0 + 0.5, rows + maps.crop.row0 + 0.5)
    bins = _edge_bins(fan)
    index = np.clip(((azimuth + fan.half_fov) / fan.hfov * bins).astype(np.intp), 0, bins - 1)
    profile = np.full(bins, np.inf)
    np.minimum.at(profile, index, rng)
    profile[~np.isfinite(profile)] = np.nan
    # list(): a copy taken at once, so another thread's insert (the setup checks run beside other stages) cannot
    # change the dictionary while it is read
    for key in [key for key, (ref, _) in list(_EDGE_PROFILES.items()) if ref() is None]:
        _EDGE_PROFILES.pop(key, None)
    _EDGE_PROFILES[id(maps)] = (weakref.ref(maps), profile)
    return profile


# Surface points of the frames' clouds for the range-profile term, by FrameContext identity (as _EDGE_PROFILES).
_FRONT_POINTS: dict[int, tuple[weakref.ref[FrameContext], NDArray[np.bool_]]] = {}


def front_points(context: FrameContext) -> NDArray[np.bool_]:
    """``(N,)`` True for the selected cloud points that lie on a surface: not isolated in the horizontal plane.

    The range-profile term takes the cloud's *nearest* point in each azimuth bin, so a single stray point in
    front of a wall (the realistic 3D-15's isolated points, about 3 % of the selected points on the wall scene,
    most of them 0.2-2.5 m out) decides its bin: on random wall seeds at the truth a third of the bins had an
    outlier as their nearest point, and the term preferred a theta sliding 0.7 m along the wall. A surface point
    has ``_FRONT_NEIGHBOURS`` neighbours within a few centimetres (every elevation of the wall falls on one line
    in the horizontal plane); an isolated one has none within decimetres. Falls back to every point when fewer
    than half would remain (a cloud too sparse to tell).
    """
    cached = _FRONT_POINTS.get(id(context))
    if cached is not None and cached[0]() is context:
        return cached[1]
    xy = np.column_stack([context.x, context.y])
    keep = np.ones(xy.shape[0], dtype=bool)
    if xy.shape[0] > _FRONT_NEIGHBOURS:
        distance, _ = cKDTree(xy).query(xy, k=_FRONT_NEIGHBOURS + 1)
        kth = distance[:, -1]
        limit = max(_FRONT_RADIUS_M, _FRONT_MEDIAN_FACTOR * float(np.median(kth)))
        surface = kth <= limit
        if surface.mean() >= 0.5:
            keep = surface
    for key in [key for key, (ref, _) in list(_FRONT_POINTS.items()) if ref() is None]:
        _FRONT_POINTS.pop(key, None)
    _FRONT_POINTS[id(context)] = (weakref.ref(context), keep)
    return keep


def spans_structure(context: FrameContext) -> bool:
    """True when the frame shows a structure the range-profile term is for: the cloud has no floor and the FLS
    mask's leading edge spans at least ``_EDGE_MIN_SPAN`` of the fan's azimuth bins.

    Compact objects (blocks on a floor, or blocks with no floor in view) are held by the mask terms; their few
    leading edges, and on a floor the seabed band's and texture's fragments in the realistic mask, pulled the
    coarse stage 4-7 px off there.
    """
    if context.selection.floor is not None or context.coarse is None:
        return False
    profile = edge_profile(context.coarse, context.fan)
    return bool(np.isfinite(profile).mean() >= _EDGE_MIN_SPAN)


def _edge_term(
    context: FrameContext,
    maps: CoarseMaps,
    display_range: NDArray[np.float32],
    display_azimuth: NDArray[np.float32],
    inside: NDArray[np.bool_],
    *,
    truncation_m: float,
) -> NDArray[np.float64]:
    """``(T,)`` mean over the azimuth bins of ``min(|c - e|, t) / t``, ``c`` the nearest projected point's
    displayed range in the bin and ``e`` the FLS mask's leading edge there; a bin where only one side has an
    edge costs 1, and only bins the cloud's own azimuth span could reach count for the FLS side.

    A beam hears the nearest surface in it first: the cloud's nearest point in each bin is where the FLS echo
    starts. The mask-distance term is 0 anywhere inside the mask, so on a wall, whose echo fills the fan beyond
    its face, the cloud slides along the wall and into the echo for free; this term holds the cloud's range
    profile across azimuth (the wall's slant, fenders, pipes) to the FLS's.
    """
    fan = context.fan
    profile = edge_profile(maps, fan)
    bins = profile.shape[0]
    n_thetas = display_range.shape[0]
    index = np.clip(((display_azimuth + fan.half_fov) / fan.hfov * bins).astype(np.intp), 0, bins - 1)
    owner = (index + bins * np.arange(n_thetas)[:, None])[inside]
    nearest = np.full(n_thetas * bins, np.inf)
    np.minimum.at(nearest, owner, display_range[inside].astype(np.float64))
    nearest = nearest.reshape(n_thetas, bins)
    cloud_has = np.isfinite(nearest)
    if _EDGE_SPREAD_BINS > 0:
        nearest = np.where(
            cloud_has, minimum_filter1d(nearest, 2 * _EDGE_SPREAD_BINS + 1, axis=1, mode="nearest"), np.inf
        )
    fls_has = np.isfinite(profile)[None, :]
    gap = np.minimum(np.abs(np.where(cloud_has & fls_has, nearest - profile[None, :], 0.0)) / truncation_m, 1.0)
    cost = np.where(cloud_has & fls_has, gap, np.where(cloud_has | fls_has, 1.0, 0.0))
    # The FLS side of the fan the 3D sonar cannot see (its field of view is narrower) is nobody's fault: count
    # the FLS-only bins between the cloud's first and last bins only.
    first = np.argmax(cloud_has, axis=1)
    last = bins - 1 - np.argmax(cloud_has[:, ::-1], axis=1)
    span = (np.arange(bins)[None, :] >= first[:, None]) & (np.arange(bins)[None, :] <= last[:, None])
    counted = cloud_has | (fls_has & span)
    cost = np.where(counted, cost, 0.0)
    result: NDArray[np.float64] = cost.sum(axis=1) / np.maximum(counted.sum(axis=1), 1)
    return result


def _maps(context: FrameContext) -> CoarseMaps:
    if context.coarse is None:
        raise CalibrationError(
            f"frame {context.index}: the coarse stage needs a context built with coarse=True (build_frame_context)"
        )
    return context.coarse


def _target_term(
    maps: CoarseMaps,
    u: NDArray[np.float32],
    v: NDArray[np.float32],
    inside: NDArray[np.bool_],
    *,
    truncation_px: float,
) -> NDArray[np.float64]:
    n_thetas = u.shape[0]
    rows = np.where(inside, v, 0.0).astype(np.intp)
    cols = np.where(inside, u, 0.0).astype(np.intp)
    distance = maps.distance_to_mask[rows, cols]
    credit = np.where(inside, np.maximum(0.0, 1.0 - distance / truncation_px), 0.0)
    n_targets = maps.n_targets
    owner = maps.nearest_target[rows, cols] + n_targets * np.arange(n_thetas)[:, None]
    hits = np.bincount(owner.reshape(-1), weights=credit.reshape(-1), minlength=n_targets * n_thetas)
    hits = hits.reshape(n_thetas, n_targets)
    covered = np.minimum(1.0, hits / _EXPECTED_HITS)
    sum_u = np.bincount(owner.reshape(-1), weights=(credit * u).reshape(-1), minlength=n_targets * n_thetas)
    sum_v = np.bincount(owner.reshape(-1), weights=(credit * v).reshape(-1), minlength=n_targets * n_thetas)
    safe = np.maximum(hits, 1e-9)
    centroid_u = sum_u.reshape(n_thetas, n_targets) / safe
    centroid_v = sum_v.reshape(n_thetas, n_targets) / safe
    # the centroids are in the maps' box coordinates, the targets' in full-image pixels
    offset = np.hypot(
        centroid_u + maps.crop.col0 - maps.target_centroids[:, 0],
        centroid_v + maps.crop.row0 - maps.target_centroids[:, 1],
    )
    misplaced = np.where(hits > 0, np.minimum(offset, truncation_px) / truncation_px, 1.0)
    result: NDArray[np.float64] = 1.0 - covered.mean(axis=1) + misplaced.mean(axis=1)
    return result


def cheap_score(
    contexts: Sequence[FrameContext],
    thetas: NDArray[np.float64],
    *,
    n_points: int,
    truncation_m: float,
    targets: bool = True,
    bilinear: bool = True,
    brightness_weight: float = 0.0,
    edge_weight: float = 0.0,
    edge_points: int = 0,
) -> NDArray[np.float64]:
    """The cheap score (module docstring) of ``(T, 4)`` thetas, summed over ``contexts``; returns ``(T,)``.

    Args:
        contexts: frame contexts.
        thetas: ``(T, 4)`` thetas ``[d_y m, psi rad, s_r, s_alpha]``.
        n_points: cloud points per frame (an even subsample).
        truncation_m: distance cap in metres.
        targets: include the all-targets coverage term.
        bilinear: sample the distance map bilinearly (smooth in theta) instead of at the nearest pixel.
    """
    thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
    if thetas.ndim != 2 or thetas.shape[1] != 4:
        raise CalibrationError(f"thetas must be a (T, 4) array, got shape {thetas.shape}")
    total = np.zeros(thetas.shape[0])
    samples = [
        (context, _sample(context.x, n_points).astype(np.float32), _sample(context.y, n_points).astype(np.float32))
        for context in contexts
    ]
    edges = [
        _edge_sample(context, edge_points) if edge_weight > 0 and spans_structure(context) else None
        for context in contexts
    ]
    largest = max([x.size for _, x, _ in samples] + [pair[0].size for pair in edges if pair is not None], default=1)
    per_chunk = max(1, _CHUNK_ELEMENTS // max(1, largest))
    for start in range(0, thetas.shape[0], per_chunk):
        block = ThetaBlock.of(thetas[start : start + per_chunk])
        for (context, x, y), edge in zip(samples, edges, strict=True):
            total[start : start + per_chunk] += _terms(
                context,
                x,
                y,
                block,
                truncation_px=truncation_m * context.fan.pixels_per_metre,
                bilinear=bilinear,
                targets=targets,
                brightness_weight=brightness_weight,
                edge_weight=edge_weight,
                edge_points=edge,
            )
    return total


def _edge_sample(context: FrameContext, count: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    front = front_points(context)
    return (
        _sample(context.x[front], count).astype(np.float32),
        _sample(context.y[front], count).astype(np.float32),
    )


def _axis(centre: float, half_range: float, step: float, low: float, high: float) -> NDArray[np.float64]:
    count = math.floor(half_range / step + 1e-9)
    values = centre + step * np.arange(-count, count + 1)
    return np.unique(np.clip(values, low, high))


def refine_cheap(
    contexts: Sequence[FrameContext],
    theta: NDArray[np.float64],
    settings: CoarseSettings,
    optimizer: OptimizerSettings,
    *,
    levels: Sequence[float] = _REFINE_LEVELS,
) -> tuple[NDArray[np.float64], float, int]:
    """Refine ``theta`` by local 4-D grids of the cheap score (5 values per parameter, spacing ``level`` grid
    steps, best cell kept, for each level in turn); returns ``(theta, score, thetas scored)``."""
    lower, upper = theta_bounds(optimizer)
    steps = np.array([settings.dy_step_m, settings.psi_step, settings.s_r_step, settings.s_alpha_step])
    offsets = np.stack(np.meshgrid(*([np.linspace(-1.0, 1.0, 5)] * 4), indexing="ij"), axis=-1).reshape(-1, 4)
    score = math.inf
    evaluated = 0
    for level in levels:
        local = np.clip(theta + offsets * (level * steps), lower, upper)
        scores = cheap_score(
            contexts,
            local,
            n_points=settings.n_points,
            truncation_m=settings.truncation_m,
            brightness_weight=settings.brightness_weight,
            edge_weight=settings.edge_weight,
            edge_points=settings.edge_points,
        )
        evaluated += local.shape[0]
        best = int(np.argmin(scores))
        theta, score = local[best], float(scores[best])
    return np.asarray(theta, dtype=np.float64), score, evaluated


def coarse_search(
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    settings: CoarseSettings,
    optimizer: OptimizerSettings,
) -> CoarseResult:
    """Find the basin of the optimum jointly over ``contexts``, from ``start`` (``(4,)`` theta).

    A 4-D grid around ``start`` (``settings`` half-ranges and steps, clipped to the problem bounds; coarse in
    ``s_alpha``, which moves the targets least) is scored with the mask term; the ``4 * n_candidates`` best cells
    get the
    full cheap score; the ``n_candidates`` best of those, at least two grid steps apart, are refined by three
    levels of local 4-D grids (5 values per parameter, spacing 1, 0.4 and 0.16 grid steps; bilinear sampling)
    and the best refinement wins.

    Raises:
        CalibrationError: no context given.
    """
    if not contexts:
        raise CalibrationError("the coarse stage needs at least one frame with targets")
    lower, upper = theta_bounds(optimizer)
    start = np.clip(np.asarray(start, dtype=np.float64), lower, upper)
    axes = [
        _axis(start[0], settings.dy_half_range_m, settings.dy_step_m, lower[0], upper[0]),
        _axis(start[1], settings.psi_half_range, settings.psi_step, lower[1], upper[1]),
        _axis(start[2], settings.s_r_half_range, settings.s_r_step, lower[2], upper[2]),
        _axis(start[3], settings.s_alpha_half_range, settings.s_alpha_step, lower[3], upper[3]),
    ]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
    n_points, truncation = settings.n_points, settings.truncation_m
    lit = settings.brightness_weight
    edge_weight, edge_points = settings.edge_weight, settings.edge_points
    mask_only = cheap_score(
        contexts,
        grid,
        n_points=n_points,
        truncation_m=truncation,
        targets=False,
        bilinear=False,
        brightness_weight=lit,
        edge_weight=edge_weight,
        edge_points=edge_points,
    )
    shortlist = grid[np.argsort(mask_only, kind="stable")[: 4 * settings.n_candidates]]
    full = cheap_score(
        contexts,
        shortlist,
        n_points=n_points,
        truncation_m=truncation,
        bilinear=False,
        brightness_weight=lit,
        edge_weight=edge_weight,
        edge_points=edge_points,
    )
    steps = np.array([settings.dy_step_m, settings.psi_step, settings.s_r_step, settings.s_alpha_step])
    chosen: list[NDArray[np.float64]] = []
    for index in np.argsort(full, kind="stable"):
        candidate = shortlist[index]
        if all(np.max(np.abs(candidate - other) / steps) >= 2.0 for other in chosen):
            chosen.append(candidate)
        if len(chosen) == settings.n_candidates:
            break
    n_grid = int(grid.shape[0] + shortlist.shape[0])
    best_theta, best_score = (
        start,
        float(
            cheap_score(
                contexts,
                start[None, :],
                n_points=n_points,
                truncation_m=truncation,
                brightness_weight=lit,
                edge_weight=edge_weight,
                edge_points=edge_points,
            )[0]
        ),
    )
    start_score = best_score
    refined: list[tuple[float, NDArray[np.float64]]] = []
    for candidate in chosen:
        theta, score, evaluated = refine_cheap(contexts, candidate, settings, optimizer)
        n_grid += evaluated
        refined.append((score, theta))
        if score < best_score:
            best_theta, best_score = theta, score
    order = sorted(range(len(refined)), key=lambda i: refined[i][0])
    return CoarseResult(
        theta=np.asarray(best_theta, dtype=np.float64),
        score=best_score,
        start_score=start_score,
        n_grid=n_grid,
        n_frames=len(contexts),
        candidates=np.array([refined[i][1] for i in order], dtype=np.float64).reshape(-1, 4),
        candidate_scores=np.array([refined[i][0] for i in order], dtype=np.float64),
    )
