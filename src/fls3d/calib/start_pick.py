"""The per-frame start on a fan narrower than the cloud: the coarse stage's basins judged by the fine objective.

The coarse stage's brightness term credits every projected point with the FLS grey under it and a point beside
the fan with nothing. With the default 130 deg fan the 3D-15's 90 deg cloud always fits, so this costs nothing;
through a 70 deg fan about a fifth of the cloud lies beside the fan, and squeezing the cloud (``s_alpha`` down
15-18 %) and turning it brings those points onto bright pixels. On the blocks scene (seed 0) every basin the
coarse stage refined lay there, and the per-frame stage, which only descends, ended 17 cm and 5.4 deg off with
the truth outside every interval, though the fine objective was lower at the truth on every frame
(docs/design/calib.md, "Narrow fans, session 10").

:func:`pick_start` acts only when more than :data:`NARROW_FAN_SHARE` of the coarse frames' selected points lie, in
the 3D sonar's own azimuth, beyond the fan's half aperture (:func:`beside_fan_share`; 0 on the default fan). It
adds the basins of the coarse score without the brightness term, descends the joint weighted loss (the bridge's,
repeated while it still improves: bounded Powell stops early in the narrow fan's valleys) from each basin, and
returns the end of the descent that scores lowest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.coarse import CoarseResult, cheap_score, coarse_search
from fls3d.calib.context import FrameContext
from fls3d.calib.optimize import refine_jointly
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.weights import estimate_weights
from fls3d.data import spread_positions
from fls3d.geometry import FanGeometry

__all__ = ["NARROW_FAN_SHARE", "beside_fan_count", "beside_fan_share", "pick_start"]

NARROW_FAN_SHARE = 0.05
"""Share of the selected points beyond the fan's half aperture (:func:`beside_fan_share`) above which
:func:`pick_start` acts."""

_DESCENTS = 4
_DISTINCT_STEPS = 1.0


def beside_fan_count(x: NDArray[np.floating], y: NDArray[np.floating], fan: FanGeometry) -> tuple[int, int]:
    """Of the points ``(x, y)`` (``(N,)`` each, metres, the 3D sonar's FRD frame) within the fan's display range,
    how many have an azimuth ``atan2(y, x)`` beyond the FLS's half aperture, and how many there are.

    It reads the sensors' geometry, not a theta: the 3D-15 sees +-45 deg, so through the default fan's +-65 deg
    the count is 0 for every mounting the search bounds allow up to psi 20 deg; through a 70 deg fan about a
    fifth of the points lie beyond it. Non-finite points are not counted.
    """
    finite = np.isfinite(x) & np.isfinite(y)
    reach = finite & (np.hypot(x, y) < fan.range_max)
    azimuth = np.abs(np.arctan2(y[reach], x[reach]))
    return int(np.count_nonzero(azimuth > fan.half_fov)), int(np.count_nonzero(reach))


def beside_fan_share(contexts: Sequence[FrameContext]) -> float:
    """Share of the ``contexts``' selected points, within the fan's range, whose azimuth in the 3D sonar's own
    frame lies beyond the FLS's half aperture (:func:`beside_fan_count`; 0 to 1, 0 without points)."""
    beside = total = 0
    for context in contexts:
        counted = beside_fan_count(context.x, context.y, context.fan)
        beside, total = beside + counted[0], total + counted[1]
    return beside / total if total else 0.0


def pick_start(
    coarse_contexts: Sequence[FrameContext],
    contexts: Sequence[FrameContext],
    coarse: CoarseResult,
    *,
    start: NDArray[np.float64],
    settings: CalibrationSettings,
) -> CoarseResult:
    """``coarse`` unchanged on a fan that holds the cloud; on a narrow fan, the basin the fine objective prefers.

    Args:
        coarse_contexts: the coarse stage's frames, built with their coarse maps.
        contexts: every probed frame (the weights' and the bridge's frames are spread over them).
        coarse: the coarse stage's result on ``coarse_contexts`` from ``start``.
        start: ``(4,)`` the run's start theta.
        settings: the run's settings.

    Returns:
        ``coarse`` itself when at most :data:`NARROW_FAN_SHARE` of the coarse frames' points lie beyond the fan's
        aperture or it found no second basin; else a copy whose ``theta`` is the end of the best descent, whose
        ``score`` is the cheap score there, and whose ``candidates`` are that theta then every basin tried, with
        their cheap scores.
    """
    if not coarse_contexts or beside_fan_share(coarse_contexts) <= NARROW_FAN_SHARE:
        return coarse
    dark = coarse_search(
        coarse_contexts, start, dataclasses.replace(settings.coarse, brightness_weight=0.0), settings.optimizer
    )
    steps = np.array(
        [settings.coarse.dy_step_m, settings.coarse.psi_step, settings.coarse.s_r_step, settings.coarse.s_alpha_step]
    )
    basins: list[NDArray[np.float64]] = []
    for candidate in [coarse.theta, *coarse.candidates, *dark.candidates]:
        if all(np.max(np.abs(candidate - other) / steps) >= _DISTINCT_STEPS for other in basins):
            basins.append(np.asarray(candidate, dtype=np.float64))
    if len(basins) < 2:
        return coarse
    weights = estimate_weights(
        [contexts[i] for i in spread_positions(len(contexts), settings.weights.n_frames)],
        coarse.theta,
        settings.weights,
    )
    judged = [contexts[i] for i in spread_positions(len(contexts), max(1, settings.bridge.n_frames))]
    best_theta, best_loss = coarse.theta, np.inf
    for basin in basins:
        theta, loss = basin, np.inf
        for _ in range(_DESCENTS):
            descent = refine_jointly(judged, theta, weights, settings.bridge, settings.optimizer)
            if not descent.loss < loss - 1e-9:
                break
            theta, loss = descent.theta, descent.loss
        if loss < best_loss:
            best_theta, best_loss = theta, loss
    # the result keeps CoarseResult's contract: its score is the cheap score (the run's coarse settings) of its
    # theta, which is the first candidate, so calibration.json's coarse score and the setup checks' bases
    # belong to the theta the run starts from
    tried = np.array([best_theta, *basins], dtype=np.float64).reshape(-1, 4)
    scores = cheap_score(
        coarse_contexts,
        tried,
        n_points=settings.coarse.n_points,
        truncation_m=settings.coarse.truncation_m,
        brightness_weight=settings.coarse.brightness_weight,
        edge_weight=settings.coarse.edge_weight,
        edge_points=settings.coarse.edge_points,
    )
    return dataclasses.replace(
        coarse,
        theta=np.asarray(best_theta, dtype=np.float64),
        score=float(scores[0]),
        candidates=tried,
        candidate_scores=np.asarray(scores, dtype=np.float64),
        n_grid=coarse.n_grid + dark.n_grid + len(tried),
    )
