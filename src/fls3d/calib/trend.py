"""Does the calibration drift over the recording? The per-frame estimates against the frames' time.

A mount is rigid, so the per-frame estimates of a right run scatter around one theta whatever the time. When the
pings and the clouds are paired wrongly in a way that changes over the recording (a 3D-sonar clock that runs
fast or slow against the FLS's, clouds in the wrong order, a wrong time offset on a moving vehicle), each frame
fits a different wrong theta, and where the mistake grows with time the estimates trend with it. Their median is
then an average over the drift: a confident wrong answer that the other checks can miss, because every frame
agrees with its neighbours (the clean world's reversed clouds of a lively run, docs/design.md, "Issue 11
verdict, session 7"). A mount that moved during the recording (a knock, a loose clamp) trends too.

Per parameter this measures:

* ``rho``: Spearman's rank correlation of the estimates against the frames' stamps (a monotone trend of any
  shape; the stamps, not the frame index, so unevenly spaced frames count at their time);
* ``drift``: the Theil-Sen slope times the recording's span, the change across the recording (robust to a few
  wild frames);
* ``drift_sigma``: ``|drift|`` over the per-frame scatter about the trend line (1.4826 MAD of the residuals):
  how far the drift stands out of the frames' own noise;
* ``drift_interval``: ``|drift|`` over the reported 95 % interval's width: a significant but tiny trend (a
  precise run whose frames follow a slowly changing view) is no reason to doubt an interval that covers it.

With fewer than ``min_frames`` frames a rank correlation has no power (8 frames: |rho| must exceed 0.74 for
p < 0.05), so the check is skipped and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.errors import CalibrationError

__all__ = ["TREND_MIN_FRAMES", "TREND_PARAMETERS", "FrameTrend", "frame_trend"]

TREND_MIN_FRAMES = 8
"""Fewer frames than this: the trend is not measured (a rank correlation over 7 frames has next to no power)."""

TREND_PARAMETERS = ("d_y", "psi", "s_r", "s_alpha")
"""The parameters' names in theta's order, as the figures name them."""

# a per-frame scatter below this share of the interval's width counts as this share (a run whose frames agree to
# the last digit would otherwise make any drift "many sigma")
_SCATTER_FLOOR_SHARE = 0.05


@dataclass(frozen=True)
class FrameTrend:
    """The per-frame estimates against time (module docstring).

    Attributes:
        n_frames: frames whose estimates were tested.
        span_s: seconds between the first and the last of them.
        measured: False when there were fewer than ``min_frames`` frames (or no time between them): the
            figures below are NaN.
        rho: ``(4,)`` Spearman's rank correlation of each parameter against time.
        drift: ``(4,)`` the change of each parameter across the recording (Theil-Sen slope x span; m, rad, -, -).
        scatter: ``(4,)`` the per-frame scatter about the trend line (1.4826 MAD of the residuals; m, rad, -, -).
        drift_sigma: ``(4,)`` ``|drift| / scatter``.
        drift_interval: ``(4,)`` ``|drift|`` over the width of the reported 95 % interval.
    """

    n_frames: int
    span_s: float
    measured: bool
    rho: NDArray[np.float64]
    drift: NDArray[np.float64]
    scatter: NDArray[np.float64]
    drift_sigma: NDArray[np.float64]
    drift_interval: NDArray[np.float64]


def _spearman(x: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    """Spearman's rho; 0 where either side is constant (scipy's NaN there would poison the figures)."""
    from scipy.stats import spearmanr

    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return 0.0
    return float(spearmanr(x, y).statistic)


def frame_trend(
    estimates: NDArray[np.float64],
    stamps_ns: NDArray[np.int64],
    interval95: NDArray[np.float64],
    *,
    min_frames: int = TREND_MIN_FRAMES,
) -> FrameTrend:
    """Measure how the per-frame estimates trend with time (module docstring).

    Args:
        estimates: ``(N, 4)`` per-frame theta ``[d_y m, psi rad, s_r, s_alpha]`` of the frames that entered the
            median.
        stamps_ns: ``(N,)`` int64 nanoseconds, each frame's time (its FLS ping's stamp); any order.
        interval95: ``(4, 2)`` the reported 95 % interval of theta (the trend is set against its width).
        min_frames: below this many frames the trend is not measured (``measured`` False, NaN figures).

    Returns:
        The :class:`FrameTrend`.
    """
    from scipy.stats import theilslopes

    values = np.asarray(estimates, dtype=np.float64)
    stamps = np.asarray(stamps_ns)
    bounds = np.asarray(interval95, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != 4:
        raise CalibrationError(f"frame_trend: estimates must be (N, 4), got shape {values.shape}")
    if stamps.shape != (values.shape[0],) or not np.issubdtype(stamps.dtype, np.integer):
        raise CalibrationError(
            f"frame_trend: stamps_ns must be ({values.shape[0]},) integer nanoseconds, "
            f"got {stamps.dtype} {stamps.shape}"
        )
    if bounds.shape != (4, 2):
        raise CalibrationError(f"frame_trend: interval95 must be (4, 2), got shape {bounds.shape}")
    if not (np.isfinite(values).all() and np.isfinite(bounds).all()):
        raise CalibrationError("frame_trend: estimates and interval95 must be finite")
    if min_frames < 3:
        raise CalibrationError(f"frame_trend: min_frames must be >= 3, got {min_frames}")
    n = values.shape[0]
    seconds = (stamps.astype(np.int64) - (int(stamps.min()) if n else 0)).astype(np.float64) * 1e-9
    span = float(seconds.max() - seconds.min()) if n else 0.0
    nan = np.full(4, math.nan)
    if n < min_frames or span <= 0:
        return FrameTrend(n, span, False, nan, nan.copy(), nan.copy(), nan.copy(), nan.copy())
    width = bounds[:, 1] - bounds[:, 0]
    rho = np.empty(4)
    drift = np.empty(4)
    scatter = np.empty(4)
    for k in range(4):
        column = values[:, k]
        rho[k] = _spearman(seconds, column)
        fit = theilslopes(column, seconds, method="joint")  # intercept: median of column - slope * seconds
        slope, intercept = float(fit.slope), float(fit.intercept)
        drift[k] = slope * span
        residuals = column - (intercept + slope * seconds)
        scatter[k] = 1.4826 * float(np.median(np.abs(residuals - np.median(residuals))))
    floor = np.maximum(_SCATTER_FLOOR_SHARE * width, np.finfo(np.float64).tiny)
    drift_sigma = np.abs(drift) / np.maximum(scatter, floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        drift_interval = np.where(width > 0, np.abs(drift) / np.where(width > 0, width, 1.0), math.inf)
    return FrameTrend(n, span, True, rho, drift, scatter, drift_sigma, drift_interval)
