"""The paper's Tables I and II (and a parameter-error table for simulated data) as text and as JSON.

:func:`comparison_tables` turns a :class:`~fls3d.evaluate.compare.Comparison` into :class:`Table` rows of
formatted strings with the best value of each column flagged (as the paper prints it in bold);
:func:`tables_markdown` writes them as Markdown and :func:`comparison_to_dict` gives the ``metrics.json``
document. Nothing here reads or writes files.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fls3d.evaluate.compare import Comparison
from fls3d.evaluate.contours import CONTOUR_METRICS
from fls3d.evaluate.labelled import LABELLED_METRICS

__all__ = ["Table", "comparison_tables", "comparison_to_dict", "tables_markdown"]


@dataclass(frozen=True)
class Table:
    """A formatted table.

    Attributes:
        title: one line saying what it shows.
        headers: column headers (the first names the row).
        rows: formatted cells, one tuple per calibration.
        best: per cell, True where it holds the column's best value (never in the first column).
    """

    title: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    best: tuple[tuple[bool, ...], ...]


def _format(value: float, digits: int) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.{digits}f}"


def _table(
    title: str,
    headers: Sequence[str],
    names: Sequence[str],
    columns: Sequence[tuple[Sequence[float], int, bool | None]],
    counts: Sequence[int],
) -> Table:
    """``columns``: (values per row, digits, higher_is_better or None for no best marker)."""
    rows: list[tuple[str, ...]] = []
    best: list[tuple[bool, ...]] = []
    winners: list[set[int]] = []
    for values, digits, higher in columns:
        rounded = [round(v, digits) if math.isfinite(v) else math.nan for v in values]
        finite = [v for v in rounded if math.isfinite(v)]
        if higher is None or len(names) < 2 or not finite:
            winners.append(set())
            continue
        target = max(finite) if higher else min(finite)
        winners.append({i for i, v in enumerate(rounded) if v == target})
    for i, name in enumerate(names):
        cells = [name] + [_format(values[i], digits) for values, digits, _ in columns] + [str(counts[i])]
        flags = [False] + [i in won for won in winners] + [False]
        rows.append(tuple(cells))
        best.append(tuple(flags))
    return Table(title=title, headers=tuple(headers), rows=tuple(rows), best=tuple(best))


def comparison_tables(comparison: Comparison) -> list[Table]:
    """Table I (labelled frames), Table II (all frames) and, with a truth, the parameter errors."""
    names = [score.name for score in comparison.scores]
    labelled = [score.labelled.means() for score in comparison.scores]
    contours = [score.contours.means() for score in comparison.scores]
    tables = [
        _table(
            f"Table I: labelled frames ({comparison.labels_total - len(comparison.labels_skipped)} labels)",
            ("calibration", "Dice (F1) ↑", "IoU ↑", "Chamfer [px] ↓", "Reproj. error [px] ↓", "labels"),
            names,
            [
                ([row["dice"] for row in labelled], 3, True),
                ([row["iou"] for row in labelled], 3, True),
                ([row["chamfer_px"] for row in labelled], 2, False),
                ([row["reprojection_px"] for row in labelled], 2, False),
            ],
            [len(score.labelled.frames) for score in comparison.scores],
        ),
        _table(
            f"Table II: all frames ({comparison.frames_total} paired, "
            f"{comparison.frames_total - sum(comparison.frames_skipped.values())} with targets)",
            ("calibration", "Coverage ↑", "IoU ↑", "Mutual information [nats] ↑", "Hausdorff [px] ↓", "frames"),
            names,
            [
                ([row["coverage"] for row in contours], 3, True),
                ([row["iou"] for row in contours], 3, True),
                ([row["mi"] for row in contours], 3, True),
                ([row["hausdorff_px"] for row in contours], 2, False),
            ],
            [len(score.contours.frames) for score in comparison.scores],
        ),
    ]
    if comparison.truth is not None:
        errors = [score.parameter_errors or {} for score in comparison.scores]

        def column(key: str, factor: float) -> list[float]:
            return [row.get(key, math.nan) * factor for row in errors]

        tables.append(
            _table(
                "Parameter errors against the truth (estimate - truth)",
                ("calibration", "d_y [cm]", "psi [deg]", "s_r [%]", "s_alpha [%]", "corners [px] ↓", "labels"),
                names,
                [
                    (column("dy_m", 100.0), 2, None),
                    (column("psi_deg", 1.0), 3, None),
                    (column("s_r", 100.0), 2, None),
                    (column("s_alpha", 100.0), 2, None),
                    (column("corners_px", 1.0), 2, False),
                ],
                [len(score.labelled.frames) for score in comparison.scores],
            )
        )
    return tables


def tables_markdown(tables: Sequence[Table]) -> str:
    """The tables as Markdown, the best value of each column in bold."""
    lines: list[str] = []
    for table in tables:
        lines += [f"**{table.title}**", ""]
        lines.append("| " + " | ".join(table.headers) + " |")
        lines.append("|" + "|".join("---" for _ in table.headers) + "|")
        for cells, flags in zip(table.rows, table.best, strict=True):
            shown = [f"**{cell}**" if flag else cell for cell, flag in zip(cells, flags, strict=True)]
            lines.append("| " + " | ".join(shown) + " |")
        lines.append("")
    return "\n".join(lines)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def comparison_to_dict(comparison: Comparison, *, files: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The ``metrics.json`` document: means over frames per calibration, and what was skipped.

    Layout::

        {"calibrations": {NAME: {"file", "params", "labelled": {"dice", "iou", "chamfer_px", "reprojection_px",
         "frames"}, "all_frames": {"coverage", "iou", "mi", "hausdorff_px", "chamfer_px", "frames"},
         "parameter_errors"?}}, "labels": {"total", "evaluated", "skipped", "skipped_labels": [...]},
         "frames": {"total", "evaluated", "skipped": {reason: count}}, "time_offset_s", "truth"?}

    Non-finite means (nothing to average) are written as ``null``.
    """
    files = files or {}
    calibrations: dict[str, Any] = {}
    for score in comparison.scores:
        labelled: dict[str, Any] = {name: _finite(value) for name, value in score.labelled.means().items()}
        labelled["frames"] = len(score.labelled.frames)
        all_frames: dict[str, Any] = {name: _finite(value) for name, value in score.contours.means().items()}
        all_frames["frames"] = len(score.contours.frames)
        entry: dict[str, Any] = {
            "file": files.get(score.name, ""),
            "params": score.calibration.to_toml_table(),
            "labelled": labelled,
            "all_frames": all_frames,
        }
        if score.parameter_errors is not None:
            entry["parameter_errors"] = dict(score.parameter_errors)
        calibrations[score.name] = entry
    first = comparison.scores[0]
    document: dict[str, Any] = {
        "calibrations": calibrations,
        "labels": {
            "total": comparison.labels_total,
            "evaluated": len(first.labelled.frames),
            "skipped": len(comparison.labels_skipped),
            "skipped_labels": [
                {"number": s.number, "points_frame": s.cloud_index, "sonar_frame": s.fls_index, "reason": s.reason}
                for s in comparison.labels_skipped
            ],
        },
        "frames": {
            "total": comparison.frames_total,
            "evaluated": len(first.contours.frames),
            "skipped": dict(comparison.frames_skipped),
        },
        "time_offset_s": comparison.time_offset_s,
        "metrics": {"labelled": list(LABELLED_METRICS), "all_frames": list(CONTOUR_METRICS)},
    }
    if comparison.truth is not None:
        document["truth"] = comparison.truth.to_toml_table()
    return document
