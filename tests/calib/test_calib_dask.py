"""The Dask path of the per-frame stage (optional ``cluster`` extra; skipped when distributed is missing)."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.calib import calibrate_dataset
from fls3d.data import Dataset

distributed = pytest.importorskip("distributed")


def test_a_local_dask_cluster_gives_the_joblib_result(toy_data: Dataset) -> None:
    # a scheduler and two worker processes on localhost, started and stopped here: the jobs are pickled and
    # run in other interpreters, as on a fleet's cluster
    local = calibrate_dataset(toy_data, frames=slice(0, 3), n_jobs=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        remote = calibrate_dataset(toy_data, frames=slice(0, 3), scheduler=cluster.scheduler_address)
    np.testing.assert_array_equal(local.calibration.as_array(), remote.calibration.as_array())
    assert [record.result.theta.tolist() for record in local.frames if record.result.theta is not None] == [
        record.result.theta.tolist() for record in remote.frames if record.result.theta is not None
    ]
