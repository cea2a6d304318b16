"""Simulated datasets shared by the simulator tests (built once per session: each costs about 0.1 s per frame)."""

from __future__ import annotations

import pytest

from fls3d.data import Dataset
from fls3d.sim import SimConfig, TrajectoryConfig, simulate


@pytest.fixture(scope="session")
def default_dataset() -> Dataset:
    """Six clouds and twelve pings with every default (paper geometry, turbidity 1, drifting vehicle)."""
    return simulate(SimConfig(world="clean", seed=3, frames=6))


@pytest.fixture(scope="session")
def static_dataset() -> Dataset:
    """A motionless vehicle with a clock offset, so corner labels can be checked exactly."""
    return simulate(
        SimConfig(
            world="clean", seed=5, frames=4, trajectory=TrajectoryConfig.static(), time_offset_s=0.35, corner_labels=4
        )
    )


@pytest.fixture(scope="session")
def physical_dataset() -> Dataset:
    """Physical geometry: slant range and a 6-DoF mount."""
    return simulate(SimConfig(world="clean", seed=7, frames=3, geometry_mode="physical", corner_labels=3))
