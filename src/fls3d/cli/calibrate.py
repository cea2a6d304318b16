"""``fls3d calibrate DATASET``: auto-calibrate the FLS against the 3D sonar and write the result.

Output directory (default ``./calibration``):

* ``calibration.toml``: the authors' ``[calibration_params]`` table first (``Calibration.to_toml``), then the
  spread, the interval, the frames used, the time offset, the settings and the version;
* ``calibration.json``: the same and more (weights, losses of the start and the result, warnings);
* ``frames.csv``: one row per frame: estimate, loss, accepted or rejected and why;
* ``overlays/``: a few frames with the FLS contours and the cloud contours before and after, and
  ``estimates.png``, the per-frame estimates with their median and interval;
* ``frames.jsonl``: the append-only journal of per-frame results, flushed after each frame. An interrupted run
  resumes from it: results whose run key (a hash of the settings, the start, the coarse stage, the weights and
  the time offset) matches are reused. A torn last line (interruption mid-write) is ignored.

The final files are written atomically (:mod:`fls3d.io.atomic`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from fls3d.cli._options import DATASET_HELP, interrupted_exit
from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    from fls3d.calib import CalibrationResult, CalibrationSettings, FrameResult
    from fls3d.calib.rigid6 import Rigid6Result
    from fls3d.data import Dataset
    from fls3d.geometry import Calibration
    from fls3d.io.run import RunFolder

__all__ = ["JOURNAL_NAME", "calibrate", "read_journal"]

JOURNAL_NAME = "frames.jsonl"


def read_journal(path: Path) -> list[FrameResult]:
    """Per-frame results recorded in a journal; unreadable lines (a torn last line) are skipped."""
    from fls3d.io.run import CALIBRATE_LAYOUT, RunFolder

    return _results(RunFolder(path.parent, CALIBRATE_LAYOUT).read_journal())


def _results(records: list[dict[str, Any]]) -> list[FrameResult]:
    from fls3d.calib import CalibrationError, FrameResult

    results = []
    for record in records:
        try:
            results.append(FrameResult.from_dict(record))
        except (CalibrationError, KeyError, TypeError, ValueError):
            continue
    return results


def _options_key(**options: Any) -> str:
    """A short hash of the options that shape a calibration's results (not --jobs, --scheduler, --overlays)."""
    import hashlib

    return hashlib.sha256(json.dumps(options, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _parse_time_offset(text: str) -> float | str:
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError as error:
        raise typer.BadParameter(f"--time-offset must be 'auto' or a number of seconds, got {text!r}") from error
    if not math.isfinite(value):
        raise typer.BadParameter(f"--time-offset must be finite, got {text!r}")
    return value


@removes_empty_output
def calibrate(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("calibration"),
    init: Annotated[
        str | None,
        typer.Option("--init", help="Start guess dy_m,psi_DEGREES,s_r,s_alpha (psi in degrees; default identity)."),
    ] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Local worker processes.")] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Dask scheduler tcp://HOST:PORT (needs the 'cluster' extra)."),
    ] = None,
    time_offset: Annotated[
        str, typer.Option("--time-offset", help="'auto' or seconds added to the 3D-sonar stamps.")
    ] = "0",
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames to use, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    range_max: Annotated[
        float | None,
        typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6).", min=0.0),
    ] = None,
    overlays: Annotated[int, typer.Option("--overlays", min=0, help="Frames drawn in overlays/.")] = 4,
    weights: Annotated[
        str,
        typer.Option(
            "--weights",
            help="Loss weights: 'mi' (mutual information alone, the default), 'spearman' (the paper's weights "
            "from perturbations), name=weight pairs of the registered losses (e.g. 'mi=1,chamfer=0.5') or four "
            "numbers chamfer,mi,iou,coverage.",
        ),
    ] = "mi",
    model: Annotated[
        str,
        typer.Option(
            "--model",
            help="paper (theta, the default) or rigid6 (then refine the full 6-DoF mount with slant range: what the "
            "data can see is estimated, the rest held at --mount or 0 and reported as held).",
        ),
    ] = "paper",
    mount: Annotated[
        str | None,
        typer.Option(
            "--mount",
            help="With --model rigid6: the measured x_m,z_m,roll_deg,pitch_deg of the 3D sonar in the FLS frame "
            "(FRD; as fls3d export --mount) or a YAML / URDF snippet file; the start and the held values.",
        ),
    ] = None,
    mount_accuracy: Annotated[
        str | None,
        typer.Option(
            "--mount-accuracy",
            help="With --mount: how well it was measured, one sigma, as offset_m,angle_deg (x and z; roll and "
            "pitch); default 0.01 m and 0.0087 rad, about 0.5 deg (a tape measure), or the mount file's "
            "accuracy_m / accuracy_deg. The held values carry it into the estimated ones' intervals.",
        ),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the run OUT holds (another dataset or other options).")
    ] = False,
    checks: Annotated[
        bool,
        typer.Option(
            "--checks/--no-checks",
            help="Setup checks and negative control (mirrored image, cloud convention, range, time offset).",
        ),
    ] = True,
) -> None:
    """Calibrate theta = (d_y, psi, s_r, s_alpha) between the FLS and the 3D sonar from a recording."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from fls3d.calib import calibrate_dataset
    from fls3d.cli._options import parse_scheduler, parse_theta
    from fls3d.data import parse_frame_slice
    from fls3d.io.detect import read_dataset
    from fls3d.io.run import CALIBRATE_LAYOUT, RunFolder, check_output_dir, dataset_fingerprint

    if model not in ("paper", "rigid6"):
        raise typer.BadParameter(f"--model must be paper or rigid6, got {model!r}")
    if mount is not None and model != "rigid6":
        raise typer.BadParameter("--mount is used by --model rigid6 (for export, give it to fls3d export --mount)")
    if mount_accuracy is not None and mount is None:
        raise typer.BadParameter("--mount-accuracy says how well --mount was measured: give --mount too")
    accuracy = _parse_mount_accuracy(mount_accuracy) if mount_accuracy is not None else None
    settings = _settings_with_weights(weights)
    start = parse_theta(init, option="--init") if init is not None else None
    offset = _parse_time_offset(time_offset)
    selection = parse_frame_slice(frames) if frames is not None else None
    if scheduler is not None:
        scheduler = parse_scheduler(scheduler)
    check_output_dir(out)
    data = read_dataset(dataset, range_max=range_max, lazy=True)
    console = Console(stderr=True)
    folder = RunFolder(out, CALIBRATE_LAYOUT)
    identity = {
        "dataset": str(dataset.resolve()),
        "fingerprint": dataset_fingerprint(dataset),
        "options": _options_key(
            settings=settings.to_dict(),
            init=None if start is None else start.as_array().tolist(),
            time_offset=offset,
            frames=frames,
            range_max=range_max,
            checks=checks,
            model=model,
            mount=mount,
            # only when given, so that run folders written before the option existed still resume
            **({"mount_accuracy": mount_accuracy} if mount_accuracy is not None else {}),
        ),
    }
    state = folder.claim(identity, overwrite=overwrite)
    if state == "resume-changed":
        console.print(
            f"[yellow]note:[/yellow] the dataset's files changed since the run in {out} began: frames whose data "
            "changed are recomputed"
        )
    known = _results(folder.read_journal())
    written = 0

    try:
        with Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            transient=True,
        ) as progress:
            tasks: dict[str, Any] = {}

            def on_progress(stage: str, done: int, total: int) -> None:
                if stage not in tasks:
                    tasks[stage] = progress.add_task(stage, total=max(total, 1))
                progress.update(tasks[stage], completed=done, total=max(total, 1))

            with folder.journal() as append:

                def on_result(result: FrameResult) -> None:
                    nonlocal written
                    append(result.to_dict())
                    written += 1

                result = calibrate_dataset(
                    data,
                    settings=settings,
                    start=start,
                    time_offset=offset,  # type: ignore[arg-type]
                    frames=selection,
                    n_jobs=jobs,
                    scheduler=scheduler,
                    known_results=known,
                    on_result=on_result,
                    on_progress=on_progress,
                    checks=checks,
                )
    except KeyboardInterrupt:
        kept = len(known) + written
        if kept == 0:
            folder.discard_if_empty()
        console.print(
            f"interrupted: {kept} per-frame results are kept in {out / JOURNAL_NAME}; run the same command again "
            "to resume from them"
            if kept
            else "interrupted before any frame was done; nothing was kept"
        )
        raise interrupted_exit() from None
    except BaseException:
        if len(known) + written == 0:
            folder.discard_if_empty()
        raise
    full = _rigid6_stage(data, result, mount, selection, accuracy) if model == "rigid6" else None
    _write_outputs(folder, data, result, overlays=overlays, rigid6=full)
    folder.compact_journal([record.result.to_dict() for record in result.frames])
    _summary(console, result, out)
    if full is not None:
        _rigid6_summary(console, full, data)
    if data.truth is not None:
        _truth_table(console, result, data.truth.calibration, data.truth.time_offset_s)
    _print_verdict(console, result)
    if full is not None and full.verdict is not None:
        # --model rigid6: the exit code follows the full model's verdict (a recovered candidate still fails).
        _print_rigid6_verdict(console, full.verdict)
        if full.verdict.status == "fail":
            raise typer.Exit(1)
        return
    if result.verdict is not None and result.verdict.status == "fail":
        raise typer.Exit(1)


def _parse_mount_accuracy(text: str) -> tuple[float, float]:
    """``offset_m,angle_deg`` -> (metres, radians), both positive and finite, or a BadParameter naming the option."""
    import math

    parts = text.split(",")
    try:
        length, angle = (float(part) for part in parts)
    except ValueError:
        raise typer.BadParameter(f"--mount-accuracy {text!r}: expected offset_m,angle_deg (two numbers)") from None
    if not all(math.isfinite(value) and value > 0 for value in (length, angle)):
        raise typer.BadParameter(f"--mount-accuracy {text!r}: both numbers must be positive and finite")
    return length, math.radians(angle)


def _rigid6_stage(
    data: Dataset,
    result: CalibrationResult,
    mount: str | None,
    selection: slice | None,
    accuracy: tuple[float, float] | None = None,
) -> Rigid6Result:
    """The full-model stage after the 4-parameter result (:func:`fls3d.calib.rigid6_stage.run_rigid6_stage`)."""
    import dataclasses

    from fls3d.calib.rigid6_stage import run_rigid6_stage
    from fls3d.geometry import MountPose
    from fls3d.io.mount import full_pose_frd, parse_mount

    measured = parse_mount(mount) if mount is not None else None
    if measured is not None and accuracy is not None:
        measured = dataclasses.replace(measured, length_accuracy=accuracy[0], angle_accuracy=accuracy[1])
    pose = MountPose.from_sonar3d_to_fls(full_pose_frd(result.calibration, measured)) if measured else None
    frames = data.frames(time_offset_s=result.time_offset_s)
    if selection is not None:
        frames = frames[selection]
    if measured is None:
        return run_rigid6_stage(frames, data.fan, result)
    return run_rigid6_stage(
        frames,
        data.fan,
        result,
        mount=pose,
        mount_source=measured.source,
        mount_accuracy=(measured.length_accuracy, measured.angle_accuracy),
    )


def _interval_text(full: Rigid6Result, index: int, angle: bool) -> str:
    """The estimated parameter's interval with the held values' uncertainty included ("-" where held)."""
    import math

    if full.interval is None or not math.isfinite(full.interval[index]):
        return "-"
    value = float(full.interval[index])
    return f"{math.degrees(value):.4f}" if angle else f"{value:.4f}"


def _rigid6_summary(console: Any, full: Rigid6Result, data: Dataset) -> None:
    import math

    from rich.table import Table

    from fls3d.geometry import RIGID6_NAMES

    table = Table(title="full model (rigid6): FLS pose in the 3D-sonar frame")
    table.add_column("parameter")
    table.add_column("value")
    table.add_column("sigma")
    table.add_column("interval")
    table.add_column("status")
    truth = None
    if data.truth is not None and data.truth.geometry_mode == "physical":
        from fls3d.sim.mounts import true_model

        truth = true_model(data.truth).as_array()
        table.add_column("truth")
    values = full.model.as_array()
    for i, name in enumerate(RIGID6_NAMES):
        angle = name in ("roll", "pitch", "yaw")
        shown = math.degrees(values[i]) if angle else values[i]
        unit = " deg" if angle else (" m" if name in ("x", "y", "z") else "")
        sigma = full.observability.sigma[i]
        sigma_shown = math.degrees(sigma) if angle else sigma
        row = [
            name,
            f"{shown:+.4f}{unit}",
            f"{sigma_shown:.4f}" if math.isfinite(sigma) else "-",
            _interval_text(full, i, angle),
            "estimated" if full.observability.observable[i] else f"HELD ({full.held_source})",
        ]
        if truth is not None:
            row.append(f"{(math.degrees(truth[i]) if angle else truth[i]):+.4f}")
        table.add_row(*row)
    console.print(table)
    console.print(
        f"full-model stage: {full.n_frames} frames, {full.n_evaluations} evaluations, {full.seconds:.2f} s, "
        f"observability read at {full.resolution_px:.2f} px (the 4-parameter frames' spread); "
        f"loss {full.loss_start:.4g} -> {full.loss:.4g}"
    )


def _print_rigid6_verdict(console: Any, verdict: Any) -> None:
    """The full model's verdict (``fls3d.calib.rigid6.rigid6_verdict``), printed after the 4-parameter one."""
    colour = {"pass": "green", "warn": "yellow", "fail": "red"}[verdict.status]
    console.print(f"[bold {colour}]full-model (rigid6) verdict: {verdict.status.upper()}[/bold {colour}]")
    for reason in verdict.reasons:
        console.print(f"  [{colour}]-[/{colour}] {reason}")


def _print_verdict(console: Any, result: CalibrationResult) -> None:
    """The verdict, printed last: green pass, amber warn, red fail, with the reasons."""
    verdict = result.verdict
    if verdict is None:
        return
    colour = {"pass": "green", "warn": "yellow", "fail": "red"}[verdict.status]
    console.print(f"[bold {colour}]verdict: {verdict.status.upper()}[/bold {colour}]")
    for reason in verdict.reasons:
        console.print(f"  [{colour}]-[/{colour}] {reason}")
    figures = verdict.figures
    shown = []
    target = figures.get("target_coverage")
    if isinstance(target, float) and math.isfinite(target):
        shown.append(f"cloud covers {100 * target:.0f} % of the FLS targets")
    contrast = figures.get("target_contrast")
    if isinstance(contrast, float) and math.isfinite(contrast):
        shown.append(f"{contrast:.1f}x what it covers beside them")
    coverage = figures.get("coverage")
    if isinstance(coverage, float) and math.isfinite(coverage):
        shown.append(f"Table II coverage {coverage:.2f}")
    if figures.get("control_informative") is False:
        shown.append("negative control not informative (the scene hardly moves between the frames compared)")
    elif isinstance(figures.get("control_ratio"), float):
        shown.append(f"negative control ratio {figures['control_ratio']:.2f}")
    rho_dy, rho_psi = figures.get("trend_rho_d_y"), figures.get("trend_rho_psi")
    if figures.get("trend_tested") is False:
        from fls3d.calib.trend import TREND_MIN_FRAMES

        shown.append(
            f"drift with time not tested ({figures.get('trend_frames') or 0:.0f} frames in the median, fewer than "
            f"{TREND_MIN_FRAMES})"
        )
    elif isinstance(rho_dy, float) and isinstance(rho_psi, float):
        shown.append(f"drift with time: rank correlation d_y {rho_dy:+.2f}, psi {rho_psi:+.2f}")
    if shown:
        console.print(f"  [dim]({'; '.join(shown)})[/dim]")


def _write_outputs(
    folder: RunFolder, data: Dataset, result: CalibrationResult, *, overlays: int, rigid6: Rigid6Result | None = None
) -> None:
    import shutil

    from fls3d import __version__
    from fls3d.io.calibration_file import write_calibration_toml
    from fls3d.io.run import CALIBRATION_JSON, CALIBRATION_TOML, FRAMES_CSV, OVERLAYS

    out = folder.path
    document = result.to_dict()
    if rigid6 is not None:
        document.update(rigid6.to_dict())
    document["version"] = __version__
    document["dataset"] = str(data.source) if data.source is not None else ""
    folder.write_json(CALIBRATION_JSON, document)
    names = ("dy", "psi", "radius_scale", "az_scale")
    extra = {
        "spread": document["spread"],
        "interval95": {name: document["interval95"][name] for name in names},
        "frames": {"used": result.frames_used, "total": result.frames_total},
        "time_offset": {"seconds": result.time_offset_s, "estimated": result.time_offset is not None},
        "settings": _without_none(result.settings.to_dict()),
        "verdict": {"status": document["verdict"]["status"], "reasons": document["verdict"]["reasons"]}
        if document.get("verdict")
        else {"status": "not checked", "reasons": []},
        "fls3d": {"version": __version__},
    }
    if rigid6 is not None:
        extra["rigid6"] = {
            "pose": rigid6.model.pose.to_dict(),
            "scales": {"s_r": rigid6.model.s_r, "s_alpha": rigid6.model.s_alpha},
            "held": list(rigid6.held),
            "held_source": rigid6.held_source,
        }
        if rigid6.verdict is not None:
            extra["rigid6"]["verdict"] = rigid6.verdict.to_dict()
    write_calibration_toml(out / CALIBRATION_TOML, result.calibration, extra_tables=extra)
    header, rows = _frames_table(result)
    folder.write_csv(FRAMES_CSV, header, rows)
    if (out / OVERLAYS).is_dir():
        shutil.rmtree(out / OVERLAYS)  # pictures of an earlier state of this run would be stale
    _write_pictures(out / OVERLAYS, data, result, count=overlays)


def _without_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _without_none(item) for key, item in value.items() if item is not None}
    if isinstance(value, list):
        return [_without_none(item) for item in value if item is not None]
    return value


def _frames_table(result: CalibrationResult) -> tuple[list[str], list[list[Any]]]:
    header = [
        "index",
        "fls_index",
        "status",
        "reason",
        "dy_m",
        "psi_deg",
        "s_r",
        "s_alpha",
        "loss",
        "loss_start",
        "n_evaluations",
        "seconds",
    ]
    rows: list[list[Any]] = []
    for record in result.frames:
        frame = record.result
        theta = frame.theta
        status = "accepted" if record.accepted else ("skipped" if frame.status == "skipped" else "rejected")
        rows.append(
            [
                frame.index,
                frame.fls_index,
                status,
                record.reason,
                "" if theta is None else f"{theta[0]:.6f}",
                "" if theta is None else f"{math.degrees(theta[1]):.5f}",
                "" if theta is None else f"{theta[2]:.6f}",
                "" if theta is None else f"{theta[3]:.6f}",
                "" if not math.isfinite(frame.loss) else f"{frame.loss:.6g}",
                "" if not math.isfinite(frame.loss_start) else f"{frame.loss_start:.6g}",
                frame.n_evaluations,
                f"{frame.seconds:.4f}",
            ]
        )
    return header, rows


def _write_pictures(folder: Path, data: Dataset, result: CalibrationResult, *, count: int) -> None:
    import numpy as np

    from fls3d.calib import FrameSkippedError, build_frame_context, evaluate
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.report.calib_plots import estimates_png
    from fls3d.report.overlay import draw_overlay, encode_png

    folder.mkdir(parents=True, exist_ok=True)
    ok = [record for record in result.frames if record.result.theta is not None]
    if ok:
        truth = data.truth.calibration.as_array() if data.truth is not None else None
        atomic_write_bytes(
            folder / "estimates.png",
            estimates_png(
                [record.result.index for record in ok],
                np.array([record.result.theta for record in ok]),
                [record.accepted for record in ok],
                median=result.calibration.as_array(),
                interval95=result.interval95,
                truth=truth,
            ),
        )
    accepted = [record for record in ok if record.accepted]
    if not accepted or count == 0:
        return
    chosen = np.unique(np.linspace(0, len(accepted) - 1, min(count, len(accepted))).round().astype(int))
    for position in chosen:
        frame = accepted[int(position)].result
        ping = data.pings[frame.fls_index]
        cloud = data.clouds[frame.index]
        try:
            context = build_frame_context(ping.image, cloud.points, data.fan, result.settings, index=frame.index)
        except FrameSkippedError:
            continue
        before = evaluate(context, result.start.as_array())
        after = evaluate(context, result.calibration.as_array())
        named_before, named_after = before.by_name(), after.by_name()
        picture = draw_overlay(
            ping.image,
            fls_contours=context.fls.contours,
            start_contours=before.cloud.contours.contours,
            cloud_contours=after.cloud.contours.contours,
            points_uv=(after.u, after.v),
            crop=context.crop,
            margin_px=40,
            min_height_px=480,
            title=f"frame {frame.index}: "
            + ", ".join(f"{name} {named_before[name]:.3g} -> {named_after[name]:.3g}" for name in after.names),
        )
        png = encode_png(picture)
        atomic_write_bytes(folder / f"frame_{frame.index:06d}.png", png)


def _settings_with_weights(text: str) -> CalibrationSettings:
    """Calibration settings with the loss weights that ``--weights`` names.

    ``mi``, ``spearman``, ``name=weight,...`` (any registered loss) or four numbers for the paper's four losses.
    """
    import dataclasses

    from fls3d.calib import PAPER_LOSSES, CalibrationError, CalibrationSettings
    from fls3d.calib.settings import MI_ONLY

    settings = CalibrationSettings()
    choice = text.strip().lower()
    fixed: dict[str, float] | None
    if choice == "mi":
        fixed = dict(MI_ONLY)
    elif choice == "spearman":
        fixed = None
    else:
        parts = [part.strip() for part in choice.split(",")]
        try:
            if all("=" in part for part in parts):
                fixed = {name.strip(): float(value) for name, value in (part.split("=", 1) for part in parts)}
            else:
                values = [float(part) for part in parts]
                if len(values) != len(PAPER_LOSSES):
                    raise typer.BadParameter(
                        f"--weights: expected name=weight pairs or 4 numbers {','.join(PAPER_LOSSES)}, got {text!r}"
                    )
                fixed = dict(zip(PAPER_LOSSES, values, strict=True))
        except ValueError as error:
            raise typer.BadParameter(
                f"--weights: expected mi, spearman, name=weight pairs or 4 numbers, got {text!r}"
            ) from error
    try:
        return dataclasses.replace(settings, weights=dataclasses.replace(settings.weights, fixed=fixed))
    except CalibrationError as error:
        raise typer.BadParameter(f"--weights: {error}") from error


def _truth_table(console: Any, result: CalibrationResult, truth: Calibration, true_offset_s: float) -> None:
    """Simulated data: the truth beside the estimate, with the error and whether the interval holds it."""
    from rich.table import Table

    table = Table(title="estimate against the simulator's ground truth", title_justify="left")
    for column in ("parameter", "truth", "estimate", "error", "95 % interval", "holds truth"):
        table.add_column(column, justify="right" if column != "parameter" else "left")
    estimate = result.calibration.as_array()
    true = truth.as_array()
    rows = (
        ("d_y", "m", 1.0, "{:+.4f}"),
        ("psi", "deg", 180 / math.pi, "{:+.3f}"),
        ("s_r", "", 1.0, "{:.4f}"),
        ("s_alpha", "", 1.0, "{:.4f}"),
    )
    for i, (name, unit, factor, fmt) in enumerate(rows):
        low, high = result.interval95[i] * factor
        holds = bool(result.interval95[i, 0] <= true[i] <= result.interval95[i, 1])
        table.add_row(
            f"{name} {unit}".strip(),
            fmt.format(true[i] * factor),
            fmt.format(estimate[i] * factor),
            fmt.format((estimate[i] - true[i]) * factor),
            f"[{fmt.format(low)}, {fmt.format(high)}]",
            "yes" if holds else "no",
        )
    table.add_row(
        "time offset s",
        f"{true_offset_s:+.3f}",
        f"{result.time_offset_s:+.3f}",
        f"{result.time_offset_s - true_offset_s:+.3f}",
        "",
        "",
    )
    console.print(table)


def _summary(console: Any, result: CalibrationResult, out: Path) -> None:
    c = result.calibration
    low, high = result.interval95[1]
    console.print(
        f"theta: dy {c.dy:+.4f} m, psi {math.degrees(c.psi):+.3f} deg "
        f"[{math.degrees(low):+.3f}, {math.degrees(high):+.3f}], s_r {c.s_r:.4f}, s_alpha {c.s_alpha:.4f}; "
        f"{result.frames_used}/{result.frames_total} frames; time offset {result.time_offset_s:+.3f} s"
        + (
            f" (+-{result.time_offset.uncertainty_s:.2f} s)"
            if result.time_offset is not None and math.isfinite(result.time_offset.uncertainty_s)
            else ""
        )
    )
    console.print(f"held-out loss: start {result.loss_start:.4g} -> result {result.loss_final:.4g}")
    console.print(
        f"frames: {result.frames_reused} reused from an earlier run, {result.frames_total - result.frames_reused} "
        "computed"
    )
    for warning in result.warnings:
        console.print(f"[yellow]warning:[/yellow] {warning}")
    console.print(f"wrote {out / 'calibration.toml'}, calibration.json, frames.csv, overlays/")
