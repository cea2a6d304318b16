"""``leading_edge``: how far, in range, the near edges of the FLS targets lie from the near edges of the cloud, metres.

Issue 10, item 4 (docs/design/calib.md, "The objective's bias"). A sonar pulse response is causal: an echo
starts at the range of the first surface the pulse meets, and the ringing tail only extends it *outwards*. Every
area or intensity comparison (mi, chamfer, iou, coverage) sees the tail as target and pulls the projected cloud
towards longer range (``s_r`` +0.75-2 % in the simulator's realistic world). The *leading* (near-range) edge of an
echo does not move with the tail, whatever its power or length, so this loss compares only leading edges and
needs no model of the sensor's pulse.

Per beam (azimuth bin of ``BEAM_DEG``), the FLS target mask's pixels and the projected cloud's points (inside the
crop) are sorted by range; a *leading edge* is the first of them and every one that follows a gap of more than
``GAP_M`` (a second target behind the first in that beam). The loss is the symmetric truncated mean of the range
distances between each edge and the nearest edge of the other side in the same beam,
``mean_e min(|r_e - r_c|, t) + mean_c min(|r_c - r_e|, t)`` with ``t = TRUNCATION_M``: an edge with no partner
in its beam (a beam the other side does not cover) costs ``t``, which is the azimuth term that constrains
``psi``, ``s_alpha`` and ``d_y``. A beam hears the nearest surface anywhere in its footprint, so each cloud point
counts in the bins across the beam width ``FOOTPRINT_DEG``; the FLS edges are moved to the echo's half-rise
(:func:`rising_edges`). Measured (docs/benchmarks.md, "A leading-edge loss"): not yet unbiased in every scene, so
it is registered with weight 0 by default.
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import map_coordinates

from fls3d.calib.lossbase import LossInputs, LossSpec

if TYPE_CHECKING:
    from fls3d.calib.context import FrameContext
    from fls3d.geometry import FanGeometry

__all__ = [
    "BEAM_DEG",
    "FOOTPRINT_DEG",
    "FREE_OFFSET",
    "GAP_M",
    "RISING",
    "SPEC",
    "TRUNCATION_M",
    "leading_edge_loss",
    "leading_edges",
    "rising_edges",
]

BEAM_DEG = 0.5
"""Width of the azimuth bins the edges are found in, degrees (about two Oculus M750d beams)."""
GAP_M = 0.08
"""A range gap longer than this inside a beam starts a new leading edge (a second target behind the first)."""
TRUNCATION_M = 0.1
"""Cap of every edge-to-edge range distance, metres (the cost of an edge without a partner in its beam)."""

FOOTPRINT_DEG = 1.0
"""The FLS beam's horizontal width (-3 dB), degrees: each cloud point is counted across it (a property of the
sensor: 1 deg for the Oculus M750d at 750 kHz, the simulator's ``beam_width``); 0 counts a point at its own
azimuth only."""
FREE_OFFSET = False
"""Remove a constant range offset between FLS and cloud edges per frame (see :func:`leading_edge_loss`)."""
RISING = True
"""Move the mask's edges to the half-rise of the echo's intensity (:func:`rising_edges`)."""
RAYS = 3
BEFORE_M = 0.06
AFTER_M = 0.06
GUARD_M = 0.02
STEP_M = 0.0025

_BEAM_KEY = 1000.0  # beams are placed this many metres apart on one sorted axis (far beyond any range)
_FLS_EDGES: dict[int, tuple[weakref.ref[FrameContext], NDArray[np.float64]]] = {}


def leading_edges(
    range_m: NDArray[np.float64], azimuth: NDArray[np.float64], *, beam: float, gap_m: float
) -> NDArray[np.float64]:
    """Sorted keys ``beam_index * 1000 + range`` of the leading edges of the samples ``(range_m, azimuth)``.

    In each azimuth bin of width ``beam`` (radians) the samples are sorted by range; the first one and every
    one more than ``gap_m`` beyond its predecessor are leading edges.
    """
    if range_m.size == 0:
        return np.empty(0)
    beams = np.floor(azimuth / beam)
    key = np.sort(beams * _BEAM_KEY + range_m)
    start = np.ones(key.size, dtype=bool)
    start[1:] = np.diff(key) > gap_m
    return key[start]


def _nearest(queries: NDArray[np.float64], keys: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed ``q - k`` for each query against the nearest of the sorted ``keys`` (another beam: >= 900 m)."""
    index = np.searchsorted(keys, queries)
    above = keys[np.minimum(index, keys.size - 1)]
    below = keys[np.maximum(index - 1, 0)]
    return np.where(np.abs(above - queries) < np.abs(queries - below), queries - above, queries - below)


def leading_edge_loss(
    fls_edges: NDArray[np.float64], cloud_edges: NDArray[np.float64], *, truncation_m: float, free_offset: bool = False
) -> float:
    """Symmetric truncated mean range distance of two sets of edge keys (:func:`leading_edges`), metres.

    ``free_offset``: first remove the median signed range difference of the matched FLS edges (a constant range
    offset between where the FLS echo starts and where the cloud's first point lies), so that only the range
    dependence (scale) and the azimuth coverage count.
    """
    if fls_edges.size == 0 or cloud_edges.size == 0:
        return 2.0 * truncation_m
    to_cloud = _nearest(fls_edges, cloud_edges)
    to_fls = _nearest(cloud_edges, fls_edges)
    offset = 0.0
    if free_offset:
        matched = to_cloud[np.abs(to_cloud) < truncation_m]
        offset = float(np.median(matched)) if matched.size else 0.0
    first = np.minimum(np.abs(to_cloud - offset), truncation_m).mean()
    second = np.minimum(np.abs(to_fls + offset), truncation_m).mean()
    return float(first + second)


def rising_edges(
    image: NDArray[np.uint8],
    origin: tuple[int, int],
    fan: FanGeometry,
    edges: NDArray[np.float64],
    *,
    beam: float,
) -> NDArray[np.float64]:
    """The mask's leading edges (keys of :func:`leading_edges`) moved to the half-rise of the echo's intensity.

    A detector's mask starts where the echo first exceeds the background's spread, which a symmetric blur (the
    pulse's main lobe, the beam pattern, the detector's own smoothing) puts *before* the surface. The half-way
    point between the background in front of the edge and the echo's level just behind it is where the surface
    is under a symmetric main lobe, whatever the tail does behind the peak (it comes later). Along
    ``RAYS`` radial rays across the beam bin, averaged, the profile from ``-BEFORE_M`` to ``+AFTER_M`` about the
    mask's edge is read (bilinear); background = median in front of ``-GUARD_M``, level = 75th percentile of the
    first ``AFTER_M`` behind the edge; the edge moves to the first half-way crossing (linear), within
    ``[-BEFORE_M, AFTER_M]``. An edge without a rise (level <= background) keeps the mask's range.
    """
    if edges.size == 0:
        return edges
    beams = np.floor(edges / _BEAM_KEY + 0.5 / _BEAM_KEY)
    ranges = edges - beams * _BEAM_KEY
    offsets = np.arange(-BEFORE_M, AFTER_M + 1e-9, STEP_M)
    profile = np.zeros((edges.size, offsets.size))
    for fraction in (np.arange(RAYS) + 0.5) / RAYS:
        azimuth = (beams + fraction) * beam
        u, v = fan.polar_to_pixel(ranges[:, None] + offsets[None, :], np.broadcast_to(azimuth[:, None], profile.shape))
        coords = np.stack([v - origin[1] - 0.5, u - origin[0] - 0.5])
        profile += map_coordinates(image.astype(np.float32), coords, order=1, mode="nearest")
    profile /= RAYS
    front = offsets < -GUARD_M
    behind = offsets >= 0
    background = np.median(profile[:, front], axis=1)
    level = np.percentile(profile[:, behind], 75, axis=1)
    half = 0.5 * (background + level)
    above = profile >= half[:, None]
    above[:, front] = False
    first = np.argmax(above, axis=1)
    valid = (level > background) & above.any(axis=1) & (first > 0)
    k = np.maximum(first, 1)
    rows = np.arange(edges.size)
    low, high = profile[rows, k - 1], profile[rows, k]
    fraction = np.clip((half - low) / np.maximum(high - low, 1e-9), 0.0, 1.0)
    crossing = offsets[k - 1] + fraction * STEP_M
    refined = np.where(valid, ranges + crossing, ranges)
    result: NDArray[np.float64] = np.sort(beams * _BEAM_KEY + refined)
    return result


def _fls_edges(context: FrameContext) -> NDArray[np.float64]:
    """The FLS targets' leading edges of one frame, at the half-rise (computed once per frame context)."""
    cached = _FLS_EDGES.get(id(context))
    if cached is not None and cached[0]() is context:
        return cached[1]
    crop = context.crop
    rows, cols = np.nonzero(context.fls.filled)
    range_m, azimuth = context.fan.pixel_to_polar(cols + crop.col0 + 0.5, rows + crop.row0 + 0.5)
    beam = math.radians(BEAM_DEG)
    edges = leading_edges(range_m, azimuth, beam=beam, gap_m=GAP_M)
    if RISING and context.fls_image is not None:
        edges = rising_edges(context.fls_image, (crop.col0, crop.row0), context.fan, edges, beam=beam)
    key = id(context)
    _FLS_EDGES[key] = (weakref.ref(context, lambda _ref: _FLS_EDGES.pop(key, None)), edges)
    return edges


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    crop = context.crop
    inside = (
        (inputs.u >= crop.col0)
        & (inputs.u < crop.col0 + crop.width)
        & (inputs.v >= crop.row0)
        & (inputs.v < crop.row0 + crop.height)
    )
    range_m, azimuth = context.fan.pixel_to_polar(inputs.u[inside], inputs.v[inside])
    if FOOTPRINT_DEG > 0:
        # a beam hears every surface in its footprint: each point counts in the bins across the beam width
        spread = math.radians(FOOTPRINT_DEG) * np.linspace(-0.5, 0.5, 5)
        range_m = np.tile(range_m, spread.size)
        azimuth = (azimuth[None, :] + spread[:, None]).ravel()
    cloud = leading_edges(range_m, azimuth, beam=math.radians(BEAM_DEG), gap_m=GAP_M)
    return leading_edge_loss(_fls_edges(context), cloud, truncation_m=TRUNCATION_M, free_offset=FREE_OFFSET)


SPEC = LossSpec(
    name="leading_edge",
    compute=_compute,
    unit="m",
    description="truncated range distance of the near (leading) edges of FLS targets and cloud, per beam",
)
