"""The full-model stage's minimiser: evaluations, time and accuracy of each ``Rigid6Settings.search`` variant.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/rigid6_search.py --cases 0,1,2,3,4,5,6,7,8,9 --frames 12 \\
        --variants "powell parabolic parabolic:step_px=1.5"

Per case of ``accuracy_rigid6.py`` (:func:`accuracy_rigid6.case_dataset`, realistic world): the 4-parameter
calibration once, then for each variant the stage as ``calibrate --model rigid6`` runs it without a mount
(:func:`fls3d.calib.rigid6_stage.run_rigid6_stage`, unseen parameters held at 0) and as ``accuracy_rigid6.py``'s tape
path runs it (a 1 cm / 0.5 deg tape-measured mount from the truth, seeded per case). Against the first variant
(the reference, main's minimiser): how far the result moved (px RMS over every third frame's cloud points inside
1.5 x the aperture of the reference result), the observable flags, the largest relative change of an interval; against
the truth: the mean object-point error (px, ``accuracy_rigid6.py``'s metric). Evaluations and the stage's CPU time.

A variant is ``name`` or ``name:field=value,field=value`` (fields of :class:`fls3d.calib.rigid6.Rigid6Settings`;
``objective=mi_psf`` takes a loss's name). Both paths use the variant's ``n_frames`` (the tape path's frames, its
matched start and its recovery are built on them).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

from accuracy_rigid6 import (
    APERTURE_FACTOR,
    _object_points,
    _pixel_error,
    _tape_measured,
    _tape_pose,
    _tape_uncertainty,
    case_dataset,
)
from fls3d.calib import CalibrationResult, calibrate_dataset
from fls3d.calib.rigid6 import (
    Rigid6Result,
    Rigid6Settings,
    alignment_resolution_px,
    matched_start,
    recover_start,
    refine_rigid6,
    rigid6_frames,
)
from fls3d.calib.rigid6_stage import run_rigid6_stage
from fls3d.data import Dataset
from fls3d.geometry import Rigid6
from fls3d.sim.mounts import true_model

TAPE = (0.01, math.radians(0.5))


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    """``"name:field=value,..."`` -> (label, the Rigid6Settings fields to set); ``name`` alone sets ``search``
    (``"powell@80"``: Powell with ``max_evals=80``)."""
    name, _, rest = text.partition(":")
    fields: dict[str, Any] = {}
    search, _, cap = name.partition("@")
    if search:
        fields["search"] = search
    if cap:
        fields["max_evals"] = int(cap)
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        default = getattr(Rigid6Settings(), key)
        if default is None or isinstance(default, str):  # objective=mi_psf
            fields[key] = value
        else:
            fields[key] = type(default)(float(value) if "." in value else int(value))
    return text, fields


def _settings(fields: dict[str, Any]) -> Rigid6Settings:
    old_tree = "search" not in {field.name for field in dataclasses.fields(Rigid6Settings)}  # before session 10
    if old_tree and fields.pop("search", "powell") != "powell":
        raise SystemExit("this tree's full-model stage has only Powell")
    return dataclasses.replace(Rigid6Settings(), **fields)


def _cloud_points(data: Dataset, model: Rigid6) -> NDArray[np.float64]:
    points = np.concatenate([np.asarray(f.cloud.points, dtype=np.float64) for f in data.frames()[::3]])
    projection = model.project(points, data.fan, aperture=APERTURE_FACTOR * data.fan.vfov / 2)
    chosen: NDArray[np.float64] = points[projection.inside]
    return chosen


def _moved_px(points: NDArray[np.float64], a: Rigid6, b: Rigid6, data: Dataset) -> float:
    pa, pb = a.project(points, data.fan), b.project(points, data.fan)
    return float(np.sqrt(np.mean((pa.u - pb.u) ** 2 + (pa.v - pb.v) ** 2)))


def case_rows(
    index: int, data: Dataset, result: CalibrationResult, variants: list[tuple[str, dict[str, Any]]]
) -> list[dict[str, Any]]:
    """Per variant: the held-at-0 and tape results and their figures (module docstring)."""
    assert data.truth is not None
    truth = true_model(data.truth)
    frames = data.frames(time_offset_s=result.time_offset_s)
    status = result.verdict.status if result.verdict is not None else "pass"
    theta = result.calibration
    tape_paths: dict[int, tuple[Any, ...]] = {}

    def tape_path(count: int) -> tuple[Any, ...]:
        """The tape path's frames, indices, start and whether it estimates, on ``count`` frames (the variant's)."""
        if count in tape_paths:
            return tape_paths[count]
        chosen, indices = rigid6_frames(frames, data.fan, result.settings, count=count)
        if status == "fail":  # as accuracy_rigid6.py's tape path: a recovery from the tape mount
            recovery = recover_start(chosen, _tape_pose(truth, TAPE, index), result.weights)
            tape_estimate = recovery.status == "pass"
            tape_start = (
                recovery.start
                if tape_estimate
                else matched_start(chosen, theta, _tape_measured(theta, truth, TAPE, index))
            )
        else:
            tape_start = matched_start(chosen, theta, _tape_measured(theta, truth, TAPE, index))
            tape_estimate = status == "pass"
        tape_paths[count] = (chosen, indices, tape_start, tape_estimate)
        return tape_paths[count]

    objects = _object_points(data, truth)
    rows: list[dict[str, Any]] = []
    for label, fields in variants:
        settings = _settings(dict(fields))
        chosen, indices, tape_start, tape_estimate = tape_path(settings.n_frames)
        cpu = time.process_time()
        # a tree before session 10 takes no settings here (its stage is Powell with the defaults)
        old_tree = "search" not in {field.name for field in dataclasses.fields(Rigid6Settings)}
        extra = {} if old_tree and settings == Rigid6Settings() else {"settings": settings}
        held = run_rigid6_stage(frames, data.fan, result, **extra)  # type: ignore[arg-type]
        held_cpu = time.process_time() - cpu
        stage = dataclasses.replace(settings, resolution_px=alignment_resolution_px(result.spread, chosen))
        cpu = time.process_time()
        taped = refine_rigid6(
            chosen,
            tape_start,
            result.weights,
            held_source="--mount",
            settings=stage,
            frame_indices=indices,
            estimate=tape_estimate,
            held_uncertainty=_tape_uncertainty(TAPE),
        )
        tape_cpu = time.process_time() - cpu
        rows.append(
            {
                "case": index,
                "variant": label,
                "status": status,
                "held": held,
                "tape": taped,
                "held_cpu": held_cpu,
                "tape_cpu": tape_cpu,
                "held_px": float(_pixel_error(objects, truth, held.model, data).mean()),
                "tape_px": float(_pixel_error(objects, truth, taped.model, data).mean()),
                "verdict": held.verdict.status if held.verdict is not None else "-",
            }
        )
    reference = rows[0]
    points = {key: _cloud_points(data, reference[key].model) for key in ("held", "tape")}
    for row in rows:
        for key in ("held", "tape"):
            mine: Rigid6Result = row[key]
            base: Rigid6Result = reference[key]
            row[f"{key}_moved"] = _moved_px(points[key], mine.model, base.model, data)
            row[f"{key}_flags"] = bool(np.array_equal(mine.observability.observable, base.observability.observable))
            with np.errstate(invalid="ignore", divide="ignore"):
                change = np.abs(np.asarray(mine.interval) / np.asarray(base.interval) - 1.0)
            row[f"{key}_interval"] = float(np.nanmax(change)) if np.isfinite(change).any() else 0.0
            row[f"{key}_loss"] = mine.loss - base.loss
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    """Markdown: one line per case and variant, then the means per variant over the estimating cases."""
    print(
        "| case | 4p | variant | evaluations (0 / tape) | stage CPU s (0 / tape) | moved px (0 / tape) | flags same | "
        "interval change (0 / tape) | loss - reference's (0 / tape) | verdict | truth px held at 0 | truth px tape |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        held, tape = row["held"], row["tape"]
        print(
            f"| {row['case']} | {row['status']} | {row['variant']} | {held.n_evaluations} / {tape.n_evaluations} | "
            f"{row['held_cpu']:.3f} / {row['tape_cpu']:.3f} | {row['held_moved']:.3f} / {row['tape_moved']:.3f} | "
            f"{'yes' if row['held_flags'] and row['tape_flags'] else 'NO'} | "
            f"{row['held_interval']:.3f} / {row['tape_interval']:.3f} | "
            f"{row['held_loss']:+.4f} / {row['tape_loss']:+.4f} | {row['verdict']} | "
            f"{row['held_px']:.3f} | {row['tape_px']:.3f} |"
        )
    print()
    print(
        "| variant | cases | mean evaluations (0 / tape) | mean stage CPU s (passing, held at 0) | "
        "mean truth px held at 0 | mean truth px tape | worse than the reference by > 0.1 px (0 / tape) |"
    )
    print("|---|---|---|---|---|---|---|")
    labels = list(dict.fromkeys(row["variant"] for row in rows))
    reference = {
        (row["case"], key): row[f"{key}_px"] for row in rows if row["variant"] == labels[0] for key in ("held", "tape")
    }
    for label in labels:
        mine = [row for row in rows if row["variant"] == label and row["status"] == "pass"]
        if not mine:
            continue
        worse = [
            sum(row[f"{key}_px"] > reference[(row["case"], key)] + 0.1 for row in mine) for key in ("held", "tape")
        ]
        print(
            f"| {label} | {len(mine)} | {np.mean([r['held'].n_evaluations for r in mine]):.0f} / "
            f"{np.mean([r['tape'].n_evaluations for r in mine]):.0f} | {np.mean([r['held_cpu'] for r in mine]):.3f} | "
            f"{np.mean([r['held_px'] for r in mine]):.3f} | {np.mean([r['tape_px'] for r in mine]):.3f} | "
            f"{worse[0]} / {worse[1]} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=str, default="0,1,2,3,4,5,6,7,8,9")
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--variants", type=str, default="powell parabolic", help="separated by spaces or ;")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    variants = [parse_variant(text) for text in args.variants.replace(";", " ").split()]
    rows: list[dict[str, Any]] = []
    for index in (int(c) for c in args.cases.split(",")):
        _, _, data = case_dataset(index, frames=args.frames, world="realistic")
        result = calibrate_dataset(data, n_jobs=args.jobs)
        rows.extend(case_rows(index, data, result, variants))
    print_table(rows)


if __name__ == "__main__":
    main()
