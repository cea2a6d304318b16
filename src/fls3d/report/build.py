"""The calibration report, built in the library: :func:`build_report` returns the page and its pictures.

Nothing here reads or writes files: the caller (``fls3d report``) reads the dataset, the calibration and what a
``fls3d calibrate`` run left (as a :class:`RunRecord`), and writes :attr:`Report.html` and
:attr:`Report.images`. Every number on the page comes from the run or from the computation (the run's settings
for the loss profiles, the evaluation's settings for Tables I and II, the denoising settings used), none is
typed into the text.

The page opens with the summary box (:func:`summary_lines`; the place for a verdict on the calibration), then
the contact sheet, Tables I and II, the per-frame estimates (when the run's estimates are given), the loss
profiles, the denoising example and the settings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d import __version__
from fls3d.calib import (
    CalibrationSettings,
    FrameContext,
    LossWeights,
    contexts_units,
    estimate_weights,
    evaluate,
    loss_profile,
)
from fls3d.data import Dataset, Frame, FrameSequence
from fls3d.denoise import DEFAULT_PERCENTILE, DenoiseSettings, denoise_frame
from fls3d.evaluate import (
    Comparison,
    FrameContexts,
    basin_extent,
    build_contexts,
    compare_calibrations,
    comparison_tables,
    evaluation_settings,
    label_counts,
    score_context,
)
from fls3d.features import MaskSettings
from fls3d.geometry import Calibration
from fls3d.report.calib_plots import estimates_png
from fls3d.report.errors import ReportError
from fls3d.report.html import Figure, ReportPage, Section, image_sources, render_report
from fls3d.report.overlay import OVERLAY_NAMES, draw_overlay, encode_png
from fls3d.report.plots import ProfileCurve, cloud_views_png, profiles_png

__all__ = ["Report", "ReportOptions", "RunRecord", "build_report", "summary_lines"]

_DISPLAY = (("d_y", "cm", 100.0), ("psi", "deg", 180.0 / math.pi), ("s_r", "%", 100.0), ("s_alpha", "%", 100.0))
_BASIN_DIP = 0.02  # dips under this share of a profile's range do not end its monotone basin
_PROFILE_SAMPLES = 61


@dataclass(frozen=True)
class ReportOptions:
    """What the report shows.

    Attributes:
        overlays: frames in the contact sheet.
        profile_frames: frames the loss profiles average.
        profile_px: half-width of the loss profiles, pixels of target motion.
        denoise_frame: cloud index of the denoising example (``None``: a middle frame with targets).
        denoise: the denoising settings of the example (its method is replaced by each of ``fls``, ``sor``
            and ``fls+sor`` in turn).
    """

    overlays: int = 8
    profile_frames: int = 6
    profile_px: float = 60.0
    denoise_frame: int | None = None
    denoise: DenoiseSettings = field(
        default_factory=lambda: DenoiseSettings(mask=MaskSettings(percentile=DEFAULT_PERCENTILE))
    )

    def __post_init__(self) -> None:
        if self.overlays < 1 or self.profile_frames < 1:
            raise ReportError(f"overlays and profile_frames must be >= 1, got {self.overlays}, {self.profile_frames}")
        if not (math.isfinite(self.profile_px) and self.profile_px >= 1):
            raise ReportError(f"profile_px must be at least 1 pixel, got {self.profile_px}")


@dataclass(frozen=True)
class RunRecord:
    """What a ``fls3d calibrate`` run left, as the caller read it (its ``calibration.json``, ``frames.csv``).

    Attributes:
        source: where it came from (named on the page).
        settings: the run's own calibration settings (``None``: not known; the defaults are used and said so).
        weights: the run's loss weights and scales (``None``: estimated around the calibration).
        interval95: ``(4, 2)`` the run's 95 % interval of theta, or ``None``.
        frame_indices: ``(n,)`` cloud index of each per-frame estimate.
        estimates: ``(n, 4)`` per-frame thetas ``[d_y m, psi rad, s_r, s_alpha]``.
        accepted: ``(n,)`` bool, whether each estimate entered the median.
        statuses: ``{status: frames}`` of all frames of the run.
        verdict: the run's verdict, ``{"status": "pass" | "warn" | "fail", "reasons": [...]}``, or ``None``.
    """

    source: str
    settings: CalibrationSettings | None = None
    weights: LossWeights | None = None
    interval95: NDArray[np.float64] | None = None
    frame_indices: Sequence[int] = ()
    estimates: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    accepted: Sequence[bool] = ()
    statuses: Mapping[str, int] = field(default_factory=dict)
    verdict: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class Report:
    """A built report.

    Attributes:
        page: the page's structure (sections in order; the summary box first).
        html: the rendered page.
        images: ``{relative path: PNG bytes}`` of every picture the page references.
    """

    page: ReportPage
    html: str
    images: Mapping[str, bytes]


@dataclass
class _Pictures:
    images: dict[str, bytes] = field(default_factory=dict)

    def add(self, path: str, png: bytes) -> str:
        self.images[path] = png
        return path


def build_report(
    data: Dataset,
    frames: Sequence[Frame],
    calibration: Calibration,
    *,
    name: str,
    dataset_label: str,
    calibration_label: str,
    run: RunRecord | None = None,
    options: ReportOptions | None = None,
    time_offset_s: float = 0.0,
    n_paired: int | None = None,
    on_progress: Callable[[int, int], object] | None = None,
) -> Report:
    """Build the calibration report of ``calibration`` on ``frames`` of ``data``.

    Args:
        data: the dataset (fan, truth, labels, kind).
        frames: the paired frames to report on (already paired with ``time_offset_s``, possibly sliced).
        calibration: the calibration judged.
        name: its short name (a row of Tables I and II).
        dataset_label, calibration_label: how the page names the dataset and the calibration file.
        run: what the calibration run left (settings, weights, per-frame estimates), if known.
        options: what to show.
        time_offset_s: the time offset the frames were paired with, seconds.
        n_paired: frames paired before any selection (for the settings table).
        on_progress: ``(done, total)`` while the frame contexts are built.

    Raises:
        ReportError: no frame with an FLS target.
    """
    options = options or ReportOptions()
    evaluation = evaluation_settings()
    rows: list[tuple[str, Calibration]] = [(name, calibration)]
    truth = data.truth.calibration if data.truth is not None else None
    if truth is not None:
        rows.append(("truth" if name != "truth" else "true theta", truth))
    # Tables I and II stream over every frame (one frame's context at a time); the pictures need only a few
    # frames, whose contexts are built again below.
    comparison = compare_calibrations(
        data, rows, paired=frames, time_offset_s=time_offset_s, settings=evaluation, on_progress=on_progress
    )
    with_targets = [frame.index for frame in comparison.scores[0].contours.frames]
    if not with_targets:
        reasons = "; ".join(f"{reason} ({n})" for reason, n in comparison.frames_skipped.items()) or "no paired frame"
        raise ReportError(f"{dataset_label}: no frame with an FLS target to report on ({reasons})")
    wanted = max(options.overlays, options.profile_frames, 1)
    shown = [with_targets[i] for i in _spread(len(with_targets), wanted)]
    if options.denoise_frame is not None:
        if options.denoise_frame not in with_targets:
            raise ReportError(
                f"denoise frame {options.denoise_frame} is not among the frames with targets "
                f"({len(with_targets)} frames)"
            )
        denoise_index = options.denoise_frame
    else:
        denoise_index = with_targets[len(with_targets) // 2]
    shown = sorted({*shown, denoise_index})
    contexts = build_contexts(data, _frames_of(frames, shown), evaluation)

    pictures = _Pictures()
    run_settings = run.settings if run is not None and run.settings is not None else None
    profile, basin_lines = _profile_section(
        pictures, data, contexts, calibration, truth, run=run, settings=run_settings, options=options
    )
    sections = [
        _contact_sheet(pictures, contexts, calibration, count=options.overlays),
        _tables_section(comparison, evaluation),
        *([estimates] if (estimates := _estimates_section(pictures, run, calibration, truth)) is not None else []),
        profile,
        _denoise_section(pictures, data, contexts, calibration, index=denoise_index, options=options),
        _settings_section(
            data,
            calibration,
            evaluation,
            run_settings,
            dataset_label=dataset_label,
            calibration_label=calibration_label,
            n_selected=len(frames),
            n_paired=len(frames) if n_paired is None else n_paired,
            n_used=len(with_targets),
            time_offset_s=time_offset_s,
        ),
    ]
    page = ReportPage(
        title=f"Calibration report: {name}",
        subtitle=f"{dataset_label}  -  {calibration_label}",
        verdict=summary_lines(calibration, comparison) + basin_lines,
        sections=sections,
        footer=f"fls3d {__version__}",
        status=None if run is None or run.verdict is None else str(run.verdict.get("status")),
        reasons=() if run is None or run.verdict is None else [str(r) for r in run.verdict.get("reasons", [])],
    )
    document = render_report(page)
    missing = [source for source in image_sources(document) if source not in pictures.images]
    if missing:
        raise ReportError(f"the report references pictures it did not draw: {', '.join(missing)}")
    return Report(page=page, html=document, images=dict(pictures.images))


def summary_lines(calibration: Calibration, comparison: Comparison) -> list[str]:
    """The headline lines of the summary box at the top of the page (theta, Tables I/II, error to the truth).

    This is the place for a verdict on the calibration: a caller may put its own lines before these.
    """
    scores = comparison.scores[0]
    means = scores.contours.means()
    lines = [
        f"theta: d_y {calibration.dy:+.4f} m, psi {math.degrees(calibration.psi):+.3f} deg, "
        f"s_r {calibration.s_r:.4f}, s_alpha {calibration.s_alpha:.4f}",
        f"Table II over {len(scores.contours.frames)} frames: coverage {means['coverage']:.3f}, "
        f"IoU {means['iou']:.3f}, MI {means['mi']:.3f} nats, Hausdorff {means['hausdorff_px']:.1f} px",
    ]
    if scores.labelled.frames:
        labelled = scores.labelled.means()
        lines.append(
            f"Table I over {len(scores.labelled.frames)} labels: Dice {labelled['dice']:.3f}, "
            f"IoU {labelled['iou']:.3f}, reprojection {labelled['reprojection_px']:.2f} px"
        )
    if scores.parameter_errors is not None:
        e = scores.parameter_errors
        lines.append(
            f"error against the truth: d_y {e['dy_m'] * 100:+.2f} cm, psi {e['psi_deg']:+.3f} deg, "
            f"s_r {e['s_r'] * 100:+.2f} %, s_alpha {e['s_alpha'] * 100:+.2f} %"
            + (f", corners {e['corners_px']:.2f} px" if "corners_px" in e else "")
        )
    return lines


def _frames_of(frames: Sequence[Frame], clouds: Sequence[int]) -> Sequence[Frame]:
    if isinstance(frames, FrameSequence):
        return frames.frames_of_clouds(clouds)
    wanted = set(clouds)
    return [frame for frame in frames if frame.index in wanted]


def _spread(count: int, wanted: int) -> list[int]:
    if count <= wanted:
        return list(range(count))
    return sorted({int(i) for i in np.linspace(0, count - 1, wanted).round()})


def _contact_sheet(pictures: _Pictures, contexts: FrameContexts, theta: Calibration, *, count: int) -> Section:
    figures = []
    for position in _spread(len(contexts.contexts), count):
        context, frame = contexts.contexts[position], contexts.frames[position]
        result = evaluate(context, theta.as_array())
        metrics = score_context(context, theta)
        picture = draw_overlay(
            frame.ping.image,
            fls_contours=context.fls.contours,
            cloud_contours=result.cloud.contours.contours,
            points_uv=(result.u, result.v),
            crop=context.crop,
            min_height_px=260,
            title=f"frame {frame.index}",
        )
        source = pictures.add(f"overlays/frame_{frame.index:06d}.png", encode_png(picture))
        figures.append(
            Figure(
                src=source,
                caption=f"frame {frame.index} (FLS {frame.fls_index}): coverage {metrics.coverage:.2f}, "
                f"IoU {metrics.iou:.2f}, Hausdorff {metrics.hausdorff_px:.0f} px",
            )
        )
    return Section(
        title="Contact sheet",
        intro=f"Crops around the FLS targets: {OVERLAY_NAMES['fls']} red, {OVERLAY_NAMES['cloud']} (the cloud "
        f"projected with this calibration) green, {OVERLAY_NAMES['points']} (those the calibration uses, seafloor "
        "removed) cyan. A good calibration puts green on red in every frame.",
        figures=figures,
    )


def _tables_section(comparison: Comparison, evaluation: CalibrationSettings) -> Section:
    notes = [
        f"label {s.number} (points_frame {s.cloud_index}, sonar_frame {s.fls_index}) skipped: {s.reason}"
        for s in comparison.labels_skipped
    ]
    notes += [f"{count} frames skipped: {reason}" for reason, count in comparison.frames_skipped.items()]
    return Section(
        title="Tables I and II",
        intro="Table I: the labelled block corners projected with each calibration against the corners labelled "
        "in the FLS image. Table II: filled FLS contours against filled cloud contours on every frame with a "
        f"target (the calibration's loss definitions, FLS mask at the {evaluation.fls.mask.percentile:g}th "
        "percentile; Hausdorff of each target's contour and its matched cloud contour). Best values in bold.",
        tables=comparison_tables(comparison),
        notes=notes,
    )


def _estimates_section(
    pictures: _Pictures, run: RunRecord | None, theta: Calibration, truth: Calibration | None
) -> Section | None:
    if run is None or len(run.frame_indices) == 0:
        return None
    estimates = np.asarray(run.estimates, dtype=np.float64).reshape(-1, 4)
    kept = np.asarray(run.accepted, dtype=bool)
    if run.interval95 is not None:
        band = np.asarray(run.interval95, dtype=np.float64).reshape(4, 2)
        band_note = "the run's 95 % interval"
    else:
        pool = estimates[kept] if kept.any() else estimates
        band = np.percentile(pool, [2.5, 97.5], axis=0).T
        band_note = "the 2.5-97.5 percentiles of the accepted estimates (the run's interval is not known)"
    png = estimates_png(
        list(run.frame_indices),
        estimates,
        kept,
        median=theta.as_array(),
        interval95=band,
        truth=None if truth is None else truth.as_array(),
    )
    counts = ", ".join(f"{count} {status}" for status, count in sorted(run.statuses.items()))
    return Section(
        title="Per-frame estimates",
        intro=f"From {run.source}: {counts}. The line is the calibration in use; the band is {band_note}.",
        figures=[
            Figure(src=pictures.add("estimates.png", png), caption="per-frame estimates (crosses: rejected outliers)")
        ],
    )


def _profile_section(
    pictures: _Pictures,
    data: Dataset,
    contexts: FrameContexts,
    theta: Calibration,
    truth: Calibration | None,
    *,
    run: RunRecord | None,
    settings: CalibrationSettings | None,
    options: ReportOptions,
) -> tuple[Section, list[str]]:
    # The profiles show the calibration's own loss, so they use the run's own settings.
    own = settings if settings is not None else CalibrationSettings()
    settings_note = (
        f"the run's own settings ({run.source})"
        if settings is not None and run is not None
        else "the default calibration settings (the run's are not known)"
    )
    frames_used = [contexts.frames[i] for i in _spread(len(contexts.frames), options.profile_frames)]
    chosen: list[FrameContext] = list(build_contexts(data, frames_used, own).contexts)
    if not chosen:
        chosen = list(build_contexts(data, list(contexts.frames), own).contexts)[: options.profile_frames]
    title = "Loss profiles through the solution"
    if not chosen:
        return Section(
            title=title, notes=["no frame has a target under the calibration's own settings: no profile"]
        ), []
    if run is not None and run.weights is not None:
        weights, weights_note = run.weights, f"the weights of {run.source}"
    else:
        weights = estimate_weights(chosen, theta.as_array(), own.weights)
        weights_note = "weights estimated around this calibration"
    units = contexts_units(chosen)
    steps = np.linspace(-options.profile_px, options.profile_px, _PROFILE_SAMPLES)
    centre = theta.as_array()
    curves, rows, tolerated = [], [], []
    for k, (label, unit, factor) in enumerate(_DISPLAY):
        offsets = steps * units[k]
        if k >= 2:  # a scale must stay positive: on a small fan one pixel is a large change of scale
            reach = float(np.max(np.abs(offsets)))
            room = 0.9 * float(centre[k])
            if reach > room > 0:
                offsets = offsets * (room / reach)
        profile = loss_profile(chosen, centre, weights, parameter=k, offsets=offsets)
        basin = basin_extent(offsets, profile.combined, tolerance=_BASIN_DIP * float(np.ptp(profile.combined)))
        curves.append(
            ProfileCurve(
                label=f"{label} offset [{unit}]",
                offsets=offsets * factor,
                loss=profile.combined,
                basin=(basin.low * factor, basin.high * factor),
                truth=None if truth is None else float((truth.as_array()[k] - centre[k]) * factor),
            )
        )
        sides = [side for side, flag in (("low", basin.low_open), ("high", basin.high_open)) if flag]
        open_side = f" (reaches the profile's {' and '.join(sides)} end: may be wider)" if sides else ""
        rows.append(
            (
                label,
                f"{basin.low * factor:+.2f} .. {basin.high * factor:+.2f} {unit} "
                f"({basin.low / units[k]:+.1f} .. {basin.high / units[k]:+.1f} px); "
                f"minimum at {basin.minimum * factor:+.2f} {unit}{open_side}",
            )
        )
        limit_open = basin.low_open if -basin.low <= basin.high else basin.high_open
        bound = ">=" if limit_open else ""
        tolerated.append(
            f"{label} +-{bound}{basin.half_width * factor:.2f} {unit} ({bound}{basin.half_width / units[k]:.1f} px)"
        )
    png = profiles_png(curves, title=f"mean weighted loss over {len(chosen)} frames")
    section = Section(
        title=title,
        intro=f"The combined loss ({weights_note}; {settings_note}) along each parameter with the others held at "
        f"the solution, averaged over {len(chosen)} frames; offsets up to {options.profile_px:g} px of target "
        f"motion. The shaded basin is where the loss rises monotonically away from its minimum (dips under "
        f"{_BASIN_DIP:.0%} of the profile's range ignored): a local search started inside it returns to the "
        "minimum.",
        rows=rows,
        figures=[
            Figure(
                src=pictures.add("profiles.png", png),
                caption="1-D loss profiles (black: solution, red dashed: truth)",
            )
        ],
    )
    return section, ["tolerated start error (monotone basin): " + ", ".join(tolerated)]


def _denoise_section(
    pictures: _Pictures,
    data: Dataset,
    contexts: FrameContexts,
    theta: Calibration,
    *,
    index: int,
    options: ReportOptions,
) -> Section:
    frame = next(f for f in contexts.frames if f.index == index)
    base = options.denoise
    rows = []
    chosen = None
    for method in ("fls", "sor", "fls+sor"):
        settings = DenoiseSettings(
            method=method,
            mask=base.mask,
            margin_px=base.margin_px,
            working_range=base.working_range,
            sor_k=base.sor_k,
            sor_std_ratio=base.sor_std_ratio,
        )
        result = denoise_frame(
            frame.cloud.points, image=frame.ping.image, fan=data.fan, calibration=theta, settings=settings
        )
        if chosen is None:
            chosen = result
        text = f"{int(result.keep.sum())} of {len(frame.cloud)} points kept"
        if frame.cloud.labels is not None:
            counts = label_counts(result.keep, frame.cloud.labels)
            text += (
                f"; object recall {counts.object_recall:.3f}, clutter removal {counts.clutter_removal:.3f}, "
                f"precision {counts.precision:.3f}, seafloor removal {counts.seafloor_removal:.3f}"
            )
        rows.append((method, text))
    assert chosen is not None
    percentile, margin = base.mask.percentile, base.margin_px
    png = cloud_views_png(
        frame.cloud.points,
        chosen.keep,
        frame.cloud.labels,
        title=f"frame {frame.index}: FLS-mask filter, percentile {percentile:g}, margin {margin:g} px",
        after_title="after the FLS filter",
    )
    return Section(
        title="Denoising example",
        intro=f"Frame {frame.index} filtered with this calibration (mask percentile {percentile:g}, margin "
        f"{margin:g} px), with SOR (k {base.sor_k}, {base.sor_std_ratio:g} sigma) on the same cloud for "
        "comparison. Colours are the truth labels where the cloud has them.",
        rows=rows,
        figures=[
            Figure(
                src=pictures.add("denoise.png", png),
                caption="top and side views before and after the FLS-mask filter",
            )
        ],
    )


def _settings_section(
    data: Dataset,
    theta: Calibration,
    evaluation: CalibrationSettings,
    run_settings: CalibrationSettings | None,
    *,
    dataset_label: str,
    calibration_label: str,
    n_selected: int,
    n_paired: int,
    n_used: int,
    time_offset_s: float,
) -> Section:
    details = {"calibration": theta.to_toml_table(), "evaluation_settings": evaluation.to_dict()}
    if run_settings is not None:
        details["run_settings"] = run_settings.to_dict()
    return Section(
        title="Settings",
        rows=[
            ("dataset", f"{dataset_label} ({data.kind}, {len(data.pings)} FLS images, {len(data.clouds)} clouds)"),
            ("calibration file", calibration_label),
            ("frames", f"{n_selected} selected of {n_paired} paired, {n_used} with targets"),
            ("time offset", f"{time_offset_s:+.3f} s"),
            (
                "fan",
                f"{data.fan.w} x {data.fan.height} px, {data.fan.range_max:g} m, {math.degrees(data.fan.hfov):.0f} deg",
            ),
            ("fls3d version", __version__),
        ],
        details=details,
    )
