"""Settings of the calibration, one frozen dataclass per stage, gathered in :class:`CalibrationSettings`.

Sizes are in metres (converted with the fan's pixels per metre where pixels are needed), angles in radians.
Tolerances of the optimiser are in *pixel units*: one unit of a parameter is the change that moves a target by
about one pixel (see :meth:`fls3d.calib.context.FrameContext.pixel_units`), which makes one tolerance fit all
four parameters and every fan size.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

from fls3d.calib.errors import CalibrationError
from fls3d.calib.registry import PAPER_LOSSES, check_loss_weights
from fls3d.errors import Fls3dError
from fls3d.features import CloudContourSettings, FlsContourSettings

__all__ = [
    "LOSS_NAMES",
    "MI_ONLY",
    "N_PARAMETERS",
    "PARAMETER_NAMES",
    "CalibrationSettings",
    "CloudSelectionSettings",
    "CoarseSettings",
    "ConsolidationSettings",
    "LossSettings",
    "OptimizerSettings",
    "RefineSettings",
    "TimeOffsetSettings",
    "WeightSettings",
]

PARAMETER_NAMES = ("dy", "psi", "s_r", "s_alpha")
"""theta's components, in order: metres, radians, -, -."""

N_PARAMETERS = len(PARAMETER_NAMES)
"""theta's dimension."""

LOSS_NAMES = PAPER_LOSSES
"""The paper's four losses (III.C). Every loss vector follows :func:`fls3d.calib.registry.loss_names`, which
starts with these and holds any loss added since."""


def _positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise CalibrationError(f"{owner}.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class CloudSelectionSettings:
    """Which 3D-sonar points take part (theta-independent, once per frame).

    Attributes:
        range_min_m: points with a horizontal range below this are dropped (metres).
        range_max_m: points with a horizontal range above this are dropped; ``None`` uses the fan's range
            divided by the smallest allowed ``s_r`` (every point that could land in the fan).
        floor: ``"auto"`` removes the seafloor (a robust plane fit, used only when the plane carries at least
            ``floor_min_fraction`` of the points); ``"none"`` keeps every point.
        floor_clearance_m: points less than this above the fitted floor are dropped.
        floor_inlier_m: distance from the plane under which a point counts as floor during the fit.
        floor_min_fraction: the fitted plane is trusted only when it holds this fraction of the points.
        max_points: deterministic subsample (every k-th point) above this many points, for speed.
        elevation_margin: points whose elevation in the 3D sonar's frame (``atan2(z, hypot(x, y))``) lies more
            than the FLS's half vertical aperture (``fan.vfov / 2``, the -3 dB half-width) plus this margin from
            the median elevation of the points left after the floor removal are dropped: the FLS does not hear
            them (radians; ``None`` keeps every elevation). The paper's model drops z, so a tall structure the 3D
            sonar sees over its whole 40 deg aperture (a piling, a wall) projects onto a longer stretch of the fan
            than the FLS's 20 deg beam draws, and the mismatch biased the optimum (docs/design/calib.md, "Issue
            10 objective, session 4").
        isolation_neighbours: where a floor was removed, points whose ``isolation_neighbours``-th nearest
            neighbour (3D) lies farther than max(0.1 m, 3 x the median of that distance) are dropped as isolated
            returns (spurious echoes, range flicker of floor pixels that the floor removal left floating above
            the floor); 0 keeps them. Floor-free frames (walls, hulls) are never filtered here. Measured in
            docs/design/calib.md, "Issue 10 floor scenes, session 6".
        face_front_keep: where a floor was looked for and none found (a wall, pier or hull), the share of the
            points lying more than ``face_band_m`` in front of the structure's dominant face plane (towards the
            3D sonar: fenders, pipes, ledges) that is kept, every point's turn taken in order (deterministic);
            1 keeps them all (main's path). An option, not the default: measured in docs/design/calib.md, "Issue
            10 wall, session 11" (the protrusions pull the wall's d_y/psi valley floor away from the truth, and
            the face alone loses the coarse stage's hold on the slide along the wall).
        face_band_m: half-width of the face plane's inlier band for ``face_front_keep`` (metres).
    """

    range_min_m: float = 0.0
    range_max_m: float | None = None
    floor: Literal["auto", "none"] = "auto"
    floor_clearance_m: float = 0.05
    floor_inlier_m: float = 0.03
    floor_min_fraction: float = 0.3
    max_points: int = 6000
    elevation_margin: float | None = math.radians(2.0)
    isolation_neighbours: int = 6
    face_front_keep: float = 1.0
    face_band_m: float = 0.06

    def __post_init__(self) -> None:
        if not 0 <= self.face_front_keep <= 1:
            raise CalibrationError(f"face_front_keep must lie in [0, 1], got {self.face_front_keep}")
        if not (math.isfinite(self.face_band_m) and self.face_band_m > 0):
            raise CalibrationError(f"face_band_m must be a positive number of metres, got {self.face_band_m}")
        if isinstance(self.isolation_neighbours, bool) or not (
            isinstance(self.isolation_neighbours, int) and 0 <= self.isolation_neighbours <= 64
        ):
            raise CalibrationError(
                f"isolation_neighbours must be an integer in 0-64 (0: off), got {self.isolation_neighbours!r}"
            )
        if self.elevation_margin is not None and not (
            math.isfinite(self.elevation_margin) and 0 <= self.elevation_margin < math.pi / 2
        ):
            raise CalibrationError(
                f"elevation_margin must lie in [0, pi/2) radians or be None, got {self.elevation_margin}"
            )
        if self.floor not in ("auto", "none"):
            raise CalibrationError(f"floor must be 'auto' or 'none', got {self.floor!r}")
        if self.range_max_m is not None:
            _positive("CloudSelectionSettings", range_max_m=self.range_max_m)
            if self.range_max_m <= self.range_min_m:
                raise CalibrationError(f"range_max_m ({self.range_max_m}) must exceed range_min_m ({self.range_min_m})")
        if not self.range_min_m >= 0:
            raise CalibrationError(f"range_min_m must be >= 0, got {self.range_min_m}")
        _positive(
            "CloudSelectionSettings", floor_clearance_m=self.floor_clearance_m, floor_inlier_m=self.floor_inlier_m
        )
        if not 0 < self.floor_min_fraction <= 1:
            raise CalibrationError(f"floor_min_fraction must lie in (0, 1], got {self.floor_min_fraction}")
        if self.max_points < 10:
            raise CalibrationError(f"max_points must be at least 10, got {self.max_points}")


_VISIBILITY_MODES = ("off", "floor", "all")


@dataclass(frozen=True)
class LossSettings:
    """The four losses of paper III.C.

    Attributes:
        crop_margin_m: the losses are computed on the box around the FLS targets grown by this margin (metres).
        chamfer_truncation_m: nearest-neighbour distances are capped here, so a far clutter contour adds a
            constant instead of pulling theta.
        mi_bins: quantisation levels of each image for mutual information (joint table ``bins x bins``).
        mi_stride: mutual information uses every ``mi_stride``-th row and column of the crop (the blurred
            density is smooth, so this loses nothing but time).
        penalty: the finite value that replaces a non-finite combined loss.
        subpixel: splat the projected points bilinearly into the raster (see
            :func:`fls3d.features.rasterize_points`) instead of the paper's one pixel per point; this makes the
            losses move with sub-pixel changes of theta instead of in pixel steps.
        psf_tail_power: power of the pulse's ringing tail relative to the echo peak, for ``mi_psf``
            (:mod:`fls3d.calib.terms.mi_psf`): a sensor setting. It cannot be fitted by the mutual information
            itself (that grows with the power whatever the sensor's tail, measured: docs/design/calib.md).
        psf_tail_decay_m: decay length of that tail, metres (a sensor property; the power absorbs most of a
            mismatch).
        psf_tail_step_m, psf_tail_steps: the tail is drawn as this many copies of the cloud this far apart.
        psf_beam_width: the FLS's horizontal -3 dB beam width, radians, for ``mi_sensor``
            (:mod:`fls3d.calib.terms.mi_sensor`): a sensor property (Oculus M750d at 1.2 MHz: about 1 deg; the
            receive beam widths of a ``ProjectedSonarImage``'s ping info where a recording carries them).
        visibility: draw the projected cloud as the FLS would hear it (:mod:`fls3d.calib.visibility`): each point
            splatted with the weight of its incidence seen from the FLS under the current theta (faces turned away
            from the FLS dropped), the FLS's vertical beam and the surface it stands for. ``"off"`` (the default;
            measured: docs/design/calib.md, "Issue 10 visibility, session 7"), ``"floor"`` (only on frames whose
            floor was removed: compact bodies on a seabed, where the faces each sonar sees differ) or ``"all"``.
        visibility_exponent: ``k`` of the generic backscatter law ``cos(incidence)^k`` (2: Lambert).
        visibility_beam: weigh by the FLS's vertical beam pattern (a Gaussian of -3 dB width ``fan.vfov``); off by
            default: it needs the FLS's pitch and height relative to the 3D sonar, which the paper's model does not
            hold, and it moved the wall's optimum away from the truth (docs/design/calib.md).
        visibility_area: weigh by the surface each 3D-sonar point stands for (``r^2 / cos`` of its own incidence).
        visibility_neighbours: neighbours of the per-point normal's principal component analysis.
        visibility_gain: the weights' scale in the splat (a point of weight 1 puts 255 into the raster).
        visibility_normalise: divide the weights by their mean over the points inside the fan, so the raster keeps
            the unweighted one's level (the mutual information's density levels are sensitive to it) and only the
            weights' shape changes.
        visibility_fls_height_m: the FLS's height above the 3D sonar (metres, along the 3D sonar's -z; from the
            mount drawing: the paper's model drops z and cannot estimate it).
    """

    crop_margin_m: float = 0.4
    chamfer_truncation_m: float = 0.3
    mi_bins: int = 16
    mi_stride: int = 2
    penalty: float = 1.0e3
    subpixel: bool = True
    psf_tail_power: float = 0.2
    psf_tail_decay_m: float = 0.1
    psf_tail_step_m: float = 0.02
    psf_tail_steps: int = 8
    psf_beam_width: float = math.radians(1.0)
    visibility: str = "off"
    visibility_exponent: float = 2.0
    visibility_beam: bool = False
    visibility_area: bool = True
    visibility_neighbours: int = 12
    visibility_gain: float = 1.0
    visibility_normalise: bool = True
    visibility_fls_height_m: float = 0.0

    def __post_init__(self) -> None:
        _positive(
            "LossSettings",
            crop_margin_m=self.crop_margin_m,
            chamfer_truncation_m=self.chamfer_truncation_m,
            penalty=self.penalty,
        )
        if not 2 <= self.mi_bins <= 256:
            raise CalibrationError(f"mi_bins must lie in [2, 256], got {self.mi_bins}")
        if self.mi_stride < 1:
            raise CalibrationError(f"mi_stride must be at least 1, got {self.mi_stride}")
        if not 0 <= self.psf_tail_power < float("inf"):
            raise CalibrationError(f"psf_tail_power must be a finite number >= 0, got {self.psf_tail_power}")
        _positive(
            "LossSettings",
            psf_tail_decay_m=self.psf_tail_decay_m,
            psf_tail_step_m=self.psf_tail_step_m,
            psf_beam_width=self.psf_beam_width,
        )
        if self.psf_tail_steps < 1:
            raise CalibrationError(f"psf_tail_steps must be at least 1, got {self.psf_tail_steps}")
        if self.visibility not in _VISIBILITY_MODES:
            raise CalibrationError(f"visibility must be one of {_VISIBILITY_MODES}, got {self.visibility!r}")
        if not 0 <= self.visibility_exponent < float("inf"):
            raise CalibrationError(f"visibility_exponent must be a finite number >= 0, got {self.visibility_exponent}")
        if self.visibility_neighbours < 3:
            raise CalibrationError(f"visibility_neighbours must be at least 3, got {self.visibility_neighbours}")
        _positive("LossSettings", visibility_gain=self.visibility_gain)
        if not math.isfinite(self.visibility_fls_height_m):
            raise CalibrationError(f"visibility_fls_height_m must be finite, got {self.visibility_fls_height_m}")


MI_ONLY: Mapping[str, float] = MappingProxyType({"mi": 1.0})
"""Weights of the default combined loss, by loss name: mutual information alone."""


@dataclass(frozen=True)
class WeightSettings:
    """Loss weights by perturbation and Spearman correlation (paper III.D).

    Attributes:
        n_perturbations: perturbations ``theta_j = theta_0 + U(-S0, S0)`` per frame.
        n_frames: frames the weights are estimated on (evenly spread over the frames with targets).
        step_px: ``S0`` in pixel units (one unit moves a target by about a pixel).
        seed: seed of the perturbations.
        fixed: weights by loss name (:mod:`fls3d.calib.registry`; a loss it does not name weighs 0) used instead
            of the Spearman estimate (still divided by the losses' measured spreads); ``None`` uses the paper's
            Spearman weights. The default puts all the
            weight on mutual information: on simulated scenes with known truth it is the only one of the four
            losses whose optimum sits at the truth in all four parameters (Chamfer, IoU and coverage compare the
            whole projected block with the FLS's bright, sensor-facing faces and prefer a theta off by up to
            0.4 deg and 1 %), and it gave the smaller errors on 20 random scenes (docs/design/calib.md). The
            Spearman correlations are still measured and reported.
    """

    n_perturbations: int = 32
    n_frames: int = 4
    step_px: float = 4.0
    seed: int = 0
    fixed: Mapping[str, float] | None = field(default_factory=lambda: dict(MI_ONLY))

    def __post_init__(self) -> None:
        if self.n_perturbations < 5:
            raise CalibrationError(f"n_perturbations must be at least 5, got {self.n_perturbations}")
        if self.n_frames < 1:
            raise CalibrationError(f"weights n_frames must be at least 1, got {self.n_frames}")
        _positive("WeightSettings", step_px=self.step_px)
        if self.fixed is not None:
            if not isinstance(self.fixed, Mapping):
                raise CalibrationError(f"fixed weights must map loss names to weights, got {self.fixed!r}")
            object.__setattr__(self, "fixed", check_loss_weights(self.fixed, what="fixed weights"))


@dataclass(frozen=True)
class CoarseSettings:
    """The global stage: a vectorised grid of a cheap score around the start, then a local refinement.

    The cheap score of theta is the mean truncated distance from the projected points to the FLS mask plus the
    mean truncated distance from FLS target pixels to the nearest projected point (all targets jointly).

    Attributes:
        n_frames: frames (with targets, evenly spread) whose scores are summed.
        dy_half_range_m, dy_step_m: grid of d_y around the start, metres.
        psi_half_range, psi_step: grid of psi around the start, radians.
        s_r_half_range, s_r_step: grid of s_r around the start.
        s_alpha_half_range, s_alpha_step: grid of s_alpha around the start.
        n_points: cloud points per frame in the score (deterministic subsample).
        truncation_m: distances are capped at this many metres.
        n_candidates: best grid cells refined locally.
        brightness_weight: weight of the brightness term (``1 -`` the mean brightness credit of the projected
            points, :attr:`fls3d.calib.context.CoarseMaps.brightness`), which needs no detector mask; 0 switches
            it off. In the realistic world the mask terms alone put the coarse optimum 6-15 cm, 1-3 deg and
            1-3 % off the truth (the seabed band, texture patches and echo tails in the mask); with weight 3 it
            came within 0.1-7 cm, 0.1-1.8 deg, 0.4-1.3 % (docs/design/calib.md).
        brightness_blur_m: Gaussian smoothing of the FLS grey before its brightness rank, one sigma, metres.
        edge_weight: weight of the range-profile term (:func:`fls3d.calib.coarse.edge_profile`): per 1-degree
            azimuth bin, the cloud's nearest projected point against the FLS mask's leading edge. On a wall or
            hull the mask terms are flat along the structure (its echo fills the fan beyond the face); this term
            is what pins the slide (docs/design/calib.md, "Walls and hulls"). Only frames whose cloud has no
            floor use it (compact objects on a floor are held by the mask terms). 0 switches it off.
        edge_points: cloud points per frame in the range-profile term (it needs points in every bin).
    """

    n_frames: int = 6
    dy_half_range_m: float = 0.7
    dy_step_m: float = 0.06
    psi_half_range: float = math.radians(20.0)
    psi_step: float = math.radians(2.0)
    s_r_half_range: float = 0.12
    s_r_step: float = 0.04
    s_alpha_half_range: float = 0.1
    s_alpha_step: float = 0.1
    n_points: int = 160
    truncation_m: float = 0.3
    n_candidates: int = 4
    brightness_weight: float = 3.0
    brightness_blur_m: float = 0.03
    edge_weight: float = 3.0
    edge_points: int = 600

    def __post_init__(self) -> None:
        _positive(
            "CoarseSettings",
            dy_step_m=self.dy_step_m,
            psi_step=self.psi_step,
            s_r_step=self.s_r_step,
            s_alpha_step=self.s_alpha_step,
            truncation_m=self.truncation_m,
        )
        for name in ("dy_half_range_m", "psi_half_range", "s_r_half_range", "s_alpha_half_range"):
            if not getattr(self, name) >= 0:
                raise CalibrationError(f"CoarseSettings.{name} must be >= 0, got {getattr(self, name)}")
        if not (math.isfinite(self.edge_weight) and self.edge_weight >= 0):
            raise CalibrationError(f"CoarseSettings.edge_weight must be >= 0, got {self.edge_weight}")
        for name in ("n_frames", "n_points", "n_candidates", "edge_points"):
            if getattr(self, name) < 1:
                raise CalibrationError(f"CoarseSettings.{name} must be at least 1, got {getattr(self, name)}")


@dataclass(frozen=True)
class OptimizerSettings:
    """Per-frame Powell (scipy ``method="Powell"``, bounded).

    Attributes:
        box_px: half-width of the per-frame Powell box around its start, pixel units.
        xtol_px: Powell's ``xtol`` in pixel units.
        ftol: Powell's relative ``ftol``.
        max_evals: cap on loss evaluations per frame.
        dy_max_m: |d_y| bound of the whole problem, metres.
        psi_max: |psi| bound of the whole problem, radians.
        scale_min, scale_max: bounds of s_r and s_alpha.
        start_jitter_px: each frame's Powell starts this far (uniform in every search coordinate, pixel units,
            seeded by the frame's index) from the common start. From one common start Powell stopped near it on
            most frames (the loss is rugged at the 0.1-px scale), so the frames' spread measured the optimiser's
            step, not how well a frame pins theta down, and the interval was too narrow; from jittered starts
            the spread shows how wide each frame's basin is (docs/design/calib.md). 0 starts every frame at the
            common start.
        search: ``"powell"`` (default): scipy's bounded Powell as above. ``"compass"``: an opportunistic compass
            search in the same pixel basis and box (steps of ``compass_step_px`` along each axis, halved after a
            sweep without improvement until they fall below ``xtol_px / 2``, at most ``max_evals``): about half
            the evaluations a frame, with accuracy measured in docs/benchmarks.md ("Issue 8 speed, session 5").
            ``"quadratic"`` (an option, not default): a local quadratic model
            (:func:`fls3d.calib.optimize.quadratic_search`): each round scores 20 points around its centre (the
            centre, +-h on each axis, a 2^(4-1) factorial at +-h and 3 pair points), fits a full quadratic by
            least squares, scores its minimum within 2h (a trust-region step) and keeps the round's best point
            where that scores better; h halves each round. Its cost is fixed by ``quadratic_rounds`` (2 + 20 per
            round: 42 a frame at 2 rounds, against Powell's 72), so ``xtol_px``, ``ftol`` and ``max_evals`` do not
            apply to it; its accuracy cost in docs/benchmarks.md ("Issue 8 speed, session 9").
        compass_step_px: the compass search's first step, pixel units.
        quadratic_step_px: the quadratic search's first half-width h, pixel units (2.5: the measured setting).
        quadratic_rounds: the quadratic search's rounds.
    """

    box_px: float = 4.0
    xtol_px: float = 0.3
    ftol: float = 1.0e-3
    max_evals: int = 70
    dy_max_m: float = 2.0
    psi_max: float = math.radians(45.0)
    scale_min: float = 0.7
    scale_max: float = 1.4
    start_jitter_px: float = 2.0
    search: str = "powell"
    compass_step_px: float = 2.0
    quadratic_step_px: float = 2.5
    quadratic_rounds: int = 2

    def __post_init__(self) -> None:
        if self.search not in ("powell", "compass", "quadratic"):
            raise CalibrationError(f"optimizer search must be 'powell', 'compass' or 'quadratic', got {self.search!r}")
        if not (isinstance(self.quadratic_rounds, int) and self.quadratic_rounds >= 1):
            raise CalibrationError(f"quadratic_rounds must be an integer >= 1, got {self.quadratic_rounds!r}")
        if not 0 <= self.start_jitter_px <= self.box_px:
            raise CalibrationError(
                f"start_jitter_px must lie in [0, box_px = {self.box_px}], got {self.start_jitter_px}"
            )
        _positive(
            "OptimizerSettings",
            box_px=self.box_px,
            xtol_px=self.xtol_px,
            ftol=self.ftol,
            dy_max_m=self.dy_max_m,
            psi_max=self.psi_max,
            scale_min=self.scale_min,
            compass_step_px=self.compass_step_px,
            quadratic_step_px=self.quadratic_step_px,
        )
        if self.max_evals < 10:
            raise CalibrationError(f"max_evals must be at least 10, got {self.max_evals}")
        if not self.scale_max > self.scale_min:
            raise CalibrationError(f"scale_max ({self.scale_max}) must exceed scale_min ({self.scale_min})")


@dataclass(frozen=True)
class ConsolidationSettings:
    """Robust consolidation of the per-frame estimates.

    Attributes:
        mad_threshold: a frame whose estimate lies more than this many robust sigmas (1.4826 MAD) from the
            median in any parameter is rejected.
        mad_floor_px: the robust sigma of each parameter is at least this many pixel units (identical estimates
            would otherwise reject every frame that differs by a rounding error).
        n_bootstrap: bootstrap resamples of the median for the 95 % interval.
        seed: seed of the bootstrap.
        held_out_frames: at most this many frames score the start and the result (cross-fitted: each frame is
            scored with the median of the estimates of the other folds).
        folds: folds of the cross-fitting.
        independent_views: how many statistically independent views the frames amount to. The frames of one
            recording see one scene from nearly one viewpoint, so their errors are correlated and a bootstrap of
            the median (which assumes independent frames) is far too narrow: the reported interval is at least
            ``median +- 1.96 spread / sqrt(independent_views)``. 1 (the default) gives the range of a single
            frame's estimate; raise it only for recordings that circle the targets.
    """

    mad_threshold: float = 3.5
    mad_floor_px: float = 0.5
    n_bootstrap: int = 2000
    independent_views: float = 1.0
    seed: int = 0
    held_out_frames: int = 40
    folds: int = 5

    def __post_init__(self) -> None:
        _positive(
            "ConsolidationSettings",
            mad_threshold=self.mad_threshold,
            mad_floor_px=self.mad_floor_px,
            independent_views=self.independent_views,
        )
        if self.n_bootstrap < 100:
            raise CalibrationError(f"n_bootstrap must be at least 100, got {self.n_bootstrap}")
        if self.folds < 2:
            raise CalibrationError(f"folds must be at least 2, got {self.folds}")
        if self.held_out_frames < 1:
            raise CalibrationError(f"held_out_frames must be at least 1, got {self.held_out_frames}")


@dataclass(frozen=True)
class TimeOffsetSettings:
    """The lag scan of ``--time-offset auto``.

    Attributes:
        half_range_s: lags in ``[-half_range_s, half_range_s]`` are scanned first.
        step_s: grid step of the first scan, seconds.
        refine_step_s: grid step of the refinement around the best lag.
        n_frames: frames scored at each lag.
        max_widenings: how often the scan is widened (doubled) when the best lag lies on its edge.
    """

    half_range_s: float = 1.0
    step_s: float = 0.05
    refine_step_s: float = 0.01
    n_frames: int = 16
    max_widenings: int = 2

    def __post_init__(self) -> None:
        _positive(
            "TimeOffsetSettings", half_range_s=self.half_range_s, step_s=self.step_s, refine_step_s=self.refine_step_s
        )
        if self.n_frames < 1:
            raise CalibrationError(f"time offset n_frames must be at least 1, got {self.n_frames}")
        if self.max_widenings < 0:
            raise CalibrationError(f"max_widenings must be >= 0, got {self.max_widenings}")


@dataclass(frozen=True)
class RefineSettings:
    """Joint refinement: one bounded Powell on the mean loss of several frames, from the median of the frames.

    Each frame's Powell stops after ``OptimizerSettings.max_evals`` evaluations on a single, noisy frame, and
    the median of such estimates drifts along the scene's weak direction (d_y, psi and s_alpha trade off when
    the targets span a narrow bearing). The mean loss of many frames is smoother and its optimum sits at the
    truth, so a last joint search from the median removes that drift (measured in docs/design/calib.md).

    Attributes:
        n_frames: frames in the joint loss, spread evenly over the recording (0 switches the stage off).
        box_px: half-width of the search box around the median, pixel units.
        xtol_px: Powell's ``xtol`` in pixel units.
        max_evals: cap on evaluations of the joint loss.
        psi_polish_px: half-span, psi pixel units, of the last polish along psi alone (default 1.0; 0: off,
            main's path before session 9): the joint loss
            at 9 evenly spaced psi values through the estimate, the others held, and psi moved to the
            least-squares parabola's vertex (kept inside the span; nothing moves where it opens downwards). The
            mean loss is flat and rugged near its optimum, and Powell stops where a ripple is. Not on the wall /
            hull path, whose valley search takes its place (docs/design/calib.md, "Issue 10 wall valley,
            session 9").
        structure_restarts: on the wall / hull path, how many more Powell searches of the joint loss start
            where the previous one stopped, as long as each still lowers it (default 0: one search, main's path;
            2 is the measured option). Powell stops on the rugged mean loss of a wall when one sweep's line
            searches gain next to nothing; a fresh start along the basis goes on (random wall seed 106: s_alpha
            -1.98 % -> -0.42 %, but d_y +1.9 -> +2.7 cm; docs/design/calib.md, "Issue 10 wall, session 10").
        structure_face_only: on the wall / hull path, the joint refinement and the valley search read only the
            points within ``CloudSelectionSettings.face_band_m`` of the face plane or behind it (the points in
            front of the face, which hold the slide along the wall for the earlier stages but shift the
            valley's floor, left out); frames without a face plane keep every point. Default off (main's path);
            measured in docs/design/calib.md, "Issue 10 wall, session 11".
    """

    n_frames: int = 16
    box_px: float = 8.0
    xtol_px: float = 0.05
    max_evals: int = 200
    psi_polish_px: float = 1.0
    structure_restarts: int = 0
    structure_face_only: bool = False

    def __post_init__(self) -> None:
        if self.n_frames < 0:
            raise CalibrationError(f"refine n_frames must be >= 0, got {self.n_frames}")
        _positive("RefineSettings", box_px=self.box_px, xtol_px=self.xtol_px)
        if self.max_evals < 10:
            raise CalibrationError(f"refine max_evals must be at least 10, got {self.max_evals}")
        if not (math.isfinite(self.psi_polish_px) and self.psi_polish_px >= 0):
            raise CalibrationError(f"refine psi_polish_px must be finite and >= 0, got {self.psi_polish_px}")
        if self.structure_restarts < 0:
            raise CalibrationError(f"refine structure_restarts must be >= 0, got {self.structure_restarts}")


@dataclass(frozen=True)
class CalibrationSettings:
    """Everything that shapes a calibration; JSON-compatible through :meth:`to_dict`.

    ``bridge`` is the joint search from the coarse theta that gives every frame its start, ``psf_check`` the joint
    search under the other image-formation model that widens the interval (``n_frames = 0`` switches either off;
    :mod:`fls3d.calib.pipeline`, docs/design/calib.md).
    """

    fls: FlsContourSettings = field(default_factory=FlsContourSettings)
    cloud_contours: CloudContourSettings = field(default_factory=CloudContourSettings)
    selection: CloudSelectionSettings = field(default_factory=CloudSelectionSettings)
    losses: LossSettings = field(default_factory=LossSettings)
    weights: WeightSettings = field(default_factory=WeightSettings)
    coarse: CoarseSettings = field(default_factory=CoarseSettings)
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    consolidation: ConsolidationSettings = field(default_factory=ConsolidationSettings)
    refine: RefineSettings = field(default_factory=RefineSettings)
    bridge: RefineSettings = field(
        default_factory=lambda: RefineSettings(n_frames=6, box_px=24.0, xtol_px=0.3, max_evals=150)
    )
    psf_check: RefineSettings = field(
        default_factory=lambda: RefineSettings(n_frames=6, box_px=8.0, xtol_px=0.1, max_evals=100)
    )
    time_offset: TimeOffsetSettings = field(default_factory=TimeOffsetSettings)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (tuples become lists) of every setting."""
        plain: dict[str, Any] = _plain(dataclasses.asdict(self))
        return plain

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], *, source: str = "settings") -> CalibrationSettings:
        """Inverse of :meth:`to_dict` (a run's own settings, e.g. from ``calibration.json``).

        Keys this version does not know are refused (they would silently change nothing); keys it has and the
        table lacks keep their defaults, so settings written by an older version still read.
        """
        built = _from_plain(cls, table, source)
        assert isinstance(built, CalibrationSettings)
        return built


def _from_plain(kind: type[Any], table: Any, where: str) -> Any:
    if not isinstance(table, Mapping):
        raise CalibrationError(f"{where}: expected a table, got {table!r}")
    hints = typing.get_type_hints(kind)
    fields = {item.name: item for item in dataclasses.fields(kind)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise CalibrationError(f"{where}: unknown setting(s) {', '.join(map(str, unknown))}")
    values: dict[str, Any] = {}
    for name, value in table.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(hint, type):
            values[name] = _from_plain(hint, value, f"{where}.{name}")
        elif isinstance(value, list):
            values[name] = tuple(value)  # every sequence setting is a tuple (to_dict wrote it as a list)
        else:
            values[name] = value
    try:
        return kind(**values)
    except (Fls3dError, TypeError, ValueError) as error:
        raise CalibrationError(f"{where}: {error}") from error


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value
