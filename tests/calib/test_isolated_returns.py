"""The point selection drops isolated returns left floating above a removed floor, and only there."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.calib import CloudSelectionSettings, select_points
from fls3d.calib.errors import CalibrationError


def _floor_scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A floor 1.5 m below the sonar (FRD), two blocks on it, and scattered returns between floor and sonar."""
    floor = np.column_stack([rng.uniform(1, 5, 4000), rng.uniform(-2, 2, 4000), rng.normal(1.5, 0.005, 4000)])
    blocks = []
    for x, y in ((2.0, -0.5), (3.0, 0.6)):
        # the faces the sonar sees: the top and the front of a 0.4 x 0.2 x 0.2 m block, a few centimetres apart
        top = np.column_stack([rng.uniform(x, x + 0.2, 250), rng.uniform(y, y + 0.4, 250), np.full(250, 1.3)])
        front = np.column_stack([np.full(250, x), rng.uniform(y, y + 0.4, 250), rng.uniform(1.3, 1.5, 250)])
        blocks += [top, front]
    block_points = np.vstack(blocks) + rng.normal(0, 0.005, (1000, 3))
    strays = np.column_stack([rng.uniform(1, 5, 150), rng.uniform(-2, 2, 150), rng.uniform(0.4, 1.4, 150)])
    return floor, block_points, strays


def _kept(selected_xy: np.ndarray, points: np.ndarray) -> int:
    keys = {tuple(np.round(p, 6)) for p in selected_xy}
    return sum(tuple(np.round(p, 6)) in keys for p in points[:, :2])


def test_isolated_returns_above_a_floor_are_dropped_and_the_blocks_kept() -> None:
    floor, blocks, strays = _floor_scene(np.random.default_rng(3))
    cloud = np.vstack([floor, blocks, strays])
    settings = CloudSelectionSettings(elevation_margin=None)
    selected = select_points(cloud, settings, range_max_default=6.0)
    assert selected.floor is not None
    above_clearance = blocks[blocks[:, 2] < 1.5 - 0.06]  # the floor removal takes the faces' bottom 5 cm
    assert _kept(selected.xy, above_clearance) >= 0.98 * above_clearance.shape[0]
    assert _kept(selected.xy, strays) <= 0.15 * strays.shape[0]
    assert selected.n_isolated >= 0.85 * strays.shape[0]
    # switched off, every stray stays
    off = select_points(
        cloud, CloudSelectionSettings(elevation_margin=None, isolation_neighbours=0), range_max_default=6.0
    )
    assert off.n_isolated == 0
    assert _kept(off.xy, strays) == strays.shape[0]


def test_floor_free_clouds_are_not_filtered() -> None:
    # the same blocks and strays with no floor in view (a wall or hull path): nothing is dropped as isolated
    _, blocks, strays = _floor_scene(np.random.default_rng(4))
    selected = select_points(
        np.vstack([blocks, strays]), CloudSelectionSettings(elevation_margin=None), range_max_default=6.0
    )
    assert selected.floor is None
    assert selected.n_isolated == 0
    assert selected.xy.shape[0] == blocks.shape[0] + strays.shape[0]


def test_a_cloud_too_sparse_to_tell_keeps_its_points() -> None:
    rng = np.random.default_rng(5)
    floor = np.column_stack([rng.uniform(1, 5, 3000), rng.uniform(-2, 2, 3000), rng.normal(1.5, 0.005, 3000)])
    sparse = np.column_stack([rng.uniform(1, 5, 60), rng.uniform(-2, 2, 60), rng.uniform(0.4, 1.3, 60)])
    selected = select_points(
        np.vstack([floor, sparse]), CloudSelectionSettings(elevation_margin=None), range_max_default=6.0
    )
    assert selected.floor is not None
    assert selected.n_isolated == 0  # every point "isolated": fewer than half would remain, so all are kept


@pytest.mark.parametrize("value", [-1, 65, 2.5, True])
def test_isolation_neighbours_is_validated(value: object) -> None:
    with pytest.raises(CalibrationError, match="isolation_neighbours"):
        CloudSelectionSettings(isolation_neighbours=value)  # type: ignore[arg-type]
