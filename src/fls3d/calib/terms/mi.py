"""``mi``: minus the mutual information (nats) of the FLS intensity and the projected cloud's density.

Both are quantised (``mi_bins`` levels) on a strided grid of the crop; the joint table is
``np.bincount(first * bins + second)``: one pass, no ``histogram2d`` (~1.5 ms against ~50 ms on a full frame).

The loss evaluated in the optimiser's inner loop does not build the joint index of the whole grid: the cloud's
density is zero on almost all of it (about 2 % of the grid is at a level above 0 in the realistic world), and the
grid's FLS histogram does not depend on theta. So the table is the frame's FLS histogram in the density-0
column, corrected only at the grid cells whose density level is above 0 (:func:`sparse_joint_counts`). The
counts are the same integers as the full table's, so the value is bit-identical to :func:`joint_information`
of the full joint index (tests/calib/test_speed_paths.py).
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossInputs, LossSpec

if TYPE_CHECKING:
    from fls3d.calib.context import FrameContext

__all__ = [
    "SPEC",
    "MiGrid",
    "information_of_counts",
    "joint_information",
    "mi_grid",
    "mutual_information",
    "raster_information",
    "sampled_joint_counts",
    "sparse_joint_counts",
]


def mutual_information(first: NDArray[np.intp], second: NDArray[np.intp], bins: int) -> float:
    """Mutual information in nats of two equally long ``(P,)`` arrays of levels in ``[0, bins)``."""
    if first.shape != second.shape:
        raise CalibrationError(f"mutual information needs equally long inputs, got {first.shape} and {second.shape}")
    if first.size and (min(first.min(), second.min()) < 0 or max(first.max(), second.max()) >= bins):
        raise CalibrationError(f"mutual information levels must lie in [0, {bins})")
    return joint_information(first.astype(np.intp) * bins + second.astype(np.intp), bins)


def joint_information(joint_index: NDArray[np.intp], bins: int) -> float:
    """Mutual information in nats of the pairs ``(i // bins, i % bins)`` of ``(P,)`` joint indices ``i``."""
    count = joint_index.size
    if count == 0:
        return 0.0
    return information_of_counts(np.bincount(joint_index, minlength=bins * bins), bins)


def raster_information(context: FrameContext, raster: NDArray[np.uint8]) -> float:
    """Mutual information in nats of the frame's FLS levels and the blurred density of ``raster``.

    ``raster``: the context's ``(h, w)`` crop, the cloud drawn by a loss in its own way (e.g. with a pulse tail).
    The joint table comes from :func:`sparse_joint_counts` (the same integer counts as the full joint index's
    ``bincount``, so the value is bit-identical; tests/calib/test_speed_paths.py).
    """
    grid = mi_grid(context)
    sampled = context.extractor.blur_sampled(raster, grid.stride)
    return information_of_counts(sampled_joint_counts(grid, sampled), grid.bins)


def information_of_counts(counts: NDArray[np.int64], bins: int) -> float:
    """Mutual information in nats of a ``(bins * bins,)`` joint table of integer counts (row: first variable)."""
    count = int(counts.sum())
    if count == 0:
        return 0.0
    joint = counts.reshape(bins, bins) / count
    first_marginal = joint.sum(axis=1)
    second_marginal = joint.sum(axis=0)
    # the table's non-zero cells in row-major order, as np.nonzero(joint) gives them (one flat pass, no 2-D index)
    cells = np.flatnonzero(counts)
    rows, cols = _cell_positions(bins)
    p = joint.reshape(-1)[cells]
    return float(np.sum(p * np.log(p / (first_marginal[rows[cells]] * second_marginal[cols[cells]]))))


@functools.cache
def _cell_positions(bins: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The row and the column of each cell of a ``(bins, bins)`` table, flat."""
    rows, cols = np.divmod(np.arange(bins * bins), bins)
    return rows, cols


@dataclass(frozen=True)
class MiGrid:
    """The theta-independent part of the mutual information of one frame, on the strided grid of its crop.

    Attributes:
        stride: the grid's step in crop pixels (``settings.losses.mi_stride``).
        fls_row: ``(ceil(h / stride), ceil(w / stride))`` int64, each grid cell's FLS level times ``bins`` (the row
            of the joint table), ``-1`` for cells outside the fan (not on the grid).
        base: ``(bins * bins,)`` int64 joint counts with every grid cell at density level 0.
        threshold: the smallest blurred raster value whose level is above 0.
        levels: ``(256,)`` blurred raster value -> level.
        bins: levels per variable.
    """

    stride: int
    fls_row: NDArray[np.int64]
    base: NDArray[np.int64]
    threshold: int
    levels: NDArray[np.intp]
    bins: int


_GRIDS: dict[int, tuple[weakref.ref[FrameContext], MiGrid]] = {}


def mi_grid(context: FrameContext) -> MiGrid:
    """The :class:`MiGrid` of ``context`` (built on first use, kept while the context lives)."""
    cached = _GRIDS.get(id(context))
    if cached is not None and cached[0]() is context:
        return cached[1]
    stride = context.settings.losses.mi_stride
    bins = context.settings.losses.mi_bins
    height, width = context.crop.shape
    shape = (-(-height // stride), -(-width // stride))
    rows, cols = np.divmod(context.mi_flat, width)
    fls_row = np.full(shape, -1, dtype=np.int64)
    fls_row[rows // stride, cols // stride] = context.mi_fls
    above = np.flatnonzero(context.mi_levels > 0)
    grid = MiGrid(
        stride=stride,
        fls_row=fls_row,
        base=np.bincount(context.mi_fls, minlength=bins * bins).astype(np.int64),
        threshold=int(above[0]) if above.size else 256,
        levels=context.mi_levels,
        bins=bins,
    )
    key = id(context)
    _GRIDS[key] = (weakref.ref(context, lambda _ref: _GRIDS.pop(key, None)), grid)
    return grid


def sparse_joint_counts(grid: MiGrid, blurred: NDArray[np.uint8]) -> NDArray[np.int64]:
    """``(bins * bins,)`` joint counts of the FLS levels and the levels of ``blurred`` (crop-shaped) on the grid.

    Equal to ``np.bincount(mi_fls + levels[blurred.flat[mi_flat]], minlength=bins * bins)``, computed from the
    grid cells whose density level is above 0 only.
    """
    return sampled_joint_counts(grid, blurred[:: grid.stride, :: grid.stride])


def sampled_joint_counts(grid: MiGrid, sampled: NDArray[np.uint8]) -> NDArray[np.int64]:
    """:func:`sparse_joint_counts` of the blurred raster already sampled on the grid (``blurred[::stride, ::stride]``,
    of shape ``grid.fls_row.shape``)."""
    hot = np.flatnonzero(sampled >= grid.threshold)
    rows = grid.fls_row.reshape(-1)[hot]
    on_grid = rows >= 0
    rows = rows[on_grid]
    hot = hot[on_grid]
    columns = sampled.shape[1]
    density = grid.levels[sampled[hot // columns, hot % columns]]
    size = grid.bins * grid.bins
    counts = grid.base + np.bincount(rows + density, minlength=size)
    counts -= np.bincount(rows, minlength=size)
    return counts


def _compute(inputs: LossInputs) -> float:
    grid = mi_grid(inputs.context)
    return -information_of_counts(sampled_joint_counts(grid, inputs.blurred_sampled(grid.stride)), grid.bins)


SPEC = LossSpec(
    name="mi", compute=_compute, unit="nats", description="minus the mutual information of FLS and cloud density"
)
