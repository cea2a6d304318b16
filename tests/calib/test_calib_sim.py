"""Calibration on the simulator's default scene (few frames; the full accuracy runs are in benchmarks/)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fls3d.calib import calibrate_dataset

sim = pytest.importorskip("fls3d.sim")
reference = pytest.importorskip("fls3d.io.reference")


def test_default_scene_from_identity_and_its_paper_snapshot(tmp_path: Path) -> None:
    data = sim.simulate(sim.SimConfig(frames=6, seed=1, world="clean"))
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    result = calibrate_dataset(data)
    error = result.calibration.as_array() - truth
    assert abs(error[0]) < 0.02, error
    assert abs(math.degrees(error[1])) < 0.5, error
    assert np.all(np.abs(error[2:]) < 0.015), error
    assert result.frames_used >= 4
    assert result.loss_final < result.loss_start

    folder = reference.write_snapshot(data, tmp_path / "snapshot")
    snapshot = reference.read_snapshot(folder)
    again = calibrate_dataset(snapshot)
    difference = again.calibration.as_array() - result.calibration.as_array()
    assert np.all(np.abs(difference) < [0.005, math.radians(0.1), 0.003, 0.003]), difference
