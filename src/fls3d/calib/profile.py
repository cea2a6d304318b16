"""1-D loss profiles through a theta, one parameter at a time (is the optimum where it should be?)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.calib.context import FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.losses import as_theta, combined_loss, loss_vector
from fls3d.calib.registry import loss_names
from fls3d.calib.settings import N_PARAMETERS, PARAMETER_NAMES
from fls3d.calib.weights import LossWeights

__all__ = ["LossProfile", "loss_profile"]


@dataclass(frozen=True)
class LossProfile:
    """Mean losses over frames along one parameter.

    Attributes:
        parameter: the parameter's name (:data:`PARAMETER_NAMES`).
        offsets: ``(n,)`` offsets from the centre theta in the parameter's unit (m, rad, -, -).
        combined: ``(n,)`` mean weighted loss.
        losses: ``(n, M)`` mean individual losses, columns in ``names`` order.
        names: the losses' names (the registry's at the time of profiling).
    """

    parameter: str
    offsets: NDArray[np.float64]
    combined: NDArray[np.float64]
    losses: NDArray[np.float64]
    names: tuple[str, ...] = ()

    def column(self, name: str) -> NDArray[np.float64]:
        """``(n,)`` mean values of loss ``name``."""
        if name not in self.names:
            raise CalibrationError(f"the profile has no loss {name!r}; it has {', '.join(self.names)}")
        return self.losses[:, self.names.index(name)]

    @property
    def best_offset(self) -> float:
        """The offset with the lowest combined loss."""
        return float(self.offsets[int(np.argmin(self.combined))])


def loss_profile(
    contexts: Sequence[FrameContext],
    theta: ArrayLike,
    weights: LossWeights,
    *,
    parameter: str | int,
    offsets: ArrayLike,
) -> LossProfile:
    """Profile the losses through ``theta`` along one parameter, averaged over ``contexts``.

    Args:
        contexts: frame contexts.
        theta: ``(4,)`` centre ``[d_y m, psi rad, s_r, s_alpha]`` (e.g. the truth, to check that it is optimal).
        weights: weights and scales of the combined loss.
        parameter: name (``"dy"``, ``"psi"``, ``"s_r"``, ``"s_alpha"``) or index 0-3.
        offsets: ``(n,)`` offsets in the parameter's own unit (metres, radians, -, -).
    """
    centre = as_theta(theta)
    if isinstance(parameter, str):
        if parameter not in PARAMETER_NAMES:
            raise CalibrationError(f"parameter must be one of {', '.join(PARAMETER_NAMES)}, got {parameter!r}")
        column = PARAMETER_NAMES.index(parameter)
    else:
        column = int(parameter)
        if not 0 <= column < N_PARAMETERS:
            raise CalibrationError(f"parameter index must lie in 0-3, got {parameter}")
    steps = np.asarray(offsets, dtype=np.float64).reshape(-1)
    if steps.size == 0 or not np.isfinite(steps).all():
        raise CalibrationError("offsets must be a non-empty array of finite numbers")
    if not contexts:
        raise CalibrationError("a loss profile needs at least one frame context")
    names = loss_names()
    aligned_weights, aligned_scales = weights.aligned(names)
    losses = np.zeros((steps.size, len(names)))
    combined = np.zeros(steps.size)
    for context in contexts:
        penalty = context.settings.losses.penalty
        for i, step in enumerate(steps):
            probe = centre.copy()
            probe[column] += step
            values = loss_vector(context, probe)
            losses[i] += values
            combined[i] += combined_loss(values, aligned_weights, aligned_scales, penalty=penalty)
    count = len(contexts)
    return LossProfile(
        parameter=PARAMETER_NAMES[column],
        offsets=steps,
        combined=combined / count,
        losses=losses / count,
        names=names,
    )
