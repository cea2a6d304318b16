"""``mi_tail``: mutual information against the projected cloud seen through the pulse's range response.

An experiment of issue 10, item 4 (docs/design/detector.md, "The objective's bias"): a real pulse rings, so every
echo has a tail towards longer range, and a loss that compares the FLS image with a *symmetric* blur of the
projected cloud pulls the cloud outwards (``s_r`` +0.75-1 % in the simulator's realistic world, 0 without the
tail). Here each projected point is also drawn at ``TAIL_STEPS`` longer ranges, ``k * TAIL_STEP_M`` further from
the apex, with weights ``TAIL_POWER * exp(-k TAIL_STEP_M / TAIL_DECAY_M)``, before the usual blur and mutual
information. The tail's power and decay are properties of the sensor (these values are the simulator's
realistic world's); they are not estimated from the data yet, so this loss is not registered by default:
``benchmarks/bias_objective.py`` adds it for its own process (``LOSSES[SPEC.name] = SPEC``).
"""

from __future__ import annotations

import numpy as np

from fls3d.calib.lossbase import LossInputs, LossSpec
from fls3d.calib.terms.mi import raster_information
from fls3d.features import rasterize_points

__all__ = ["SPEC", "TAIL_DECAY_M", "TAIL_POWER", "TAIL_STEPS", "TAIL_STEP_M"]

TAIL_POWER = 0.2
TAIL_DECAY_M = 0.12
TAIL_STEP_M = 0.03
TAIL_STEPS = 5


def _compute(inputs: LossInputs) -> float:
    context = inputs.context
    fan = context.fan
    crop = context.crop
    subpixel = context.settings.losses.subpixel
    du = inputs.u - fan.w / 2
    dv = inputs.v - fan.height
    radius = np.maximum(np.hypot(du, dv), 1e-9)
    total = inputs.raster.astype(np.float64)
    ppm = fan.pixels_per_metre
    for k in range(1, TAIL_STEPS + 1):
        shift = k * TAIL_STEP_M * ppm
        weight = TAIL_POWER * np.exp(-k * TAIL_STEP_M / TAIL_DECAY_M)
        shifted = rasterize_points(
            inputs.u + du / radius * shift, inputs.v + dv / radius * shift, crop, subpixel=subpixel
        )
        total += weight * shifted
    raster = np.clip(total, 0, 255).astype(np.uint8)
    return -raster_information(context, raster)


SPEC = LossSpec(
    name="mi_tail",
    compute=_compute,
    unit="nats",
    description="minus the mutual information of FLS and cloud density with the pulse's range tail",
)
