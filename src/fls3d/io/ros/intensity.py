"""Sonar intensities of any sample type (8, 16, 32, 64-bit integers, floats, dB) to 8-bit fan grey levels.

A fan image is uint8 (ARCHITECTURE.md). Drivers publish wider samples: the Oculus in 16-bit mode fills only the
low part of the uint16 range, so dividing by the type maximum leaves the fan about 92 % black; simulators publish
floats, some in dB (negative values). The modes:

* ``linear``: integers from ``[0, type max]`` to ``[0, 255]``; floats taken as normalised to ``[0, 1]``.
* ``percentile``: per ping, ``[lo, hi]`` to ``[0, 255]`` with ``hi`` the :data:`PERCENTILE_HIGH` percentile of the
  samples and ``lo`` 0 for non-negative data or the :data:`PERCENTILE_LOW` percentile for data with negative values
  (dB). Linear in the samples, so relative brightness within a ping is kept; the brightest 0.5 % saturate.
* ``log``: ``log1p`` of the non-negative samples over ``log1p`` of the type maximum (integers) or the ping's
  maximum (floats); dB floats are already logarithmic and are mapped as ``percentile``.
* ``auto`` (the default): ``uint8`` as is; every other integer type ``percentile``; floats ``linear`` when they lie
  in ``[0, 1]``, else ``percentile`` (dB or raw amplitudes).
"""

from __future__ import annotations

from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from fls3d.io.errors import DatasetError

__all__ = ["INTENSITY_SCALINGS", "PERCENTILE_HIGH", "PERCENTILE_LOW", "IntensityScaling", "scale_intensity"]

IntensityScaling = Literal["auto", "linear", "percentile", "log"]
INTENSITY_SCALINGS: Final = ("auto", "linear", "percentile", "log")
PERCENTILE_HIGH: Final = 99.5
PERCENTILE_LOW: Final = 1.0
# The percentiles are taken on at most this many evenly strided samples: a 512 x 600 ping costs ~0.3 ms, not 5 ms.
_PERCENTILE_SAMPLES: Final = 20_000


def _percentile_bounds(values: NDArray[np.float64]) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    step = max(1, finite.size // _PERCENTILE_SAMPLES)
    sample = finite[::step]
    low = float(np.percentile(sample, PERCENTILE_LOW)) if float(sample.min()) < 0 else 0.0
    high = float(np.percentile(sample, PERCENTILE_HIGH))
    if not high > low:
        high = float(finite.max())
    if not high > low:
        high = low + 1.0
    return low, high


def _to_uint8(scaled: NDArray[np.float64]) -> NDArray[np.uint8]:
    with np.errstate(invalid="ignore"):
        clipped = np.nan_to_num(np.clip(scaled, 0.0, 255.0), nan=0.0)
    result: NDArray[np.uint8] = np.rint(clipped).astype(np.uint8)
    return result


def scale_intensity(values: NDArray[Any], *, mode: IntensityScaling = "auto", where: str = "ping") -> NDArray[np.uint8]:
    """Intensities of one ping as uint8 grey levels (module docstring for the modes).

    Args:
        values: samples of any numeric dtype, any shape (the shape is kept).
        mode: ``auto``, ``linear``, ``percentile`` or ``log``.

    Returns:
        uint8 array of ``values.shape``; NaN samples become 0.

    Raises:
        DatasetError: an unknown mode or a non-numeric dtype (``where`` names the message).
    """
    array = np.asarray(values)
    if mode not in INTENSITY_SCALINGS:
        raise DatasetError(f"{where}: unknown intensity scaling {mode!r} (known: {', '.join(INTENSITY_SCALINGS)})")
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise DatasetError(f"{where}: intensities of dtype {array.dtype} are not numbers")
    is_integer = bool(np.issubdtype(array.dtype, np.integer))
    if mode == "auto":
        if array.dtype == np.uint8:
            return array
        if is_integer:
            mode = "percentile"
        else:
            with np.errstate(invalid="ignore"):
                finite = array[np.isfinite(array)]
            normalised = finite.size == 0 or (float(finite.min()) >= 0.0 and float(finite.max()) <= 1.0)
            mode = "linear" if normalised else "percentile"
    samples = array.astype(np.float64)
    if mode == "linear":
        if array.dtype == np.uint8:
            return array
        top = float(np.iinfo(array.dtype).max) if is_integer else 1.0
        return _to_uint8(samples * (255.0 / top))
    if mode == "log":
        has_negative = bool(np.nanmin(samples) < 0) if samples.size else False
        if not has_negative:
            top = float(np.iinfo(array.dtype).max) if is_integer else float(np.nanmax(samples) if samples.size else 1.0)
            denominator = np.log1p(top) if top > 0 else 1.0
            return _to_uint8(np.log1p(np.clip(samples, 0.0, None)) * (255.0 / denominator))
        # dB (negative) samples are logarithmic already
    low, high = _percentile_bounds(samples.reshape(-1))
    return _to_uint8((samples - low) * (255.0 / (high - low)))
