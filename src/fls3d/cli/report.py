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

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from fls3d.cli._options import DATASET_HELP
from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from fls3d.report import RunRecord

__all__ = ["read_frames_csv", "read_run_record", "report"]


def read_frames_csv(path: Path) -> tuple[list[int], NDArray[np.float64], list[bool], dict[str, int]]:
    """Per-frame estimates of a ``fls3d calibrate`` ``frames.csv``.

    Returns:
        ``(indices, estimates (n, 4) [d_y m, psi rad, s_r, s_alpha], accepted, {status: count})`` for the rows
        that hold an estimate.
    """
    import numpy as np

    from fls3d.errors import Fls3dError
    from fls3d.io.run import CALIBRATE_LAYOUT, RunFolder, RunFolderError

    indices: list[int] = []
    estimates: list[list[float]] = []
    accepted: list[bool] = []
    statuses: dict[str, int] = {}
    try:
        for row in RunFolder(path.parent, CALIBRATE_LAYOUT).read_csv(path.name):
            status = row.get("status", "")
            statuses[status] = statuses.get(status, 0) + 1
            if not row.get("dy_m"):
                continue
            indices.append(int(row["index"]))
            estimates.append(
                [float(row["dy_m"]), math.radians(float(row["psi_deg"])), float(row["s_r"]), float(row["s_alpha"])]
            )
            accepted.append(status == "accepted")
    except (RunFolderError, KeyError, ValueError) as error:
        raise Fls3dError(f"{path}: not a readable frames.csv of fls3d calibrate ({error})") from error
    return indices, np.asarray(estimates, dtype=np.float64).reshape(-1, 4), accepted, statuses


def _read_json(path: Path) -> dict[str, Any] | None:
    from fls3d.io.run import CALIBRATE_LAYOUT, RunFolder

    document = RunFolder(path.parent, CALIBRATE_LAYOUT).read_json(path.name)
    return document if isinstance(document, dict) else None


@removes_empty_output
def report(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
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

    from fls3d.cli.evaluate import file_time_offset
    from fls3d.data import parse_frame_slice
    from fls3d.denoise import DEFAULT_PERCENTILE, DenoiseSettings
    from fls3d.errors import Fls3dError
    from fls3d.features import MaskSettings
    from fls3d.io.atomic import atomic_write_bytes, atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset
    from fls3d.io.run import check_output_dir
    from fls3d.report import ReportOptions, build_report

    check_output_dir(out)
    theta = read_calibration(calibration)
    selection = parse_frame_slice(frames) if frames is not None else None
    data = read_dataset(dataset, range_max=range_max, lazy=True)
    if not data.pings:
        raise Fls3dError(
            f"{dataset}: the dataset has no FLS images to score the calibration on (a .sonar recording holds the "
            "3D sonar only: join it with an FLS recording with fls3d extract --fls FLS --cloud CLOUD)"
        )
    offset = time_offset if time_offset is not None else (file_time_offset(calibration) or 0.0)
    paired = data.frames(time_offset_s=offset)
    selected = paired if selection is None else paired[selection]
    folder = calibration_dir if calibration_dir is not None else calibration.parent
    run = read_run_record(folder)
    if run is None and calibration_dir is not None:
        # asked for by name: a wrong folder must not give a report silently without the run's estimates
        raise Fls3dError(f"--calibration-dir {folder}: holds no calibration.json or frames.csv of fls3d calibrate")
    if selection is not None and not selected:
        raise Fls3dError(f"{dataset}: --frames {frames} selects no paired frame (of {len(paired)})")
    options = ReportOptions(
        overlays=overlays,
        profile_frames=profile_frames,
        profile_px=profile_px,
        denoise_frame=denoise_frame_index,
        denoise=DenoiseSettings(
            mask=MaskSettings(percentile=DEFAULT_PERCENTILE if percentile is None else percentile), margin_px=margin
        ),
    )
    console = Console(stderr=True)
    with Progress(transient=True, console=console) as progress:
        task = progress.add_task("frame contours, tables, overlays, profiles", total=len(selected))
        built = build_report(
            data,
            selected,
            theta,
            name=calibration.stem,
            dataset_label=str(dataset),
            calibration_label=str(calibration),
            run=run,
            options=options,
            time_offset_s=offset,
            n_paired=len(paired),
            on_progress=lambda done, total: progress.update(task, completed=done),
        )
    out.mkdir(parents=True, exist_ok=True)
    for source, png in built.images.items():
        (out / source).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out / source, png)
    atomic_write_text(out / "report.html", built.html)
    typer.echo(f"wrote {out / 'report.html'} ({len(built.images)} pictures)")


def read_run_record(folder: Path) -> RunRecord | None:
    """What a ``fls3d calibrate`` output ``folder`` holds (``calibration.json``, ``frames.csv``), or ``None``.

    A missing or unreadable ``calibration.json`` leaves the run's settings and weights unknown (the report says
    so); a ``frames.csv`` that exists but cannot be read is an error.
    """
    import numpy as np

    from fls3d.calib import CalibrationError, CalibrationSettings, LossWeights
    from fls3d.report import RunRecord

    document = _read_json(folder / "calibration.json")
    path = folder / "frames.csv"
    if document is None and not path.is_file():
        return None
    document = document or {}
    settings = weights = interval = None
    try:
        if isinstance(document.get("settings"), dict):
            settings = CalibrationSettings.from_dict(document["settings"], source=f"{folder / 'calibration.json'}")
        if isinstance(document.get("weights"), dict):
            weights = LossWeights.from_dict(document["weights"])
    except CalibrationError as error:
        typer.echo(f"warning: {error}; the report uses default settings", err=True)
    names = ("dy", "psi", "radius_scale", "az_scale")
    band = document.get("interval95")
    if isinstance(band, dict) and all(key in band for key in names):
        interval = np.array([band[key] for key in names], dtype=np.float64).reshape(4, 2)
    indices: list[int] = []
    estimates = np.zeros((0, 4))
    accepted: list[bool] = []
    statuses: dict[str, int] = {}
    if path.is_file():
        indices, estimates, accepted, statuses = read_frames_csv(path)
    verdict = document.get("verdict")
    return RunRecord(
        source=str(folder),
        settings=settings,
        weights=weights,
        interval95=interval,
        frame_indices=indices,
        estimates=estimates,
        accepted=accepted,
        statuses=statuses,
        verdict=verdict if isinstance(verdict, dict) and verdict.get("status") in ("pass", "warn", "fail") else None,
    )
