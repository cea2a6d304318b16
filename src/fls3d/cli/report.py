"""``fls3d report DATASET --calibration FILE --out DIR``: one HTML page for judging a calibration at a glance.

``DIR/report.html`` references PNG files beside it (``overlays/``, ``profiles.png``, ``estimates.png``,
``denoise.png``), so the folder is self-contained. Sections: a contact sheet of overlays (FLS contours red,
projected-cloud contours green, projected points cyan), the paper's Tables I and II (with the truth as a second
row for simulated data), the per-frame estimates when a ``fls3d calibrate`` output folder is found
(``--calibration-dir``, or the calibration file's folder, holding ``frames.csv``), 1-D loss profiles through the
solution with their monotone basin (the start error a local search tolerates), before/after views of a denoised
cloud, and the settings and version.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from fls3d.calib import FrameContext, LossWeights
    from fls3d.data import Dataset
    from fls3d.evaluate import FrameContexts
    from fls3d.geometry import Calibration
    from fls3d.report.html import Figure, Section

__all__ = ["read_frames_csv", "report"]

_DISPLAY = (("d_y", "cm", 100.0), ("psi", "deg", 180.0 / math.pi), ("s_r", "%", 100.0), ("s_alpha", "%", 100.0))


def read_frames_csv(path: Path) -> tuple[list[int], NDArray[np.float64], list[bool], dict[str, int]]:
    """Per-frame estimates of a ``fls3d calibrate`` ``frames.csv``.

    Returns:
        ``(indices, estimates (n, 4) [d_y m, psi rad, s_r, s_alpha], accepted, {status: count})`` for the rows
        that hold an estimate.
    """
    import numpy as np

    from fls3d.errors import Fls3dError

    indices: list[int] = []
    estimates: list[list[float]] = []
    accepted: list[bool] = []
    statuses: dict[str, int] = {}
    try:
        with open(path, encoding="utf-8", newline="") as handle:
            for row in csv.DictReader(handle):
                status = row.get("status", "")
                statuses[status] = statuses.get(status, 0) + 1
                if not row.get("dy_m"):
                    continue
                indices.append(int(row["index"]))
                estimates.append(
                    [float(row["dy_m"]), math.radians(float(row["psi_deg"])), float(row["s_r"]), float(row["s_alpha"])]
                )
                accepted.append(status == "accepted")
    except (OSError, KeyError, ValueError) as error:
        raise Fls3dError(f"{path}: not a readable frames.csv of fls3d calibrate ({error})") from None
    return indices, np.asarray(estimates, dtype=np.float64).reshape(-1, 4), accepted, statuses


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return document if isinstance(document, dict) else None


def report(
    dataset: Annotated[Path, typer.Argument(help="Native dataset directory or paper snapshot folder.")],
    calibration: Annotated[
        Path,
        typer.Option(
            "--calibration", "-c", help="Calibration file: the authors' TOML (calibration_params table) or fls3d JSON."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for report.html and its pictures.")],
    calibration_dir: Annotated[
        Path | None,
        typer.Option("--calibration-dir", help="fls3d calibrate output (frames.csv); default: the file's folder."),
    ] = None,
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames to use, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    overlays: Annotated[int, typer.Option("--overlays", min=1, help="Frames in the contact sheet.")] = 8,
    profile_frames: Annotated[
        int, typer.Option("--profile-frames", min=1, help="Frames the loss profiles average.")
    ] = 6,
    profile_px: Annotated[
        float,
        typer.Option("--profile-px", min=1.0, help="Half-width of the loss profiles, in PIXELS of target motion."),
    ] = 60.0,
    denoise_frame_index: Annotated[
        int | None,
        typer.Option("--denoise-frame", help="Cloud index of the denoising example (default: a middle one)."),
    ] = None,
    margin: Annotated[float, typer.Option("--margin", min=0.0, help="Denoising: FLS mask margin, PIXELS.")] = 2.0,
    percentile: Annotated[
        float | None,
        typer.Option("--percentile", min=0.0, max=100.0, help="Denoising: mask percentile (default 98.5)."),
    ] = None,
    time_offset: Annotated[
        float | None,
        typer.Option("--time-offset", help="Seconds added to the 3D-sonar stamps (default: the file's, else 0)."),
    ] = None,
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6).")
    ] = None,
) -> None:
    """Write an HTML report (overlays, Tables I/II, estimates, loss profiles, denoising) for a calibration."""
    from rich.console import Console
    from rich.progress import Progress

    from fls3d import __version__
    from fls3d.cli.evaluate import file_time_offset
    from fls3d.data import parse_frame_slice
    from fls3d.errors import Fls3dError
    from fls3d.evaluate import build_contexts, compare_calibrations, comparison_tables, evaluation_settings
    from fls3d.io.atomic import atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset
    from fls3d.report.html import ReportPage, Section, image_sources, render_report

    theta = read_calibration(calibration)
    selection = parse_frame_slice(frames) if frames is not None else None
    data = read_dataset(dataset, range_max=range_max)
    offset = time_offset if time_offset is not None else (file_time_offset(calibration) or 0.0)
    paired = data.frames(time_offset_s=offset)
    selected = paired if selection is None else paired[selection]
    settings = evaluation_settings()
    console = Console(stderr=True)
    with Progress(transient=True, console=console) as progress:
        task = progress.add_task("frame contours", total=len(selected))
        contexts = build_contexts(
            data, selected, settings, on_progress=lambda done, total: progress.update(task, completed=done)
        )
    if not contexts.contexts:
        reasons = "; ".join(f"{reason} ({count})" for reason, count in contexts.skipped.items()) or "no paired frame"
        raise Fls3dError(f"{dataset}: no frame with an FLS target to report on ({reasons})")
    out.mkdir(parents=True, exist_ok=True)
    name = calibration.stem
    rows: list[tuple[str, Calibration]] = [(name, theta)]
    truth = data.truth.calibration if data.truth is not None else None
    if truth is not None:
        rows.append(("truth" if name != "truth" else "true theta", truth))
    comparison = compare_calibrations(data, rows, contexts=contexts, time_offset_s=offset)
    tables = comparison_tables(comparison)
    scores = comparison.scores[0]

    console.print("drawing overlays, loss profiles and the denoising example")
    sheet = _contact_sheet(out, data, contexts, theta, count=overlays)
    folder = calibration_dir if calibration_dir is not None else calibration.parent
    estimates = _estimates_section(out, folder, theta, truth)
    profile_section, basin_lines = _profile_section(
        out, data, contexts, theta, truth, folder=folder, frames=profile_frames, half_px=profile_px
    )
    denoise_section = _denoise_section(
        out, data, contexts, theta, index=denoise_frame_index, margin=margin, percentile=percentile
    )

    means = scores.contours.means()
    verdict = [
        f"theta: d_y {theta.dy:+.4f} m, psi {math.degrees(theta.psi):+.3f} deg, s_r {theta.s_r:.4f}, "
        f"s_alpha {theta.s_alpha:.4f}",
        f"Table II over {len(scores.contours.frames)} frames: coverage {means['coverage']:.3f}, "
        f"IoU {means['iou']:.3f}, MI {means['mi']:.3f} nats, Hausdorff {means['hausdorff_px']:.1f} px",
    ]
    if scores.labelled.frames:
        labelled = scores.labelled.means()
        verdict.append(
            f"Table I over {len(scores.labelled.frames)} labels: Dice {labelled['dice']:.3f}, "
            f"IoU {labelled['iou']:.3f}, reprojection {labelled['reprojection_px']:.2f} px"
        )
    if scores.parameter_errors is not None:
        e = scores.parameter_errors
        verdict.append(
            f"error against the truth: d_y {e['dy_m'] * 100:+.2f} cm, psi {e['psi_deg']:+.3f} deg, "
            f"s_r {e['s_r'] * 100:+.2f} %, s_alpha {e['s_alpha'] * 100:+.2f} %"
            + (f", corners {e['corners_px']:.2f} px" if "corners_px" in e else "")
        )
    verdict += basin_lines
    notes = [
        f"label {s.number} (points_frame {s.cloud_index}, sonar_frame {s.fls_index}) skipped: {s.reason}"
        for s in comparison.labels_skipped
    ]
    notes += [f"{count} frames skipped: {reason}" for reason, count in comparison.frames_skipped.items()]
    sections = [
        Section(
            title="Contact sheet",
            intro="Crops around the FLS targets. Red: FLS contours; green: contours of the cloud projected with this "
            "calibration; cyan: the projected points the calibration uses (seafloor removed). A good calibration "
            "puts green on red in every frame.",
            figures=sheet,
        ),
        Section(
            title="Tables I and II",
            intro="Table I: the labelled block corners projected with each calibration against the corners labelled "
            "in the FLS image. Table II: filled FLS contours against filled cloud contours on every frame with a "
            "target (the calibration's loss definitions, FLS mask at the 98.5th percentile; Hausdorff of each "
            "target's contour and its matched cloud contour). Best values in bold.",
            tables=tables,
            notes=notes,
        ),
        *([estimates] if estimates is not None else []),
        profile_section,
        denoise_section,
        Section(
            title="Settings",
            rows=[
                ("dataset", f"{dataset} ({data.kind}, {len(data.pings)} FLS images, {len(data.clouds)} clouds)"),
                ("calibration file", str(calibration)),
                ("frames", f"{len(selected)} selected of {len(paired)} paired, {len(contexts.contexts)} with targets"),
                ("time offset", f"{offset:+.3f} s"),
                (
                    "fan",
                    f"{data.fan.w} x {data.fan.height} px, {data.fan.range_max:g} m, "
                    f"{math.degrees(data.fan.hfov):.0f} deg",
                ),
                ("fls3d version", __version__),
            ],
            details={"calibration": theta.to_toml_table(), "calibration_settings": settings.to_dict()},
        ),
    ]
    page = ReportPage(
        title=f"Calibration report: {name}",
        subtitle=f"{dataset}  -  {calibration}",
        verdict=verdict,
        sections=sections,
        footer=f"fls3d {__version__}",
    )
    document = render_report(page)
    missing = [source for source in image_sources(document) if not (out / source).is_file()]
    if missing:
        raise Fls3dError(f"report pictures were not written: {', '.join(missing)}")
    atomic_write_text(out / "report.html", document)
    typer.echo(f"wrote {out / 'report.html'} ({len(image_sources(document))} pictures)")


def _spread(count: int, wanted: int) -> list[int]:
    import numpy as np

    if count <= wanted:
        return list(range(count))
    return sorted({int(i) for i in np.linspace(0, count - 1, wanted).round()})


def _contact_sheet(
    out: Path, data: Dataset, contexts: FrameContexts, theta: Calibration, *, count: int
) -> list[Figure]:
    from fls3d.calib import evaluate
    from fls3d.evaluate import score_context
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.report.html import Figure
    from fls3d.report.plots import contour_overlay_png

    folder = out / "overlays"
    folder.mkdir(exist_ok=True)
    figures = []
    for position in _spread(len(contexts.contexts), count):
        context, frame = contexts.contexts[position], contexts.frames[position]
        result = evaluate(context, theta.as_array())
        metrics = score_context(context, theta)
        image = frame.ping.image
        png = contour_overlay_png(
            image,
            fls_contours=context.fls.contours,
            cloud_contours=result.cloud.contours.contours,
            points_uv=(result.u, result.v),
            crop=context.crop,
            title=f"frame {frame.index}",
        )
        source = f"overlays/frame_{frame.index:06d}.png"
        atomic_write_bytes(out / source, png)
        figures.append(
            Figure(
                src=source,
                caption=f"frame {frame.index} (FLS {frame.fls_index}): coverage {metrics.coverage:.2f}, "
                f"IoU {metrics.iou:.2f}, Hausdorff {metrics.hausdorff_px:.0f} px",
            )
        )
    return figures


def _estimates_section(out: Path, folder: Path, theta: Calibration, truth: Calibration | None) -> Section | None:
    import numpy as np

    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.report.calib_plots import estimates_png
    from fls3d.report.html import Figure, Section

    path = folder / "frames.csv"
    if not path.is_file():
        return None
    indices, estimates, accepted, statuses = read_frames_csv(path)
    if not indices:
        return None
    kept = np.asarray(accepted, dtype=bool)
    document = _read_json(folder / "calibration.json") or {}
    names = ("dy", "psi", "radius_scale", "az_scale")
    interval = document.get("interval95")
    if isinstance(interval, dict) and all(key in interval for key in names):
        band = np.array([interval[key] for key in names], dtype=np.float64)
        band_note = "the 95 % interval from calibration.json"
    else:
        pool = estimates[kept] if kept.any() else estimates
        band = np.percentile(pool, [2.5, 97.5], axis=0).T
        band_note = "the 2.5-97.5 percentiles of the accepted estimates (no calibration.json found)"
    png = estimates_png(
        indices,
        estimates,
        kept,
        median=theta.as_array(),
        interval95=band,
        truth=None if truth is None else truth.as_array(),
    )
    atomic_write_bytes(out / "estimates.png", png)
    counts = ", ".join(f"{count} {status}" for status, count in sorted(statuses.items()))
    return Section(
        title="Per-frame estimates",
        intro=f"From {path}: {counts}. The line is the calibration in use; the band is {band_note}.",
        figures=[Figure(src="estimates.png", caption="per-frame estimates (crosses: rejected outliers)")],
    )


def _profile_weights(contexts: list[FrameContext], theta: Calibration, folder: Path) -> tuple[LossWeights, str]:
    from fls3d.calib import CalibrationError, LossWeights, WeightSettings, estimate_weights

    document = _read_json(folder / "calibration.json") or {}
    table = document.get("weights")
    if isinstance(table, dict):
        try:
            return LossWeights.from_dict(table), f"the weights of {folder / 'calibration.json'}"
        except CalibrationError:
            pass
    return estimate_weights(contexts, theta.as_array(), WeightSettings()), "weights estimated around this calibration"


def _profile_section(
    out: Path,
    data: Dataset,
    contexts: FrameContexts,
    theta: Calibration,
    truth: Calibration | None,
    *,
    folder: Path,
    frames: int,
    half_px: float,
) -> tuple[Section, list[str]]:
    import numpy as np

    from fls3d.calib import CalibrationSettings, contexts_units, loss_profile
    from fls3d.evaluate import basin_extent, build_contexts
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.report.html import Figure, Section
    from fls3d.report.plots import ProfileCurve, profiles_png

    # The profiles show the calibration's own loss, so they use its own settings (99.5 percentile mask).
    frames_used = [contexts.frames[i] for i in _spread(len(contexts.frames), frames)]
    chosen = list(build_contexts(data, frames_used, CalibrationSettings()).contexts)
    if not chosen:
        chosen = list(build_contexts(data, list(contexts.frames), CalibrationSettings()).contexts)[:frames]
    if not chosen:
        return (
            Section(
                title="Loss profiles through the solution",
                notes=["no frame has a target under the calibration's own mask settings: no profile"],
            ),
            [],
        )
    weights, weights_note = _profile_weights(chosen, theta, folder)
    units = contexts_units(chosen)
    steps = np.linspace(-half_px, half_px, 61)
    centre = theta.as_array()
    curves, rows, tolerated = [], [], []
    for k, (label, unit, factor) in enumerate(_DISPLAY):
        offsets = steps * units[k]
        profile = loss_profile(chosen, centre, weights, parameter=k, offsets=offsets)
        spread = float(np.ptp(profile.combined))
        basin = basin_extent(offsets, profile.combined, tolerance=0.02 * spread)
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
    atomic_write_bytes(
        out / "profiles.png", profiles_png(curves, title=f"mean weighted loss over {len(chosen)} frames")
    )
    section = Section(
        title="Loss profiles through the solution",
        intro=f"The combined loss ({weights_note}) along each parameter with the others held at the solution, "
        f"averaged over {len(chosen)} frames; offsets up to {half_px:g} px of target motion. The shaded basin is "
        "where the loss rises monotonically away from its minimum (dips under 2 % of the profile's range "
        "ignored): a local search started inside it returns to the minimum.",
        rows=rows,
        figures=[Figure(src="profiles.png", caption="1-D loss profiles (black: solution, red dashed: truth)")],
    )
    return section, ["tolerated start error (monotone basin): " + ", ".join(tolerated)]


def _denoise_section(
    out: Path,
    data: Dataset,
    contexts: FrameContexts,
    theta: Calibration,
    *,
    index: int | None,
    margin: float,
    percentile: float | None,
) -> Section:
    from fls3d.denoise import DEFAULT_PERCENTILE, DenoiseSettings, denoise_frame
    from fls3d.errors import Fls3dError
    from fls3d.evaluate import label_counts
    from fls3d.features import MaskSettings
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.report.html import Figure, Section
    from fls3d.report.plots import cloud_views_png

    frames = list(contexts.frames)
    if index is None:
        frame = frames[len(frames) // 2]
    else:
        matches = [f for f in frames if f.index == index]
        if not matches:
            raise Fls3dError(f"--denoise-frame {index} is not among the frames with targets ({len(frames)} frames)")
        frame = matches[0]
    mask = MaskSettings(percentile=DEFAULT_PERCENTILE if percentile is None else percentile)
    rows = []
    chosen = None
    for method in ("fls", "sor", "fls+sor"):
        settings = DenoiseSettings(method=method, mask=mask, margin_px=margin)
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
    png = cloud_views_png(
        frame.cloud.points,
        chosen.keep,
        frame.cloud.labels,
        title=f"frame {frame.index}: FLS-mask filter, percentile {mask.percentile:g}, margin {margin:g} px",
        after_title="after the FLS filter",
    )
    atomic_write_bytes(out / "denoise.png", png)
    return Section(
        title="Denoising example",
        intro=f"Frame {frame.index} filtered with this calibration (mask percentile {mask.percentile:g}, margin "
        f"{margin:g} px), with SOR (k 20, 2 sigma) on the same cloud for comparison. Colours are the truth labels "
        "where the cloud has them.",
        rows=rows,
        figures=[Figure(src="denoise.png", caption="top and side views before and after the FLS-mask filter")],
    )
