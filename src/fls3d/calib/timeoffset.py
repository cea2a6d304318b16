"""Estimate the time offset between the two sonars by scanning lags with the calibration loss.

For a lag ``tau`` the clouds are re-paired with the FLS pings (``Dataset.frames(time_offset_s=tau)``) and a fixed
subset of clouds is scored with the coarse stage's cheap score jointly over the subset, after a short local
refinement of theta from the current theta (:func:`~fls3d.calib.coarse.refine_cheap`). The refit matters: a theta
fitted under a wrong pairing absorbs the average misalignment of that pairing, so at that fixed theta the wrong
lag would look best; what singles out the right lag is that one theta then fits *every* frame. The best lag of
a coarse grid is refined on a finer grid around it. A best lag on the edge of the grid widens the grid (doubling
it, at most
``max_widenings`` times) and, if it stays on the edge, is reported with ``at_edge`` set rather than silently.
Pairing is discrete, so the loss is flat between the lags where a cloud changes partner: the estimate is the
centre of the best flat run and ``resolution_s`` its width.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.coarse import refine_cheap
from fls3d.calib.context import FrameContext, FrameSkippedError, build_frame_context
from fls3d.calib.errors import CalibrationError
from fls3d.calib.settings import CalibrationSettings
from fls3d.data import Dataset

__all__ = ["TimeOffsetResult", "estimate_time_offset", "lag_uncertainty", "target_speed"]

_REFIT_LEVELS = (1.0, 0.4)
_CACHE_PER_CLOUD = 3


@dataclass(frozen=True)
class TimeOffsetResult:
    """Outcome of :func:`estimate_time_offset`.

    Attributes:
        offset_s: the estimate, seconds added to the 3D-sonar stamps.
        resolution_s: width of the flat run of lags that score as well as the estimate.
        lags_s: ``(L,)`` every lag scored, ascending.
        scores: ``(L,)`` cheap score (summed over the scored frames, after the refit) at each lag.
        at_edge: True when the best lag stayed on the edge of the widest grid.
        widenings: how often the grid was widened.
        n_frames: clouds scored per lag.
        uncertainty_s: about how far off the estimate may be (95 %), from how fast the targets move through
            the FLS image: a lag error tau misplaces them by ``speed * tau``, which is only seen once it exceeds
            a frame's own scatter (see :func:`lag_uncertainty`); NaN until the pipeline has measured both.
    """

    offset_s: float
    resolution_s: float
    lags_s: NDArray[np.float64]
    scores: NDArray[np.float64]
    at_edge: bool
    widenings: int
    n_frames: int
    uncertainty_s: float = math.nan


def estimate_time_offset(
    dataset: Dataset,
    theta: NDArray[np.float64],
    settings: CalibrationSettings,
    *,
    cloud_indices: Sequence[int],
    centre_s: float = 0.0,
) -> TimeOffsetResult:
    """Scan lags around ``centre_s`` and return the one whose pairing scores best at ``theta``.

    Args:
        dataset: the recording (both streams).
        theta: ``(4,)`` current theta (the refit at each lag starts here).
        settings: calibration settings (``settings.time_offset`` shapes the scan).
        cloud_indices: the clouds scored at every lag (a fixed subset, so that lags compare like with like).
        centre_s: the lag the scan is centred on.

    Raises:
        CalibrationError: no cloud index given, or no scored frame has a target at any lag.
    """
    scan = settings.time_offset
    if not cloud_indices:
        raise CalibrationError("the time-offset scan needs at least one cloud")
    if not dataset.pings:
        raise CalibrationError("the time-offset scan needs FLS pings")
    wanted = {int(i) for i in cloud_indices}
    # Contexts of (cloud, ping) pairs, most recently used last: consecutive lags share most pairs, and the
    # cache is bounded so that the scan's memory does not grow with the lags scanned or the ping rate.
    cache: OrderedDict[tuple[int, int], FrameContext | None] = OrderedDict()
    cache_size = _CACHE_PER_CLOUD * len(wanted)
    scored: dict[float, float] = {}
    by_pairing: dict[tuple[tuple[int, int], ...], float] = {}

    def score(lag: float) -> float:
        key = round(lag, 9)
        if key in scored:
            return scored[key]
        pairs = tuple((f.index, f.fls_index) for f in dataset.frames(time_offset_s=lag) if f.index in wanted)
        if pairs in by_pairing:
            scored[key] = by_pairing[pairs]
            return scored[key]
        contexts = []
        for frame in dataset.frames(time_offset_s=lag):
            if frame.index not in wanted:
                continue
            pair = (frame.index, frame.fls_index)
            if pair in cache:
                cache.move_to_end(pair)
            else:
                try:
                    cache[pair] = build_frame_context(
                        frame.ping.image, frame.cloud.points, dataset.fan, settings, index=frame.index, coarse=True
                    )
                except FrameSkippedError:
                    cache[pair] = None
                while len(cache) > cache_size:
                    cache.popitem(last=False)
            context = cache[pair]
            if context is not None:
                contexts.append(context)
        if not contexts:
            scored[key] = math.inf
        else:
            _, value, _ = refine_cheap(contexts, theta, settings.coarse, settings.optimizer, levels=_REFIT_LEVELS)
            scored[key] = value / len(contexts)
        by_pairing[pairs] = scored[key]
        return scored[key]

    half = scan.half_range_s
    widenings = 0
    while True:
        lags = centre_s + scan.step_s * np.arange(-round(half / scan.step_s), round(half / scan.step_s) + 1)
        values = np.array([score(float(lag)) for lag in lags])
        if not np.isfinite(values).any():
            raise CalibrationError("no scored frame has an FLS target at any lag of the time-offset scan")
        best = int(np.argmin(values))
        on_edge = best in (0, lags.size - 1)
        if not on_edge or widenings >= scan.max_widenings:
            break
        half *= 2.0
        widenings += 1
    coarse_best = float(lags[best])
    fine = coarse_best + scan.refine_step_s * np.arange(
        -round(scan.step_s / scan.refine_step_s), round(scan.step_s / scan.refine_step_s) + 1
    )
    for lag in fine:
        score(float(lag))
    all_lags = np.array(sorted(scored))
    all_scores = np.array([scored[lag] for lag in all_lags])
    minimum = float(np.min(all_scores))
    tied = np.isclose(all_scores, minimum, rtol=0.0, atol=1e-12)
    best_index = int(np.argmin(np.abs(all_lags - coarse_best) + np.where(tied, 0.0, np.inf)))
    low = high = best_index
    while low > 0 and tied[low - 1]:
        low -= 1
    while high < all_lags.size - 1 and tied[high + 1]:
        high += 1
    offset = 0.5 * (all_lags[low] + all_lags[high])
    resolution = float(all_lags[high] - all_lags[low]) if high > low else scan.refine_step_s
    return TimeOffsetResult(
        offset_s=float(offset),
        resolution_s=resolution,
        lags_s=all_lags,
        scores=all_scores,
        at_edge=bool(on_edge),
        widenings=widenings,
        n_frames=len(wanted),
    )


def target_speed(contexts: Sequence[FrameContext], stamps_ns: Sequence[int]) -> float:
    """Mean apparent speed of the FLS targets, metres per second, from the frames' target centres.

    Args:
        contexts: frame contexts in time order (their ``target_centre`` in the FLS display frame, metres).
        stamps_ns: each context's stamp, int nanoseconds, ascending.

    Returns:
        Path length of the target centre over elapsed time (0 when fewer than two frames or no time passes).
    """
    if len(contexts) < 2 or len(contexts) != len(stamps_ns):
        return 0.0
    centres = np.array([context.target_centre for context in contexts], dtype=np.float64)
    elapsed = (int(stamps_ns[-1]) - int(stamps_ns[0])) / 1e9
    if elapsed <= 0:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(centres, axis=0).T)) / elapsed)


def lag_uncertainty(speed_m_s: float, frame_scatter_m: float) -> float:
    """About how far off (95 %) a lag estimate may be: ``1.96 * frame_scatter / speed`` seconds.

    A lag error ``tau`` shifts the targets by ``speed * tau`` between the two sensors, which the loss only tells
    from noise once it exceeds a frame's own lateral scatter (the robust spread of the per-frame ``d_y``).
    Infinite when the targets do not move.
    """
    if not (speed_m_s > 0 and math.isfinite(speed_m_s)):
        return math.inf
    return 1.959964 * frame_scatter_m / speed_m_s
