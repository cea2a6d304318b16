"""What the 336-frame orchestration may run early: the held-out check beside the joint refinement only where it
does not read the result, and the pool started before the per-frame stage."""

from __future__ import annotations

import numpy as np

from fls3d.calib import CalibrationSettings, run_parallel
from fls3d.calib.parallel import start_workers
from fls3d.calib.pipeline import _held_out_folds, _held_out_needs_result


def test_the_held_out_check_needs_the_result_only_where_a_fold_has_no_accepted_frame_beside_it() -> None:
    settings = CalibrationSettings()
    chosen, fold_of = _held_out_folds(12, settings)
    assert chosen == list(range(12))
    assert fold_of.tolist() == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]
    assert not _held_out_needs_result(12, np.ones(12, dtype=bool), settings)
    # every accepted frame in fold 0: fold 0's frames have none in the other folds, so they are scored at the
    # result, which the refinement moves
    only_fold_0 = fold_of == 0
    assert _held_out_needs_result(12, only_fold_0, settings)
    # one accepted frame in each of two folds: each frame has one in another fold
    two = np.zeros(12, dtype=bool)
    two[[0, 1]] = True
    assert not _held_out_needs_result(12, two, settings)


def _double(value: int) -> int:
    return 2 * value


def test_started_workers_run_the_jobs_of_the_run() -> None:
    ready = start_workers(n_jobs=2)
    ready()
    assert list(run_parallel(_double, [1, 2, 3], n_jobs=2)) == [2, 4, 6]
    start_workers(n_jobs=1)()  # nothing to start
