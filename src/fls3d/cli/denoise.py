"""``fls3d denoise DATASET --calibration FILE --out DIR``: remove clutter from the 3D-sonar clouds.

Output directory:

* ``clouds/NNNNNN.ply``: the cleaned cloud of frame NNNNNN (the cloud's index in the dataset; for a paper
  snapshot its index in ``points.npy``), with the input's intensity and labels where present;
* ``keep/NNNNNN.npy``: ``(N,)`` bool, True for the kept points, over the input cloud in its input order;
* ``frames/NNNNNN.json``: the frame's counts and the run key; written last, so its presence marks the frame
  done. A rerun with the same settings, calibration and dataset skips such frames; other settings need
  ``--overwrite`` (or another ``--out``);
* ``run.json``: the run key, the settings and the calibration, written before the first frame;
* ``summary.json``: totals, per-frame counts and, for labelled (simulated) clouds, the point-level scores of
  :mod:`fls3d.evaluate.points` (object recall, clutter removal, precision, kept fraction per label).

Every file is written atomically (:mod:`fls3d.io.atomic`).
"""

from __future__ import annotations

import enum
import hashlib
import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from fls3d.cli._options import DATASET_HELP, MaxGapOption, TimeOffsetOption, failed_verdict_warning, interrupted_exit
from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    from collections.abc import Iterator

    import numpy as np
    from numpy.typing import NDArray

    from fls3d.data import Cloud, FlsPing
    from fls3d.denoise import DenoiseSettings, SorScale
    from fls3d.evaluate import LabelCounts

__all__ = ["denoise", "parse_working_range"]

RUN_JSON = "run.json"
SUMMARY_JSON = "summary.json"


class Method(enum.StrEnum):
    """The filters ``fls3d denoise`` offers."""

    fls = "fls"
    sor = "sor"
    fls_sor = "fls+sor"


def parse_working_range(text: str) -> tuple[float, float]:
    """``"MIN:MAX"`` metres (e.g. ``"0.5:6"``) into ``(min, max)``; typer.BadParameter when malformed."""
    parts = text.replace(",", ":").split(":")
    try:
        low, high = (float(part) for part in parts)
    except ValueError as error:
        raise typer.BadParameter(f"--working-range must be MIN:MAX metres, e.g. 0.5:6, got {text!r}") from error
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high):
        raise typer.BadParameter(f"--working-range needs 0 <= MIN < MAX metres, got {text!r}")
    return low, high


def _run_key(settings: DenoiseSettings, theta: dict[str, float], dataset: Path, n_clouds: int, offset: float) -> str:
    from fls3d.io.run import dataset_fingerprint

    payload = json.dumps(
        {
            "settings": settings.to_dict(),
            "calibration": theta,
            "dataset": str(dataset.resolve()),
            "fingerprint": dataset_fingerprint(dataset),
            "clouds": n_clouds,
            "time_offset_s": offset,
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _npy_bytes(array: NDArray[np.bool_]) -> bytes:
    import numpy as np

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _done_keep(out: Path, index: int, key: str, n_points: int) -> NDArray[np.bool_] | None:
    """The keep mask of a frame finished by an earlier run with the same key, or None."""
    import numpy as np

    record_path = out / "frames" / f"{index:06d}.json"
    keep_path = out / "keep" / f"{index:06d}.npy"
    if not (record_path.is_file() and keep_path.is_file() and (out / "clouds" / f"{index:06d}.ply").is_file()):
        return None
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
        keep = np.load(keep_path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    if keep.dtype != np.bool_ or keep.shape != (n_points,):
        return None
    result: NDArray[np.bool_] = keep
    return result


def _check_previous_run(out: Path, key: str, *, overwrite: bool) -> None:
    from fls3d.errors import Fls3dError

    path = out / RUN_JSON
    if overwrite or not path.is_file():
        return
    try:
        previous = json.loads(path.read_text(encoding="utf-8")).get("key")
    except (OSError, ValueError, AttributeError):
        previous = None
    if previous != key:
        raise Fls3dError(
            f"{out} holds a denoising run with other settings, calibration or dataset (run key {previous} vs "
            f"{key}); pass --overwrite to replace its frames, or choose another --out"
        )


@removes_empty_output
def denoise(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (created; a rerun resumes).")],
    calibration: Annotated[
        Path | None,
        typer.Option(
            "--calibration",
            "-c",
            help="Calibration file: the authors' TOML (calibration_params table) or fls3d JSON; needed by the "
            "FLS filter, not by --method sor.",
        ),
    ] = None,
    method: Annotated[
        Method, typer.Option("--method", help="fls (the paper's FLS-mask filter), sor, or fls+sor.")
    ] = Method.fls,
    margin: Annotated[
        float, typer.Option("--margin", min=0.0, help="Grow the FLS mask by this many PIXELS before the lookup.")
    ] = 2.0,
    percentile: Annotated[
        float | None,
        typer.Option("--percentile", min=0.0, max=100.0, help="FLS bright-mask percentile (default 98.5)."),
    ] = None,
    working_range: Annotated[
        str | None,
        typer.Option("--working-range", help="Keep only points displayed within MIN:MAX METRES (e.g. 0.5:6)."),
    ] = None,
    sor_k: Annotated[int, typer.Option("--sor-k", min=1, help="SOR neighbours per point.")] = 20,
    sor_std: Annotated[float, typer.Option("--sor-std", help="SOR threshold in standard deviations.")] = 2.0,
    sor_scale: Annotated[
        str,
        typer.Option(
            "--sor-scale",
            help="metric (PCL / Open3D SOR) or range (neighbour distances divided by the spacing the 3D sonar's "
            "angular grid gives at each point's range).",
        ),
    ] = "metric",
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames to denoise, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    time_offset: TimeOffsetOption = None,
    max_gap: MaxGapOption = None,
    range_max: Annotated[
        float | None,
        typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6), as elsewhere."),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Recompute every frame even if OUT holds another run.")
    ] = False,
) -> None:
    """Keep the 3D-sonar points that the calibrated FLS image confirms (or run the SOR baseline)."""
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from fls3d import __version__
    from fls3d.cli.evaluate import file_time_offset
    from fls3d.data import Cloud, parse_frame_slice
    from fls3d.denoise import DEFAULT_PERCENTILE, DenoiseSettings, denoise_frame
    from fls3d.errors import Fls3dError
    from fls3d.evaluate import LabelCounts, label_counts
    from fls3d.features import MaskSettings
    from fls3d.geometry import Calibration
    from fls3d.io.atomic import atomic_write_bytes, atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset
    from fls3d.io.ply import write_ply
    from fls3d.io.run import DENOISE_LAYOUT, RunFolder, check_output_dir

    check_output_dir(out)
    settings = DenoiseSettings(
        method=method.value,
        mask=MaskSettings(percentile=DEFAULT_PERCENTILE if percentile is None else percentile),
        margin_px=margin,
        working_range=parse_working_range(working_range) if working_range is not None else None,
        sor_k=sor_k,
        sor_std_ratio=sor_std,
        sor_scale=_sor_scale(sor_scale),
    )
    if calibration is None and settings.uses_fls:
        raise Fls3dError(f"--method {method.value} projects the cloud into the FLS image: give --calibration FILE")
    theta = read_calibration(calibration) if calibration is not None else Calibration.identity()
    if calibration is not None:
        failed_verdict_warning(calibration)
    selection = parse_frame_slice(frames) if frames is not None else None
    file_offset = file_time_offset(calibration) if calibration is not None else None
    offset = time_offset if time_offset is not None else (file_offset or 0.0)
    data = read_dataset(dataset, range_max=range_max, lazy=True)
    # (cloud index, ping index) pairs; each frame's cloud and ping are read only when it is denoised (a lazily
    # read dataset then streams: memory stays that of a few frames however long the recording).
    if settings.uses_fls:
        if not data.pings:
            raise Fls3dError(f"{dataset}: the dataset has no FLS images; --method {method.value} needs them (try sor)")
        paired_frames = data.frames(max_gap_s=max_gap, time_offset_s=offset)
        pairs = list(zip(paired_frames.cloud_index.tolist(), paired_frames.fls_index.tolist(), strict=True))
    else:
        pairs = [(index, -1) for index in range(len(data.clouds))]
    paired = len(pairs)
    if selection is not None:
        pairs = pairs[selection]

    def _jobs() -> Iterator[tuple[int, int, Cloud, FlsPing | None]]:
        for index, fls_index in pairs:
            yield index, fls_index, data.clouds[index], (data.pings[fls_index] if fls_index >= 0 else None)

    jobs = pairs
    if not jobs:
        raise Fls3dError(f"{dataset}: no frame to denoise ({paired} paired frames, selection {frames!r})")

    key = _run_key(settings, theta.to_toml_table(), dataset, len(data.clouds), offset)
    _check_previous_run(out, key, overwrite=overwrite)
    if overwrite:
        RunFolder(out, DENOISE_LAYOUT).remove_run()  # stale clouds of a larger earlier run must not stay behind
    out.mkdir(parents=True, exist_ok=True)
    run = {
        "key": key,
        "version": __version__,
        "dataset": str(dataset),
        "calibration_file": None if calibration is None else str(calibration),
        "calibration": None if calibration is None else theta.to_toml_table(),
        "time_offset_s": offset,
        "settings": settings.to_dict(),
    }
    atomic_write_text(out / RUN_JSON, json.dumps(run, indent=2) + "\n")
    for folder in ("clouds", "keep", "frames"):
        (out / folder).mkdir(exist_ok=True)

    console = Console(stderr=True)
    per_frame: list[dict[str, Any]] = []
    counts = LabelCounts.zeros()
    labelled = 0
    reused = 0
    with Progress(
        TextColumn("denoising"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console, transient=True
    ) as progress:
        task = progress.add_task("denoising", total=len(jobs))
        try:
            for index, fls_index, cloud, ping in _jobs():
                keep = None if overwrite else _done_keep(out, index, key, len(cloud))
                if keep is None:
                    result = denoise_frame(
                        cloud.points,
                        image=None if ping is None else ping.image,
                        fan=data.fan,
                        calibration=theta,
                        settings=settings,
                    )
                    keep = result.keep
                    kept_cloud = Cloud(
                        stamp_ns=cloud.stamp_ns,
                        points=np.ascontiguousarray(cloud.points[keep]),
                        intensity=None if cloud.intensity is None else cloud.intensity[keep],
                        labels=None if cloud.labels is None else cloud.labels[keep],
                    )
                    write_ply(out / "clouds" / f"{index:06d}.ply", kept_cloud)
                    atomic_write_bytes(out / "keep" / f"{index:06d}.npy", _npy_bytes(keep))
                    record = {"index": index, "fls_index": fls_index, "points": len(cloud), "kept": int(keep.sum())}
                    atomic_write_text(out / "frames" / f"{index:06d}.json", json.dumps({**record, "key": key}) + "\n")
                else:
                    reused += 1
                per_frame.append(
                    {"index": index, "fls_index": fls_index, "points": len(cloud), "kept": int(keep.sum())}
                )
                if cloud.labels is not None:
                    counts = counts + label_counts(keep, cloud.labels)
                    labelled += 1
                progress.advance(task)
        except KeyboardInterrupt:
            console.print(
                f"interrupted: {len(per_frame)} denoised frames are kept in {out}; run the same command again to "
                "resume from them"
            )
            raise interrupted_exit() from None

    summary = _summary(run, per_frame, counts if labelled else None, paired=paired, reused=reused)
    atomic_write_text(out / SUMMARY_JSON, json.dumps(summary, indent=2) + "\n")
    _print_summary(Console(), summary, counts if labelled else None, out)


def _summary(
    run: dict[str, Any], per_frame: list[dict[str, Any]], counts: LabelCounts | None, *, paired: int, reused: int
) -> dict[str, Any]:
    points = sum(frame["points"] for frame in per_frame)
    kept = sum(frame["kept"] for frame in per_frame)
    return {
        **{key: run[key] for key in ("version", "dataset", "calibration_file", "calibration", "settings")},
        "frames": {"denoised": len(per_frame), "reused": reused, "available": paired},
        "points": {"input": points, "kept": kept, "kept_fraction": kept / points if points else None},
        "labels": None if counts is None else counts.to_dict(),
        "per_frame": per_frame,
    }


def _print_summary(console: Any, summary: dict[str, Any], counts: LabelCounts | None, out: Path) -> None:
    from rich.table import Table

    frames, points = summary["frames"], summary["points"]
    table = Table(title=f"denoise ({summary['settings']['method']})", title_justify="left", show_header=False)
    table.add_column("what", style="bold")
    table.add_column("value")
    table.add_row("frames", f"{frames['denoised']} denoised ({frames['reused']} reused from an earlier run)")
    fraction = points["kept_fraction"]
    table.add_row(
        "points", f"{points['kept']} of {points['input']} kept ({'n/a' if fraction is None else f'{fraction:.1%}'})"
    )
    if counts is not None:
        table.add_row("object recall", f"{counts.object_recall:.3f}  (kept object / all object points)")
        table.add_row(
            "clutter removal", f"{counts.clutter_removal:.3f}  (removed / all clutter, water-column, outlier points)"
        )
        table.add_row("precision", f"{counts.precision:.3f}  (kept object / all kept points)")
        table.add_row("seafloor removal", f"{counts.seafloor_removal:.3f}")
        table.add_row(
            "kept per label", ", ".join(f"{name} {value:.3f}" for name, value in counts.kept_fractions().items())
        )
    console.print(table)
    console.print(f"wrote {out / 'clouds'}, {out / 'keep'}, {out / SUMMARY_JSON}")


def _sor_scale(text: str) -> SorScale:
    from fls3d.denoise import SOR_SCALES

    for scale in SOR_SCALES:
        if text == scale:
            return scale
    raise typer.BadParameter(f"--sor-scale must be one of {', '.join(SOR_SCALES)}, got {text!r}")
