"""The detector's fast row median is ``np.median(..., axis=1)`` to the bit (issue 8, item 6)."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.features.targets import _row_median


@pytest.mark.parametrize("width", [1, 2, 3, 128, 129, 512, 683])
def test_row_median_equals_numpys(width: int) -> None:
    rng = np.random.default_rng(width)
    values = rng.gamma(2.0, size=(37, width)) * rng.random((37, 1))
    values[::5] = np.round(values[::5], 1)  # ties, as in a blank or quantised image
    values[3] = 1.0  # a constant row
    np.testing.assert_array_equal(_row_median(values), np.median(values, axis=1))
    # a strided view (a sector of the rings) gives the same as a copy
    view = values[:, ::2]
    np.testing.assert_array_equal(_row_median(view), np.median(view, axis=1))
