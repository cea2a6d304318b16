"""``mi_sensor``: mutual information of the FLS image and the projected cloud drawn through the sensor's
point-spread function (issue 10, item 4: "compare the fan with the projected cloud blurred by the sensor's
point-spread function").

An FLS does not draw an echo where it is: across beams it spreads it over the horizontal beam pattern (an angle,
so the wider the farther), along range over the pulse's response, whose ringing tail trails *behind* the echo
(longer range). ``mi`` blurs the projected cloud with a small symmetric Gaussian instead, and the simulator's
ablation (``benchmarks/bias_ablation.py``, docs/benchmarks.md "Issue 10 wall tilt, session 8") put the
objective's tilts there: without the tail the wall's d_y tilt goes, without the beam's width the blocks' psi tilt.

Here the projected points are splatted onto a polar grid over the crop (2 px in range, at most 2 px across at
the crop's far edge), blurred across azimuth by a Gaussian of the beam's -3 dB width
(``LossSettings.psf_beam_width``) and along range by a unit-sum causal response (a delta plus the tail
``psf_tail_power * exp(-d / psf_tail_decay_m)`` per cell behind it), scaled by each polar
cell's area (so the raster is a density per square pixel, as :func:`~fls3d.features.rasterize_points`'s
bilinear splat), resampled onto the crop and passed to the usual blur and mutual information. The polar grid and
the resampling maps are built once per frame. The beam width and the tail are properties of the sensor and its
settings (an FLS's datasheet and its ``ProjectedSonarImage`` ping info give the beam widths; the tail is a
documented setting), not fitted: the mutual information grows with a tail's power whatever the images' own
(docs/design/calib.md, session 3).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.calib.lossbase import LossInputs, LossSpec
from fls3d.calib.terms.mi import raster_information

if TYPE_CHECKING:
    from fls3d.calib.context import FrameContext

__all__ = ["SPEC", "PolarGrid", "polar_grid", "psf_density", "psf_raster", "range_response"]

_FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
# The grid's range step and its azimuth step at the crop's far edge, pixels: the mutual information reads every
# second pixel of a 5 x 5 blur, so a finer grid would only cost time.
_RANGE_STEP_PX = 2.0


@dataclass(frozen=True)
class PolarGrid:
    """The polar grid of one frame's crop and the maps that resample it onto the crop.

    Attributes:
        range0_px: range (pixels from the apex) of row 0's lower edge.
        azimuth0: display azimuth (radians) of column 0's lower edge.
        azimuth_step: azimuth of one column, radians (at most one pixel across at the grid's far edge).
        shape: ``(rows, columns)``.
        area: ``(rows, 1)`` float32, the square pixels one cell covers (``range * azimuth_step``).
        map_x, map_y: ``crop.shape`` float32 cell coordinates (column, row; cell centres at integers) of each crop
            pixel's centre, for ``cv2.remap``.
    """

    range0_px: float
    azimuth0: float
    azimuth_step: float
    shape: tuple[int, int]
    area: NDArray[np.float32]
    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]


_GRIDS: dict[int, tuple[weakref.ref[FrameContext], PolarGrid]] = {}


def polar_grid(context: FrameContext) -> PolarGrid:
    """The :class:`PolarGrid` of ``context`` (built on first use, kept while the context lives).

    The grid covers the crop's pixels and a margin for what blurs into it: the range tail's reach (4 decay
    lengths) below the crop's nearest range and three beam sigmas to either side.
    """
    cached = _GRIDS.get(id(context))
    if cached is not None and cached[0]() is context:
        return cached[1]
    fan, crop, losses = context.fan, context.crop, context.settings.losses
    rows, cols = np.mgrid[crop.row0 : crop.row0 + crop.shape[0], crop.col0 : crop.col0 + crop.shape[1]]
    range_m, azimuth = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    ppm = fan.pixels_per_metre
    range_px = range_m * ppm
    far = max(float(range_px.max()) + 2.0 * _RANGE_STEP_PX, 2.0)
    step = _RANGE_STEP_PX / far
    reach_px = 4.0 * losses.psf_tail_decay_m * ppm
    margin = 3.0 * losses.psf_beam_width / _FWHM_PER_SIGMA
    range0 = max(float(range_px.min()) - reach_px - 2.0, 0.0)
    azimuth0 = float(azimuth.min()) - margin - 2.0 * step
    n_rows = math.ceil((far - range0) / _RANGE_STEP_PX) + 1
    n_cols = math.ceil((float(azimuth.max()) + margin + 2.0 * step - azimuth0) / step) + 1
    centres = range0 + (np.arange(n_rows, dtype=np.float64) + 0.5) * _RANGE_STEP_PX
    grid = PolarGrid(
        range0_px=range0,
        azimuth0=azimuth0,
        azimuth_step=step,
        shape=(n_rows, n_cols),
        area=np.maximum(centres * step * _RANGE_STEP_PX, 1e-3).astype(np.float32)[:, None],
        map_x=((azimuth - azimuth0) / step - 0.5).astype(np.float32),
        map_y=((range_px - range0) / _RANGE_STEP_PX - 0.5).astype(np.float32),
    )
    key = id(context)
    _GRIDS[key] = (weakref.ref(context, lambda _ref: _GRIDS.pop(key, None)), grid)
    return grid


def range_response(power: float, decay_cells: float) -> NDArray[np.float32]:
    """``(2 n + 1,)`` centred kernel ``h[0] = 1``, ``h[k] = power exp(-k / decay_cells)`` for ``k = 1 .. n`` (``n``:
    4 decay lengths), 0 before the centre, scaled to unit sum: the pulse's causal range response (the echo and
    its tail behind it, at longer range)."""
    reach = max(1, math.ceil(4.0 * decay_cells))
    kernel = np.zeros(2 * reach + 1)
    kernel[reach] = 1.0
    kernel[reach + 1 :] = power * np.exp(-np.arange(1, reach + 1) / decay_cells)
    result: NDArray[np.float32] = (kernel / kernel.sum()).astype(np.float32)
    return result


def psf_raster(context: FrameContext, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.uint8]:
    """``crop.shape`` uint8 raster of the projected points ``(u, v)`` (full-image pixels) drawn through the
    sensor's point-spread function (see the module docstring): :func:`psf_density` saturating at 255."""
    return np.asarray(np.clip(psf_density(context, u, v), 0.0, 255.0), dtype=np.uint8)


def psf_density(context: FrameContext, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float32]:
    """``crop.shape`` float32 density of the projected points ``(u, v)`` (full-image pixels) drawn through the
    sensor's point-spread function: a lone point sums to 255 over the crop (as in
    :func:`~fls3d.features.rasterize_points`'s bilinear splat) once it lies a beam width and a tail inside it."""
    fan, losses = context.fan, context.settings.losses
    grid = polar_grid(context)
    du = u - fan.w / 2.0
    dv = fan.height - v
    rows = (np.hypot(du, dv) - grid.range0_px) / _RANGE_STEP_PX - 0.5
    cols = (np.arctan2(du, dv) - grid.azimuth0) / grid.azimuth_step - 0.5
    n_rows, n_cols = grid.shape
    keep = (rows >= 0) & (rows < n_rows - 1) & (cols >= 0) & (cols < n_cols - 1)
    rows, cols = rows[keep], cols[keep]
    r0, c0 = np.floor(rows), np.floor(cols)
    fr, fc = rows - r0, cols - c0
    index = r0.astype(np.intp) * n_cols + c0.astype(np.intp)
    polar = np.bincount(
        np.concatenate([index, index + 1, index + n_cols, index + n_cols + 1]),
        weights=np.concatenate([(1 - fr) * (1 - fc), (1 - fr) * fc, fr * (1 - fc), fr * fc]),
        minlength=n_rows * n_cols,
    ).reshape(n_rows, n_cols)
    along = range_response(losses.psf_tail_power, losses.psf_tail_decay_m * fan.pixels_per_metre / _RANGE_STEP_PX)
    across = _beam_kernel(losses.psf_beam_width / _FWHM_PER_SIGMA / grid.azimuth_step)
    # OpenCV correlates: the causal kernel is flipped so that the tail lands behind the echo
    polar = np.asarray(
        cv2.sepFilter2D(
            polar.astype(np.float32), -1, across, np.ascontiguousarray(along[::-1]), borderType=cv2.BORDER_CONSTANT
        ),
        dtype=np.float32,
    )
    density = polar * (np.float32(255.0) / grid.area)
    image = cv2.remap(density, grid.map_x, grid.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return np.asarray(image, dtype=np.float32)


def _beam_kernel(sigma_cells: float) -> NDArray[np.float32]:
    """Unit-sum Gaussian of ``sigma_cells`` (cells across azimuth) to three sigmas."""
    reach = max(1, math.ceil(3.0 * sigma_cells))
    kernel = np.exp(-0.5 * (np.arange(-reach, reach + 1) / max(sigma_cells, 1e-3)) ** 2)
    result: NDArray[np.float32] = (kernel / kernel.sum()).astype(np.float32)
    return result


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    return -raster_information(context, psf_raster(context, inputs.u, inputs.v))


SPEC = LossSpec(
    name="mi_sensor",
    compute=_compute,
    unit="nats",
    description="minus the mutual information of FLS and the cloud drawn through the sensor's beam and pulse",
)
