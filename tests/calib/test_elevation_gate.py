"""The elevation gate of the point selection: the 3D sonar's points the FLS's vertical beam cannot hear."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.calib import CalibrationError
from fls3d.calib.selection import select_points
from fls3d.calib.settings import CloudSelectionSettings


def _piling(elevations_deg: np.ndarray, distance: float = 4.0) -> np.ndarray:
    """Points of a vertical line ``distance`` m ahead, one per elevation (FRD: z down, negative above)."""
    z = distance * np.tan(np.radians(elevations_deg))
    return np.column_stack([np.full_like(z, distance), np.zeros_like(z), z])


def test_gate_keeps_the_fls_aperture_plus_margin() -> None:
    elevations = np.arange(-20.0, 20.5, 0.5)
    settings = CloudSelectionSettings(floor="none")
    selected = select_points(
        _piling(elevations), settings, range_max_default=10.0, fls_half_aperture=math.radians(10.0)
    )
    kept = np.degrees(np.arctan2(selected.z, np.hypot(selected.xy[:, 0], selected.xy[:, 1])))
    assert kept.min() >= -12.0 - 1e-6
    assert kept.max() <= 12.0 + 1e-6
    # Every elevation inside the gate survives (the boundary itself may go either way in floating point).
    assert selected.xy.shape[0] >= np.count_nonzero(np.abs(elevations) < 12.0)
    assert selected.n_aperture == elevations.size - selected.xy.shape[0]


def test_gate_off_without_aperture_or_margin() -> None:
    points = _piling(np.arange(-20.0, 20.5, 0.5))
    every = select_points(points, CloudSelectionSettings(floor="none"), range_max_default=10.0)
    assert every.xy.shape[0] == points.shape[0]
    ungated = select_points(
        points,
        CloudSelectionSettings(floor="none", elevation_margin=None),
        range_max_default=10.0,
        fls_half_aperture=math.radians(10.0),
    )
    assert ungated.xy.shape[0] == points.shape[0]


@pytest.mark.parametrize("margin", [-0.1, math.pi, float("nan")])
def test_bad_margin_is_refused(margin: float) -> None:
    with pytest.raises(CalibrationError, match="elevation_margin"):
        CloudSelectionSettings(elevation_margin=margin)


def test_gate_follows_a_pitched_fls_onto_the_structure() -> None:
    # Blocks 26 deg below the 3D sonar's plane (the FLS pitched down more than the 3D sonar): all kept, while a
    # tall structure's points far above that band are dropped.
    blocks = _piling(np.linspace(-31.0, -21.0, 60), distance=2.0)
    mast = _piling(np.linspace(0.0, 10.0, 10), distance=2.5)
    selected = select_points(
        np.vstack([blocks, mast]),
        CloudSelectionSettings(floor="none"),
        range_max_default=10.0,
        fls_half_aperture=math.radians(10.0),
    )
    assert selected.xy.shape[0] == blocks.shape[0]
    assert np.all(selected.xy[:, 0] == pytest.approx(2.0))
