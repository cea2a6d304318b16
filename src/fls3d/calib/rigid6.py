"""Calibration with the full model (``fls3d calibrate --model rigid6``): refine what the data can see.

Stages, after the 4-parameter calibration (:func:`~fls3d.calib.calibrate_dataset`):

1. the start: :func:`~fls3d.geometry.rigid6_from_theta` of the 4-parameter theta and the measured mount
   (``--mount``; without one its ``x``, ``z``, ``roll`` and ``pitch`` are 0);
2. observability (:func:`observability`): the pixel Jacobian ``J`` of the selected cloud points the model images,
   over the frames used, gives the Fisher information ``F = J^T J / (n r^2)`` of the eight parameters for a
   pixel resolution ``r`` (``resolution_px``) of the image alignment. ``sigma_i = sqrt((F^-1)_ii)`` is the change
   of parameter ``i`` that the other parameters cannot absorb to better than ``r`` pixels RMS. A parameter
   whose ``sigma`` exceeds its ``visible`` threshold is not seen by the data: the worst is dropped and the rest
   recomputed until every free parameter is seen. Unseen parameters are held at the start (the measured mount,
   or 0) and reported as held, never estimated;
3. refinement: the mean weighted loss of the frames (the registered losses on the full-model projection of the
   points the start images, a fixed set) minimised over the seen parameters in the whitened coordinates of ``F``
   (a unit moves the points one pixel RMS along decorrelated directions), within ``box_px`` of the start, by
   three-point parabolic line searches along those axes (``Rigid6Settings.search``; scipy's bounded Powell up to
   session 10); the start is kept if nothing scores better. The observability is reported at the result.

Where the 4-parameter result does not pass its checks (an FLS pitched 10-14 deg against the 3D sonar images only
part of the cloud, and the paper's model then prefers a wrong basin), :func:`aperture_search` finds where the
vertical aperture points (pitch and height, from the range profile of what it images) and :func:`recover_start`
a start from a grid scored on the points each candidate's aperture images, with a per-frame check against the best
rival; the stage refines from it only when that check passes (docs/design/fullmodel.md, session 7). The full model's
own verdict (:func:`rigid6_verdict`) keeps such a recovered pose a candidate: it fails with the 4-parameter result
(session 8).

The resolution ``r`` comes from the 4-parameter run (:func:`alignment_resolution_px`: its per-frame spread over
the square root of the frames averaged). Measured limits (docs/design/fullmodel.md): in the realistic world the
loss's own optimum lies 0.3-0.9 px from the truth and the unseen height and pitch held at 0 cost up to 1.6 px, so
the stage is as good as its start and the image loss allow.

Everything here is pure: contexts and arrays in, a :class:`Rigid6Result` out.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from fls3d.calib.boxed_mi import boxed_pixel_loss
from fls3d.calib.context import FrameContext, FrameSkippedError, build_frame_context
from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossInputs
from fls3d.calib.registry import loss_spec
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.weights import LossWeights
from fls3d.data import Cloud, Dataset, Frame, LazyStream
from fls3d.features import WHOLE_TARGET_PERCENTILE, MaskSettings, bright_mask, rasterize_points, splat_weighted
from fls3d.geometry import (
    RIGID6_NAMES,
    Calibration,
    FanGeometry,
    MountPose,
    Rigid6,
    inside_fan,
    project_rigid6,
    rigid6_from_theta,
)

__all__ = [
    "HELD_AT_ZERO_UNCERTAINTY",
    "SEARCHES",
    "VISIBLE_DEFAULT",
    "ApertureSearch",
    "Observability",
    "Recovery",
    "Rigid6Frame",
    "Rigid6Result",
    "Rigid6Settings",
    "Rigid6Verdict",
    "alignment_resolution_px",
    "aperture_search",
    "gate_dataset",
    "held_sensitivity",
    "matched_start",
    "observability",
    "recover_start",
    "refine_rigid6",
    "rigid6_frames",
    "rigid6_loss",
    "rigid6_start",
    "rigid6_verdict",
]

VISIBLE_DEFAULT = (0.05, 0.05, 0.05, math.radians(1.0), math.radians(1.0), math.radians(2.0), 0.02, 0.02)
"""Per-parameter ``sigma`` above which the data is said not to see a parameter (m, m, m, rad, rad, rad, -, -):
a number known no better than 5 cm, 2 degrees or 2 % of scale is better taken from a tape measure; roll and pitch
1 degree (estimated at a 1.5-3 degree sigma, roll ended up to 2.8 degrees off while a held roll costs the object
points a fraction of a pixel)."""


HELD_AT_ZERO_UNCERTAINTY = (
    0.1 / math.sqrt(3),
    0.3 / math.sqrt(3),
    0.3 / math.sqrt(3),
    math.radians(5.0) / math.sqrt(3),
    math.radians(15.0) / math.sqrt(3),
    math.radians(5.0) / math.sqrt(3),
    0.05 / math.sqrt(3),
    0.05 / math.sqrt(3),
)
"""One-sigma uncertainty of a parameter held at 0 without a measured mount (m, m, m, rad, rad, rad, -, -): the
standard deviation of a uniform spread over the mounts the issue names (forward 0.1 m, lateral and height 0.3 m,
roll 5 deg, pitch 15 deg, yaw 5 deg, scales 5 %)."""


SEARCHES = ("parabolic", "powell")
"""The minimisers of :class:`Rigid6Settings` ``search``."""


@dataclass(frozen=True)
class Rigid6Settings:
    """The full-model stage.

    Attributes:
        n_frames: frames of the joint loss, spread evenly over the recording.
        resolution_px: pixel RMS the image alignment resolves (the ``r`` of the Fisher information).
        visible: ``(8,)`` thresholds on ``sigma`` (:data:`VISIBLE_DEFAULT`), in :data:`RIGID6_NAMES` order.
        box_px: half-width of the search box in whitened pixel units.
        xtol_px: ``"parabolic"`` stops when a sweep at ``min_step_px`` moves less than this; Powell's ``xtol``.
        ftol: Powell's relative tolerance on the joint loss (unused by ``"parabolic"``).
        max_evals: cap on evaluations of the joint loss: 150 (a safety net for ``"parabolic"``, which stopped by
            itself after 37-79 in the realistic cases). Powell at its ``xtol`` needs 84-270 evaluations
            and the realistic world's loss is flat to ~0.5-1.3 px about its optimum, so the cap decides where it
            stops. Session 9 tried 80 (the stage then adds ~19.5 ms wall a frame of a 12-frame recording after a
            4-parameter run); on the 10 passing cases of ``benchmarks/accuracy_rigid6.py`` it left the object
            points 1.99 px off held at 0 and 1.30 px with a tape mount, against 1.77 and 1.12 px at 150 (worse on
            7 of 10), so the cap stays 150 (docs/design/fullmodel.md, session 9).
        aperture_factor: points within this multiple of ``vfov / 2`` of the FLS plane count as imaged.
        fixed_points: score only the points the start images, whatever the candidate model (else every
            evaluation gates the points by the aperture).
        beam_weighted: draw each scored point into the loss's raster with the vertical beam pattern's weight
            ``exp(-ln 2 (2 e / vfov)^2)`` at its elevation ``e`` under the start (fixed per point, as the points
            are), so that points near the aperture's edge count as weakly as their echo; False: every point
            weighs 1, as in the 4-parameter loss (which cannot know the elevation). Off by default: measured
            (session 6, 4 cases started at the truth) the loss's own optimum moved 0.62 -> 0.45, 1.00 -> 0.78,
            0.00 -> 0.60 and 4.4 -> 7.2 px from the truth: no better on balance (docs/design/fullmodel.md).
        search: the minimiser of the joint loss in the whitened coordinates. ``"parabolic"`` (default,
            :func:`_parabolic_search`): three evaluations a direction, the probe step halved from ``step_px`` to
            ``min_step_px``, never accepting a worse point; 37-79 evaluations on the realistic cases where
            ``"powell"`` (scipy's bounded Powell, the stage's minimiser up to session 9: each line search a
            bounded Brent over the whole box, whose result can be worse than the point it started from) needs
            90-150 and stops at the cap in most. Measured on the 8 passing cases of ``accuracy_rigid6.py``'s 0-9
            (12 frames): the object points 1.66 px from the truth held at 0 and 0.91 px with a tape mount,
            against Powell's 1.69 and 1.11 px; flags and verdicts the same (docs/design/fullmodel.md, session 10).
        step_px, min_step_px: the first and the last probe step of ``"parabolic"`` (whitened pixel units).
        point_stride: score every ``point_stride``-th of each frame's selected points (1: all), so that more
            frames cost what fewer cost with every point.
        objective: the one registered loss the stage minimises (e.g. ``"mi_psf"``: the cloud drawn with the
            pulse's range tail of ``LossSettings.psf_tail_*``), or None: the 4-parameter run's weights.
        surface_samples: after the search, evaluate this many points drawn (seeded) in a ball of
            ``surface_radius_px`` about its result, fit a quadratic to the loss there by least squares and move
            to the quadratic's minimum (within the ball) when it is a minimum and scores no worse than the
            start (0: off; needs more samples than the quadratic's ``1 + n + n (n + 1) / 2`` coefficients).
            Measured (session 11, 11 passing cases of ``accuracy_rigid6.py``, 12 frames): 32 samples in 1.5 px
            left the object points 0.757 px from the truth with a tape mount against 0.921 px, 1.648 against 1.683
            px held at 0, for 1.4-1.5x the stage's CPU (~23 ms a frame of a 12-frame recording, over issue 13's 20
            ms): off by default (docs/design/fullmodel.md, session 11).
        surface_radius_px: the ball's radius, whitened pixel units.
    """

    n_frames: int = 6
    resolution_px: float = 0.5
    visible: tuple[float, ...] = VISIBLE_DEFAULT
    box_px: float = 12.0
    xtol_px: float = 0.2
    ftol: float = 1e-7
    max_evals: int = 150
    aperture_factor: float = 1.5
    fixed_points: bool = True
    beam_weighted: bool = False
    search: str = "parabolic"
    step_px: float = 2.0
    min_step_px: float = 0.5
    point_stride: int = 1
    objective: str | None = None
    surface_samples: int = 0
    surface_radius_px: float = 3.0

    def __post_init__(self) -> None:
        if self.search not in SEARCHES:
            raise CalibrationError(f"rigid6 search must be one of {', '.join(SEARCHES)}, got {self.search!r}")
        if self.n_frames < 1:
            raise CalibrationError(f"rigid6 n_frames must be >= 1, got {self.n_frames}")
        if len(self.visible) != 8 or not all(math.isfinite(v) and v > 0 for v in self.visible):
            raise CalibrationError(f"rigid6 visible needs 8 positive thresholds, got {self.visible}")
        if self.surface_samples < 0:
            raise CalibrationError(f"rigid6 surface_samples must be >= 0, got {self.surface_samples}")
        for name in (
            "resolution_px",
            "box_px",
            "xtol_px",
            "aperture_factor",
            "step_px",
            "min_step_px",
            "surface_radius_px",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise CalibrationError(f"rigid6 {name} must be a positive number, got {value!r}")
        if self.objective is not None:
            loss_spec(self.objective)  # a CalibrationError naming the known losses
        if self.point_stride < 1:
            raise CalibrationError(f"rigid6 point_stride must be >= 1, got {self.point_stride}")
        if self.max_evals < 10:
            raise CalibrationError(f"rigid6 max_evals must be at least 10, got {self.max_evals}")
        if self.min_step_px > self.step_px:
            # the probe step only halves down to the minimum: a minimum above the first step would grow it
            raise CalibrationError(
                f"rigid6 min_step_px ({self.min_step_px!r}) must not exceed step_px ({self.step_px!r})"
            )


@dataclass(frozen=True)
class Rigid6Frame:
    """A frame's context and the 3D positions of its selected points.

    Attributes:
        context: the frame's :class:`~fls3d.calib.FrameContext` (crop, FLS features, loss tables).
        points: ``(N, 3)`` float64 selected points in the 3D-sonar frame (FRD, metres).
        weights: ``(N,)`` raster weights of the points in ``[0, 1]`` (``Rigid6Settings.beam_weighted``), or None
            (every point weighs 1).
    """

    context: FrameContext
    points: NDArray[np.float64]
    weights: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class Observability:
    """What the data can see of the eight parameters.

    Attributes:
        sigma: ``(8,)`` change of each parameter that the free others cannot hide beyond ``resolution_px`` RMS
            (m, rad, -); for a held parameter, its value when it was dropped.
        observable: ``(8,)`` bool.
        n_points: imaged points the Jacobian was computed over.
    """

    sigma: NDArray[np.float64]
    observable: NDArray[np.bool_]
    n_points: int


@dataclass(frozen=True)
class Rigid6Result:
    """The full-model calibration.

    Attributes:
        model: the refined model (held parameters at their start values).
        start: the start (4-parameter theta plus mount).
        observability: at the result.
        held_source: where held parameters come from (``"--mount"`` or ``"0"``).
        loss_start, loss: mean weighted loss of the frames at the start and the result.
        n_frames: frames of the joint loss.
        n_evaluations: loss evaluations.
        seconds: wall time of the stage (observability and refinement, contexts excluded).
        frames: the frames' indices.
        resolution_px: the alignment resolution the observability was read at.
        held_sensitivity: ``(8, 8)`` change of each estimated parameter (row) per unit error of each held one
            (column) (:func:`held_sensitivity`; m/m, m/rad, rad/m, ...), zero rows for held parameters; None
            where not computed.
        interval: ``(8,)`` one-sigma interval of each estimated parameter with the held values' uncertainty
            included: ``sqrt(sigma_i^2 + sum_j (S_ij u_j)^2)`` for the held sensitivity ``S`` and the held
            parameters' uncertainties ``u`` (``held_uncertainty`` of :func:`refine_rigid6`); ``sigma`` alone where
            none was given, NaN for held parameters. A free parameter that follows a held one is only as well
            known as the held value: its ``sigma`` (the data's noise) hides that bias, this does not.
        search, recovery: where the 4-parameter result failed, the aperture search and the recovered start
            (:func:`aperture_search`, :func:`recover_start`) the stage ran from; None otherwise.
        verdict: the full model's own verdict (:func:`rigid6_verdict`), None where not judged.
        held_uncertainty: ``(8,)`` the one-sigma uncertainty each held value was given (m, rad; a measured
            mount's accuracy or the mount spread), the one ``interval`` includes; None where none was given.
    """

    model: Rigid6
    start: Rigid6
    observability: Observability
    held_source: str
    loss_start: float
    loss: float
    n_frames: int
    n_evaluations: int
    seconds: float
    frames: tuple[int, ...] = field(default=())
    resolution_px: float = 0.5
    held_sensitivity: NDArray[np.float64] | None = None
    interval: NDArray[np.float64] | None = None
    search: ApertureSearch | None = None
    recovery: Recovery | None = None
    verdict: Rigid6Verdict | None = None
    held_uncertainty: NDArray[np.float64] | None = None

    @property
    def held(self) -> tuple[str, ...]:
        """Names of the parameters held at the start (not seen by the data)."""
        return tuple(name for name, seen in zip(RIGID6_NAMES, self.observability.observable, strict=True) if not seen)

    def to_dict(self) -> dict[str, Any]:
        """The keys ``calibration.json`` gains: ``model``, ``pose``, ``scales``, ``observable`` and ``rigid6``."""
        observable = {name: bool(flag) for name, flag in zip(RIGID6_NAMES, self.observability.observable, strict=True)}
        sigma = {name: float(value) for name, value in zip(RIGID6_NAMES, self.observability.sigma, strict=True)}
        return {
            "model": "rigid6",
            "pose": self.model.pose.to_dict(),
            "scales": {"s_r": self.model.s_r, "s_alpha": self.model.s_alpha},
            "observable": observable,
            "rigid6": {
                "sigma": {name: (value if math.isfinite(value) else None) for name, value in sigma.items()},
                "held": [name for name, seen in observable.items() if not seen],
                "held_source": self.held_source,
                "start": {**self.start.pose.to_dict(), "s_r": self.start.s_r, "s_alpha": self.start.s_alpha},
                "loss_start": self.loss_start,
                "loss": self.loss,
                "n_frames": self.n_frames,
                "frames": list(self.frames),
                "n_evaluations": self.n_evaluations,
                "seconds": self.seconds,
                "resolution_px": self.resolution_px,
                "held_sensitivity": self._sensitivity_dict(),
                "held_uncertainty": self._held_uncertainty_dict(),
                "interval": self._interval_dict(),
                "aperture_search": self.search.to_dict() if self.search is not None else None,
                "recovery": self.recovery.to_dict() if self.recovery is not None else None,
                "verdict": self.verdict.to_dict() if self.verdict is not None else None,
            },
        }

    def _interval_dict(self) -> dict[str, float]:
        if self.interval is None:
            return {}
        seen = self.observability.observable
        return {
            RIGID6_NAMES[i]: float(self.interval[i]) for i in np.flatnonzero(seen) if math.isfinite(self.interval[i])
        }

    def _held_uncertainty_dict(self) -> dict[str, float]:
        if self.held_uncertainty is None:
            return {}
        seen = self.observability.observable
        return {RIGID6_NAMES[j]: float(self.held_uncertainty[j]) for j in np.flatnonzero(~seen)}

    def _sensitivity_dict(self) -> dict[str, dict[str, float]]:
        if self.held_sensitivity is None:
            return {}
        seen = self.observability.observable
        return {
            RIGID6_NAMES[i]: {RIGID6_NAMES[j]: float(self.held_sensitivity[i, j]) for j in np.flatnonzero(~seen)}
            for i in np.flatnonzero(seen)
        }


def rigid6_frames(
    frames: Sequence[Frame], fan: FanGeometry, settings: CalibrationSettings, *, count: int
) -> tuple[list[Rigid6Frame], list[int]]:
    """Contexts with 3D points of up to ``count`` frames with targets, spread evenly over ``frames``."""
    if not frames:
        raise CalibrationError("the full-model stage needs frames")
    order = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), 3 * count)).round().astype(int))
    chosen: list[Rigid6Frame] = []
    indices: list[int] = []
    # Every third candidate first, so the frames spread over the recording; the rest fill in skipped ones.
    for position in [*order[::3], *[p for i, p in enumerate(order) if i % 3]]:
        if len(chosen) >= count:
            break
        frame = frames[int(position)]
        try:
            context = build_frame_context(frame.ping.image, frame.cloud.points, fan, settings, index=frame.index)
        except FrameSkippedError:
            continue
        selection = context.selection
        assert selection.z is not None
        points = np.column_stack([selection.xy, selection.z])
        chosen.append(Rigid6Frame(context=context, points=points))
        indices.append(frame.index)
    if not chosen:
        raise CalibrationError("the full-model stage found no frame with targets")
    return chosen, indices


def _imaged(
    frame: Rigid6Frame, params: NDArray[np.float64], aperture: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    fan = frame.context.fan
    u, v, display_range, display_azimuth, elevation = project_rigid6(frame.points, params, fan)
    inside = inside_fan(u, v, display_range, display_azimuth, fan) & (np.abs(elevation) <= aperture)
    return u, v, inside


def rigid6_loss(frame: Rigid6Frame, params: NDArray[np.float64], weights: LossWeights, *, aperture: float) -> float:
    """The weighted loss of the full model ``params`` (:data:`RIGID6_NAMES` order) on one frame."""
    u, v, inside = _imaged(frame, params, aperture)
    return _generic_pixel_loss(frame, weights)(u, v, inside)


def _generic_pixel_loss(frame: Rigid6Frame, weights: LossWeights) -> Callable[..., float]:
    """``(u, v, inside) -> loss``: :func:`rigid6_loss` of already projected pixels (``inside`` the imaged ones)."""
    context = frame.context

    def loss(u: NDArray[np.float64], v: NDArray[np.float64], inside: NDArray[np.bool_]) -> float:
        if frame.weights is not None and context.settings.losses.subpixel:
            crop = context.crop
            raster = splat_weighted(
                u[inside] - crop.col0 - 0.5, v[inside] - crop.row0 - 0.5, frame.weights[inside], crop.shape
            )
        else:
            raster = rasterize_points(u[inside], v[inside], context.crop, subpixel=context.settings.losses.subpixel)
        inputs = LossInputs(context, u[inside], v[inside], raster)
        value = 0.0
        for name, weight, scale in zip(weights.names, weights.weights, weights.scales, strict=True):
            if weight > 0:
                value += float(weight) * loss_spec(name).compute(inputs) / float(scale)
        return value if math.isfinite(value) else context.settings.losses.penalty

    return loss


class _FramesLoss:
    """Per-frame :func:`rigid6_loss` of many models on fixed frames, the same values to the bit, faster.

    The frames' points are projected in one call per model (the projection is row by row, so each frame's pixels
    are those of its own call), and where :func:`~fls3d.calib.boxed_mi.boxed_pixel_loss` applies (the default
    objective) each frame's loss is computed on its points' box instead of its whole crop.
    """

    def __init__(self, frames: Sequence[Rigid6Frame], weights: LossWeights, aperture: float) -> None:
        if not frames:
            raise CalibrationError("the full-model stage needs frames")
        fans = {frame.context.fan for frame in frames}
        if len(fans) != 1:  # one projection call serves every frame only under one fan
            raise CalibrationError(f"the full-model stage's frames must share one FLS fan, got {len(fans)}")
        self._fan = frames[0].context.fan
        self._aperture = aperture
        self._points = np.concatenate([frame.points for frame in frames])
        self._bounds = np.cumsum([0, *[frame.points.shape[0] for frame in frames]]).tolist()
        self._boxed = [
            None if frame.weights is not None else boxed_pixel_loss(frame.context, weights) for frame in frames
        ]
        self._generic = [_generic_pixel_loss(frame, weights) for frame in frames]

    def per_frame(self, params: NDArray[np.float64]) -> list[float]:
        """``[loss of frame k under params]`` (``(8,)``, :data:`RIGID6_NAMES` order)."""
        fan = self._fan
        u, v, display_range, display_azimuth, elevation = project_rigid6(self._points, params, fan)
        inside = inside_fan(u, v, display_range, display_azimuth, fan)
        if math.isfinite(self._aperture):
            inside &= np.abs(elevation) <= self._aperture
        values = []
        for k, (boxed, generic) in enumerate(zip(self._boxed, self._generic, strict=True)):
            lo, hi = self._bounds[k], self._bounds[k + 1]
            frame_inside = inside[lo:hi]
            if boxed is not None:
                values.append(boxed(u[lo:hi][frame_inside], v[lo:hi][frame_inside]))
            else:
                values.append(generic(u[lo:hi], v[lo:hi], frame_inside))
        return values


def _beam_weights(points: NDArray[np.float64], params: NDArray[np.float64], fan: FanGeometry) -> NDArray[np.float64]:
    """``(N,)`` the vertical beam pattern ``exp(-ln 2 (2 e / vfov)^2)`` at the points' elevation under ``params``."""
    elevation = project_rigid6(points, params, fan)[4]
    weights: NDArray[np.float64] = np.exp(-math.log(2.0) * (2.0 * elevation / fan.vfov) ** 2)
    return weights


_STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5])


def _information(frames: Sequence[Rigid6Frame], params: NDArray[np.float64], aperture: float) -> tuple[Any, int]:
    """``J^T J / n`` (8 x 8, pixels^2 per squared parameter unit) over the imaged points of all frames.

    The Jacobian's rows are frame by frame (each frame's ``u`` rows, then its ``v`` rows); the frames' points are
    projected together, one call per step (the projection is row by row: the same numbers as frame by frame)."""
    imaged = [frame.points[_imaged(frame, params, aperture)[2]] for frame in frames]
    counts = [points.shape[0] for points in imaged]
    if not frames or sum(counts) == 0:
        return np.zeros((8, 8)), 0
    fan = frames[0].context.fan
    points = np.concatenate(imaged)
    bounds = np.cumsum([0, *counts]).tolist()
    spans = [(bounds[k], bounds[k + 1]) for k in range(len(imaged)) if counts[k]]
    columns = []
    for i, step in enumerate(_STEPS):
        plus, minus = params.copy(), params.copy()
        plus[i] += step
        minus[i] -= step
        u1, v1, *_ = project_rigid6(points, plus, fan)
        u0, v0, *_ = project_rigid6(points, minus, fan)
        du, dv = u1 - u0, v1 - v0
        columns.append(np.concatenate([part for lo, hi in spans for part in (du[lo:hi], dv[lo:hi])]) / (2 * step))
    jacobian = np.column_stack(columns)
    n_points = jacobian.shape[0] // 2
    return jacobian.T @ jacobian / n_points, n_points


def observability(
    frames: Sequence[Rigid6Frame],
    params: NDArray[np.float64],
    *,
    resolution_px: float = 0.5,
    visible: Sequence[float] = VISIBLE_DEFAULT,
    aperture: float,
) -> Observability:
    """Which of the eight parameters the frames' imaged points constrain (module docstring, stage 2).

    Args:
        frames: the frames with their selected 3D points.
        params: ``(8,)`` the model at which to linearise.
        resolution_px: the pixel RMS the alignment resolves.
        visible: ``(8,)`` thresholds on ``sigma`` (m, rad, -).
        aperture: half-height of the vertical aperture counted as imaged, radians.
    """
    information, n_points = _information(frames, np.asarray(params, dtype=np.float64), aperture)
    return _observability_of(information, n_points, resolution_px=resolution_px, visible=visible)


def _observability_of(
    information: NDArray[np.float64], n_points: int, *, resolution_px: float, visible: Sequence[float]
) -> Observability:
    """:func:`observability` from the information ``J^T J / n`` of :func:`_information` already computed."""
    thresholds = np.asarray(visible, dtype=np.float64)
    sigma = np.full(8, np.inf)
    free = np.ones(8, dtype=bool)
    while n_points > 0 and free.any():
        index = np.flatnonzero(free)
        sub = information[np.ix_(index, index)]
        scale = np.sqrt(np.maximum(np.diag(sub), 1e-300))
        normalised = sub / np.outer(scale, scale)
        eigenvalues, vectors = np.linalg.eigh(normalised)
        inverse_diag = (vectors**2 / np.maximum(eigenvalues, 1e-12)) @ np.ones(len(index))
        sigma[index] = resolution_px * np.sqrt(inverse_diag) / scale
        ratio = sigma[index] / thresholds[index]
        worst = int(np.argmax(ratio))
        if ratio[worst] <= 1.0:
            break
        free[index[worst]] = False
    observable = free & np.isfinite(sigma) & (n_points > 0)
    return Observability(sigma=sigma, observable=observable, n_points=n_points)


def held_sensitivity(
    frames: Sequence[Rigid6Frame], params: NDArray[np.float64], observable: NDArray[np.bool_], *, aperture: float
) -> NDArray[np.float64]:
    """How much an error in a held parameter moves the estimated ones: ``(8, 8)``, row ``i`` estimated, column
    ``j`` held, ``-(F_ff^-1 F_fh)`` of the pixel information ``F`` at ``params`` (the first-order shift of a
    pixel fit of the free parameters when a held one is off by one unit; zero elsewhere).

    The Fisher ``sigma`` says how well the data pins a free parameter *given* the held ones; this says how far
    the free ones follow a held one that is wrong (a height held at 0 that is really 23 cm moved the estimated
    forward offset by 6 cm in the realistic world, all of it inside a small ``sigma``). With a tape-measured
    mount it turns the tape's error into the estimates' error."""
    information, n_points = _information(frames, np.asarray(params, dtype=np.float64), aperture)
    return _held_sensitivity_of(information, n_points, observable)


def _held_sensitivity_of(
    information: NDArray[np.float64], n_points: int, observable: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """:func:`held_sensitivity` from the information of :func:`_information` already computed."""
    result = np.zeros((8, 8))
    free = np.flatnonzero(observable)
    held = np.flatnonzero(~np.asarray(observable, dtype=bool))
    if n_points == 0 or free.size == 0 or held.size == 0:
        return result
    sub = information[np.ix_(free, free)]
    coupling = information[np.ix_(free, held)]
    result[np.ix_(free, held)] = -np.linalg.lstsq(sub, coupling, rcond=None)[0]
    return result


def alignment_resolution_px(
    spread: NDArray[np.float64], frames: Sequence[Rigid6Frame], *, floor_px: float = 0.5
) -> float:
    """The pixel RMS the joint loss of ``frames`` resolves, from the 4-parameter run: its per-frame spread of
    theta (``(4,)`` robust standard deviations, m, rad, -, -) in the frames' pixel units, divided by the square
    root of the number of frames the joint loss averages, never below ``floor_px``.

    Single frames disagree by the spread about where the targets lie; the mean loss of ``n`` frames averages that
    disagreement down by ``sqrt(n)``, and the Fisher information must not be read at a finer resolution: a bad or
    noisy 4-parameter alignment then holds more parameters instead of estimating them wrongly (a roll "seen" at
    0.5 px was off by 17 deg in the realistic world when the frames disagreed by several pixels). Read at the
    undivided spread, x, y and the scales were held where the joint loss placed them within 1 cm.
    """
    values = np.asarray(spread, dtype=np.float64).reshape(-1)
    if values.shape != (4,) or not frames:
        return floor_px
    units = np.median(np.array([frame.context.pixel_units() for frame in frames]), axis=0)
    pixels = np.abs(values) / units
    resolution = float(np.sqrt(np.sum(pixels[np.isfinite(pixels)] ** 2))) / math.sqrt(len(frames))
    return max(floor_px, resolution) if math.isfinite(resolution) else floor_px


def rigid6_start(theta: Calibration, measured: MountPose | None = None) -> Rigid6:
    """The start of the stage: theta's yaw, lateral offset and scales; ``measured`` (a full FLS pose built from
    theta and a tape-measured mount, e.g. by ``fls3d.io.mount.full_pose_frd``) when given, else
    :func:`~fls3d.geometry.rigid6_from_theta` (x, z, roll, pitch at 0)."""
    if measured is None:
        return rigid6_from_theta(theta)
    return Rigid6(pose=measured, s_r=theta.s_r, s_alpha=theta.s_alpha)


def matched_start(
    frames: Sequence[Rigid6Frame], theta: Calibration, start: Rigid6, *, aperture_factor: float = 1.5
) -> Rigid6:
    """The start with its ``y``, ``yaw`` and scales refitted so that it draws the frames' points where the
    4-parameter ``theta`` draws them (least squares in pixels; ``x``, ``z``, roll and pitch stay at ``start``'s,
    e.g. a measured mount).

    :func:`~fls3d.geometry.rigid6_from_theta` converts theta's numbers; but theta's scales and offset absorb the
    height and pitch the paper's model leaves out, while its *projection* of the targets is what the images
    support. With a measured mount the algebraic conversion keeps that compensation on top of the measured height
    and pitch (measured, session 6, 1 cm / 0.5 deg tape mounts: starts 5.86 and 7.07 px from the truth where
    this fit gives 1.42 and 8.80 px, the second a case whose 4-parameter result is 10.7 px off); matching the
    projection removes most of it. Points used: those ``start`` images within ``aperture_factor x vfov / 2``.
    Returns ``start`` unchanged where fewer than 8 points are imaged.
    """
    from scipy.optimize import least_squares

    from fls3d.geometry import project_points

    if not frames:
        raise CalibrationError("matched_start needs frames")
    fan = frames[0].context.fan
    aperture = aperture_factor * fan.vfov / 2
    params = start.as_array()
    chosen = [frame.points[_imaged(frame, params, aperture)[2]] for frame in frames]
    points = np.concatenate(chosen) if chosen else np.zeros((0, 3))
    if points.shape[0] < 8:
        return start
    target = project_points(points, theta, fan)
    free = np.array([1, 5, 6, 7])  # y, yaw, s_r, s_alpha

    def residuals(values: NDArray[np.float64]) -> NDArray[np.float64]:
        candidate = params.copy()
        candidate[free] = values
        u, v, *_ = project_rigid6(points, candidate, fan)
        return np.concatenate([u - target.u, v - target.v])

    fitted = params.copy()
    fitted[free] = least_squares(residuals, params[free], x_scale=np.array([0.01, 0.002, 0.002, 0.002])).x
    if not np.isfinite(fitted).all() or fitted[6] <= 0 or fitted[7] <= 0:
        return start
    return Rigid6.from_array(fitted)


def refine_rigid6(
    frames: Sequence[Rigid6Frame],
    start: Rigid6,
    weights: LossWeights,
    *,
    held_source: str = "0",
    settings: Rigid6Settings | None = None,
    frame_indices: Sequence[int] = (),
    estimate: bool = True,
    held_uncertainty: Sequence[float] | None = None,
) -> Rigid6Result:
    """The full-model stage from ``start`` (module docstring).

    Args:
        frames: frames with targets and their 3D points (:func:`rigid6_frames`).
        start: the start (:func:`rigid6_start`); parameters the data cannot see stay at its values.
        weights: loss weights and scales (those of the 4-parameter run).
        held_source: where the start's unseen values come from (``"--mount ..."`` or ``"0"``), for the report.
        settings: stage settings.
        frame_indices: the frames' indices, recorded in the result.
        estimate: False holds every parameter at the start (the 4-parameter result failed its checks: refining
            from it would only dress a wrong answer in more numbers).
        held_uncertainty: ``(8,)`` one-sigma uncertainty of each parameter's start value where it is held (m,
            rad, -; e.g. :data:`HELD_AT_ZERO_UNCERTAINTY` without a mount, the tape's accuracy with one), widening
            the estimated parameters' ``interval`` by what they absorb of a wrong held value.
    """
    settings = settings or Rigid6Settings()
    if not frames:
        raise CalibrationError("the full-model stage needs at least one frame with targets")
    if not isinstance(start, Rigid6):
        raise CalibrationError(f"the full-model stage starts from a Rigid6, got {type(start).__name__}")
    began = time.perf_counter()
    fan = frames[0].context.fan
    aperture = settings.aperture_factor * fan.vfov / 2
    start_params = start.as_array()
    if settings.fixed_points:
        # Score the points the start images and only those: gating every evaluation by the aperture lets the
        # loss improve by turning badly matching points out of the aperture with roll and pitch.
        frames = [
            Rigid6Frame(context=frame.context, points=frame.points[_imaged(frame, start_params, aperture)[2]])
            for frame in frames
        ]
        aperture = math.inf
    if settings.point_stride > 1:
        frames = [
            Rigid6Frame(
                context=frame.context,
                points=frame.points[:: settings.point_stride],
                weights=None if frame.weights is None else frame.weights[:: settings.point_stride],
            )
            for frame in frames
        ]
    if settings.beam_weighted:
        frames = [
            Rigid6Frame(
                context=frame.context, points=frame.points, weights=_beam_weights(frame.points, start_params, fan)
            )
            for frame in frames
        ]
    # The information at the start serves the observability and the whitening, the one at the result the
    # reported observability and the held sensitivity: each computed once.
    information_start, n_points_start = _information(frames, start_params, aperture)
    seen = _observability_of(
        information_start, n_points_start, resolution_px=settings.resolution_px, visible=settings.visible
    )
    if not estimate:
        seen = Observability(sigma=seen.sigma, observable=np.zeros(8, dtype=bool), n_points=seen.n_points)
    free = np.flatnonzero(seen.observable)
    evaluations = 0
    if settings.objective is not None:
        weights = LossWeights((settings.objective,), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    frames_loss = _FramesLoss(frames, weights, aperture)

    def mean_loss(params: NDArray[np.float64]) -> float:
        nonlocal evaluations
        evaluations += 1
        return float(np.mean(frames_loss.per_frame(params)))

    loss_start = mean_loss(start_params)
    params = start_params
    loss = loss_start
    if free.size:
        sub = information_start[np.ix_(free, free)]
        eigenvalues, vectors = np.linalg.eigh(sub)
        basis = vectors / np.sqrt(np.maximum(eigenvalues, 1e-12))  # z -> parameter change, 1 px RMS per unit
        box = np.full(free.size, settings.box_px)
        lower = np.array([-2.0, -2.0, -2.0, -math.pi / 4, -math.radians(60), -math.pi / 4, 0.5, 0.5])
        upper = np.array([2.0, 2.0, 2.0, math.pi / 4, math.radians(60), math.pi / 4, 2.0, 2.0])

        def to_params(z: NDArray[np.float64]) -> NDArray[np.float64]:
            candidate = start_params.copy()
            candidate[free] += basis @ np.clip(z, -box, box)
            return np.clip(candidate, lower, upper)

        def objective(z: NDArray[np.float64]) -> float:
            return mean_loss(to_params(z))

        best_z, best_loss = _minimise(objective, free.size, box, loss_start, settings)
        if best_loss < loss_start:
            params, loss = to_params(best_z), best_loss
    information_final, n_points_final = (
        (information_start, n_points_start) if params is start_params else _information(frames, params, aperture)
    )
    final = _observability_of(
        information_final, n_points_final, resolution_px=settings.resolution_px, visible=settings.visible
    )
    # Report as observable only what was estimated: a parameter held at the start stays held.
    reported = Observability(sigma=final.sigma, observable=final.observable & seen.observable, n_points=final.n_points)
    sensitivity = _held_sensitivity_of(information_final, n_points_final, reported.observable)
    interval = np.where(reported.observable, reported.sigma, np.nan)
    uncertainty = None
    if held_uncertainty is not None:
        uncertainty = np.asarray(held_uncertainty, dtype=np.float64).reshape(-1)
        if uncertainty.shape != (8,) or not np.all(np.isfinite(uncertainty) & (uncertainty >= 0)):
            raise CalibrationError(f"held_uncertainty needs 8 non-negative numbers, got {held_uncertainty!r}")
        absorbed = np.sqrt(((sensitivity * uncertainty[None, :]) ** 2).sum(axis=1))
        interval = np.where(reported.observable, np.hypot(reported.sigma, absorbed), np.nan)
    return Rigid6Result(
        model=Rigid6.from_array(params),
        start=start,
        observability=reported,
        held_source=held_source,
        loss_start=loss_start,
        loss=loss,
        n_frames=len(frames),
        n_evaluations=evaluations,
        seconds=time.perf_counter() - began,
        frames=tuple(frame_indices),
        resolution_px=settings.resolution_px,
        held_sensitivity=sensitivity,
        interval=interval,
        held_uncertainty=uncertainty,
    )


def _minimise(
    objective: Callable[[NDArray[np.float64]], float],
    size: int,
    box: NDArray[np.float64],
    loss_start: float,
    settings: Rigid6Settings,
) -> tuple[NDArray[np.float64], float]:
    """The whitened coordinates ``(size,)`` and loss of the minimum ``settings.search`` finds from 0 (loss
    ``loss_start``), within ``box``."""
    if settings.search == "parabolic":
        z, value = _parabolic_search(objective, size, box, loss_start, settings)
    else:
        result = minimize(
            objective,
            np.zeros(size),
            method="Powell",
            bounds=list(zip(-box, box, strict=True)),
            options={"xtol": settings.xtol_px, "ftol": settings.ftol, "maxfev": settings.max_evals},
        )
        z, value = np.asarray(result.x, dtype=np.float64), float(result.fun)
    if settings.surface_samples > 0:
        return _surface_minimum(objective, z, value, box, loss_start, settings)
    return z, value


def _quadratic_features(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N, 1 + n + n (n + 1) / 2)``: 1, the ``n`` coordinates and their products ``d_i d_j`` (``i <= j``)."""
    rows, cols = np.triu_indices(d.shape[1])
    return np.column_stack([np.ones(d.shape[0]), d, d[:, rows] * d[:, cols]])


def _surface_minimum(
    objective: Callable[[NDArray[np.float64]], float],
    z: NDArray[np.float64],
    value: float,
    box: NDArray[np.float64],
    loss_start: float,
    settings: Rigid6Settings,
) -> tuple[NDArray[np.float64], float]:
    """``Rigid6Settings.surface_samples``: the minimum of a quadratic fitted to the loss about ``z``.

    The loss is rough at the pixel scale (local minima a few hundredths deep, docs/design/fullmodel.md, session
    10), so a line search stops in whichever dimple it meets; the quadratic through many samples of a ball of a
    few pixels is the basin's shape without the dimples. Returns ``(z, value)`` unchanged where the quadratic has
    no minimum, where there are too few samples for it, or where its minimum scores worse than the start."""
    size = z.size
    radius = settings.surface_radius_px
    if settings.surface_samples <= 1 + size + size * (size + 1) // 2:
        return z, value
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(settings.surface_samples, size))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    offsets = directions * radius * rng.uniform(size=(settings.surface_samples, 1)) ** (1.0 / size)
    samples = np.clip(z + offsets, -box, box)
    losses = np.array([objective(sample) for sample in samples])
    d = np.vstack([np.zeros(size), samples - z])
    coefficients = np.linalg.lstsq(_quadratic_features(d), np.concatenate([[value], losses]), rcond=None)[0]
    gradient = coefficients[1 : 1 + size]
    hessian = np.zeros((size, size))
    rows, cols = np.triu_indices(size)
    hessian[rows, cols] = coefficients[1 + size :]
    hessian = hessian + hessian.T  # d_i^2 enters with c_ii (Hessian 2 c_ii), d_i d_j with c_ij on both sides
    if np.linalg.eigvalsh(hessian).min() <= 0:
        return z, value
    step = -np.linalg.solve(hessian, gradient)
    length = float(np.linalg.norm(step))
    if length > radius:
        step *= radius / length
    candidate = np.clip(z + step, -box, box)
    candidate_value = objective(candidate)
    if candidate_value > loss_start:
        return z, value
    return candidate, candidate_value


def _parabolic_search(
    objective: Callable[[NDArray[np.float64]], float],
    size: int,
    box: NDArray[np.float64],
    loss_start: float,
    settings: Rigid6Settings,
) -> tuple[NDArray[np.float64], float]:
    """Line searches of three evaluations along the whitened axes (and, after each sweep, along the sweep's net
    displacement, Powell's new direction), the probe step halved from ``step_px`` to ``min_step_px``.

    In the whitened coordinates a unit moves the points one pixel RMS along directions the pixel information
    decorrelates, so the axes are (to first order) the conjugate directions Powell spends most of its evaluations
    discovering, and a probe of ``h`` pixels either side fits a parabola whose minimum is the step: ``f(x +- h d)``
    and the known ``f(x)``, then one evaluation at the parabola's minimum (at most ``2 h`` away; ``2 h`` downhill
    where the three are not convex). The best point seen is kept. A sweep whose moves all stayed within ``h``
    halves ``h``; the search stops when a sweep at ``min_step_px`` moves less than ``xtol_px`` or at
    ``max_evals``."""
    x = np.zeros(size)
    fx = loss_start
    evaluations = 0
    h = settings.step_px

    def clipped(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.clip(z, -box, box)

    def line(x: NDArray[np.float64], fx: float, d: NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float]:
        nonlocal evaluations
        points = [(0.0, fx)]
        for t in (h, -h):
            points.append((t, objective(clipped(x + t * d))))
            evaluations += 1
        f0, fp, fm = fx, points[1][1], points[2][1]
        curvature = fp + fm - 2.0 * f0
        if curvature > 0:
            t_star = float(np.clip(h * (fm - fp) / (2.0 * curvature), -2.0 * h, 2.0 * h))
        else:
            t_star = 2.0 * h if fp < fm else -2.0 * h
        if all(abs(t_star - t) > 1e-9 * h for t, _ in points):
            points.append((t_star, objective(clipped(x + t_star * d))))
            evaluations += 1
        t_best, f_best = min(points, key=lambda item: item[1])
        return clipped(x + t_best * d), f_best, abs(t_best)

    while evaluations + 3 <= settings.max_evals:
        x_sweep = x.copy()
        largest = 0.0
        for axis in range(size):
            if evaluations + 3 > settings.max_evals:
                break
            d = np.zeros(size)
            d[axis] = 1.0
            x, fx, moved = line(x, fx, d)
            largest = max(largest, moved)
        net = x - x_sweep
        norm = float(np.linalg.norm(net))
        if norm > h and evaluations + 3 <= settings.max_evals:
            x, fx, moved = line(x, fx, net / norm)
            largest = max(largest, moved)
        if largest <= h:  # every move inside the probes: the minimum is bracketed at this step
            if h <= settings.min_step_px and norm < settings.xtol_px:
                break
            h = max(h / 2.0, settings.min_step_px)
    return x, fx


APERTURE_PITCHES = tuple(math.radians(d) for d in range(-15, 16))
"""Pitch candidates of :func:`aperture_search`, radians: the issue's mount range (+-15 deg) in 1 deg steps."""

APERTURE_HEIGHTS = tuple(round(0.05 * k, 2) for k in range(-6, 7))
"""Height candidates (FLS below the 3D sonar, FRD ``z``), metres: +-0.3 m in 5 cm steps."""


@dataclass(frozen=True)
class ApertureSearch:
    """Where the FLS's vertical aperture points: the coarse pitch and height search (:func:`aperture_search`).

    Attributes:
        pitch, z: the best candidate (rad, m): the pose whose vertical aperture, applied to the cloud, leaves
            the slant ranges the FLS images.
        score: its mean correlation of range profiles (in ``[-1, 1]``).
        level_score: the same score of the level mount (pitch 0, z 0), what the 4-parameter model assumes.
        pitches, heights: the grid.
        scores: ``(len(heights), len(pitches))`` the grid's scores.
        n_frames: frames scored.
        margin: the gain over the level mount below which the search says it found nothing.
    """

    pitch: float
    z: float
    score: float
    level_score: float
    pitches: NDArray[np.float64]
    heights: NDArray[np.float64]
    scores: NDArray[np.float64]
    n_frames: int
    margin: float = 0.1

    @property
    def found(self) -> bool:
        """True when the best candidate explains the FLS's ranges clearly better than a level mount."""
        return bool(math.isfinite(self.score) and self.score - self.level_score >= self.margin)

    @property
    def pose(self) -> MountPose:
        """The best candidate as a pose (x, y, roll, yaw 0: the search does not see them)."""
        return MountPose(z=self.z, pitch=self.pitch)

    def spread(self) -> tuple[float, float]:
        """``(pitch, z)`` half-widths (rad, m) of the grid cells scoring within 10 % of the gain of the best,
        at least one grid step: the pitch-height ridge along which the ranges cannot tell candidates apart."""
        gain = self.score - self.level_score
        near = self.scores >= self.score - 0.1 * max(gain, 0.0)
        rows, cols = np.nonzero(near)
        step_p = float(np.min(np.diff(self.pitches))) if self.pitches.size > 1 else math.radians(1.0)
        step_z = float(np.min(np.diff(self.heights))) if self.heights.size > 1 else 0.05
        pitch = max(step_p, float(np.max(np.abs(self.pitches[cols] - self.pitch))))
        height = max(step_z, float(np.max(np.abs(self.heights[rows] - self.z))))
        return pitch, height

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible summary (radians, metres)."""
        pitch_spread, z_spread = self.spread()
        return {
            "found": self.found,
            "pitch": self.pitch,
            "z": self.z,
            "score": self.score,
            "level_score": self.level_score,
            "margin": self.margin,
            "pitch_spread": pitch_spread,
            "z_spread": z_spread,
            "n_frames": self.n_frames,
        }


def _range_profile(values: NDArray[np.float64], edges: NDArray[np.float64]) -> NDArray[np.float64]:
    histogram = np.histogram(values, edges)[0].astype(np.float64)
    kernel = np.exp(-0.5 * (np.arange(-6, 7) / 2.0) ** 2)
    smoothed: NDArray[np.float64] = np.convolve(histogram, kernel / kernel.sum(), mode="same")
    centred: NDArray[np.float64] = smoothed - float(smoothed.mean())
    return centred


def aperture_search(
    frames: Sequence[Frame],
    fan: FanGeometry,
    settings: CalibrationSettings,
    *,
    count: int = 6,
    pitches: Sequence[float] = APERTURE_PITCHES,
    heights: Sequence[float] = APERTURE_HEIGHTS,
    aperture_factor: float = 1.5,
    margin: float = 0.1,
) -> ApertureSearch:
    """Coarse search of the FLS's pitch and height from what its vertical aperture lets it image.

    The paper's four parameters project every cloud point, but an FLS pitched 12-14 deg against the 3D sonar
    images only the part of the cloud inside its vertical aperture (``aperture_factor x vfov / 2`` about its own
    plane): the rest (in the realistic world ~40 % of the selected points, 75 % of the object points beyond the
    nominal aperture) is drawn where the FLS shows nothing, and the 4-parameter registration then matches the
    wrong echoes. Which points are imaged depends on the pitch and height, hardly on the in-plane offset, yaw or
    scales (elevation is measured about the FLS plane), and so does the *slant range* of what is imaged, which
    the yaw and lateral offset do not change: per frame, the range profile of the FLS's bright (whole-target)
    pixels is compared (correlation of smoothed histograms, 5 cm bins) with the slant-range profile of the
    selected cloud points inside the candidate's aperture, over a grid of pitches and heights (x, y, roll, yaw
    0, scales 1). The mean over ``count`` frames is the score.

    Args:
        frames: the recording's frames (pings and clouds, 3D-sonar frame FRD, metres).
        fan: the FLS fan geometry.
        settings: the calibration settings (the target selection of the contexts).
        count: frames with targets to score, spread over the recording.
        pitches, heights: the grid (rad, m; FLS pitch nose up positive, z down positive).
        aperture_factor: the gate, as a multiple of ``vfov / 2``.
        margin: the gain over the level mount needed to report a finding.

    Raises:
        CalibrationError: no frame with targets, or an empty grid.
    """
    pitch_grid = np.asarray(pitches, dtype=np.float64).reshape(-1)
    height_grid = np.asarray(heights, dtype=np.float64).reshape(-1)
    if pitch_grid.size == 0 or height_grid.size == 0 or not np.isfinite(pitch_grid).all():
        raise CalibrationError("aperture_search needs a non-empty, finite grid of pitches and heights")
    if not np.isfinite(height_grid).all():
        raise CalibrationError("aperture_search needs finite heights")
    chosen, indices = rigid6_frames(frames, fan, settings, count=count)
    by_index = {frame.index: frame for frame in frames}
    bin_m = max(0.05, 2.0 * fan.range_max / fan.height)
    edges = np.arange(0.0, fan.range_max + bin_m, bin_m)
    mask_settings = MaskSettings(percentile=WHOLE_TARGET_PERCENTILE)
    profiles = []
    for index in indices:
        mask = bright_mask(by_index[index].ping.image, fan, mask_settings)
        rows, cols = np.nonzero(mask)
        display_range, _ = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
        profiles.append(_range_profile(np.asarray(display_range, dtype=np.float64), edges))
    aperture = aperture_factor * fan.vfov / 2

    def score(z: float, pitch: float) -> float:
        """Mean correlation over the frames of the FLS's range profile with the gated cloud's at this pose."""
        params = np.array([0.0, 0.0, z, 0.0, pitch, 0.0, 1.0, 1.0])
        values = []
        for frame, profile in zip(chosen, profiles, strict=True):
            _, _, display_range, _, elevation = project_rigid6(frame.points, params, fan)
            model = _range_profile(display_range[np.abs(elevation) <= aperture], edges)
            norm = float(np.linalg.norm(profile) * np.linalg.norm(model))
            values.append(float(profile @ model) / norm if norm > 0 else 0.0)
        return float(np.mean(values))

    scores = np.full((height_grid.size, pitch_grid.size), -1.0)
    for row, z in enumerate(height_grid):
        for col, pitch in enumerate(pitch_grid):
            scores[row, col] = score(float(z), float(pitch))
    best_row, best_col = np.unravel_index(int(np.argmax(scores)), scores.shape)
    return ApertureSearch(
        pitch=float(pitch_grid[best_col]),
        z=float(height_grid[best_row]),
        score=float(scores[best_row, best_col]),
        level_score=score(0.0, 0.0),
        pitches=pitch_grid,
        heights=height_grid,
        scores=scores,
        n_frames=len(chosen),
        margin=margin,
    )


class _GatedClouds:
    """Loads cloud ``index`` of a dataset keeping only the points a pose's vertical aperture images."""

    def __init__(self, clouds: Sequence[Cloud], pose: MountPose, fan: FanGeometry, aperture: float) -> None:
        self._clouds = clouds
        self._params = Rigid6(pose=pose).as_array()
        self._fan = fan
        self._aperture = aperture

    def __call__(self, index: int) -> Cloud:
        cloud = self._clouds[index]
        points = np.asarray(cloud.points, dtype=np.float64)
        if points.shape[0] == 0:
            return cloud
        elevation = project_rigid6(points, self._params, self._fan)[4]
        keep = np.abs(elevation) <= self._aperture
        return Cloud(
            stamp_ns=cloud.stamp_ns,
            points=cloud.points[keep],
            intensity=None if cloud.intensity is None else cloud.intensity[keep],
            labels=None if cloud.labels is None else cloud.labels[keep],
            dropped_nonfinite=cloud.dropped_nonfinite,
            source=cloud.source,
        )


def gate_dataset(dataset: Dataset, pose: MountPose, *, aperture_factor: float = 1.5) -> Dataset:
    """``dataset`` with every cloud cut to the points inside the vertical aperture (``aperture_factor x vfov /
    2``, elevation about the FLS plane) of an FLS at ``pose`` (3D-sonar frame FRD): what the FLS can image.
    The clouds are cut when read (a lazy stream), the pings and everything else are shared."""
    if not (math.isfinite(aperture_factor) and aperture_factor > 0):
        raise CalibrationError(f"gate_dataset aperture_factor must be a positive number, got {aperture_factor!r}")
    aperture = aperture_factor * dataset.fan.vfov / 2
    clouds: LazyStream[Cloud] = LazyStream(
        dataset.cloud_stamps_ns, _GatedClouds(dataset.clouds, pose, dataset.fan, aperture)
    )
    return Dataset(
        fan=dataset.fan,
        pings=dataset.pings,
        clouds=clouds,
        sonar3d=dataset.sonar3d,
        truth=dataset.truth,
        corner_labels=dataset.corner_labels,
        source=dataset.source,
        kind=dataset.kind,
        provenance={**dataset.provenance, "gated_by_aperture": pose.to_dict()},
    )


RECOVERY_SCALES = (0.9, 0.95, 1.0, 1.05, 1.1)
"""Range-scale candidates of :func:`recover_start` (the azimuth scale starts at 1)."""

RECOVERY_OFFSETS = tuple(round(0.1 * k, 1) for k in range(-5, 6))
"""Lateral-offset candidates (FRD ``y``), metres."""

RECOVERY_YAWS = tuple(math.radians(d) for d in range(-10, 11))
"""Yaw candidates, radians."""


@dataclass(frozen=True)
class Recovery:
    """A full-model start found where the 4-parameter result failed (:func:`recover_start`).

    Attributes:
        start: the best grid candidate (the held part of the pose as given, ``y``, yaw and ``s_r`` from the grid).
        loss: its mean loss over the frames.
        rival: the best candidate that draws the points more than ``rival_px`` RMS elsewhere (another basin).
        rival_loss: its mean loss.
        frame_wins: frames on which ``start`` scores better than ``rival``.
        n_frames: frames scored.
        status: ``"pass"`` (the start wins on at least 80 % of the frames), ``"warn"`` (on most) or ``"fail"``.
        n_candidates: grid candidates scored.
        seconds: wall time.
        on_edge: the grid's parameters (``"y"``, ``"yaw"``, ``"s_r"``) at whose first or last value the best
            candidate lies; any makes the status ``"fail"``.
    """

    start: Rigid6
    loss: float
    rival: Rigid6 | None
    rival_loss: float
    frame_wins: int
    n_frames: int
    status: str
    n_candidates: int
    seconds: float
    on_edge: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible summary (radians, metres)."""
        return {
            "start": {**self.start.pose.to_dict(), "s_r": self.start.s_r, "s_alpha": self.start.s_alpha},
            "loss": self.loss,
            "rival_loss": self.rival_loss if math.isfinite(self.rival_loss) else None,
            "frame_wins": self.frame_wins,
            "n_frames": self.n_frames,
            "status": self.status,
            "n_candidates": self.n_candidates,
            "seconds": self.seconds,
            "on_edge": list(self.on_edge),
        }


def recover_start(
    frames: Sequence[Rigid6Frame],
    pose: MountPose,
    weights: LossWeights,
    *,
    scales: Sequence[float] = RECOVERY_SCALES,
    offsets: Sequence[float] = RECOVERY_OFFSETS,
    yaws: Sequence[float] = RECOVERY_YAWS,
    aperture_factor: float = 1.5,
    rival_px: float = 5.0,
) -> Recovery:
    """A start for the full-model stage where the 4-parameter result failed, from the vertical aperture.

    ``pose`` gives what the in-plane parameters cannot: the height and pitch (:func:`aperture_search`, or a
    tape-measured mount with its forward offset and roll). Every candidate of a grid over the lateral offset,
    yaw and range scale (the x, z, roll and pitch of ``pose``, azimuth scale 1) is scored with the 4-parameter
    run's loss on the full-model projection of the points *that candidate's* vertical aperture images
    (``aperture_factor x vfov / 2``). Gating is what the paper's model cannot do: measured on a 13.4 deg pitch
    (docs/design/fullmodel.md, session 7) its loss prefers a wrong basin (46 px, range scale 0.84) to the best
    4-parameter fit, while the gated full-model loss prefers the truth's basin.

    The check: the best candidate against the best *rival* (a candidate drawing the frames' points more than
    ``rival_px`` RMS elsewhere) frame by frame; ``"pass"`` where the best wins on at least 80 % of the frames,
    ``"warn"`` on more than half, else ``"fail"`` (the stage then holds everything, as after a failed
    4-parameter result). A best candidate on the first or last value of the lateral offset, yaw or range scale
    grid (of three values or more) fails whatever its wins: the grid spans twice the mounts the issue names, so the
    loss is then preferring something outside it, a wrong basin (session 8, 12 frames: the two recoveries that
    passed on their wins but ended 24 and 34 px off had s_r at 1.10 and 0.90, the grid's ends, against a true
    1.03; docs/design/fullmodel.md).

    Raises:
        CalibrationError: no frames, or an empty grid.
    """
    if not frames:
        raise CalibrationError("recover_start needs frames with targets")
    grid = [(s_r, y, yaw) for s_r in scales for y in offsets for yaw in yaws]
    if not grid:
        raise CalibrationError("recover_start needs a non-empty grid")
    began = time.perf_counter()
    fan = frames[0].context.fan
    aperture = aperture_factor * fan.vfov / 2
    base = Rigid6(pose=pose).as_array()
    candidates = []
    for s_r, y, yaw in grid:
        params = base.copy()
        params[1], params[5], params[6], params[7] = y, yaw, s_r, 1.0
        candidates.append(params)
    frames_loss = _FramesLoss(frames, weights, aperture)
    losses = np.array([frames_loss.per_frame(params) for params in candidates])
    mean = losses.mean(axis=1)
    best = int(np.argmin(mean))
    # Pixel distance between candidates over the frames' points (imaged by the best), for the rival.
    points = np.concatenate([frame.points[_imaged(frame, candidates[best], aperture)[2]] for frame in frames])
    rival_index = -1
    if points.shape[0]:
        u0, v0, *_ = project_rigid6(points, candidates[best], fan)
        for index in np.argsort(mean):
            if index == best:
                continue
            u1, v1, *_ = project_rigid6(points, candidates[int(index)], fan)
            if float(np.sqrt(np.mean((u1 - u0) ** 2 + (v1 - v0) ** 2))) > rival_px:
                rival_index = int(index)
                break
    if rival_index >= 0:
        wins = int(np.sum(losses[best] < losses[rival_index]))
        rival_loss = float(mean[rival_index])
        rival: Rigid6 | None = Rigid6.from_array(candidates[rival_index])
    else:
        wins, rival_loss, rival = len(frames), math.nan, None
    share = wins / len(frames)
    status = "pass" if share >= 0.8 else "warn" if share > 0.5 else "fail"
    best_s_r, best_y, best_yaw = grid[best]
    on_edge = tuple(
        name
        for name, value, values in (("y", best_y, offsets), ("yaw", best_yaw, yaws), ("s_r", best_s_r, scales))
        if len(set(values)) > 2 and value in (min(values), max(values))
    )
    if on_edge:
        status = "fail"
    return Recovery(
        start=Rigid6.from_array(candidates[best]),
        loss=float(mean[best]),
        rival=rival,
        rival_loss=rival_loss,
        frame_wins=wins,
        n_frames=len(frames),
        status=status,
        n_candidates=len(candidates),
        seconds=time.perf_counter() - began,
        on_edge=on_edge,
    )


@dataclass(frozen=True)
class Rigid6Verdict:
    """The full model's verdict, beside the 4-parameter one (``calibrate --model rigid6`` exits on it).

    Attributes:
        status: ``"pass"``, ``"warn"`` or ``"fail"``.
        reasons: why, in words (for ``pass`` what was held and at what).
    """

    status: str
    reasons: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """``{"status": ..., "reasons": [...]}``."""
        return {"status": self.status, "reasons": list(self.reasons)}


def rigid6_verdict(four_parameter_status: str, result: Rigid6Result) -> Rigid6Verdict:
    """The full model's verdict from the 4-parameter verdict and what the stage did.

    * The 4-parameter result passed: the full model refined it, ``pass`` (the held parameters named).
    * It failed, and the recovery (:func:`recover_start`) passed its own check so that the stage estimated from the
      recovered start: still ``fail``. The recovered pose is written as a candidate, never as an answer: the
      4-parameter checks (coverage, negative control, time offset) ran on the failed theta, not on it, and the
      recovery's frame-by-frame check does not protect against a loss that prefers the same wrong basin in every
      frame (session 8, 12 frames: of 9 recoveries that passed it, 4 ended 0.6-3.2 px from the truth, 2 at 6-7.5
      px, 3 at 24, 34 and 120 px; docs/design/fullmodel.md).
    * Otherwise everything is held at the 4-parameter result and its status stands (a ``warn`` stays ``warn``).

    Args:
        four_parameter_status: the 4-parameter verdict's status (``"pass"``, ``"warn"``, ``"fail"``).
        result: the stage's result (with ``recovery`` and ``search`` where they ran).
    """
    if four_parameter_status not in ("pass", "warn", "fail"):
        raise CalibrationError(f"a verdict status is pass, warn or fail, got {four_parameter_status!r}")
    held = ", ".join(result.held) or "nothing"
    estimated = bool(np.any(result.observability.observable))
    if four_parameter_status == "pass":
        return Rigid6Verdict("pass", (f"held (not seen by the data): {held}, at {result.held_source}",))
    recovery = result.recovery
    if recovery is not None and recovery.status == "pass" and estimated:
        where = (
            f" (aperture search: pitch {math.degrees(result.search.pitch):+.0f} deg, z {result.search.z:+.2f} m)"
            if result.search is not None and result.search.found
            else " (from the measured mount)"
        )
        return Rigid6Verdict(
            "fail",
            (
                f"the 4-parameter result did not pass its checks ({four_parameter_status}); the full pose written "
                f"is a CANDIDATE estimated from a start recovered from the vertical aperture{where}, which beat its "
                f"best rival on {recovery.frame_wins} of {recovery.n_frames} frames: not an answer",
                "the 4-parameter checks were not rerun on the recovered model, and the recovery's own check does not "
                "catch a loss that prefers the same wrong basin in every frame (measured: some recoveries that "
                "passed it were 24-120 px off); confirm it with a measured mount (--mount) and the overlays",
                f"held (not seen by the data): {held}",
            ),
        )
    why = (
        "no recovery ran"
        if recovery is None
        else f"the recovered start did not pass its own check ({recovery.status}: it beat its best rival on "
        f"{recovery.frame_wins} of {recovery.n_frames} frames"
        + (
            f"; it lies on the edge of its grid in {', '.join(recovery.on_edge)}, where the loss prefers a start "
            "the grid does not hold: most likely a wrong basin)"
            if recovery.on_edge
            else ")"
        )
    )
    if recovery is None and result.search is not None and not result.search.found:
        why = "the aperture search found no pitch that images the targets better than a level mount"
    return Rigid6Verdict(
        four_parameter_status,
        (
            f"the 4-parameter result did not pass its checks ({four_parameter_status}) and {why}: every "
            "parameter is held at the 4-parameter result, nothing of the full pose is estimated",
        ),
    )
