"""The monotone basin of a 1-D loss profile."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.evaluate import EvaluationError, basin_extent


def test_a_v_shape_is_one_basin_reaching_both_ends() -> None:
    offsets = np.linspace(-5.0, 5.0, 11)
    basin = basin_extent(offsets, np.abs(offsets))
    assert (basin.minimum, basin.low, basin.high) == (0.0, -5.0, 5.0)
    assert basin.low_open
    assert basin.high_open
    assert basin.half_width == 5.0


def test_a_dip_ends_the_basin_and_a_plateau_does_not_count() -> None:
    offsets = np.arange(-6.0, 7.0)
    #            -6   -5   -4   -3   -2   -1   0    1    2    3    4    5    6
    values = [3.0, 3.0, 3.0, 3.0, 2.0, 1.0, 0.0, 1.0, 2.0, 1.5, 1.0, 2.5, 3.0]
    basin = basin_extent(offsets, values)
    assert basin.low == -3.0  # the plateau from -6 to -3 gives a descent no slope
    assert basin.high == 2.0  # the loss dips after +2: a start beyond it slides into the other minimum
    assert not basin.low_open
    assert not basin.high_open
    assert basin.half_width == 2.0


def test_the_descent_starts_at_the_solution_and_follows_the_slope() -> None:
    offsets = np.linspace(-4.0, 4.0, 9)
    values = (offsets - 1.0) ** 2  # the minimum is 1 to the right of the solution
    basin = basin_extent(offsets, values)
    assert basin.minimum == 1.0
    assert basin.low == -4.0
    assert basin.half_width == 4.0


def test_small_dips_within_the_tolerance_are_ignored() -> None:
    offsets = np.linspace(-4.0, 4.0, 9)
    values = np.abs(offsets)
    values[7] = 1.9  # at +3 the loss dips 0.1 below its value at +2
    assert basin_extent(offsets, values).high == 2.0
    assert basin_extent(offsets, values, tolerance=0.2).high == 4.0


@pytest.mark.parametrize(
    ("offsets", "values", "message"),
    [
        ([0.0], [0.0], ">= 2 offsets"),
        ([0.0, 1.0], [0.0, np.nan], "finite"),
        ([1.0, 0.0], [0.0, 1.0], "increase strictly"),
    ],
)
def test_malformed_profiles_are_refused(offsets: list[float], values: list[float], message: str) -> None:
    with pytest.raises(EvaluationError, match=message):
        basin_extent(offsets, values)
