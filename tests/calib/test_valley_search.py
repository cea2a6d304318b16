"""The wall path's valley search (``pipeline._valley_search``): a parabola through a flat, rugged valley."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.pipeline import _valley_search

UNITS = np.array([0.01, 0.0025, 0.0025, 0.005])
CENTRE = np.array([0.1, 0.02, 1.0, 1.0])
AXIS = np.array([1.0, -0.3, -0.2, 0.1]) / math.sqrt(1.14)
BOUNDS = (np.array([-1.0, -1.0, 0.5, 0.5]), np.array([1.0, 1.0, 2.0, 2.0]))


def _rugged_valley(minimum_px: float, curvature: float = 0.01):
    """Mean loss with a shallow parabola of vertex ``minimum_px`` along ``AXIS`` (pixel units), a steep wall
    across it and a ripple at the sub-pixel scale with dips deeper than the parabola's fall over a pixel."""

    def loss(theta: NDArray[np.float64]) -> float:
        z = (theta - CENTRE) / UNITS
        t = float(z @ AXIS)
        across = z - t * AXIS
        return curvature * (t - minimum_px) ** 2 + float(across @ across) + 0.05 * math.sin(7.0 * t)

    return loss


def _estimates_along(centre_px: float, count: int = 16) -> NDArray[np.float64]:
    rng = np.random.default_rng(3)
    along = centre_px + rng.normal(0.0, 3.0, count)
    across = rng.normal(0.0, 0.3, (count, 4))
    return CENTRE + UNITS * (along[:, None] * AXIS + across)


def test_the_vertex_of_the_valley_not_the_ripple_next_to_the_start() -> None:
    loss = _rugged_valley(minimum_px=3.0)
    start = CENTRE + UNITS * 7.0 * AXIS  # where a local search stopped, up the valley
    moved, value = _valley_search(loss, start, _estimates_along(7.0), UNITS, BOUNDS)
    along = float(((moved - CENTRE) / UNITS) @ AXIS)
    assert abs(along - 3.0) < 0.8
    assert value == loss(moved)
    # the move follows the valley: almost nothing across it
    across = (moved - start) / UNITS - ((moved - start) / UNITS @ AXIS) * AXIS
    assert float(np.linalg.norm(across)) < 0.5


def test_the_vertex_stays_inside_the_sampled_stretch() -> None:
    loss = _rugged_valley(minimum_px=-40.0)
    start = CENTRE.copy()
    moved, _ = _valley_search(loss, start, _estimates_along(0.0), UNITS, BOUNDS)
    along = float(((moved - CENTRE) / UNITS) @ AXIS)
    assert -13.0 < along < -2.0  # two robust spreads of ~3 px, not the far vertex


def test_too_few_estimates_keep_the_joint_estimate() -> None:
    loss = _rugged_valley(minimum_px=3.0)
    start = CENTRE + UNITS * 7.0 * AXIS
    moved, value = _valley_search(loss, start, _estimates_along(7.0, count=2), UNITS, BOUNDS)
    assert np.array_equal(moved, start)
    assert math.isnan(value)
