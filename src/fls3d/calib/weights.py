"""Loss weights from perturbations and Spearman correlation (paper III.D), with robust normalisation.

Around a reference ``theta_0`` the parameters are perturbed, ``theta_j = theta_0 + u_j`` with
``u_j ~ U(-S0, S0)`` per component of the decorrelated search coordinates of
:meth:`~fls3d.calib.context.FrameContext.search_basis` (``S0`` in pixel units, so one draw moves the targets by a
few pixels along every direction); ``D_j = ||u_j / S0||`` is the normalised distance. Each loss ``m`` is
correlated with ``D`` by
Spearman's rho over all perturbations of all frames (losses as differences ``L_m(theta_j) - L_m(theta_0)`` of
the same frame, so frames of different difficulty do not mask the trend), and
``w_m = max(0, rho_m) / sum max(0, rho)``. A loss that does not grow away from ``theta_0`` gets no weight.

The losses have different units (metres, nats, fractions), so each is divided by its robust spread under the
same perturbations, the median of ``|L_m(theta_j) - L_m(theta_0)|``: after that a typical perturbation changes
each loss by about 1 and none dominates by its units alone. Deterministic for a given seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import spearmanr

from fls3d.calib.context import FrameContext
from fls3d.calib.errors import CalibrationError
from fls3d.calib.losses import loss_vector
from fls3d.calib.registry import PAPER_LOSSES, loss_names
from fls3d.calib.settings import N_PARAMETERS, WeightSettings

__all__ = ["LossWeights", "estimate_weights"]

_TINY_SPREAD = 1e-9


@dataclass(frozen=True)
class LossWeights:
    """Weights and normalising scales of the losses, keyed by name (registry order when estimated).

    Attributes:
        names: the losses' names; every array below is in this order.
        weights: ``(M,)`` non-negative, summing to 1.
        scales: ``(M,)`` positive robust spreads the losses are divided by.
        rho: ``(M,)`` Spearman correlations with the perturbation distance (NaN where a loss never changed).
        n_samples: perturbations the estimate rests on.
        fallback: True when no loss correlated positively and equal weights were used.
    """

    names: tuple[str, ...]
    weights: NDArray[np.float64]
    scales: NDArray[np.float64]
    rho: NDArray[np.float64]
    n_samples: int
    fallback: bool = False

    def __post_init__(self) -> None:
        size = len(self.names)
        for field_name in ("weights", "scales", "rho"):
            array = np.asarray(getattr(self, field_name), dtype=np.float64).reshape(-1)
            if array.shape != (size,):
                raise CalibrationError(
                    f"loss weights: {field_name} has {array.size} values for {size} losses ({', '.join(self.names)})"
                )
            object.__setattr__(self, field_name, array)

    @classmethod
    def equal(cls, names: Sequence[str] | None = None) -> LossWeights:
        """Equal weights, unit scales over ``names`` (default: every registered loss)."""
        chosen = tuple(loss_names() if names is None else names)
        size = len(chosen)
        return cls(chosen, np.full(size, 1.0 / size), np.ones(size), np.full(size, np.nan), n_samples=0)

    def weight_of(self) -> dict[str, float]:
        """``{loss name: weight}``."""
        return {name: float(w) for name, w in zip(self.names, self.weights, strict=True)}

    def aligned(self, names: Sequence[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(weights, scales)`` reordered to ``names`` (weight 0 and scale 1 for a loss these weights lack)."""
        index = {name: i for i, name in enumerate(self.names)}
        weights = np.array([self.weights[index[name]] if name in index else 0.0 for name in names])
        scales = np.array([self.scales[index[name]] if name in index else 1.0 for name in names])
        return weights, scales

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible ``{loss: {weight, scale, rho}}`` plus the sample count."""
        table: dict[str, Any] = {
            name: {
                "weight": float(w),
                "scale": float(s),
                "rho": None if not np.isfinite(r) else float(r),
            }
            for name, w, s, r in zip(self.names, self.weights, self.scales, self.rho, strict=True)
        }
        table["n_samples"] = self.n_samples
        table["fallback"] = self.fallback
        return table

    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> LossWeights:
        """Inverse of :meth:`to_dict` (the losses are the table's entries that are tables)."""
        try:
            names = tuple(str(name) for name, entry in table.items() if isinstance(entry, dict))
            weights = np.array([float(table[name]["weight"]) for name in names])
            scales = np.array([float(table[name]["scale"]) for name in names])
            rho = np.array([np.nan if table[name]["rho"] is None else float(table[name]["rho"]) for name in names])
            return cls(names, weights, scales, rho, int(table["n_samples"]), bool(table.get("fallback", False)))
        except (KeyError, TypeError, ValueError) as error:
            raise CalibrationError(f"malformed loss weights table ({error})") from error


def estimate_weights(
    contexts: Sequence[FrameContext], theta0: NDArray[np.float64], settings: WeightSettings
) -> LossWeights:
    """Estimate the loss weights around ``theta0`` on ``contexts`` (see the module docstring).

    Args:
        contexts: frame contexts (a few frames suffice).
        theta0: ``(4,)`` reference theta ``[d_y m, psi rad, s_r, s_alpha]``, ideally near the optimum.
        settings: perturbation count, ``S0`` in pixel units, seed, or fixed weights.

    Returns:
        The weights over every registered loss; with ``settings.fixed`` those weights (normalised, 0 for the
        losses it does not name) with the measured scales.
    """
    if not contexts:
        raise CalibrationError("estimating loss weights needs at least one frame with targets")
    names = loss_names()
    n_losses = len(names)
    rng = np.random.default_rng(settings.seed)
    distances: list[float] = []
    changes: list[NDArray[np.float64]] = []
    for context in contexts:
        basis = context.search_basis()
        reference = loss_vector(context, theta0)
        for _ in range(settings.n_perturbations):
            draw = rng.uniform(-1.0, 1.0, size=N_PARAMETERS)
            theta = theta0 + basis @ (draw * settings.step_px)
            theta[2:] = np.maximum(theta[2:], 1e-3)
            distances.append(float(np.sqrt(np.sum(draw**2))))
            changes.append(loss_vector(context, theta) - reference)
    distance = np.asarray(distances)
    delta = np.asarray(changes).reshape(-1, n_losses)
    spread = np.median(np.abs(delta), axis=0)
    scales = np.where(spread > _TINY_SPREAD, spread, 1.0)
    rho = np.full(n_losses, np.nan)
    for m in range(n_losses):
        if np.ptp(delta[:, m]) > _TINY_SPREAD:
            rho[m] = float(spearmanr(distance, delta[:, m]).statistic)
    if settings.fixed is not None:
        fixed = np.array([settings.fixed.get(name, 0.0) for name in names], dtype=np.float64)
        return LossWeights(names, fixed / fixed.sum(), scales, rho, int(distance.size))
    # The paper's Spearman weighting covers its four losses; later registry entries (e.g. the experimental
    # leading-edge loss) are measured and reported but weigh in only when named in fixed weights.
    paper = np.array([name in PAPER_LOSSES for name in names])
    positive = np.where(np.isfinite(rho) & paper, np.maximum(rho, 0.0), 0.0)
    if positive.sum() <= 0:
        return LossWeights(names, paper / paper.sum(), scales, rho, int(distance.size), fallback=True)
    return LossWeights(names, positive / positive.sum(), scales, rho, int(distance.size))
