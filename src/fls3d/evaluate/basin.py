"""How wide the basin of a 1-D loss profile is: the start errors from which a descent still reaches the solution.

A local optimiser started at an offset ``x`` from the solution slides back to it when the loss falls all the way
from ``x`` to the solution. :func:`basin_extent` finds, around the profile's local minimum nearest the solution,
the widest interval on which the loss never dips on the way out (rises monotonically away from the minimum), up
to a noise tolerance: a dip smaller than ``tolerance`` below the highest value seen so far is ignored (contour
losses are pixel-quantised and slightly rugged). The basin ends at the last point that set a new maximum, so a
plateau (a saturated loss far from the solution, where a descent has no slope to follow) does not count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.evaluate.errors import EvaluationError

__all__ = ["Basin", "basin_extent"]


@dataclass(frozen=True)
class Basin:
    """The monotone basin of a loss profile.

    Attributes:
        minimum: offset of the local minimum the basin surrounds (same unit as the offsets).
        low, high: offsets where the basin ends on either side (the profile's ends when it never dips).
        low_open, high_open: True when the basin reaches the end of the profile on that side (it may be wider).
    """

    minimum: float
    low: float
    high: float
    low_open: bool
    high_open: bool

    @property
    def half_width(self) -> float:
        """The smaller distance from the solution (offset 0) to either end: the start error tolerated both ways."""
        return max(0.0, min(-self.low, self.high))


def basin_extent(offsets: ArrayLike, values: ArrayLike, *, tolerance: float = 0.0) -> Basin:
    """The monotone basin of a profile around the solution at offset 0.

    Args:
        offsets: ``(n,)`` strictly increasing offsets from the solution (any unit), containing or bracketing 0.
        values: ``(n,)`` finite loss values at those offsets.
        tolerance: dips smaller than this (in loss units) do not end the basin.

    Returns:
        The :class:`Basin`: from the sample nearest offset 0, the descent to its local minimum, then the extent
        on both sides over which the loss keeps rising (within ``tolerance``).
    """
    x = np.asarray(offsets, dtype=np.float64).reshape(-1)
    y = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size < 2 or x.shape != y.shape:
        raise EvaluationError(f"a profile needs >= 2 offsets and as many values, got {x.size} and {y.size}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise EvaluationError("profile offsets and values must be finite")
    if np.any(np.diff(x) <= 0):
        raise EvaluationError("profile offsets must increase strictly")
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise EvaluationError(f"tolerance must be a non-negative number, got {tolerance}")
    centre = int(np.argmin(np.abs(x)))
    while True:
        neighbours = [i for i in (centre - 1, centre + 1) if 0 <= i < x.size and y[i] < y[centre]]
        if not neighbours:
            break
        centre = min(neighbours, key=lambda i: y[i])
    low = _walk(y[centre::-1], tolerance)
    low = centre - low
    high = centre + _walk(y[centre:], tolerance)
    return Basin(
        minimum=float(x[centre]),
        low=float(x[low]),
        high=float(x[high]),
        low_open=low == 0,
        high_open=high == x.size - 1,
    )


def _walk(outward: NDArray[np.float64], tolerance: float) -> int:
    """Steps from ``outward[0]`` (the minimum) to the last new maximum before the first dip beyond ``tolerance``."""
    highest = outward[0]
    end = 0
    for step in range(1, outward.size):
        value = outward[step]
        if value < highest - tolerance:
            break
        if value > highest:
            highest = value
            end = step
    return end
