"""The full-model stage's default objective (mutual information alone) on the projected points' box.

:func:`fls3d.calib.rigid6.rigid6_loss` rasterises the imaged points over the frame's whole crop (~480 x 780 px),
blurs it onto the MI grid and counts the joint table: ~0.6 ms of its ~0.85 ms a frame-evaluation, while the points
cover a box of part of the crop and the blur reaches 2-3 px beyond them. :func:`boxed_pixel_loss` takes the
same sums on that box only, the arithmetic of :mod:`fls3d.calib.boxed_mi` (the 4-parameter form, whose reasons
and proof of equality hold unchanged) applied to pixel coordinates the full model has already projected, so the
value is bit-identical to :func:`~fls3d.calib.rigid6.rigid6_loss`'s (tests/calib/test_calib_rigid6_speed.py).

It applies where that holds: ``mi`` the only weighted loss and the registry's own ``mi``, the sub-pixel raster,
no per-point raster weights, and a grid whose density level 0 is the blank raster's; elsewhere it returns
``None`` and the caller takes the generic path. (The box arithmetic is a copy of the 4-parameter form's after its
projection: that module takes ``theta`` and projects itself; a shared ``(u, v)`` entry point there would let
both call one body.)
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.calib.context import FrameContext
from fls3d.calib.registry import loss_spec
from fls3d.calib.terms import mi
from fls3d.calib.weights import LossWeights
from fls3d.features.contours import _splat_buffer

__all__ = ["PixelLoss", "boxed_pixel_loss"]

PixelLoss = Callable[[NDArray[np.float64], NDArray[np.float64]], float]
"""``(u, v) -> loss``: the frame's weighted loss of the imaged points at pixels ``u``, ``v`` (``(N,)`` each, full
image, continuous, inside the fan)."""


def boxed_pixel_loss(context: FrameContext, weights: LossWeights) -> PixelLoss | None:
    """The frame's weighted loss of projected pixels computed on their box, or ``None`` where it would not equal
    the generic path's value to the bit (module docstring).

    Args:
        context: the frame.
        weights: loss weights and scales; only ``mi`` may carry weight.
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
    # blank pixels past the blur's reach, rounded up to the grid's stride (fls3d.calib.boxed_mi)
    margin = -(-(extractor.blur_px // 2 + 1) // stride) * stride
    crop = context.crop
    height, width = crop.shape
    bins = grid.bins
    size = bins * bins
    fls_row = grid.fls_row
    penalty = losses.penalty

    def loss(u: NDArray[np.float64], v: NDArray[np.float64]) -> float:
        # fls3d.features.contours._splat, step for step, on the points' box (fls3d.calib.boxed_mi)
        cols = u - crop.col0 - 0.5
        rows = v - crop.row0 - 0.5
        keep = (cols >= -1) & (cols < width) & (rows >= -1) & (rows < height)
        cols, rows = cols[keep], rows[keep]
        counts = grid.base
        if cols.size:
            col0 = np.floor(cols)
            row0 = np.floor(rows)
            fc, fr = cols - col0, rows - row0
            top = row0.astype(np.intp)
            left = col0.astype(np.intp)
            row_lo = max(0, int(top.min()) - margin) // stride * stride
            col_lo = max(0, int(left.min()) - margin) // stride * stride
            row_hi = min(height, int(top.max()) + 2 + margin)
            col_hi = min(width, int(left.max()) + 2 + margin)
            box_height, box_width = row_hi - row_lo, col_hi - col_lo
            ring_width = box_width + 2
            flat = (top - (row_lo - 1)) * ring_width + (left - (col_lo - 1))
            index = np.concatenate([flat, flat + 1, flat + ring_width, flat + ring_width + 1])
            share = np.concatenate([(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr])
            total = _splat_buffer((box_height + 2) * ring_width)
            try:
                np.add.at(total, index, share)
                values = np.minimum(total[index] * 255.0, 255.0).astype(np.uint8)
            finally:
                total[index] = 0.0
            ringed = np.zeros((box_height + 2) * ring_width, dtype=np.uint8)
            ringed[index] = values
            box = ringed.reshape(box_height + 2, ring_width)[1:-1, 1:-1]
            if box.size:
                if pyramid:
                    sampled = np.asarray(cv2.pyrDown(box), dtype=np.uint8)
                else:
                    sampled = np.ascontiguousarray(extractor.blur(box)[::stride, ::stride])
                box_columns = sampled.shape[1]
                hot = np.flatnonzero(sampled >= grid.threshold)
                if hot.size:
                    hot_row, hot_col = np.divmod(hot, box_columns)
                    table_row = fls_row[hot_row + row_lo // stride, hot_col + col_lo // stride]
                    on_grid = table_row >= 0
                    table_row = table_row[on_grid]
                    density = grid.levels[sampled.reshape(-1)[hot[on_grid]]]
                    counts = grid.base + np.bincount(table_row + density, minlength=size)
                    counts -= np.bincount(table_row, minlength=size)
        value = 0.0
        value += weight * -mi.information_of_counts(counts, bins) / scale
        return value if math.isfinite(value) else penalty

    return loss
