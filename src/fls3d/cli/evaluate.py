"""``fls3d evaluate DATASET --calibration A [--against B ...]``: the paper's Tables I and II for each calibration.

One row per calibration, named after its file's stem (``manual.toml`` -> ``manual``; when two stems clash, the
parent directory is prefixed: ``auto/calibration``). With ``--out DIR`` it writes ``tables.md`` (the tables in
Markdown) and ``metrics.json`` (means over frames per calibration, the labels and frames skipped; layout in
:func:`fls3d.evaluate.comparison_to_dict`), atomically.

Labels: the dataset's own corner labels, or ``--labels FILE`` (a native ``labels.json`` or the paper's
``correspondences.json``). Labels that point at a cloud or an FLS image the dataset lacks are reported (a
warning line each, and counted in ``metrics.json``) and left out. (A dataset whose *own* labels file points
nowhere is refused by the reader; ``--labels`` is the way to evaluate with such a file.)
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from fls3d.cli._options import DATASET_HELP, MaxGapOption, TimeOffsetOption
from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    from fls3d.data import CornerLabel
    from fls3d.evaluate import Table

__all__ = ["calibration_names", "evaluate", "file_time_offset", "read_labels_file"]


def calibration_names(paths: list[Path]) -> list[str]:
    """Row names for calibration files: their stems, prefixed by the parent directory where stems clash."""
    stems = [path.stem for path in paths]
    names = [f"{path.parent.name}/{path.stem}" if stems.count(path.stem) > 1 else path.stem for path in paths]
    if len(set(names)) < len(names):
        names = [str(path) for path in paths]
    return names


def file_time_offset(path: Path) -> float | None:
    """The time offset a ``fls3d calibrate`` output stores (``[time_offset] seconds`` / ``time_offset_s``).

    ``None`` when the file stores none (or cannot be parsed: :func:`~fls3d.io.read_calibration` reports that).

    Raises:
        DatasetError: a stored offset that is not a finite number.
    """
    try:
        text = path.read_text(encoding="utf-8")
        document: Any = json.loads(text) if text.lstrip().startswith("{") else tomllib.loads(text)
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    value: Any = document.get("time_offset_s")
    table = document.get("time_offset")
    if isinstance(table, dict):
        value = table.get("seconds", value)
    if value is None:
        return None
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    from fls3d.io.errors import DatasetError

    # a stored offset that is not a number is a damaged file: applying 0 instead would pair the wrong frames
    raise DatasetError(f"{path}: the stored time offset must be a finite number of seconds, got {value!r}")


def read_labels_file(path: Path) -> list[CornerLabel]:
    """Corner labels from a native ``labels.json`` (``{"version": 1, "order", "labels"}``) or the paper's
    ``correspondences.json`` (a list, corners in "Z" order). Indices are not checked here: the evaluation
    reports labels that point at frames the dataset lacks."""
    from fls3d.io._checks import corner_labels_from_json
    from fls3d.io.errors import DatasetError

    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as error:
        raise DatasetError(f"{path}: labels file not found") from error
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: not a readable JSON labels file ({error})") from error
    if isinstance(document, list):
        return corner_labels_from_json(document, where=str(path), z_order=True)
    if not isinstance(document, dict) or "labels" not in document:
        raise DatasetError(f'{path}: expected a list of correspondences or an object with "labels"')
    order = document.get("order", "polygon")
    if order not in ("polygon", "z"):
        raise DatasetError(f"{path}: order must be 'polygon' or 'z', got {order!r}")
    return corner_labels_from_json(document["labels"], where=str(path), z_order=order == "z")


@removes_empty_output
def evaluate(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
    calibration: Annotated[
        Path,
        typer.Option(
            "--calibration", "-c", help="Calibration file: the authors' TOML (calibration_params table) or fls3d JSON."
        ),
    ],
    against: Annotated[
        list[Path] | None, typer.Option("--against", help="Further calibration files to compare (repeatable).")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Directory for tables.md and metrics.json (created).")
    ] = None,
    labels: Annotated[
        Path | None,
        typer.Option(
            "--labels", help="Corner labels file (labels.json or correspondences.json) instead of the dataset's."
        ),
    ] = None,
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames for Table II, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    time_offset: TimeOffsetOption = None,
    max_gap: MaxGapOption = None,
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6).")
    ] = None,
    percentile: Annotated[
        float | None,
        typer.Option(
            "--percentile", min=0.0, max=100.0, help="FLS mask percentile of the Table II contours (default 98.5)."
        ),
    ] = None,
) -> None:
    """Score calibrations on hand-labelled frames (Table I) and on all frames' contours (Table II)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import Progress

    from fls3d import __version__
    from fls3d.data import parse_frame_slice
    from fls3d.errors import Fls3dError
    from fls3d.evaluate import (
        compare_calibrations,
        comparison_tables,
        comparison_to_dict,
        evaluation_settings,
        tables_markdown,
    )
    from fls3d.features import WHOLE_TARGET_PERCENTILE
    from fls3d.io.atomic import atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset

    if out is not None:
        from fls3d.io.run import check_output_dir

        check_output_dir(out)
    if percentile is None:
        percentile = WHOLE_TARGET_PERCENTILE

    paths = [calibration, *(against or [])]
    thetas = [read_calibration(path) for path in paths]
    names = calibration_names(paths)
    selection = parse_frame_slice(frames) if frames is not None else None
    chosen_labels = read_labels_file(labels) if labels is not None else None
    data = read_dataset(dataset, range_max=range_max, lazy=True)
    if not data.pings:
        raise Fls3dError(
            f"{dataset}: the dataset has no FLS images to score the calibration on (a .sonar recording holds the "
            "3D sonar only: join it with an FLS recording with fls3d extract --fls FLS --cloud CLOUD)"
        )
    offset = time_offset if time_offset is not None else (file_time_offset(calibration) or 0.0)
    console = Console()
    errors = Console(stderr=True)
    n_paired = len(data.frames(max_gap_s=max_gap, time_offset_s=offset))
    if selection is not None and not range(n_paired)[selection]:
        # as overlay, denoise and targets do: an empty selection is a typo, not an empty Table II
        raise Fls3dError(f"{dataset}: --frames {frames} selects no paired frame (of {n_paired})")
    if not n_paired:
        errors.print(
            "[yellow]warning:[/yellow] no cloud pairs with an FLS ping"
            + (f" within --max-gap {max_gap:g} s" if max_gap is not None else "")
            + ": Table II is empty",
            soft_wrap=True,
        )
    with Progress(transient=True, console=errors) as progress:
        task = progress.add_task("frame contours", total=None)
        comparison = compare_calibrations(
            data,
            list(zip(names, thetas, strict=True)),
            labels=chosen_labels,
            frames=selection,
            time_offset_s=offset,
            max_gap_s=max_gap,
            settings=evaluation_settings(percentile),
            on_progress=lambda done, total: progress.update(task, completed=done, total=total),
        )
    for skipped in comparison.labels_skipped:
        errors.print(
            f"[yellow]warning:[/yellow] label {skipped.number} (points_frame {skipped.cloud_index}, sonar_frame "
            f"{skipped.fls_index}) skipped: {escape(skipped.reason)}",
            soft_wrap=True,
        )
    if not comparison.labels_total:
        errors.print("[yellow]note:[/yellow] no corner labels: Table I is empty (give --labels FILE)", soft_wrap=True)
    for reason, count in comparison.frames_skipped.items():
        errors.print(f"note: {count} frames skipped for Table II: {escape(reason)}", soft_wrap=True)
    tables = comparison_tables(comparison)
    for table in tables:
        console.print(_rich_table(table))
    if out is not None:
        document = comparison_to_dict(
            comparison, files={name: str(path) for name, path in zip(names, paths, strict=True)}
        )
        document["dataset"] = str(dataset)
        document["fls_mask_percentile"] = percentile
        document["version"] = __version__
        atomic_write_text(out / "tables.md", tables_markdown(tables), make_parents=True)
        atomic_write_text(out / "metrics.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
        console.print(f"wrote {out / 'tables.md'} and {out / 'metrics.json'} (time offset {offset:+.3f} s)")


def _rich_table(table: Table) -> Any:
    from rich.markup import escape
    from rich.table import Table as RichTable

    shown = RichTable(title=escape(table.title), title_justify="left")
    for header in table.headers:
        shown.add_column(escape(header), justify="left" if header == table.headers[0] else "right")
    for cells, flags in zip(table.rows, table.best, strict=True):
        shown.add_row(
            *(
                f"[bold green]{escape(cell)}[/bold green]" if flag else escape(cell)
                for cell, flag in zip(cells, flags, strict=True)
            )
        )
    return shown
