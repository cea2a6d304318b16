"""``mi_psf``: mutual information of the FLS image and the projected cloud seen through the pulse's range response.

Issue 10, item 4. A real pulse rings: behind every echo the FLS shows a decaying tail towards longer range, which
the 3D cloud does not have. ``mi`` compares the image with a *symmetric* blur of the projected cloud and so pulls
the cloud outwards (``s_r`` +0.3-0.75 % in the realistic world; 0 without the tail). Here every projected point is
also drawn at ``k * psf_tail_step_m`` further from the apex, ``k = 1 .. psf_tail_steps``, with weight
``psf_tail_power * exp(-k step / psf_tail_decay_m)`` (one weighted splat of all copies, then the usual blur and
mutual information), so the predicted image has the tail too. The tail's power and decay are properties of the
sensor and its settings, exposed as :class:`~fls3d.calib.settings.LossSettings` ``psf_tail_*``. Fitting the power
to the recording by this loss does not work: the mutual information grows with the power whatever the images'
own tail (measured on the realistic world with and without a tail, docs/design/calib.md). Cost: the splat
handles ``1 + steps`` times the points (docs/benchmarks.md, "Issue 10 objective, session 3").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.lossbase import LossInputs, LossSpec
from fls3d.calib.terms.mi import raster_information
from fls3d.features import splat_weighted

__all__ = ["SPEC", "tail_raster"]


def tail_raster(inputs: LossInputs, power: float) -> NDArray[np.uint8]:
    """``crop.shape`` uint8 raster of the projected points with their range tail of relative ``power``."""
    context = inputs.context
    losses = context.settings.losses
    fan = context.fan
    crop = context.crop
    du = inputs.u - fan.w / 2
    dv = inputs.v - fan.height
    radius = np.maximum(np.hypot(du, dv), 1e-9)
    step_px = losses.psf_tail_step_m * fan.pixels_per_metre
    ks = np.arange(losses.psf_tail_steps + 1, dtype=np.float64)
    weights = np.ones(ks.size)
    weights[1:] = power * np.exp(-ks[1:] * losses.psf_tail_step_m / losses.psf_tail_decay_m)
    shift = ks[:, None] * step_px / radius[None, :]
    cols = (inputs.u[None, :] + du[None, :] * shift).reshape(-1) - crop.col0 - 0.5
    rows = (inputs.v[None, :] + dv[None, :] * shift).reshape(-1) - crop.row0 - 0.5
    point_weight = np.repeat(weights, inputs.u.size)
    return _weighted_splat(cols, rows, point_weight, crop.shape)


def _weighted_splat(
    cols: NDArray[np.float64], rows: NDArray[np.float64], weight: NDArray[np.float64], shape: tuple[int, int]
) -> NDArray[np.uint8]:
    """Bilinear splat of weighted points (a point of weight 1 puts 255 in all), saturating at 255."""
    return splat_weighted(cols, rows, weight, shape)


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    raster = tail_raster(inputs, context.settings.losses.psf_tail_power)
    return -raster_information(context, raster)


SPEC = LossSpec(
    name="mi_psf",
    compute=_compute,
    unit="nats",
    description="minus the mutual information of FLS and cloud density seen through the pulse's range tail",
)
