"""The verdict of a calibration run: ``pass``, ``warn`` or ``fail``, with the reasons.

A confident wrong calibration is the worst result fls3d can give, so every run ends with a verdict that rests
on measured checks (:mod:`fls3d.calib.checks` and the pipeline's own figures):

* the Table II overlap (coverage) at the result, with the whole-target FLS mask of ``fls3d evaluate``;
* the estimate on, or within a small margin of, a bound of the search;
* the share of the frames with an estimate that agree with the median (the consolidation's inliers);
* the held-out check (the result must score better than the start on frames it was not fitted on);
* the negative control (the true pairing must fit clearly better than a shuffled one);
* the setup checks: a mirrored image / an image flipped in range / the other cloud convention (or a 3D sonar
  mounted upside down) / z negated alone, a wrong display range or aperture, a wrong time offset;
* the drift of the per-frame estimates with time (:mod:`fls3d.calib.trend`): a pairing that goes wrong over the
  recording (clock drift, clouds out of order, a wrong offset) or a mount that moved.

A failed check that names its fix (re-extract with ``--fls-mirror``, ``--cloud-frame``, ``--range-max``, give
``--time-offset``) makes the verdict ``fail``: the calibration of a wrong setup is wrong, however narrow its
interval. The thresholds live in :class:`VerdictThresholds`; each default is set from the figures measured on
good and broken simulated runs by ``benchmarks/accuracy_verdict.py`` (see ``docs/design.md``, "Verdict", and
``docs/benchmarks.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from fls3d.calib.checks import CONTRAST_SHIFTS, MirrorCheck, Overlap, SetupChecks
from fls3d.calib.errors import CalibrationError
from fls3d.calib.trend import TREND_MIN_FRAMES, TREND_PARAMETERS, FrameTrend

__all__ = ["SLIDE_NEAR_SHARE", "VERDICT_STATUSES", "Verdict", "VerdictThresholds", "judge"]

# The lateral-slide check's near shift of d_y as a share of the FLS range and, where it is shorter, of the check
# scale (fls3d.calib.checks.check_scale_m: three times the targets' range); the worse ratio counts. 0.25 m on the
# 6 m fan it was measured on.
SLIDE_NEAR_SHARE = 0.25 / 6.0

# the largest wrong-theta shifts of the overlap contrast, as the reason quotes them
_SHIFT_DY_SHARE = max(abs(dy) for dy, _ in CONTRAST_SHIFTS)
_SHIFT_PSI = max(abs(dpsi) for _, dpsi in CONTRAST_SHIFTS)

VerdictStatus = Literal["pass", "warn", "fail"]
VERDICT_STATUSES: tuple[VerdictStatus, ...] = ("pass", "warn", "fail")
"""The verdicts, from best to worst."""


@dataclass(frozen=True)
class VerdictThresholds:
    """Where each check turns a run into ``warn`` or ``fail`` (measured figures in ``docs/design.md``).

    Attributes:
        coverage_fail, coverage_warn: Table II coverage at the result below which the run fails / warns (no warn
            band by default: accurate realistic runs score 0.19-0.25, so the target coverage warns instead); the
            fail holds only where the target contrast is below ``target_contrast_rescue``.
        target_coverage_fail, target_coverage_warn: the share of the run's own FLS target mask covered by the
            cloud at the result (:class:`~fls3d.calib.checks.Overlap`) below which the run fails / warns.
        coverage_floor, target_coverage_floor: below these the two coverages fail whatever the contrast (the
            cloud covers next to nothing).
        target_contrast_rescue: the target coverage at the result over the best target coverage at deliberately
            wrong thetas (:attr:`~fls3d.calib.checks.Overlap.target_contrast`) from which a coverage between
            its floor and its fail threshold is no fail: the fit is specific to where the targets are, so the
            coverage is low because of the image (floor texture in the Table II mask), not the pairing (good
            realistic runs 7.6-25, unrelated or mistimed clouds 0.7-2.7).
        target_contrast_fail: a target contrast below this fails at any coverage (the cloud covers the targets
            no better at the result than beside it; good runs >= 4.4, the clean world's being the lowest).
        bound_margin: share of a parameter's bound range within which an estimate counts as on the bound.
        agree_fail, agree_warn: share of the frames with an estimate that entered the median.
        frames_warn: fewer frames than this in the median warn (too few for the interval: the bootstrap over
            3 frames has only 10 distinct resamples).
        control_warn, control_fail: negative control ratio (true / shuffled coarse score) above which the
            pairing does not fit clearly better than a shuffled one (warn), or no better at all (fail); only
            counted when the control is informative (the clouds move between the swapped frames).
        mirror_ratio: an alternative setup's (mirrored image, image flipped in range, other cloud convention, z
            negated) coarse score over the run's own setup's, both optima of the same search on the same frames,
            below which it fits better (session 6: good runs' alternatives >= 1.28; the right alternative of a
            broken run 0.76-0.89; session 11: good runs' range flip 2.1-2.6, a flipped recording's 0.36);
        alternative_contrast: ... and only when the alternative's target contrast at its own optimum reaches this
            (:attr:`~fls3d.calib.checks.MirrorCheck.contrast`: the right alternative of a broken run 13-15, a
            wrong one that scores well 0.8-2.1), so that neither an unrelated cloud nor a floor blanketing the fan
            names a fix.
        specific_warn, specific_fail: the larger of the mirror and convention ratios below which the run's own
            setup fits hardly better than both wrong ones (warn) or no better (fail): the image and the clouds do
            not pin each other down, as with clouds of another recording seen from a static vehicle, where the
            negative control cannot tell (session 6, like-with-like ratios: good runs 1.11-1.63, unrelated
            clouds 0.90-0.99 realistic; docs/design.md, "Issue 11 verdict, session 6"). Counted only where the
            result's target contrast is below ``target_contrast_rescue`` (the overlap shows no specific fit).
        range_ratio: the wide range-scale search's score over the normal one below which it fits clearly better.
        range_min_change: ... and only when its ``s_r`` differs from the run's by more than this.
        range_contrast: ... and only when the target contrast at the wide search's optimum reaches this and the
            run's own (at its coarse theta, same contexts): with targets in the near part of the fan a scale of
            1.8-1.9 lays the cloud on the seabed band beyond them and scores better without fitting (session 11,
            realistic, blocks 1.5-2.5 m: wide contrast 1.18-1.20 against the run's 1.44-2.09; a wrong
            ``--range-max``: 6.8 against 0.37; docs/design.md, "Near targets and the range check").
        s_r_warn: a final ``|s_r - 1|`` above this warns (with the implied display range).
        azimuth_ratio: the wide azimuth-scale search's score over the normal one below which it fits clearly better.
        azimuth_min_change: ... and only when its ``s_alpha`` differs from the run's by more than this.
        s_alpha_warn: a final ``|s_alpha - 1|`` above this warns (with the implied azimuth field of view).
        footprint_share: the images' content spanning an aperture that differs from the stated ``hfov`` by more
            than this share of it (and by more than 5 deg) warns: ``--fls-hfov`` is wrong for drawn fan images.
        offset_ratio: the best lag's score over the given lag's below which another offset fits clearly better.
        offset_min_change_s: ... and only when it differs from the given one by more than this many seconds.
        slide_warn, slide_fail: the lateral-slide ratio (the share of the objective's depth that it keeps with
            d_y moved :data:`SLIDE_NEAR_SHARE` of the range either way, on the held-out frames, and of
            :func:`~fls3d.calib.checks.check_scale_m` where that is shorter: the worse counts) above which d_y is
            poorly (warn) or not (fail) determined: a structure that looks the same slid sideways, such as a long wall.
        trend_rho_warn, trend_sigma_warn, trend_interval_warn: the per-frame estimates of d_y or psi drift with
            time (:class:`~fls3d.calib.trend.FrameTrend`) when all three hold: ``|rho|`` against the frames'
            stamps at least ``trend_rho_warn``, the drift across the recording at least ``trend_sigma_warn``
            times the per-frame scatter about the trend, and at least ``trend_interval_warn`` times the width of
            the reported 95 % interval (a significant but tiny trend does not warn); ``trend_interval_fail``:
            from this many interval widths the drift fails. Only d_y and psi (the mount's pose) are tested: the
            scales follow the image formation, which changes with the range the targets are seen at. Measured on
            90 good runs of both worlds (largest |rho| 0.58, drift 0.448 x the interval: clean t2 seed 109) and the
            clean world's reversed lively clouds (0.74 / 0.51, 20 cm off): docs/benchmarks.md, "Issue 11 verdict,
            session 7".
        trend_min_frames: with fewer frames in the median the trend is not tested (no power) and the figures say so.
        beyond_aperture_warn: share of the cloud's points beyond the FLS's aperture (in the 3D sonar's azimuth)
            above which the run warns: a fan narrower than the 3D sonar's view is less certain.
    """

    coverage_fail: float = 0.2
    coverage_warn: float = 0.2
    target_coverage_fail: float = 0.1
    target_coverage_warn: float = 0.1
    coverage_floor: float = 0.12
    target_coverage_floor: float = 0.05
    target_contrast_rescue: float = 4.0
    target_contrast_fail: float = 1.5
    bound_margin: float = 0.02
    agree_fail: float = 0.5
    agree_warn: float = 0.7
    frames_warn: float = 5.0
    control_warn: float = 0.8
    control_fail: float = 0.9
    mirror_ratio: float = 1.0
    alternative_contrast: float = 4.0
    specific_warn: float = 1.25
    specific_fail: float = 1.1
    range_ratio: float = 0.8
    range_min_change: float = 0.1
    range_contrast: float = 1.5
    s_r_warn: float = 0.15
    azimuth_ratio: float = 0.8
    azimuth_min_change: float = 0.1
    s_alpha_warn: float = 0.15
    footprint_share: float = 0.1
    offset_ratio: float = 0.7
    offset_min_change_s: float = 0.25
    slide_warn: float = 0.45
    slide_fail: float = 0.6
    trend_rho_warn: float = 0.65
    trend_sigma_warn: float = 2.5
    trend_interval_warn: float = 0.45
    trend_interval_fail: float = 1.0
    trend_min_frames: float = float(TREND_MIN_FRAMES)
    beyond_aperture_warn: float = 0.12

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise CalibrationError(f"VerdictThresholds.{name} must be a finite number >= 0, got {value!r}")
        if (
            self.coverage_fail > self.coverage_warn
            or self.target_coverage_fail > self.target_coverage_warn
            or self.coverage_floor > self.coverage_fail
            or self.target_coverage_floor > self.target_coverage_fail
            or self.target_contrast_fail > self.target_contrast_rescue
            or self.agree_fail > self.agree_warn
            or self.slide_warn > self.slide_fail
            or self.specific_fail > self.specific_warn
            or self.trend_interval_warn > self.trend_interval_fail
        ):
            raise CalibrationError("VerdictThresholds: each fail threshold must not exceed its warn threshold")


@dataclass(frozen=True)
class Verdict:
    """The outcome of :func:`judge`.

    Attributes:
        status: ``"pass"``, ``"warn"`` or ``"fail"`` (the worst of the checks).
        reasons: one sentence per check that did not pass, worst first; each names its fix where there is one.
        figures: the measured value of every check (JSON-compatible; NaN becomes ``None`` in :meth:`to_dict`).
    """

    status: VerdictStatus
    reasons: tuple[str, ...]
    figures: dict[str, float | bool | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in VERDICT_STATUSES:
            raise CalibrationError(f"verdict status must be one of {VERDICT_STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict[str, Any]:
        """``{"status", "reasons", "figures"}`` (plain JSON)."""
        figures = {
            name: (None if isinstance(value, float) and not math.isfinite(value) else value)
            for name, value in self.figures.items()
        }
        return {"status": self.status, "reasons": list(self.reasons), "figures": figures}


def judge(
    *,
    theta: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    overlap: Overlap,
    frames_used: int,
    frames_estimated: int,
    loss_start: float,
    loss_final: float,
    start_is_identity: bool,
    checks: SetupChecks | None,
    range_max_m: float,
    hfov: float = math.radians(130.0),
    cloud_convention: str | None = None,
    slide_ratio: float = math.nan,
    trend: FrameTrend | None = None,
    thresholds: VerdictThresholds | None = None,
    beyond_aperture: float = math.nan,
) -> Verdict:
    """Combine the checks of a run into a verdict (module docstring).

    Args:
        theta: ``(4,)`` the final theta ``[d_y m, psi rad, s_r, s_alpha]``.
        lower, upper: ``(4,)`` the bounds of the search.
        overlap: Table II overlap at ``theta``.
        frames_used: frames whose estimate entered the median.
        frames_estimated: frames with an estimate (not skipped).
        loss_start, loss_final: mean held-out loss of the start and of the result (NaN when not measured).
        start_is_identity: the start was identity (a user's start may already be right: then an equal held-out
            loss is no warning sign).
        checks: the setup checks and negative control (``None`` when switched off).
        range_max_m: the FLS display range the run used, metres.
        hfov: the FLS azimuth field of view the run used, radians.
        cloud_convention: the clouds' convention as the reader recorded it (``"flu"``/``"frd"``), if known.
        slide_ratio: the lateral-slide ratio of the held-out frames (:class:`VerdictThresholds`; NaN: not measured).
        trend: the per-frame estimates against time (:func:`~fls3d.calib.trend.frame_trend`; ``None``: not measured).
        thresholds: the thresholds (defaults: :class:`VerdictThresholds`).
        beyond_aperture: share of the cloud's points beyond the FLS's aperture in the 3D sonar's own azimuth
            (:func:`~fls3d.calib.checks.beyond_aperture_share`; NaN: not measured).
    """
    limits = thresholds or VerdictThresholds()
    fails: list[str] = []
    unspecific: list[str] = []
    unspecific_warns: list[str] = []
    warns: list[str] = []
    figures: dict[str, float | bool | None] = {
        "coverage": overlap.coverage,
        "iou": overlap.iou,
        "overlap_frames": float(overlap.n_frames),
        "agree_share": frames_used / frames_estimated if frames_estimated else math.nan,
    }
    names = ("d_y", "psi", "s_r", "s_alpha")

    if checks is not None and checks.mirror is not None:
        # the run's setup being hardly specific is the symptom of most broken setups: its reason goes after
        # those of the checks that name a fix (a wrong range, offset, aperture), so the fix is read first
        _judge_setup(
            checks.mirror,
            limits,
            cloud_convention,
            figures,
            fails,
            unspecific,
            unspecific_warns,
            overlap_contrast=overlap.target_contrast,
        )
    if checks is not None and checks.range_scale is not None:
        wide = checks.range_scale
        figures["range_ratio"] = wide.ratio
        figures["range_s_r"] = wide.s_r
        figures["range_contrast"] = wide.contrast
        figures["range_own_contrast"] = wide.own_contrast
        far = abs(wide.s_r - float(theta[2])) > limits.range_min_change or abs(wide.s_r - 1.0) > limits.s_r_warn
        # NaN contrasts (checks measured before they were recorded) keep the score rule alone
        specific = not math.isfinite(wide.contrast) or (
            wide.contrast >= limits.range_contrast
            and not (math.isfinite(wide.own_contrast) and wide.contrast < wide.own_contrast)
        )
        if wide.ratio < limits.range_ratio and far and specific:
            contrast_shown = (
                f", target contrast {wide.contrast:.1f} against the run's {wide.own_contrast:.1f}"
                if math.isfinite(wide.contrast) and math.isfinite(wide.own_contrast)
                else ""
            )
            fails.append(
                f"a range scale s_r = {wide.s_r:.2f}, far from 1, fits clearly better (score ratio "
                f"{wide.ratio:.2f}{contrast_shown}): the FLS display range is probably about "
                f"{wide.implied_range_m:.1f} m, not {range_max_m:g} m; check --range-max (of extract or calibrate)"
            )
    if checks is not None and checks.azimuth_scale is not None:
        wide_alpha = checks.azimuth_scale
        figures["azimuth_ratio"] = wide_alpha.ratio
        figures["azimuth_s_alpha"] = wide_alpha.s_alpha
        far = (
            abs(wide_alpha.s_alpha - float(theta[3])) > limits.azimuth_min_change
            or abs(wide_alpha.s_alpha - 1.0) > limits.s_alpha_warn
        )
        if wide_alpha.ratio < limits.azimuth_ratio and far:
            fails.append(
                f"an azimuth scale s_alpha = {wide_alpha.s_alpha:.2f}, far from 1, fits clearly better (score ratio "
                f"{wide_alpha.ratio:.2f}): the FLS azimuth field of view is probably about "
                f"{math.degrees(wide_alpha.implied_hfov):.0f} deg, not {math.degrees(hfov):.0f} deg; check "
                "--fls-hfov (of extract)"
            )
    if checks is not None and checks.footprint is not None:
        drawn = checks.footprint
        figures["footprint_hfov_deg"] = math.degrees(drawn.implied_hfov)
        gap = abs(drawn.implied_hfov - drawn.stated_hfov)
        if gap > max(limits.footprint_share * drawn.stated_hfov, math.radians(5.0)):
            side = "beyond the stated fan" if drawn.implied_hfov > drawn.stated_hfov else "only on part of the fan"
            warns.append(
                f"the FLS images hold content over about {math.degrees(drawn.implied_hfov):.0f} deg of azimuth, "
                f"{side} of {math.degrees(drawn.stated_hfov):.0f} deg: the aperture given is probably wrong; "
                f"re-extract with --fls-hfov {math.degrees(drawn.implied_hfov):.0f} (the result may still hold: "
                "the fan image's pixels keep their geometry, only the fan's edge moves)"
            )
    if checks is not None and checks.offset is not None:
        lag = checks.offset
        figures["offset_ratio"] = lag.ratio
        figures["offset_best_s"] = lag.best_s
        if lag.ratio < limits.offset_ratio and abs(lag.best_s - lag.given_s) > limits.offset_min_change_s:
            fails.append(
                f"a time offset of about {lag.best_s:+.2f} s fits clearly better than the {lag.given_s:+.2f} s used "
                f"(score ratio {lag.ratio:.2f}): rerun with --time-offset {lag.best_s:.2f} or --time-offset auto"
            )
    if checks is not None and checks.control is not None:
        control = checks.control
        figures["control_ratio"] = control.ratio
        figures["control_motion_m"] = control.motion_m
        figures["control_informative"] = control.informative
        if control.informative and control.ratio > limits.control_warn:
            (fails if control.ratio > limits.control_fail else warns).append(
                f"negative control: the true pairing fits hardly better than clouds paired with pings far away in "
                f"time (score ratio {control.ratio:.2f} > {limits.control_warn}): the data may not determine the "
                "calibration. Are the FLS and the clouds from the same recording, with the right time base?"
            )
    figures["target_coverage"] = overlap.target_coverage
    figures["contrast"] = overlap.contrast
    figures["target_contrast"] = overlap.target_contrast
    # The overlap's absolute figures depend on how much of the FLS mask any cloud can cover (floor texture in the
    # Table II mask: accurate realistic runs score 0.19-0.25 against 0.11-0.17 for unrelated clouds), so a low one
    # is a fail only where the target contrast (the same frames at wrong thetas) does not show a fit specific to
    # the targets; below the floors no contrast can rescue it (docs/design.md, "Issue 11 verdict, session 5").
    contrast = overlap.target_contrast
    # the shifts of the contrast and the slide check are shares of the targets' scale (checks.check_scale_m)
    shift_scale = overlap.scale_m if math.isfinite(overlap.scale_m) else range_max_m
    figures["check_scale_m"] = shift_scale
    figures["whole_target_percentile"] = overlap.whole_percentile
    specific = math.isfinite(contrast) and contrast >= limits.target_contrast_rescue
    rescued = (
        f" (a fit specific to the targets rescues a coverage down to {limits.coverage_floor} / "
        f"{100 * limits.target_coverage_floor:.0f} %: target contrast {contrast:.1f} >= "
        f"{limits.target_contrast_rescue:g}; it is {contrast:.1f} here)"
        if math.isfinite(contrast)
        else ""
    )
    if math.isfinite(overlap.coverage):
        if overlap.coverage < limits.coverage_floor or (overlap.coverage < limits.coverage_fail and not specific):
            fails.append(
                f"Table II coverage at the result is {overlap.coverage:.2f} (< {limits.coverage_fail}): the cloud "
                f"does not cover the FLS targets{rescued}"
            )
        elif limits.coverage_fail <= overlap.coverage < limits.coverage_warn:
            warns.append(f"Table II coverage at the result is only {overlap.coverage:.2f} (< {limits.coverage_warn})")
    if math.isfinite(overlap.target_coverage):
        low = overlap.target_coverage < limits.target_coverage_fail
        if overlap.target_coverage < limits.target_coverage_floor or (low and not specific):
            fails.append(
                f"the cloud covers only {100 * overlap.target_coverage:.0f} % of the FLS targets at the result "
                f"(< {100 * limits.target_coverage_fail:.0f} %): the cloud and the image do not show the same "
                "objects here. Are they from the same recording, with the right time base? (Or the FLS image is "
                f"too poor to show the targets: turbid water, a low gain; then the overlay pictures show it){rescued}"
            )
        elif limits.target_coverage_fail <= overlap.target_coverage < limits.target_coverage_warn:
            warns.append(
                f"the cloud covers only {100 * overlap.target_coverage:.0f} % of the FLS targets at the result "
                f"(< {100 * limits.target_coverage_warn:.0f} %)"
            )
    if math.isfinite(contrast) and contrast < limits.target_contrast_fail:
        fails.append(
            f"the cloud covers the FLS targets hardly better at the result than beside it (with d_y moved "
            f"{_SHIFT_DY_SHARE * shift_scale:.2g} m or psi {math.degrees(_SHIFT_PSI):.0f} deg: ratio {contrast:.1f} "
            f"< {limits.target_contrast_fail:g}): the fit is not specific to where the targets are. Are the FLS "
            "and the clouds from the same recording, with the right time base?"
        )
    if not (math.isfinite(overlap.coverage) or math.isfinite(overlap.target_coverage)):
        warns.append("no frame could be scored for the Table II overlap")
    span = np.asarray(upper, dtype=np.float64) - np.asarray(lower, dtype=np.float64)
    on_bound = (theta - lower <= limits.bound_margin * span) | (upper - theta <= limits.bound_margin * span)
    for name, flag, value in zip(names, on_bound, theta, strict=True):
        if flag:
            shown = f"{math.degrees(value):+.1f} deg" if name == "psi" else f"{value:+.3f}"
            fails.append(
                f"{name} = {shown} lies on a bound of the search: the data pushed it as far as allowed, so it is "
                "not an estimate"
            )
    share = figures["agree_share"]
    if isinstance(share, float) and math.isfinite(share):
        if share < limits.agree_fail:
            fails.append(f"only {frames_used} of {frames_estimated} frames agree with the median ({100 * share:.0f} %)")
        elif share < limits.agree_warn:
            warns.append(f"only {frames_used} of {frames_estimated} frames agree with the median ({100 * share:.0f} %)")
    if 0 < frames_used < limits.frames_warn:
        warns.append(
            f"only {frames_used} frame{'s' if frames_used > 1 else ''} entered the median: too few for the "
            f"interval to mean much; calibrate on more frames (at least {limits.frames_warn:g}; 20 or more "
            "with the targets seen from several positions)"
        )
    if abs(float(theta[2]) - 1.0) > limits.s_r_warn:
        warns.append(
            f"s_r = {float(theta[2]):.3f} is far from 1: the FLS display range may be wrong (the scale implies "
            f"{range_max_m / float(theta[2]):.1f} m against the {range_max_m:g} m used); check --range-max"
        )
    if abs(float(theta[3]) - 1.0) > limits.s_alpha_warn:
        warns.append(
            f"s_alpha = {float(theta[3]):.3f} is far from 1: the FLS azimuth field of view may be wrong (the scale "
            f"implies {math.degrees(hfov / float(theta[3])):.0f} deg against the {math.degrees(hfov):.0f} deg used); "
            "check --fls-hfov (of extract)"
        )
    figures["loss_start"] = loss_start
    figures["loss_final"] = loss_final
    if math.isfinite(loss_start) and math.isfinite(loss_final) and loss_final >= loss_start and start_is_identity:
        warns.append(
            f"on held-out frames the result does not score better than the start (loss {loss_final:.4g} vs "
            f"{loss_start:.4g})"
        )
    figures["slide_ratio"] = slide_ratio
    if math.isfinite(slide_ratio) and slide_ratio > limits.slide_warn:
        message = (
            f"d_y is {'not' if slide_ratio > limits.slide_fail else 'poorly'} determined: with d_y moved "
            f"{' or '.join(f'{SLIDE_NEAR_SHARE * scale:.2g}' for scale in sorted({shift_scale, range_max_m}))} m "
            f"either way the objective keeps {100 * slide_ratio:.0f} % of its depth on the held-out frames (a "
            "structure that looks the same slid sideways, such as a long wall); the estimate may be far off: add "
            "frames with distinct objects in view or give a measured --init"
        )
        (fails if slide_ratio > limits.slide_fail else warns).append(message)
    if trend is not None:
        _judge_trend(trend, limits, figures, fails, warns)
    if math.isfinite(beyond_aperture):
        figures["beyond_aperture"] = beyond_aperture
        if beyond_aperture > limits.beyond_aperture_warn:
            # Measured (docs/design/calib.md, session 10): through a 70 deg fan over the blocks scene the search
            # ended 11-17 cm off with every check content before the narrow-fan start rule (calib.start_pick);
            # with it 0.2-1.9 cm, once with the truth outside the interval: a narrow fan is less certain
            warns.append(
                f"{100 * beyond_aperture:.0f} % of the 3D sonar's points lie beyond the FLS's "
                f"{math.degrees(hfov):.0f} deg aperture (in the 3D sonar's own azimuth): the fan cuts objects the "
                "cloud still shows, which can pull psi and s_alpha onto the wrong blobs (on simulated blocks seen "
                "through a 70 deg fan the result was 0.2-1.9 cm off, once outside its interval); check the overlays"
            )
    fails += unspecific
    warns += unspecific_warns
    status: VerdictStatus = "fail" if fails else ("warn" if warns else "pass")
    return Verdict(status=status, reasons=tuple(fails + warns), figures=figures)


def _judge_setup(
    mirror: MirrorCheck,
    limits: VerdictThresholds,
    cloud_convention: str | None,
    figures: dict[str, float | bool | None],
    fails: list[str],
    unspecific: list[str],
    unspecific_warns: list[str],
    *,
    overlap_contrast: float = math.nan,
) -> None:
    """The mirror, convention and z alternatives (:class:`~fls3d.calib.checks.MirrorCheck`): name the one that
    fits clearly better (in ``fails``), or say that the run's own setup is hardly better than both wrong ones (a
    fail in ``unspecific`` or a warn in ``unspecific_warns``, which the verdict lists after the other fails and
    warns). The latter is a fallback for when the overlap cannot show a specific fit: where the result's own
    target contrast (``overlap_contrast``) reaches ``target_contrast_rescue``, the cloud covers the targets where
    they are and not beside them, and the cheap scores' ratios do not overrule that (realistic good seed 111:
    ratios 1.11 / 1.01, target contrast 8.6, accurate to 1.4 cm)."""
    figures["mirror_ratio"] = mirror.ratio
    figures["convention_ratio"] = mirror.convention_ratio
    figures["zflip_ratio"] = mirror.zflip_ratio
    figures["mirror_contrast"] = mirror.contrast
    figures["convention_contrast"] = mirror.convention_contrast
    figures["zflip_contrast"] = mirror.zflip_contrast
    figures["rangeflip_ratio"] = mirror.rangeflip_ratio
    figures["rangeflip_contrast"] = mirror.rangeflip_contrast
    figures["setup_contrast"] = mirror.base_contrast
    figures["median_z_m"] = mirror.median_z_m
    other = "frd" if cloud_convention == "flu" else "flu" if cloud_convention == "frd" else "flu or frd"

    def fits(ratio: float, contrast: float) -> bool:
        # a better score alone is no proof (a cloud with its floor left in blankets the fan and scores well
        # anywhere): the alternative must also cover the targets specifically (a contrast not measured proves nothing)
        specific = math.isfinite(contrast) and contrast >= limits.alternative_contrast
        return math.isfinite(ratio) and ratio < limits.mirror_ratio and specific

    def figures_of(ratio: float, contrast: float) -> str:
        shown = (
            f", target contrast {contrast:.1f} >= {limits.alternative_contrast:g}" if math.isfinite(contrast) else ""
        )
        return f"coarse score ratio {ratio:.2f} < {limits.mirror_ratio:g}{shown}"

    candidates = []
    if fits(mirror.ratio, mirror.contrast):
        candidates.append(("mirror", mirror.contrast))
    if fits(mirror.convention_ratio, mirror.convention_contrast):
        candidates.append(("convention", mirror.convention_contrast))
    if fits(mirror.zflip_ratio, mirror.zflip_contrast):
        candidates.append(("zflip", mirror.zflip_contrast))
    if fits(mirror.rangeflip_ratio, mirror.rangeflip_contrast):
        candidates.append(("rangeflip", mirror.rangeflip_contrast))
    convention = (
        f"the clouds in the other convention (y and z negated) fit clearly better "
        f"({figures_of(mirror.convention_ratio, mirror.convention_contrast)}): re-extract with --cloud-frame {other}, "
        "or, if the 3D sonar is mounted upside down (rolled 180 deg) and its driver does not say so, rotate its "
        "clouds by 180 deg about x (the same y and z negated)"
    )
    mirrored = (
        f"the FLS image mirrored left-right fits clearly better ({figures_of(mirror.ratio, mirror.contrast)}): "
        "starboard is drawn on the left; re-extract with --fls-mirror"
    )
    if candidates:
        names = {name for name, _ in candidates}
        best = max(candidates, key=lambda item: item[1] if math.isfinite(item[1]) else -math.inf)[0]
        # In the paper's model (no z) a mirrored image and the other convention are alike; where both fit and
        # their target contrasts do not tell them apart (no floor to blanket the fan), the clouds' height does:
        # FRD puts the floor and the targets below the sonar.
        # (only between those two, and only when one of them is the best: an image flipped in range that fits far
        # better makes both score better too, realistic rangeflip seed 201: ratios 0.92 / 0.97 / 0.36)
        paired = [value for name, value in candidates if name in ("mirror", "convention") and math.isfinite(value)]
        alike = (
            best in ("mirror", "convention")
            and {"mirror", "convention"} <= names
            and (len(paired) < 2 or max(paired) < 2 * min(paired))
        )
        if alike:
            if math.isfinite(mirror.median_z_m) and mirror.median_z_m < 0:
                fails.append(f"{convention} (the points lie mostly above the sonar, z < 0; or --fls-mirror)")
            else:
                fails.append(f"{mirrored} (or, if the clouds are in the other convention, --cloud-frame {other})")
        elif best == "convention":
            fails.append(convention)
        elif best == "mirror":
            fails.append(mirrored)
        elif best == "rangeflip":
            fails.append(
                "the FLS image flipped in range fits clearly better "
                f"({figures_of(mirror.rangeflip_ratio, mirror.rangeflip_contrast)}): the image draws the far "
                "samples near the apex. The driver or the converter writes each beam's samples in the reverse "
                "order (or reads the rows of a polar image bottom-up): fix the sample order there and extract again"
            )
        else:
            fails.append(
                "the clouds with z negated alone fit clearly better "
                f"({figures_of(mirror.zflip_ratio, mirror.zflip_contrast)}"
                f"; the points lie mostly above the sonar, median z {mirror.median_z_m:+.2f} m): the clouds' z axis "
                "points up while x and y are FRD's (a left-handed frame). fls3d reads FRD (z down): negate z in the "
                "driver or the converter. --cloud-frame flu does not fix this (it also negates y, which mirrors the "
                "result); use it only if y points to port as well"
            )
        return
    specific = max(mirror.ratio, mirror.convention_ratio)
    figures["setup_specificity"] = specific
    shown_specific = math.isfinite(overlap_contrast) and overlap_contrast >= limits.target_contrast_rescue
    if specific < limits.specific_warn and not shown_specific:
        (unspecific if specific < limits.specific_fail else unspecific_warns).append(
            f"the run's setup fits hardly better than a mirrored image or the other cloud convention (best of "
            f"the two score ratios {specific:.2f} < {limits.specific_warn}): the image and the clouds do not pin "
            "each other down. Are they from the same recording? (with a static vehicle the negative control "
            "cannot check the pairing)"
        )


def _judge_trend(
    trend: FrameTrend,
    limits: VerdictThresholds,
    figures: dict[str, float | bool | None],
    fails: list[str],
    warns: list[str],
) -> None:
    """The drift of the per-frame estimates with time (:mod:`fls3d.calib.trend`): its figures, and a warn or a
    fail where d_y or psi drifts clearly (:class:`VerdictThresholds`)."""
    figures["trend_frames"] = float(trend.n_frames)
    tested = trend.measured and trend.n_frames >= limits.trend_min_frames
    figures["trend_tested"] = tested
    for k, name in enumerate(TREND_PARAMETERS):
        figures[f"trend_rho_{name}"] = float(trend.rho[k])
        figures[f"trend_drift_{name}"] = float(trend.drift[k])
        figures[f"trend_drift_sigma_{name}"] = float(trend.drift_sigma[k])
        figures[f"trend_drift_interval_{name}"] = float(trend.drift_interval[k])
    if not tested:
        return
    drifting = []
    worst = 0.0
    for k, name in enumerate(TREND_PARAMETERS[:2]):
        rho, sigma, widths = float(trend.rho[k]), float(trend.drift_sigma[k]), float(trend.drift_interval[k])
        clear = abs(rho) >= limits.trend_rho_warn and sigma >= limits.trend_sigma_warn
        if clear and widths >= limits.trend_interval_warn:
            change = float(trend.drift[k])
            shown = f"{math.degrees(change):+.1f} deg" if name == "psi" else f"{100 * change:+.1f} cm"
            drifting.append(
                f"{name} by {shown} (rank correlation {rho:+.2f}, {sigma:.1f} x the per-frame scatter, "
                f"{widths:.1f} x the 95 % interval's width)"
            )
            worst = max(worst, widths)
    if drifting:
        (fails if worst >= limits.trend_interval_fail else warns).append(
            f"the per-frame estimates drift over the {trend.span_s:.1f} s of the recording ({trend.n_frames} frames): "
            + " and ".join(drifting)
            + ": a rigid mount gives one theta at every time, so the pairing of pings and clouds is probably wrong "
            "or drifts (a 3D-sonar clock running fast or slow against the FLS's, clouds in the wrong order, a wrong "
            "time offset: check the stamps and the order of the clouds, and the offset with --time-offset auto or a "
            "measured --time-offset), or the mount moved during the recording. The result averages over the drift"
        )
