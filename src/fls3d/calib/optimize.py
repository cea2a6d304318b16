"""Per-frame optimisation: bounded Powell on the weighted loss, in pixel units around a start.

The search variable ``z`` maps to ``theta = start + B z`` with :meth:`FrameContext.search_basis`: one unit of
every component moves the targets by about one pixel, and the components are decorrelated (the ``d_y``/``psi``
valley becomes an axis), so Powell's tolerances and box are meaningful for all four at once. The box
(``box_px`` around the start, inside the problem bounds) keeps the bounded line
searches in the basin found by the coarse stage. Non-finite losses are mapped to a large finite penalty before
they reach scipy.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from fls3d.calib.boxed_mi import boxed_objective
from fls3d.calib.coarse import theta_bounds
from fls3d.calib.context import FrameContext
from fls3d.calib.losses import loss_inputs, weighted_loss
from fls3d.calib.registry import loss_names, loss_spec
from fls3d.calib.settings import N_PARAMETERS, OptimizerSettings, RefineSettings
from fls3d.calib.weights import LossWeights

_JITTER_SEED = 0x5EED

__all__ = [
    "FrameEstimate",
    "JointEstimate",
    "frame_objective",
    "optimize_frame",
    "quadratic_search",
    "refine_jointly",
    "weighted_loss_vector",
]


@dataclass(frozen=True)
class FrameEstimate:
    """Result of :func:`optimize_frame`.

    Attributes:
        theta: ``(4,)`` estimate ``[d_y m, psi rad, s_r, s_alpha]``.
        loss: combined loss at ``theta``.
        loss_start: combined loss at the start.
        losses: individual losses at ``theta``, in :func:`~fls3d.calib.registry.loss_names` order: the losses
            that carry weight, NaN for the others (see :func:`weighted_loss_vector`).
        n_evaluations: loss evaluations used.
        seconds: wall time of the optimisation.
        converged: scipy's success flag.
    """

    theta: NDArray[np.float64]
    loss: float
    loss_start: float
    losses: NDArray[np.float64]
    n_evaluations: int
    seconds: float
    converged: bool


def _remembered(known: dict[bytes, float], theta: NDArray[np.float64], compute: Callable[[], float]) -> float:
    """The loss of ``theta`` from ``known`` when this exact theta was scored before, else ``compute()`` (kept).

    Powell's bounded line searches come back to points they have scored (a bracket's end, the start of the next
    direction), and the box clip maps some steps onto the same theta: 1-3 of a frame's ~70 evaluations. The loss
    is a deterministic function of the bytes of ``theta``, so the remembered value is the one a new evaluation
    would give, and the search takes exactly the same path (``n_evaluations`` still counts the optimiser's calls).
    """
    key = theta.tobytes()
    value = known.get(key)
    if value is None:
        value = compute()
        known[key] = value
    return value


_Objective = Callable[[NDArray[np.float64]], float]
_OBJECTIVES: dict[int, tuple[weakref.ref[FrameContext], LossWeights, _Objective | None]] = {}


def frame_objective(context: FrameContext, theta: NDArray[np.float64], weights: LossWeights) -> float:
    """The combined loss of ``theta`` on one frame (finite: non-finite values become the penalty).

    At the default settings (mutual information alone) the value comes from
    :func:`fls3d.calib.boxed_mi.boxed_objective`, which works on the projected points' box instead of the whole
    crop and gives :func:`~fls3d.calib.losses.weighted_loss`'s value to the bit; elsewhere from that function.
    """
    return _objective_of(context, weights)(np.asarray(theta, dtype=np.float64).reshape(-1))


def _objective_of(context: FrameContext, weights: LossWeights) -> _Objective:
    """``theta -> frame_objective(context, theta, weights)``: the boxed form when it applies (kept per context)."""
    key = id(context)
    cached = _OBJECTIVES.get(key)
    if cached is not None and cached[0]() is context and cached[1] is weights:
        boxed = cached[2]
    else:
        boxed = boxed_objective(context, weights)
        _OBJECTIVES[key] = (weakref.ref(context, lambda _ref: _OBJECTIVES.pop(key, None)), weights, boxed)
    if boxed is None:
        return lambda theta: weighted_loss(context, theta, weights)
    return boxed


def weighted_loss_vector(
    context: FrameContext, theta: NDArray[np.float64], weights: LossWeights
) -> NDArray[np.float64]:
    """``(M,)`` losses of ``theta`` in :func:`~fls3d.calib.registry.loss_names` order, NaN for those of weight 0.

    Only the weighted losses are computed, from the one projection the objective uses. The whole vector
    (:func:`fls3d.calib.losses.loss_vector`) traces the cloud's contours, builds two KD-trees and the
    leading-edge loss's rising edges and draws the pulse-tail raster: about 10 ms a realistic 600 px frame, a
    sixth of the per-frame job, for values nothing downstream of the per-frame stage reads (they go to
    ``frames.jsonl`` only; docs/design.md, "Issue 8 speed, session 4").
    """
    names = loss_names()
    values = np.full(len(names), np.nan)
    weighted = {name for name, weight in zip(weights.names, weights.weights, strict=True) if weight > 0}
    if weighted:
        inputs = loss_inputs(context, theta)
        for position, name in enumerate(names):
            if name in weighted:
                values[position] = loss_spec(name).compute(inputs)
    return values


def optimize_frame(
    context: FrameContext, start: NDArray[np.float64], weights: LossWeights, settings: OptimizerSettings
) -> FrameEstimate:
    """Minimise the weighted loss of one frame with bounded Powell from ``start``.

    Args:
        context: the frame.
        start: ``(4,)`` start theta (the coarse stage's result, or the user's guess).
        weights: loss weights and scales.
        settings: box, tolerances and evaluation budget.
    """
    began = time.perf_counter()
    basis = context.search_basis()
    lower, upper = theta_bounds(settings)
    start = np.clip(np.asarray(start, dtype=np.float64), lower, upper)
    z_low = np.full(N_PARAMETERS, -settings.box_px)
    z_high = np.full(N_PARAMETERS, settings.box_px)
    penalty = context.settings.losses.penalty
    evaluations = 0
    known: dict[bytes, float] = {}

    loss_of = _objective_of(context, weights)

    def objective(z: NDArray[np.float64]) -> float:
        nonlocal evaluations
        evaluations += 1
        if not np.isfinite(z).all():
            return penalty
        # np.clip's own arithmetic (maximum, then minimum) without its Python-level dispatch, ~10 us a call
        theta = np.minimum(np.maximum(start + basis @ np.minimum(np.maximum(z, z_low), z_high), lower), upper)
        return _remembered(known, theta, lambda: loss_of(theta))

    loss_start = objective(np.zeros(4))
    z_first, loss_first = np.zeros(4), loss_start
    if settings.start_jitter_px > 0:
        # seeded by the frame alone, so a frame's result does not depend on which other frames ran or in what order
        jitter = np.random.default_rng([_JITTER_SEED, max(0, context.index)]).uniform(-1.0, 1.0, N_PARAMETERS)
        z_first = settings.start_jitter_px * jitter
        loss_first = objective(z_first)
    if settings.search == "compass":
        z, loss, converged = _compass_search(objective, z_first, loss_first, settings, evaluations_used=evaluations)
    elif settings.search == "quadratic":
        z, loss = quadratic_search(
            objective,
            z_first,
            loss_first,
            step_px=settings.quadratic_step_px,
            rounds=settings.quadratic_rounds,
            box_px=settings.box_px,
        )
        converged = True  # a fixed number of rounds: it has no convergence test to fail
    else:
        result = minimize(
            objective,
            z_first,
            method="Powell",
            bounds=list(zip(z_low, z_high, strict=True)),
            options={
                "xtol": settings.xtol_px,
                "ftol": settings.ftol,
                "maxfev": settings.max_evals,
                "direc": np.eye(4),
            },
        )
        z = np.clip(np.asarray(result.x, dtype=np.float64), z_low, z_high)
        loss = float(result.fun)
        converged = bool(result.success)
    if loss_first <= loss:
        z, loss = z_first, loss_first
    theta = np.clip(start + basis @ z, lower, upper)
    return FrameEstimate(
        theta=theta,
        loss=loss,
        loss_start=loss_start,
        losses=weighted_loss_vector(context, theta, weights),
        n_evaluations=evaluations,
        seconds=time.perf_counter() - began,
        converged=converged,
    )


# The design of one quadratic round in units of its half-width: the centre, the 8 axial points, the 2^(4-1)
# fractional factorial (x4 = x1 x2 x3) and 3 pair points, 20 points for the 15 coefficients of a full quadratic
# in 4 variables. The factorial alone aliases the two-factor interactions in pairs (x1 x2 with x3 x4, x1 x3 with
# x2 x4, x1 x4 with x2 x3: rank 12 with the axial points); one point on each pair's first member separates them.
_FACTORIAL = np.array(
    [[a, b, c, a * b * c] for a in (-1.0, 1.0) for b in (-1.0, 1.0) for c in (-1.0, 1.0)], dtype=np.float64
)
_SEPARATE = np.array([[1.0, 1.0, 0.0, 0.0], [1.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 1.0]])
_DESIGN = np.vstack([np.zeros((1, 4)), np.eye(4), -np.eye(4), _FACTORIAL, _SEPARATE])
_PAIRS = [(i, j) for i in range(4) for j in range(i, 4)]


def _quadratic_features(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(n, 15)`` regressors of a full quadratic in 4 variables: 1, z_i, z_i z_j (i <= j)."""
    return np.hstack(
        [np.ones((points.shape[0], 1)), points, np.stack([points[:, i] * points[:, j] for i, j in _PAIRS], axis=1)]
    )


def _model_minimum(points: NDArray[np.float64], values: NDArray[np.float64], reach: float) -> NDArray[np.float64]:
    """The minimum of the least-squares quadratic through ``values`` at ``points`` (offsets from the centre, in
    half-widths) within the ball of radius ``reach``: the trust-region step.

    The per-frame loss is a valley (``d_y`` against ``psi`` and the scales), so over a few pixels the model is
    often flat or slightly concave along one or two directions and has no minimum of its own; the step is then
    the model's lowest point on the ball (``(H + mu I) s = -g`` with the ``mu >= 0`` that puts ``s`` on it,
    found by bisection on the eigen-decomposition of ``H``).
    """
    coefficients, *_ = np.linalg.lstsq(_quadratic_features(points), values, rcond=None)
    gradient = np.asarray(coefficients[1:5], dtype=np.float64)
    hessian = np.zeros((4, 4))
    for (i, j), value in zip(_PAIRS, coefficients[5:], strict=True):
        if i == j:
            hessian[i, i] = 2.0 * value
        else:
            hessian[i, j] = hessian[j, i] = value
    if not (np.isfinite(hessian).all() and np.isfinite(gradient).all()):
        return np.zeros(4)
    eigenvalues, vectors = np.linalg.eigh(hessian)
    along = vectors.T @ gradient

    def step(mu: float) -> NDArray[np.float64]:
        result: NDArray[np.float64] = -(vectors @ (along / (eigenvalues + mu)))
        return result

    smallest = float(eigenvalues[0])
    if smallest > 0:
        newton = step(0.0)
        if float(np.linalg.norm(newton)) <= reach:
            return newton
    norm = float(np.linalg.norm(gradient))
    low = max(0.0, -smallest) + 1e-12 * max(1.0, abs(smallest))
    if (
        norm == 0.0
    ):  # a saddle or a flat model at the centre: its lowest point on the ball lies along the least curvature
        return reach * vectors[:, 0] if smallest < 0 else np.zeros(4)
    high = max(0.0, -smallest) + norm / reach
    for _ in range(60):  # |s(mu)| falls monotonically with mu on (low, inf)
        middle = 0.5 * (low + high)
        if float(np.linalg.norm(step(middle))) > reach:
            low = middle
        else:
            high = middle
    return step(high)


def quadratic_search(
    objective: Callable[[NDArray[np.float64]], float],
    z: NDArray[np.float64],
    loss: float,
    *,
    step_px: float,
    rounds: int,
    box_px: float,
) -> tuple[NDArray[np.float64], float]:
    """Minimise ``objective`` over the 4 search coordinates (pixel units) with rounds of local quadratic models.

    Each round scores the 20 points of ``_DESIGN`` at half-width ``h`` around the centre (the centre's own loss
    is known), fits a full quadratic by least squares, and scores the model's minimum within ``2 h`` of the
    centre (:func:`_model_minimum`); the next centre is that minimum, or the round's best point where that scores
    better. ``h`` starts at ``step_px`` and halves each round. Points
    are clipped to ``|z_i| <= box_px``. The model averages the loss over ``+-h``, so the search is not stopped by
    ripples finer than ``h`` (the loss is rugged at the 0.1-px scale); it costs ``20 rounds`` evaluations.

    Args:
        objective: loss of a ``(4,)`` search coordinate.
        z: ``(4,)`` start, of loss ``loss``.
        loss: the objective's value at ``z`` (already known to the caller: not evaluated again).
        step_px: first half-width, pixel units.
        rounds: rounds (each halves the half-width).
        box_px: the box the points are clipped to.

    Returns:
        The last centre and its loss.
    """
    centre = np.clip(np.asarray(z, dtype=np.float64), -box_px, box_px)
    centre_loss = float(loss)
    half = float(step_px)
    for _ in range(rounds):
        points = np.clip(centre + half * _DESIGN, -box_px, box_px)
        values = np.empty(points.shape[0])
        values[0] = centre_loss
        for k in range(1, points.shape[0]):
            values[k] = objective(points[k])
        offset = _model_minimum((points - centre) / half, values, reach=2.0)
        model = np.clip(centre + half * offset, -box_px, box_px)
        model_loss = float(objective(model))
        best = int(np.argmin(values))
        # the model's minimum where it scores at least as well as every point of the round, else the best point:
        # on the valley's flat directions the model's step is noise, and a step that scores worse than a point
        # already in hand would throw that point away (trusting the model alone: 2.6 px from the truth on 8
        # frames at 600 px, against 1.6 px this way and Powell's 2.0)
        if values[best] < model_loss:
            centre, centre_loss = points[best], float(values[best])
        else:
            centre, centre_loss = model, model_loss
        half /= 2.0
    return centre, centre_loss


def _compass_search(
    objective: Callable[[NDArray[np.float64]], float],
    z: NDArray[np.float64],
    loss: float,
    settings: OptimizerSettings,
    *,
    evaluations_used: int,
) -> tuple[NDArray[np.float64], float, bool]:
    """Opportunistic compass search from ``z`` (of loss ``loss``) in the box ``|z_i| <= box_px``.

    Each axis in turn: a step of ``h`` forwards, and backwards if that did not improve; an improving step is
    repeated along the same axis while it keeps improving. After a sweep of the four axes without improvement
    ``h`` is halved; the search stops when ``h < xtol_px / 2`` (converged) or after ``max_evals`` evaluations in
    all (``evaluations_used`` were spent before). Steps that would leave the box are not tried. Returns the
    best ``z``, its loss and whether the step size converged.
    """
    z = z.copy()
    step = settings.compass_step_px
    budget = settings.max_evals - evaluations_used
    limit = settings.box_px

    def attempt(candidate: NDArray[np.float64]) -> float | None:
        nonlocal budget
        if budget <= 0 or np.any(np.abs(candidate) > limit):
            return None
        budget -= 1
        return objective(candidate)

    while step >= settings.xtol_px / 2:
        improved = False
        for axis in range(z.size):
            for sign in (1.0, -1.0):
                moved = False
                while True:
                    candidate = z.copy()
                    candidate[axis] += sign * step
                    value = attempt(candidate)
                    if value is None or not value < loss:
                        break
                    z, loss, moved = candidate, value, True
                if moved:
                    improved = True
                    break
            if budget <= 0:
                return z, loss, False
        if not improved:
            step /= 2
    return z, loss, True


@dataclass(frozen=True)
class JointEstimate:
    """Result of :func:`refine_jointly`.

    Attributes:
        theta: ``(4,)`` refined theta ``[d_y m, psi rad, s_r, s_alpha]``.
        loss: mean combined loss of the frames at ``theta``.
        loss_start: the same at the start.
        n_frames: frames in the joint loss.
        n_evaluations: evaluations of the joint loss.
    """

    theta: NDArray[np.float64]
    loss: float
    loss_start: float
    n_frames: int
    n_evaluations: int


def refine_jointly(
    contexts: Sequence[FrameContext],
    start: NDArray[np.float64],
    weights: LossWeights,
    settings: RefineSettings,
    bounds: OptimizerSettings,
) -> JointEstimate:
    """Minimise the mean weighted loss of ``contexts`` with bounded Powell from ``start``.

    The search runs in the median of the frames' pixel-unit search bases (see :func:`optimize_frame`), inside
    ``settings.box_px`` of the start and the problem bounds; the start is kept if nothing scores better.

    Args:
        contexts: the frames of the joint loss (at least one).
        start: ``(4,)`` start theta (the median of the per-frame estimates).
        weights: loss weights and scales.
        settings: box, tolerance and evaluation budget.
        bounds: the problem bounds (``OptimizerSettings``).
    """
    start = np.asarray(start, dtype=np.float64)
    if not contexts:
        return JointEstimate(theta=start, loss=float("nan"), loss_start=float("nan"), n_frames=0, n_evaluations=0)
    basis = np.median(np.array([context.search_basis() for context in contexts]), axis=0)
    lower, upper = theta_bounds(bounds)
    box = np.full(N_PARAMETERS, settings.box_px)
    evaluations = 0
    known: dict[bytes, float] = {}

    losses_of = [_objective_of(context, weights) for context in contexts]
    low_box = -box

    def objective(z: NDArray[np.float64]) -> float:
        nonlocal evaluations
        evaluations += 1
        theta = np.minimum(np.maximum(start + basis @ np.minimum(np.maximum(z, low_box), box), lower), upper)
        return _remembered(known, theta, lambda: float(np.mean([loss_of(theta) for loss_of in losses_of])))

    loss_start = objective(np.zeros(4))
    result = minimize(
        objective,
        np.zeros(4),
        method="Powell",
        bounds=list(zip(-box, box, strict=True)),
        options={"xtol": settings.xtol_px, "ftol": 1e-6, "maxfev": settings.max_evals, "direc": np.eye(4)},
    )
    z = np.clip(np.asarray(result.x, dtype=np.float64), -box, box)
    loss = float(result.fun)
    if not loss < loss_start:
        z, loss = np.zeros(4), loss_start
    theta = np.clip(start + basis @ z, lower, upper)
    return JointEstimate(
        theta=theta, loss=loss, loss_start=loss_start, n_frames=len(contexts), n_evaluations=evaluations
    )
