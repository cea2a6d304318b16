"""The Dask path of the per-frame stage (optional ``cluster`` extra; skipped when distributed is missing)."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.calib import calibrate_dataset
from fls3d.data import Dataset

distributed = pytest.importorskip("distributed")


def test_a_local_dask_cluster_gives_the_local_result(toy_data: Dataset) -> None:
    local = calibrate_dataset(toy_data, frames=slice(0, 3))
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        remote = calibrate_dataset(toy_data, frames=slice(0, 3), scheduler=cluster.scheduler_address)
    np.testing.assert_array_equal(local.calibration.as_array(), remote.calibration.as_array())
