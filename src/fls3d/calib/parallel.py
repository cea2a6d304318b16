"""Per-frame jobs and their parallel execution (joblib locally, Dask through joblib's ``dask`` backend).

A job carries everything a frame needs (image, points, fan, settings, start, weights), so it can run in another
process or on a cluster worker; :func:`run_frame_job` and :func:`score_frame_job` are top-level functions for
the same reason. Each job is deterministic and independent of the others, so the results are identical for
every number of workers, and they come back in job order.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sized
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.context import FrameSkippedError, build_frame_context, reuse_contexts
from fls3d.calib.errors import CalibrationError
from fls3d.calib.optimize import frame_objective, optimize_frame
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.weights import LossWeights
from fls3d.geometry import FanGeometry

__all__ = [
    "FrameJob",
    "FrameResult",
    "ScoreJob",
    "ScoreResult",
    "run_frame_job",
    "run_parallel",
    "score_frame_job",
    "start_workers",
]

Status = Literal["ok", "skipped"]
JobT = TypeVar("JobT")
ResultT = TypeVar("ResultT")


@dataclass(frozen=True)
class FrameJob:
    """One frame to optimise.

    Attributes:
        index: the frame's index (cloud index in the dataset).
        fls_index: index of the paired FLS ping.
        image: ``(H, W)`` uint8 FLS image.
        points: ``(N, 3)`` 3D-sonar points (FRD, metres).
        fan: the fan geometry.
        settings: calibration settings.
        start: ``(4,)`` start theta.
        weights: loss weights and scales.
        key: identifies the run's inputs (settings, start, weights, time offset) for resuming.
    """

    index: int
    fls_index: int
    image: NDArray[np.uint8]
    points: NDArray[np.floating[Any]]
    fan: FanGeometry
    settings: CalibrationSettings
    start: NDArray[np.float64]
    weights: LossWeights
    key: str = ""


@dataclass(frozen=True)
class FrameResult:
    """The outcome of one :class:`FrameJob`.

    Attributes:
        index, fls_index: as in the job.
        status: ``"ok"`` (optimised) or ``"skipped"`` (not usable; ``reason`` says why).
        reason: why the frame was skipped; empty when ``ok``.
        theta: ``(4,)`` estimate, or ``None`` when skipped.
        loss, loss_start: combined loss at the estimate and at the start (NaN when skipped).
        losses: ``(M,)`` individual losses at the estimate in registry order (the weighted ones; NaN, ``null`` in
            ``frames.jsonl``, for losses of weight 0, which are not computed), or ``None``.
        n_evaluations: loss evaluations spent.
        seconds: wall time of the job (context and optimisation).
        key: the job's key.
    """

    index: int
    fls_index: int
    status: Status
    reason: str = ""
    theta: NDArray[np.float64] | None = None
    loss: float = math.nan
    loss_start: float = math.nan
    losses: NDArray[np.float64] | None = None
    n_evaluations: int = 0
    seconds: float = 0.0
    key: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible form (for the resumable per-frame results file)."""
        return {
            "index": self.index,
            "fls_index": self.fls_index,
            "status": self.status,
            "reason": self.reason,
            "theta": None if self.theta is None else [float(x) for x in self.theta],
            "loss": None if not math.isfinite(self.loss) else self.loss,
            "loss_start": None if not math.isfinite(self.loss_start) else self.loss_start,
            "losses": None if self.losses is None else [float(x) if math.isfinite(x) else None for x in self.losses],
            "n_evaluations": self.n_evaluations,
            "seconds": self.seconds,
            "key": self.key,
        }

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> FrameResult:
        """Inverse of :meth:`to_dict`; raises :class:`CalibrationError` on a malformed record."""
        try:
            status = str(record["status"])
            if status not in ("ok", "skipped"):
                raise ValueError(f"unknown status {status!r}")
            theta = None if record["theta"] is None else np.asarray(record["theta"], dtype=np.float64)
            losses = None if record["losses"] is None else np.asarray(record["losses"], dtype=np.float64)
            if theta is not None and theta.shape != (4,):
                raise ValueError("theta must hold 4 numbers")
            return cls(
                index=int(record["index"]),
                fls_index=int(record["fls_index"]),
                status="ok" if status == "ok" else "skipped",
                reason=str(record["reason"]),
                theta=theta,
                loss=math.nan if record["loss"] is None else float(record["loss"]),
                loss_start=math.nan if record["loss_start"] is None else float(record["loss_start"]),
                losses=losses,
                n_evaluations=int(record["n_evaluations"]),
                seconds=float(record["seconds"]),
                key=str(record["key"]),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise CalibrationError(f"malformed per-frame result ({error})") from error


def run_frame_job(job: FrameJob) -> FrameResult:
    """Build the frame's context and optimise it; a frame without targets comes back ``skipped``."""
    began = time.perf_counter()
    try:
        # looked up (the coarse stage built some of these frames in this process) but not kept: each frame comes
        # here once, and keeping them would push out the frames the later stages come back to
        context = build_frame_context(job.image, job.points, job.fan, job.settings, index=job.index, keep=False)
    except FrameSkippedError as skipped:
        return FrameResult(
            index=job.index,
            fls_index=job.fls_index,
            status="skipped",
            reason=str(skipped),
            key=job.key,
            seconds=time.perf_counter() - began,
        )
    estimate = optimize_frame(context, job.start, job.weights, job.settings.optimizer)
    return FrameResult(
        index=job.index,
        fls_index=job.fls_index,
        status="ok",
        theta=estimate.theta,
        loss=estimate.loss,
        loss_start=estimate.loss_start,
        losses=estimate.losses,
        n_evaluations=estimate.n_evaluations,
        seconds=time.perf_counter() - began,
        key=job.key,
    )


@dataclass(frozen=True)
class ScoreJob:
    """Score fixed thetas on one frame (held-out comparison, time-offset scan).

    Attributes:
        index: the frame's index.
        image, points, fan, settings, weights: as in :class:`FrameJob`.
        thetas: ``(k, 4)`` thetas to score.
    """

    index: int
    image: NDArray[np.uint8]
    points: NDArray[np.floating[Any]]
    fan: FanGeometry
    settings: CalibrationSettings
    weights: LossWeights
    thetas: NDArray[np.float64]


@dataclass(frozen=True)
class ScoreResult:
    """Combined losses of a :class:`ScoreJob`'s thetas (``None`` when the frame has no target)."""

    index: int
    losses: NDArray[np.float64] | None


def score_frame_job(job: ScoreJob) -> ScoreResult:
    """The combined loss of each of ``job.thetas`` on the job's frame."""
    try:
        context = build_frame_context(job.image, job.points, job.fan, job.settings, index=job.index)
    except FrameSkippedError:
        return ScoreResult(index=job.index, losses=None)
    values = np.array([frame_objective(context, theta, job.weights) for theta in job.thetas])
    return ScoreResult(index=job.index, losses=values)


_IN_WORKER = False


@dataclass(frozen=True)
class _InWorker:
    """``function`` as a worker process runs it: OpenCV on one thread, no contexts kept.

    A local pool has one worker per core (``--jobs``), and OpenCV's own thread pool would put a second thread on
    every core (measured: ~14 % more CPU per frame job for the same results; OpenCV's filters give the same
    pixels on any number of threads). A worker builds each of its frames once, so the reuse of contexts would
    only cost their digests and hold memory (:func:`~fls3d.calib.context.reuse_contexts`).
    """

    function: Callable[[Any], Any]

    def __call__(self, job: Any) -> Any:
        global _IN_WORKER
        # only in a child process (should joblib ever run the calls here, this process keeps its own settings)
        if not _IN_WORKER and multiprocessing.parent_process() is not None:
            import cv2

            cv2.setNumThreads(1)
            reuse_contexts(False)
            _IN_WORKER = True
        return self.function(job)


def _dask_client(address: str) -> Any:
    try:
        from distributed import Client
    except ImportError as error:
        raise CalibrationError(
            "running on a Dask cluster needs the optional 'cluster' extra: pip install 'fls3d[cluster]' "
            "(dask[distributed])"
        ) from error
    try:
        return Client(address, timeout=30)  # type: ignore[no-untyped-call]
    except OSError as error:
        raise CalibrationError(f"cannot reach the Dask scheduler at {address!r} ({error})") from error


def run_parallel(
    function: Callable[[JobT], ResultT],
    jobs: Iterable[JobT],
    *,
    n_jobs: int = 1,
    scheduler: str | None = None,
) -> Iterator[ResultT]:
    """Run ``function`` on every job, yielding the results in job order as they are ready.

    Args:
        function: a top-level (picklable) function.
        jobs: the jobs; a generator is consumed as workers free up (joblib dispatches ``2 * n_jobs`` ahead), so
            a long recording's images are never all in memory.
        n_jobs: local worker processes (joblib ``loky``); 1 runs in this process.
        scheduler: address of a Dask scheduler (``tcp://HOST:PORT``); the jobs then run on that cluster through
            joblib's ``dask`` backend and ``n_jobs`` is ignored. Needs the optional ``cluster`` extra.

    Raises:
        CalibrationError: ``n_jobs < 1``, or a scheduler without dask[distributed] installed or reachable.
    """
    if n_jobs < 1:
        raise CalibrationError(f"--jobs must be at least 1, got {n_jobs}")
    if scheduler is None and (n_jobs == 1 or (isinstance(jobs, Sized) and len(jobs) <= 1)):
        for job in jobs:
            yield function(job)
        return
    from joblib import Parallel, delayed, parallel_config

    if scheduler is None:
        in_worker: Callable[[Any], Any] = _InWorker(function)
        calls: Iterable[Any] = (delayed(in_worker)(job) for job in jobs)
    else:
        calls = (delayed(function)(job) for job in jobs)
    if scheduler is not None:
        client = _dask_client(scheduler)
        try:
            with parallel_config(backend="dask"):
                yield from Parallel(return_as="generator")(calls)
        finally:
            client.close()
        return
    yield from Parallel(n_jobs=n_jobs, return_as="generator")(calls)


def _ready(_: int) -> None:
    """A job that does nothing: unpickling it imports this module (numpy, SciPy, OpenCV, the calibration) in
    the worker, and :class:`_InWorker` sets the worker's OpenCV threads, as the first frame job would."""


def start_workers(*, n_jobs: int, scheduler: str | None = None) -> Callable[[], None]:
    """Start the local pool of ``n_jobs`` workers in the background (in a thread) and return a function that
    waits until they are up.

    A local pool's start (spawning the processes, each importing numpy, SciPy, OpenCV and the calibration) took
    2.3 s of CPU for two workers and 6.5 s of wall on a loaded 2-core machine, and it used to come at the per-frame
    stage's first job, after the coarse stage had run in this process while the other core idled; started first,
    it runs beside the coarse stage. joblib's loky backend keeps the pool for the run's later calls (the same
    ``n_jobs``), so the per-frame stage finds its workers ready. Nothing to do with one job or a Dask scheduler
    (its workers are up). A failed start is left to the per-frame stage, which raises the real error.
    """
    if scheduler is not None or n_jobs <= 1:
        return _nothing

    def start() -> None:
        # a failure here shows again, with its context, when the per-frame stage starts the pool
        with contextlib.suppress(Exception):
            for _ in run_parallel(_ready, range(n_jobs), n_jobs=n_jobs):
                pass

    thread = threading.Thread(target=start, name="fls3d-workers", daemon=True)
    thread.start()
    return thread.join


def _nothing() -> None:
    return None
