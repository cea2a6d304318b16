"""Robust consolidation of per-frame estimates: MAD outlier rejection, median, spread and bootstrap interval.

A frame is rejected when its estimate lies more than ``mad_threshold`` robust sigmas from the median in any
parameter (robust sigma = 1.4826 MAD, floored at ``mad_floor_px`` pixel units so that near-identical estimates do
not reject frames over rounding). The result is the median of the inliers, their per-parameter robust spread,
and a 95 % interval: the seeded bootstrap percentile interval of that median, widened to at least
``median +- 1.96 spread / sqrt(independent_views)``. The widening is what makes the interval honest: the frames of
one recording share the scene and nearly the viewpoint, so their errors are correlated and the bootstrap, which
assumes independent frames, shrinks the interval with the frame count while the common error stays (measured on
20 random simulated scenes: the error of the median reached 1.6 per-frame robust sigmas but about 4 bootstrap
half-widths; docs/design/calib.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.calib.errors import CalibrationError
from fls3d.calib.settings import PARAMETER_NAMES, ConsolidationSettings

__all__ = ["Consolidated", "bootstrap_medians", "consolidate"]

_MAD_TO_SIGMA = 1.4826
_Z95 = 1.959964


@dataclass(frozen=True)
class Consolidated:
    """The consolidated theta.

    Attributes:
        theta: ``(4,)`` median of the inlier estimates ``[d_y m, psi rad, s_r, s_alpha]``.
        spread: ``(4,)`` robust standard deviation (1.4826 MAD) of the inlier estimates, same units.
        interval95: ``(4, 2)`` 95 % interval of theta (see the module docstring), same units.
        inliers: ``(n,)`` bool, True for the estimates kept.
        reasons: ``(n,)`` rejection reason per estimate (empty string for inliers).
    """

    theta: NDArray[np.float64]
    spread: NDArray[np.float64]
    interval95: NDArray[np.float64]
    inliers: NDArray[np.bool_]
    reasons: tuple[str, ...]

    @property
    def n_inliers(self) -> int:
        """Number of estimates kept."""
        return int(self.inliers.sum())


def consolidate(
    estimates: ArrayLike, settings: ConsolidationSettings, *, units: ArrayLike | None = None
) -> Consolidated:
    """Consolidate ``(n, 4)`` per-frame estimates.

    Args:
        estimates: ``(n, 4)`` per-frame thetas ``[d_y m, psi rad, s_r, s_alpha]``, ``n >= 1``, finite.
        settings: rejection threshold, MAD floor, bootstrap size and seed.
        units: ``(4,)`` pixel units of the parameters (the floor of the robust sigma is ``mad_floor_px`` of
            them); default: 1 cm, 0.1 deg, 0.2 %, 0.5 %.

    Raises:
        CalibrationError: empty or malformed estimates.
    """
    values = np.asarray(estimates, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != 4 or values.shape[0] == 0:
        raise CalibrationError(f"estimates must be a non-empty (n, 4) array, got shape {values.shape}")
    if not np.isfinite(values).all():
        raise CalibrationError("estimates must be finite")
    scale = np.asarray(units, dtype=np.float64) if units is not None else np.array([0.01, 0.00175, 0.002, 0.005])
    median = np.median(values, axis=0)
    sigma = np.maximum(_MAD_TO_SIGMA * np.median(np.abs(values - median), axis=0), settings.mad_floor_px * scale)
    z = np.abs(values - median) / sigma
    inliers = np.all(z <= settings.mad_threshold, axis=1)
    reasons = []
    for row in z:
        worst = int(np.argmax(row))
        reasons.append(
            ""
            if row[worst] <= settings.mad_threshold
            else f"outlier in {PARAMETER_NAMES[worst]} ({row[worst]:.1f} sigma)"
        )
    kept = values[inliers]
    theta = np.median(kept, axis=0)
    spread = _MAD_TO_SIGMA * np.median(np.abs(kept - theta), axis=0)
    rng = np.random.default_rng(settings.seed)
    draws = rng.integers(0, kept.shape[0], size=(settings.n_bootstrap, kept.shape[0]))
    medians = bootstrap_medians(kept, draws)
    half_width = _Z95 * spread / np.sqrt(settings.independent_views)
    low = np.minimum(np.percentile(medians, 2.5, axis=0), theta - half_width)
    high = np.maximum(np.percentile(medians, 97.5, axis=0), theta + half_width)
    interval = np.stack([low, high], axis=1)
    return Consolidated(theta=theta, spread=spread, interval95=interval, inliers=inliers, reasons=tuple(reasons))


_BOOTSTRAP_CHUNK_VALUES = 1 << 20
"""Resampled values gathered at once by :func:`bootstrap_medians` (8 MB of float64)."""


def bootstrap_medians(kept: NDArray[np.float64], draws: NDArray[np.integer[Any]]) -> NDArray[np.float64]:
    """``np.median(kept[draws], axis=1)``, a block of resamples at a time.

    ``kept`` is ``(n, 4)``, ``draws`` ``(B, n)``: gathering every resample at once held ``B * n * 4`` floats (and
    the median's copy of them), 430 MB for the 2000 resamples of a 3,000-frame recording and 1.3 GB at 9,000
    frames. Each resample's median is independent of the others, so the blocks give the same values.
    """
    rows = max(1, _BOOTSTRAP_CHUNK_VALUES // max(1, kept.size))
    medians = np.empty((draws.shape[0], kept.shape[1]))
    for start in range(0, draws.shape[0], rows):
        medians[start : start + rows] = np.median(kept[draws[start : start + rows]], axis=1)
    return medians
