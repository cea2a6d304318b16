"""The default objective (mutual information alone) evaluated on the projected points' box: the same value.

Powell scores ~70 thetas a frame, and at the default settings the objective is ``mi`` alone
(:mod:`fls3d.calib.terms.mi`): project the selected points, splat them on the frame's crop, blur the raster onto
the MI grid with ``cv2.pyrDown`` and correct the frame's FLS histogram at the grid cells the cloud reaches. The
generic path (:func:`fls3d.calib.losses.weighted_loss`) allocates, splats into and blurs the whole
~480 x 780 px crop, while the points cover a box of 40-80 % of it and the blur reaches only 2 px beyond them.

:func:`boxed_objective` does the same arithmetic on the points' box only: the bilinear sums are taken exactly as
:func:`fls3d.features.rasterize_points` takes them (the same ``np.add.at`` in the same order), the box is widened
by blank pixels past the blur's reach and aligned to the grid's rows and columns, so the blur of the box is the
blur of the crop at those cells (the filter reads only zeros across the box's edge, or the crop's own reflect-101
border where the box reaches the crop's edge), and the cells outside the box are at density 0, which the frame's
base histogram already counts. The joint table is the same integers, hence the value is bit-identical to the
generic path's (tests/calib/test_boxed_mi.py holds it equal on many thetas, both fans).

It applies only where that holds: ``mi`` the only weighted loss and the registry's own ``mi``, the sub-pixel
raster, visibility weighting off, and a grid whose density level 0 is the blank raster's. The blur is the
generic path's: ``pyrDown`` for the 5 px kernel on a stride-2 grid (the 600 px Oculus fan's defaults), else the
extractor's Gaussian blur, sampled (the 800 px fan's 7 px kernel), run not on the whole box but on the 16 x 16 px
blocks the points reach, each with the kernel's reach around it, laid side by side (:func:`_tiled_loss`: about a
sixth of the box's pixels at the 800 px fan, the same bytes). Anywhere else
:func:`boxed_objective` returns ``None`` and the caller uses the generic path. :func:`boxed_pixel_loss` is its body
after the projection, for pixels another model has projected (the full model's stage, :mod:`fls3d.calib.rigid6`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.calib.context import FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.registry import loss_spec
from fls3d.calib.terms import mi
from fls3d.calib.weights import LossWeights
from fls3d.features.contours import Crop, _splat_buffer
from fls3d.geometry import inside_fan, project_xy

__all__ = ["PixelLoss", "boxed_objective", "boxed_pixel_loss"]


PixelLoss = Callable[[NDArray[np.float64], NDArray[np.float64]], float]
"""``(u, v) -> loss``: the frame's weighted loss of the imaged points at pixels ``u``, ``v`` (``(N,)`` each, full
image, continuous, inside the fan)."""


def boxed_objective(context: FrameContext, weights: LossWeights) -> Callable[[NDArray[np.float64]], float] | None:
    """``theta -> weighted loss`` of ``context`` on the points' box, or ``None`` where it would not be exact.

    Args:
        context: the frame.
        weights: loss weights and scales; only ``mi`` may carry weight.

    Returns:
        A function of a ``(4,)`` theta ``[d_y m, psi rad, s_r, s_alpha]`` (scales positive) giving the value of
        :func:`fls3d.calib.losses.weighted_loss` to the bit, or ``None`` when the settings or weights are not the
        ones this form reproduces (see the module docstring).
    """
    if context.settings.losses.visibility != "off":
        return None
    if context.x.dtype != np.float64 or context.y.dtype != np.float64:  # proved equal in float64 only
        return None
    pixel_loss = boxed_pixel_loss(context, weights)
    if pixel_loss is None:
        return None
    project = _projection(context)

    def objective(theta: NDArray[np.float64]) -> float:
        values = theta.tolist()
        # the generic path's checks (fls3d.calib.losses.as_theta and loss_inputs), with its messages
        if len(values) != 4 or not all(math.isfinite(value) for value in values):
            raise CalibrationError(f"theta must be 4 finite numbers (dy m, psi rad, s_r, s_alpha), got {theta!r}")
        if values[2] <= 0 or values[3] <= 0:
            raise CalibrationError(f"theta scales must be positive, got s_r={values[2]}, s_alpha={values[3]}")
        return pixel_loss(*project(theta))

    return objective


def boxed_pixel_loss(context: FrameContext, weights: LossWeights) -> PixelLoss | None:
    """``(u, v) -> weighted loss`` of ``context`` for points already projected to pixels, on their box.

    The body :func:`boxed_objective` calls after its projection, and the full model's stage
    (:mod:`fls3d.calib.rigid6`) after its own: the same value as the generic path's raster of those pixels, to
    the bit (tests/calib/test_boxed_mi.py, tests/calib/test_calib_rigid6_speed.py).

    Args:
        context: the frame (its crop, MI grid and loss settings).
        weights: loss weights and scales; only ``mi`` may carry weight.

    Returns:
        A function of the imaged points' pixel coordinates ``u``, ``v`` (``(N,)`` float64 each, full image,
        inside the fan) giving the weighted loss, or ``None`` where this form is not exact (another weighted
        loss, the whole-pixel raster, a grid whose density level 0 is not the blank raster's); per-point raster
        weights are the caller's to exclude.
    """
    weighted = [
        (name, float(weight), float(scale))
        for name, weight, scale in zip(weights.names, weights.weights, weights.scales, strict=True)
        if weight > 0
    ]
    losses = context.settings.losses
    if len(weighted) != 1 or weighted[0][0] != "mi" or loss_spec("mi").compute is not mi.SPEC.compute:
        return None
    if not losses.subpixel:
        return None
    grid = mi.mi_grid(context)
    if grid.threshold < 1:
        return None
    _, weight, scale = weighted[0]
    stride = grid.stride
    extractor = context.extractor
    pyramid = stride == 2 and extractor.blur_px == 5  # what CloudContourExtractor.blur_sampled does there
    # Blank pixels kept around the splatted points: a k x k blur reads k // 2 px across the box's edge and, by
    # reflect-101, as many inside it, so k // 2 + 1 blank rows and columns make the box's blur the crop's;
    # rounded up to the grid's stride, so that the box's origin is a grid cell.
    margin = -(-(extractor.blur_px // 2 + 1) // stride) * stride
    crop = context.crop
    height, width = crop.shape
    bins = grid.bins
    size = bins * bins
    fls_row = grid.fls_row
    penalty = losses.penalty
    if not pyramid and min(height, width) > extractor.blur_px:
        return _tiled_loss(crop, grid, extractor.blur, extractor.blur_px // 2, weight, scale, penalty)

    fls_flat = fls_row.reshape(-1)
    grid_columns = fls_row.shape[1]

    def loss(u: NDArray[np.float64], v: NDArray[np.float64]) -> float:
        # fls3d.features.contours._splat, step for step, up to where it writes the whole padded crop
        top, left, fc, fr = _splat_corners(u, v, crop, height, width)
        counts = grid.base
        if top.size:
            # the raster pixels a point touches are (top..top + 1, left..left + 1), those inside the crop drawn
            row_lo = max(0, int(top.min()) - margin) // stride * stride
            col_lo = max(0, int(left.min()) - margin) // stride * stride
            row_hi = min(height, int(top.max()) + 2 + margin)
            col_hi = min(width, int(left.max()) + 2 + margin)
            # the box with a one-pixel ring, as _splat pads the crop: a point's four pixels always have an index
            box_height, box_width = row_hi - row_lo, col_hi - col_lo
            ring_width = box_width + 2
            flat = (top - (row_lo - 1)) * ring_width + (left - (col_lo - 1))
            index = np.concatenate([flat, flat + 1, flat + ring_width, flat + ring_width + 1])
            left_share, top_share = 1 - fc, 1 - fr  # the same values _splat forms twice each
            share = np.concatenate([left_share * top_share, fc * top_share, left_share * fr, fc * fr])
            # the same sums in the same order as _splat's (np.add.at adds each pixel's shares in input order)
            ring_size = (box_height + 2) * ring_width
            total = _splat_buffer(ring_size)
            try:
                np.add.at(total, index, share)
                values = np.minimum(total[index] * 255.0, 255.0).astype(np.uint8)
            finally:
                total[index] = 0.0
            ringed = _raster_buffer(ring_size)  # zeroed, and zeroed again below (no new box to clear every call)
            try:
                ringed[index] = values
                box = ringed.reshape(box_height + 2, ring_width)[1:-1, 1:-1]
                sampled = None
                if box.size:
                    if pyramid:
                        sampled = np.asarray(cv2.pyrDown(box), dtype=np.uint8)
                    else:
                        sampled = np.ascontiguousarray(extractor.blur(box)[::stride, ::stride])
            finally:
                ringed[index] = 0
            if sampled is not None:
                box_columns = sampled.shape[1]
                hot = np.flatnonzero(sampled >= grid.threshold)
                if hot.size:
                    # the grid's flat cell of the box's (row, column) = hot + row * (grid - box columns) + origin
                    origin = row_lo // stride * grid_columns + col_lo // stride
                    table_row = fls_flat[hot + (hot // box_columns) * (grid_columns - box_columns) + origin]
                    counts = _reached_counts(grid, table_row, sampled.reshape(-1)[hot], size)
        value = 0.0
        value += weight * -mi.information_of_counts(counts, bins) / scale
        return value if math.isfinite(value) else penalty

    return loss


_Projection = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


def _projection(context: FrameContext) -> _Projection:
    """:func:`fls3d.calib.losses.project_inside` of ``context``, holding the cloud and the fan, not the context, so
    that the objective kept beside a context does not keep the context alive. (An inlined copy of the projection
    saved ~9 us of the ~310 us evaluation, about 1 % of a frame: not worth a second implementation of the model.)"""
    x, y, fan = context.x, context.y, context.fan

    def project(theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        u, v, display_range, display_azimuth = project_xy(x, y, theta, fan)
        inside = inside_fan(u, v, display_range, display_azimuth, fan)
        return u[inside], v[inside]

    return project


_TILE_PX = 16  # a tile's core edge (rounded up to the grid's stride); the blur's reach is added on every side
_RASTERS = threading.local()


def _splat_corners(
    u: NDArray[np.float64], v: NDArray[np.float64], crop: Crop, height: int, width: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """``(top, left, fc, fr)`` of the imaged points (full-image pixel coordinates ``u``, ``v``) that touch the
    ``height`` x ``width`` crop, as ``fls3d.features.contours._splat`` forms them: each point's upper-left raster
    pixel in crop coordinates (it touches that pixel and the three below and to the right) and its fractional
    offsets from it."""
    cols = u - crop.col0 - 0.5
    rows = v - crop.row0 - 0.5
    keep = (cols >= -1) & (cols < width) & (rows >= -1) & (rows < height)
    if not keep.all():
        cols, rows = cols[keep], rows[keep]
    col0 = np.floor(cols)
    row0 = np.floor(rows)
    return row0.astype(np.intp), col0.astype(np.intp), cols - col0, rows - row0


def _reached_counts(
    grid: mi.MiGrid, table_row: NDArray[np.intp], raster: NDArray[np.uint8], size: int
) -> NDArray[np.int64]:
    """The joint histogram's ``(size,)`` counts with the grid cells the cloud reaches corrected.

    ``table_row`` holds, per reached cell, its FLS row offset in the table (negative off the grid) and ``raster``
    its blurred cloud value: each on-grid cell moves from density level 0 (``grid.base`` counts every cell there)
    to its own level.
    """
    on_grid = table_row >= 0
    rows = table_row[on_grid]
    density = grid.levels[raster[on_grid]]
    counts = grid.base + np.bincount(rows + density, minlength=size)
    counts -= np.bincount(rows, minlength=size)
    return counts


def _raster_buffer(size: int) -> NDArray[np.uint8]:
    """A zeroed uint8 buffer of ``size`` values for this thread (callers leave it zeroed), like ``_splat_buffer``."""
    buffer: NDArray[np.uint8] | None = getattr(_RASTERS, "buffer", None)
    if buffer is None or buffer.size < size:
        buffer = np.zeros(size, dtype=np.uint8)
        _RASTERS.buffer = buffer
    return buffer[:size]


def _tiled_loss(
    crop: Crop,
    grid: mi.MiGrid,
    blur: Callable[[NDArray[np.uint8]], NDArray[np.uint8]],
    reach: int,
    weight: float,
    scale: float,
    penalty: float,
) -> PixelLoss:
    """The boxed loss with the blur run on the tiles the points reach, laid side by side, not on their whole box.

    At the 800 px fan the 7 px Gaussian of the points' box (~575 x 717 px) was ~0.36 ms, over half an
    evaluation, while the ~1,400 points reach about a sixth of its 16 x 16 px blocks. Each reached block (its
    ``core``) is cut out with ``reach`` px of its surroundings, the tiles are blurred as one ``(T, n T)`` image
    and each core is read back: a core pixel's kernel window lies inside its own tile, which holds the crop's raster
    there (and, past the crop's edge, the lit pixels' reflect-101 images, which is all the crop's blur reads there),
    so its blurred byte is the crop's. Blocks no point reaches are blank after the blur. Same bytes on the grid,
    same joint table, same value (tests/calib/test_boxed_mi.py).
    """
    height, width = crop.shape
    stride = grid.stride
    core = -(-max(_TILE_PX, 2 * reach + 2) // stride) * stride
    tile = core + 2 * reach
    block_rows = -(-height // core)
    block_cols = -(-width // core)
    # the raster of the crop at offset ``reach`` in a buffer of whole blocks plus the reach on every side; the
    # splat's one-pixel ring (rows -1 and height, columns -1 and width) lands in that margin and is cleared
    padded_width = block_cols * core + 2 * reach
    padded_size = (block_rows * core + 2 * reach) * padded_width
    cells = core // stride
    # the grid's FLS rows over whole blocks (-1 past the crop: not on the grid)
    fls_row = np.full((block_rows * cells, block_cols * cells), -1, dtype=np.int64)
    fls_row[: grid.fls_row.shape[0], : grid.fls_row.shape[1]] = grid.fls_row
    fls_flat = fls_row.reshape(-1)
    grid_columns = fls_row.shape[1]
    # a block's cell (i, j), i * cells + j, as an offset on the flat grid from the block's first cell
    in_block = np.add.outer(np.arange(cells) * grid_columns, np.arange(cells)).reshape(-1)
    bins = grid.bins
    size = bins * bins
    ring = [reach - 1, reach + height]  # the ring's rows (and, with width, its columns) in the buffer

    def loss(u: NDArray[np.float64], v: NDArray[np.float64]) -> float:
        # fls3d.features.contours._splat, step for step, up to where it writes the padded crop
        top, left, fc, fr = _splat_corners(u, v, crop, height, width)
        counts = grid.base
        if top.size:
            flat = (top + reach) * padded_width + (left + reach)
            index = np.concatenate([flat, flat + 1, flat + padded_width, flat + padded_width + 1])
            share = np.concatenate([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr])
            # the same sums in the same order as _splat's (np.add.at adds each pixel's shares in input order)
            total = _splat_buffer(padded_size)
            try:
                np.add.at(total, index, share)
                values = np.minimum(total[index] * 255.0, 255.0).astype(np.uint8)
            finally:
                total[index] = 0.0
            raster = _raster_buffer(padded_size)
            padded = raster.reshape(-1, padded_width)
            images = None
            try:
                raster[index] = values
                padded[ring, :] = 0
                padded[:, ring[0]] = 0
                padded[:, reach + width] = 0
                top_min, top_max = int(top.min()), int(top.max())
                left_min, left_max = int(left.min()), int(left.max())
                if (
                    top_min <= reach
                    or top_max + 1 > height - 2 - reach
                    or left_min <= reach
                    or left_max + 1 > width - 2 - reach
                ):
                    images = _reflected(index, values, padded_width, reach, height, width)
                    raster[images[0]] = images[1]
                # the blocks whose core a point's pixels reach (the region spans at most 2 x 2 blocks)
                # on a map with a blank block around it, so that no clipping is needed (those blocks are dropped)
                reached = np.zeros((block_rows + 2, block_cols + 2), dtype=bool)
                flat_reached = reached.reshape(-1)
                low_row = (top + (core - reach)) // core * (block_cols + 2)
                high_row = (top + (core + 1 + reach)) // core * (block_cols + 2)
                low_col = (left + (core - reach)) // core
                high_col = (left + (core + 1 + reach)) // core
                flat_reached[low_row + low_col] = True
                flat_reached[low_row + high_col] = True
                flat_reached[high_row + low_col] = True
                flat_reached[high_row + high_col] = True
                blocks = np.flatnonzero(reached[1:-1, 1:-1])  # never empty: a point has a corner in a crop block
                block_row, block_col = np.divmod(blocks, block_cols)
                # the tiles side by side, (T, n, T), gathered in that layout (a wide image blurs faster than a tall one)
                step = padded.strides[0]
                windows = np.lib.stride_tricks.as_strided(
                    padded, shape=(tile, block_rows, block_cols, tile), strides=(step, core * step, core, 1)
                )
                tiles = windows[:, block_row, block_col]
            finally:
                raster[index] = 0
                if images is not None:
                    raster[images[0]] = 0
            blurred = blur(tiles.reshape(tile, -1)).reshape(tile, blocks.size, tile)
            # (n, cells, cells): each block's grid cells, in the order of in_block
            sampled = np.ascontiguousarray(
                blurred[reach : reach + core : stride, :, reach : reach + core : stride].transpose(1, 0, 2)
            )
            hot = np.flatnonzero(sampled >= grid.threshold)
            if hot.size:
                which, cell = np.divmod(hot, cells * cells)
                block_origin = block_row * (cells * grid_columns) + block_col * cells
                table_row = fls_flat[block_origin[which] + in_block[cell]]
                counts = _reached_counts(grid, table_row, sampled.reshape(-1)[hot], size)
        value = 0.0
        value += weight * -mi.information_of_counts(counts, bins) / scale
        return value if math.isfinite(value) else penalty

    return loss


def _reflected(
    index: NDArray[np.intp], values: NDArray[np.uint8], padded_width: int, reach: int, height: int, width: int
) -> tuple[NDArray[np.intp], NDArray[np.uint8]]:
    """Buffer indices and values of the reflect-101 images of the raster's lit pixels within ``reach`` of the
    crop's edges (OpenCV reads ``-p`` for ``p`` and ``2 (n - 1) - p`` past the ends): across each edge, and across
    both at the corners."""
    row, col = np.divmod(index, padded_width)
    row -= reach
    col -= reach
    lit = (values > 0) & (row >= 0) & (row < height) & (col >= 0) & (col < width)
    row, col, shown = row[lit], col[lit], values[lit]
    row_images = [row, -row, 2 * (height - 1) - row]
    row_used = [
        np.ones(row.size, dtype=bool),
        (row >= 1) & (row <= reach),
        (row <= height - 2) & (row >= height - 1 - reach),
    ]
    col_images = [col, -col, 2 * (width - 1) - col]
    col_used = [row_used[0], (col >= 1) & (col <= reach), (col <= width - 2) & (col >= width - 1 - reach)]
    where, what = [], []
    for row_image, row_mask in zip(row_images, row_used, strict=True):
        for col_image, col_mask in zip(col_images, col_used, strict=True):
            if row_image is row and col_image is col:
                continue
            chosen = row_mask & col_mask
            where.append((row_image[chosen] + reach) * padded_width + col_image[chosen] + reach)
            what.append(shown[chosen])
    return np.concatenate(where), np.concatenate(what)
