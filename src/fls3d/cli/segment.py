"""``fls3d segment train | evaluate | sweep``: PointNet segmentation of raw, SOR- and FLS-filtered clouds.

* ``train --out MODEL_DIR``: seeded training clouds (``--source``: realistic-world recordings by default, the paper's
  IV.A synthetic clouds, or both), then PointNet training. MODEL_DIR holds
  ``model.pt`` (the best epoch's state dict), ``model.json`` (architecture, settings, history, provenance) and
  ``checkpoint.pt`` (the resumable state), all rewritten atomically after every epoch; a rerun with the same
  settings resumes from the checkpoint, other settings need ``--overwrite``.
* ``evaluate DATASET --model MODEL_DIR --calibration FILE``: the paper's Table III for PointNet and the
  training-free baseline (:mod:`fls3d.segment.evaluate`); with ``--out DIR`` also ``table.md``,
  ``metrics.json``, ``confusion_pointnet.png`` / ``confusion_baseline.png`` (Fig. 5) and ``segmentation.png``
  (Fig. 6: truth / SOR / FLS-filtered). PointNet is scored in four rows: ``pointnet`` cuts each input's block
  probability at the threshold chosen for that input kind on the training validation split (``model.json``
  ``thresholds``), ``pointnet-0.5`` at 0.5, and ``pointnet-height`` / ``pointnet-height-0.5`` the same after the
  height check (``--min-object-top``).
* ``sweep --model MODEL_DIR --out DIR``: simulated recordings at several turbidities, each evaluated like
  ``evaluate`` (under the simulator's true calibration), with ``sweep.md``, ``sweep.json`` and ``sweep.png``;
  each level is saved as it finishes and reused by a rerun.

torch is imported inside the commands only (``fls3d --help`` stays fast, and the rest of the CLI works without
the ``segment`` extra).
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from fls3d.data import Dataset
    from fls3d.segment import SegmentationTable, Segmenter
    from fls3d.segment.pointnet import PointNetSeg

__all__ = [
    "AT_HALF",
    "INPUT_KIND",
    "MinObjectTopOption",
    "app",
    "decision_thresholds",
    "evaluate",
    "load_model",
    "sweep",
    "train",
]

app = typer.Typer(
    name="segment",
    help="PointNet segmentation of raw, SOR- and FLS-filtered clouds (paper Table III), with a baseline.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

MODEL_WEIGHTS = "model.pt"
MODEL_JSON = "model.json"
CHECKPOINT = "checkpoint.pt"
REFERENCE = "all-object"
CHECKED = "pointnet-height"
"""PointNet, then :func:`fls3d.segment.shape.drop_low_blobs` (blobs lower than half the lowest object dropped)."""
"""The reference row of every table: every point labelled object."""
WORKING_RANGE_HELP = "Crop every input to the displayed range MIN:MAX METRES (the FLS working range)."
RangeSorOption = Annotated[
    bool,
    typer.Option(
        "--range-sor/--no-range-sor",
        help="Also score the range-normalised SOR (neighbour distances over the spacing the 3D sonar's "
        "angular grid gives at each point's range), beside PCL's SOR.",
    ),
]


MinObjectTopOption = Annotated[
    float | None,
    typer.Option(
        "--min-object-top",
        min=0.0,
        help="Height check (pointnet-height rows): blobs PointNet labels object whose top (0.9 quantile of heights "
        "above the cloud's floor) stands below METRES are relabelled background; default "
        "fls3d.segment.shape.MIN_OBJECT_TOP (0.075 m, half the lowest simulated object, a 0.15 m pipe). Lower it "
        "for smaller real objects; 0 keeps every blob.",
    ),
]


class TrainingSource(enum.StrEnum):
    """Where the training clouds come from."""

    synthetic = "synthetic"
    simulated = "simulated"
    both = "both"


class LabelRotations(enum.StrEnum):
    """Units of labelCloud's box rotations."""

    degrees = "degrees"
    radians = "radians"


def _progress() -> Any:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )


def _run_key(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


@app.command("train")
def train(
    out: Annotated[Path, typer.Option("--out", "-o", help="Model directory (created; a rerun resumes).")],
    source: Annotated[
        TrainingSource,
        typer.Option(
            "--source",
            help="Training clouds: synthetic (paper IV.A), simulated (realistic-world recordings on training-only "
            "seeds and layouts: raw, SOR and FLS-filtered crops of each frame) or both.",
        ),
    ] = TrainingSource.simulated,
    clouds: Annotated[
        int, typer.Option("--clouds", min=0, help="Synthetic training clouds (paper IV.A; 15 % of all validate).")
    ] = 300,
    recordings: Annotated[
        int, typer.Option("--recordings", min=0, help="Simulated training recordings (3 frames x 3 inputs each).")
    ] = 40,
    epochs: Annotated[int, typer.Option("--epochs", min=1, help="Most training epochs (early stopping).")] = 12,
    width: Annotated[float, typer.Option("--width", min=0.01, max=8.0, help="Width multiplier of the network.")] = 1.0,
    global_features: Annotated[
        int, typer.Option("--global-features", min=8, help="Global feature width at width 1 (paper: 1024).")
    ] = 256,
    tnets: Annotated[
        bool, typer.Option("--tnets/--no-tnets", help="Input and feature T-Nets (with the orthogonality loss).")
    ] = False,
    input_frame: Annotated[
        str,
        typer.Option(
            "--input-frame",
            help="floor: points in the frame of the cloud's own RANSAC floor (height above it; default); sensor: "
            "the 3D sonar's frame as recorded.",
        ),
    ] = "floor",
    point_features: Annotated[
        str,
        typer.Option(
            "--point-features",
            help="column: each point also carries the height and point count of the column of points within "
            "0.15 m of it on the floor (default; needs --input-frame floor); xyz: the coordinates only.",
        ),
    ] = "column",
    points: Annotated[int, typer.Option("--points", min=16, help="Points sampled per cloud and epoch.")] = 1024,
    batch_size: Annotated[int, typer.Option("--batch-size", min=2, help="Clouds per Adam step.")] = 8,
    patience: Annotated[int, typer.Option("--patience", min=1, help="Epochs without validation gain.")] = 4,
    seed: Annotated[int, typer.Option("--seed", help="Seeds the clouds, the weights and the sampling.")] = 0,
    threads: Annotated[int, typer.Option("--threads", min=1, help="torch CPU threads (fixes the result).")] = 2,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Start afresh even if OUT holds another run's checkpoint.")
    ] = False,
) -> None:
    """Train PointNet on seeded realistic-world recordings (default) or the paper's IV.A synthetic clouds (--source)."""
    import time

    from rich.console import Console

    from fls3d import __version__
    from fls3d.errors import Fls3dError
    from fls3d.io.atomic import atomic_write_bytes, atomic_write_text
    from fls3d.segment import SyntheticSettings, synthetic_clouds
    from fls3d.segment.pointnet import PointNetConfig
    from fls3d.segment.simulated import TRAINING_SEED_BASE, SimulatedSettings, simulated_inputs
    from fls3d.segment.train import EpochRecord, TrainSettings, from_bytes, to_bytes, train_pointnet

    if input_frame not in ("floor", "sensor"):
        raise typer.BadParameter(f"--input-frame must be floor or sensor, got {input_frame!r}")
    if point_features not in ("column", "xyz"):
        raise typer.BadParameter(f"--point-features must be column or xyz, got {point_features!r}")
    if point_features == "column" and input_frame != "floor":
        raise typer.BadParameter("--point-features column needs --input-frame floor (a column stands on the floor)")
    config = PointNetConfig(
        width=width,
        global_features=global_features,
        input_transform=tnets,
        feature_transform=tnets,
        input_frame=input_frame,
        point_features=point_features,
    )
    settings = TrainSettings(
        epochs=epochs, batch_size=batch_size, n_points=points, patience=patience, seed=seed, threads=threads
    )
    synthetic = SyntheticSettings()
    simulated = SimulatedSettings()
    n_synthetic = clouds if source != TrainingSource.simulated else 0
    n_recordings = recordings if source != TrainingSource.synthetic else 0
    if n_synthetic + n_recordings == 0:
        raise Fls3dError(f"--source {source.value} with --clouds {clouds} and --recordings {recordings}: no data")
    key = _run_key(
        {
            "config": config.to_dict(),
            "settings": settings.to_dict(),
            "clouds": n_synthetic,
            "synthetic": repr(synthetic),
            "recordings": n_recordings,
            "simulated": repr(simulated),
        }
    )
    out.mkdir(parents=True, exist_ok=True)
    resume = None
    checkpoint_path = out / CHECKPOINT
    if checkpoint_path.is_file() and not overwrite:
        previous = json.loads((out / MODEL_JSON).read_text(encoding="utf-8")) if (out / MODEL_JSON).is_file() else {}
        if previous.get("run_key") != key:
            raise Fls3dError(
                f"{out} holds a model trained with other settings (run key {previous.get('run_key')} vs {key}); "
                "pass --overwrite to replace it, or choose another --out"
            )
        resume = from_bytes(checkpoint_path.read_bytes(), source=str(checkpoint_path))

    console = Console()
    started = time.perf_counter()
    data: list[tuple[Any, Any]] = []
    kinds: list[str] = []
    if n_synthetic:
        data += [(c.points, c.labels) for c in synthetic_clouds(n_synthetic, seed=seed, settings=synthetic)]
        kinds += ["synthetic"] * n_synthetic
        console.print(f"{n_synthetic} synthetic clouds in {time.perf_counter() - started:.1f} s")
    if n_recordings:
        with _progress() as progress:
            task = progress.add_task("simulating training recordings", total=n_recordings)
            sim_clouds = simulated_inputs(
                n_recordings,
                seed=seed,
                settings=simulated,
                on_recording=lambda done: progress.update(task, completed=done),
            )
        data += [(points, labels) for points, labels, _ in sim_clouds]
        kinds += [kind for _, _, kind in sim_clouds]
        console.print(
            f"{len(sim_clouds)} clouds from {n_recordings} simulated training recordings "
            f"(seeds from {TRAINING_SEED_BASE + 1000 * seed}) in {time.perf_counter() - started:.1f} s"
        )

    def save(record: EpochRecord, state: dict[str, Any]) -> None:
        atomic_write_bytes(out / MODEL_WEIGHTS, to_bytes(state["best_model"]))
        atomic_write_bytes(checkpoint_path, to_bytes(state))
        document = {
            "format": "fls3d-pointnet",
            "version": __version__,
            "run_key": key,
            "architecture": config.to_dict(),
            "training": settings.to_dict(),
            "source": source.value,
            "clouds": n_synthetic,
            "synthetic": repr(synthetic),
            "recordings": n_recordings,
            "simulated": repr(simulated),
            "training_seeds": [TRAINING_SEED_BASE + 1000 * seed, TRAINING_SEED_BASE + 1000 * seed + n_recordings - 1]
            if n_recordings
            else [],
            "input": {
                "frame": "floor: the cloud's own RANSAC floor (x forward, z down = -height), metres"
                if config.input_frame == "floor"
                else "3D sonar, FRD, metres",
                "offset_m": [3.0, 0.0, 0.0],
                "scale_m": 3.0,
                "height": "asinh(z / 0.03 m)" if config.input_frame == "floor" else "z / 3 m",
                "point_features": "column top (0.9 quantile of heights within 0.15 m) / 0.3 m, log1p(count) / 3"
                if config.point_features == "column"
                else "none",
            },
            "epochs_done": state["epoch"],
            "best_epoch": state["best_epoch"],
            "best_val_loss": state["best_loss"],
            "history": state["history"],
        }
        atomic_write_text(out / MODEL_JSON, json.dumps(document, indent=2) + "\n")
        console.print(
            f"epoch {record.epoch}: train loss {record.train_loss:.4f}, validation loss {record.val_loss:.4f}, "
            f"Dice {record.val_dice:.3f}, IoU {record.val_iou:.3f}"
        )

    with _progress() as progress:
        task = progress.add_task("training", total=None)

        def step(done: int, total: int) -> None:
            progress.update(task, completed=done, total=total)

        result = train_pointnet(
            data,
            config=config,
            settings=settings,
            resume=resume,
            on_epoch=save,
            on_step=step,
            kinds=kinds,
        )
    if not result.history:
        raise Fls3dError("training ran no epoch")
    document = json.loads((out / MODEL_JSON).read_text(encoding="utf-8"))
    document["threshold"] = result.threshold
    # One cut per input kind, each chosen on the validation clouds of that kind (their class balances differ);
    # evaluate and sweep use them, and report the 0.5 cut beside them.
    document["thresholds"] = result.thresholds
    atomic_write_text(out / MODEL_JSON, json.dumps(document, indent=2) + "\n")
    best = next(r for r in result.history if r.epoch == result.best_epoch)
    console.print(
        f"best epoch {result.best_epoch} of {len(result.history)}"
        f"{' (stopped early)' if result.stopped_early else ''}: validation Dice {best.val_dice:.3f}, "
        f"IoU {best.val_iou:.3f}; decision threshold {result.threshold:.2f} pooled, "
        + ", ".join(f"{kind} {cut:.2f}" for kind, cut in result.thresholds.items())
        + " per input (best validation Dice); "
        f"{time.perf_counter() - started:.0f} s -> {out / MODEL_WEIGHTS}"
    )
    if result.history[0].train_loss <= result.history[-1].train_loss:
        console.print("[yellow]warning: the training loss did not fall; the model is not trustworthy[/yellow]")


def load_model(model_dir: Path) -> tuple[PointNetSeg, dict[str, Any]]:
    """The network saved by ``fls3d segment train`` in ``model_dir`` and its ``model.json``."""
    from fls3d.errors import Fls3dError
    from fls3d.segment.pointnet import PointNetConfig
    from fls3d.segment.train import from_bytes, model_from_state

    weights_path = model_dir / MODEL_WEIGHTS
    json_path = model_dir / MODEL_JSON
    for path in (weights_path, json_path):
        if not path.is_file():
            raise Fls3dError(f"{path}: missing; train a model with `fls3d segment train --out {model_dir}`")
    try:
        document = json.loads(json_path.read_text(encoding="utf-8"))
        config = PointNetConfig.from_dict(document["architecture"])
    except (ValueError, KeyError, TypeError) as error:
        raise Fls3dError(f"{json_path}: not an fls3d PointNet description ({error})") from error
    weights = from_bytes(weights_path.read_bytes(), source=str(weights_path))
    return model_from_state(config, weights, source=str(weights_path)), document


INPUT_KIND = {"raw": "raw", "sor": "sor", "sor_range": "sor", "fls": "fls"}
"""Which training input kind's decision threshold each evaluated input uses: the range-normalised SOR was never a
training input, and it removes outliers as PCL's SOR does, so it takes SOR's cut."""
AT_HALF = "-0.5"
"""Suffix of the rows that cut the block probability at 0.5 instead of the validation split's chosen cuts."""


def decision_thresholds(document: dict[str, Any]) -> dict[str, float]:
    """The cut of each evaluated input (``raw``, ``sor``, ``sor_range``, ``fls``) from a ``model.json``: the
    per-input ``thresholds`` chosen on the validation split where the model has them, else its pooled
    ``threshold`` (models trained before per-input cuts), else 0.5."""
    pooled = float(document.get("threshold", 0.5))
    chosen = document.get("thresholds") or {}
    return {name: float(chosen.get(kind, pooled)) for name, kind in INPUT_KIND.items()}


def _min_object_top(value: float | None) -> float:
    """``--min-object-top``: the library's :data:`~fls3d.segment.shape.MIN_OBJECT_TOP` unless given; finite."""
    import math

    from fls3d.segment.shape import MIN_OBJECT_TOP

    if value is None:
        return MIN_OBJECT_TOP
    if not math.isfinite(value):
        raise typer.BadParameter(f"--min-object-top must be a finite height in metres, got {value}")
    return value


def _segmenters(
    model: PointNetSeg | None,
    document: dict[str, Any],
    *,
    baseline: bool,
    min_object_top: float | None = None,
) -> dict[str, Segmenter | dict[str, Segmenter]]:
    from fls3d.segment import segment_baseline

    segmenters: dict[str, Segmenter | dict[str, Segmenter]] = {}
    if model is not None:
        import hashlib as _hashlib

        from fls3d.segment.inputs import floor_frame
        from fls3d.segment.shape import MIN_OBJECT_TOP, drop_low_blobs
        from fls3d.segment.train import predict

        chunk = int(document.get("training", {}).get("n_points", 1024))
        cuts = decision_thresholds(document)
        min_top = MIN_OBJECT_TOP if min_object_top is None else min_object_top
        # Block probabilities of the last few inputs: every row below (two cuts, with and without the height
        # check) labels the same input from one network pass and one floor fit.
        cache: dict[bytes, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}

        def network(points: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
            key = _hashlib.blake2b(points.tobytes(), digest_size=16).digest() + repr(points.shape).encode()
            if key not in cache:
                aligned = floor_frame(points)[0]
                given = aligned if model.config.input_frame == "floor" else None
                probability = predict(model, points, n_points=chunk, aligned=given)[1]
                if len(cache) >= 8:
                    cache.pop(next(iter(cache)))
                cache[key] = (probability, aligned)
            return cache[key]

        def labelled(cut: float, checked: bool) -> Segmenter:
            def segment(points: NDArray[np.float32]) -> NDArray[np.uint8]:
                probability, aligned = network(points)
                labels = (probability >= cut).astype("uint8")
                return drop_low_blobs(points, labels, min_top=min_top, aligned=aligned) if checked else labels

            return segment

        segmenters["pointnet"] = {name: labelled(cut, False) for name, cut in cuts.items()}
        segmenters["pointnet" + AT_HALF] = labelled(0.5, False)
        segmenters[CHECKED] = {name: labelled(cut, True) for name, cut in cuts.items()}
        segmenters[CHECKED + AT_HALF] = labelled(0.5, True)
    if baseline:
        segmenters["baseline"] = segment_baseline
    # What labelling every point "object" scores: on a well-filtered cloud it is already high, so a segmenter
    # is only worth what it adds above this row.
    segmenters[REFERENCE] = _all_object
    return segmenters


def _all_object(points: NDArray[np.float32]) -> NDArray[np.uint8]:
    import numpy as np

    return np.ones(points.shape[0], dtype=np.uint8)


def _table_markdown(table: SegmentationTable, *, title: str) -> str:
    from fls3d.segment import INPUTS, SOR_RANGE

    names = {
        "raw": "No filter (raw, cropped)",
        "sor": "SOR",
        SOR_RANGE: "SOR, range-normalised",
        "fls": "FLS-filtered",
    }
    lines = [f"## {title}", "", f"{table.frames} frames; Dice and IoU of the object class, pooled over points.", ""]
    lines += [
        "| segmenter | input | Dice | IoU | Dice end-to-end | frame Dice median [p10, p90] | points kept |",
        "|---|---|---|---|---|---|---|",
    ]
    summary = table.to_dict()
    for segmenter, row in table.scores.items():
        for name in (*INPUTS[:2], SOR_RANGE, *INPUTS[2:]):
            if name not in row:
                continue
            score, whole = row[name], table.end_to_end[segmenter][name]
            spread = summary["frame_dice"][segmenter][name]
            frame_text = (
                "n/a"
                if spread["median"] is None
                else f"{spread['median']:.3f} [{spread['p10']:.3f}, {spread['p90']:.3f}]"
            )
            lines.append(
                f"| {segmenter} | {names[name]} | {score.dice:.3f} | {score.iou:.3f} | {whole.dice:.3f} | "
                f"{frame_text} | {table.kept_fraction.get(name, math.nan):.1%} |"
            )
    lines += [
        "",
        "Dice/IoU: over the points of each input (the paper's protocol). End-to-end: over the raw crop, points a "
        f"filter removed counted as not object. {REFERENCE}: every point labelled object (what a segmenter must "
        "beat).",
    ]
    return "\n".join(lines) + "\n"


def _verdict(table: SegmentationTable, segmenter: str) -> str:
    row = table.scores.get(segmenter, {})
    if not {"raw", "sor", "fls"} <= set(row):
        return f"{segmenter}: no FLS input, no ordering to check"
    raw, sor, fls = (row[name].dice for name in ("raw", "sor", "fls"))
    ordered = raw < sor < fls
    text = (
        f"{segmenter}: Dice raw {raw:.3f}, SOR {sor:.3f}, FLS {fls:.3f}: "
        f"{'raw < SOR < FLS holds' if ordered else 'raw < SOR < FLS does NOT hold'}"
    )
    if "sor_range" in row:
        ranged = row["sor_range"].dice
        holds = "holds" if raw < ranged < fls else "does NOT hold"
        text += f"; range-normalised SOR {ranged:.3f}: raw < it < FLS {holds}"
    return text


def _labelcloud_truth(labels_dir: Path, index: int, points: NDArray[np.float32], rotations: str) -> NDArray[np.uint8]:
    from fls3d.errors import Fls3dError
    from fls3d.segment import labels_from_boxes, parse_labelcloud

    path = labels_dir / f"{index:06d}.json"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise Fls3dError(f"{path}: cannot read ({error.strerror})") from error
    except ValueError as error:
        raise Fls3dError(f"{path}: not JSON ({error})") from error
    boxes = parse_labelcloud(document, source=str(path), rotations="radians" if rotations == "radians" else "degrees")
    return labels_from_boxes(points, boxes)


def _write_pictures(out: Path, table: SegmentationTable, kept: list[Any], *, title: str) -> list[Path]:
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.segment.plots import confusion_png, segmentation_png

    written = []
    for segmenter, row in table.scores.items():
        if segmenter == REFERENCE:
            continue
        path = out / f"confusion_{segmenter}.png"
        atomic_write_bytes(path, confusion_png(row, title=f"{title}: {segmenter}"))
        written.append(path)
    if kept and "pointnet" in kept[0].predicted:
        frame = kept[0]
        keep = frame.inputs.keep
        panels = [("ground truth (raw crop)", keep["raw"], frame.truth)]
        panels.append(("PointNet on SOR", keep["sor"], frame.predicted["pointnet"]["sor"]))
        if "fls" in keep:
            panels.append(("PointNet on FLS-filtered", keep["fls"], frame.predicted["pointnet"]["fls"]))
            if CHECKED in frame.predicted:
                panels.append(("PointNet + height check, FLS", keep["fls"], frame.predicted[CHECKED]["fls"]))
        path = out / "segmentation.png"
        atomic_write_bytes(path, segmentation_png(frame.points, panels))
        written.append(path)
    return written


def _evaluate_dataset(
    data: Dataset,
    segmenters: dict[str, Segmenter | dict[str, Segmenter]],
    *,
    calibration: Any,
    working_range: tuple[float, float],
    labels_dir: Path | None,
    rotations: str,
    selection: slice | None,
    time_offset: float,
    max_gap: float | None,
    description: str,
    range_sor: bool = True,
) -> tuple[SegmentationTable, list[Any]]:
    import numpy as np

    from fls3d.data import PointLabel
    from fls3d.errors import Fls3dError
    from fls3d.segment import evaluate_frames

    frames = data.frames(max_gap_s=max_gap, time_offset_s=time_offset)
    if selection is not None:
        frames = frames[selection]
    if not frames:
        raise Fls3dError(f"{data.source}: no paired frame to evaluate")
    if labels_dir is None and any(data.clouds[int(i)].labels is None for i in frames.cloud_index):
        raise Fls3dError(
            f"{data.source}: the clouds carry no per-point labels (real data); give --labels DIR with labelCloud "
            "JSON files named after the clouds (NNNNNN.json)"
        )
    if labels_dir is not None:
        frames = frames.where([(labels_dir / f"{cloud:06d}.json").is_file() for cloud in frames.cloud_index.tolist()])
        if not frames:
            raise Fls3dError(f"{labels_dir}: no labelCloud file NNNNNN.json matches a frame of {data.source}")

    def items() -> Any:
        for frame in frames:
            points = frame.cloud.points
            if labels_dir is not None:
                truth = _labelcloud_truth(labels_dir, frame.index, points, rotations)
            else:
                assert frame.cloud.labels is not None
                truth = (frame.cloud.labels == PointLabel.OBJECT).astype(np.uint8)
            yield frame.index, points, truth, frame.ping.image

    with _progress() as progress:
        task = progress.add_task(description, total=len(frames))
        return evaluate_frames(
            items(),
            segmenters,
            fan=data.fan,
            calibration=calibration,
            working_range=working_range,
            range_sor=range_sor,
            keep_frames=1,
            on_frame=lambda done: progress.update(task, completed=done),
        )


@app.command("evaluate")
def evaluate(
    dataset: Annotated[Path, typer.Argument(help="Native dataset directory, paper snapshot or recording.")],
    model: Annotated[Path, typer.Option("--model", "-m", help="Model directory of `fls3d segment train`.")],
    calibration: Annotated[
        Path, typer.Option("--calibration", "-c", help="Calibration file (TOML or JSON) for the FLS filter.")
    ],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Write tables, metrics and pictures here.")] = None,
    labels: Annotated[
        Path | None,
        typer.Option("--labels", help="labelCloud JSON folder (NNNNNN.json per cloud) for data without truth."),
    ] = None,
    label_rotations: Annotated[
        LabelRotations, typer.Option("--label-rotations", help="labelCloud rotation units (its default: degrees).")
    ] = LabelRotations.degrees,
    working_range: Annotated[str, typer.Option("--working-range", help=WORKING_RANGE_HELP)] = "0:6",
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames to evaluate, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    baseline: Annotated[bool, typer.Option("--baseline/--no-baseline", help="Also score the baseline.")] = True,
    range_sor: RangeSorOption = True,
    min_object_top: MinObjectTopOption = None,
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6).")
    ] = None,
    time_offset: Annotated[
        float | None, typer.Option("--time-offset", help="Seconds added to the 3D-sonar stamps (default: file's).")
    ] = None,
    max_gap: Annotated[
        float | None, typer.Option("--max-gap", min=0.0, help="Skip clouds with no FLS ping within SECONDS.")
    ] = None,
) -> None:
    """Segment raw, SOR- and FLS-filtered clouds and score them against the labels (paper Table III)."""
    from rich.console import Console

    from fls3d.cli.denoise import parse_working_range
    from fls3d.cli.evaluate import file_time_offset
    from fls3d.data import parse_frame_slice
    from fls3d.io.atomic import atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset

    min_object_top = _min_object_top(min_object_top)
    limits = parse_working_range(working_range)
    theta = read_calibration(calibration)
    offset = time_offset if time_offset is not None else (file_time_offset(calibration) or 0.0)
    network, document = load_model(model)
    data = read_dataset(dataset, range_max=range_max)
    table, kept = _evaluate_dataset(
        data,
        _segmenters(network, document, baseline=baseline, min_object_top=min_object_top),
        calibration=theta,
        working_range=limits,
        labels_dir=labels,
        rotations=label_rotations.value,
        selection=parse_frame_slice(frames) if frames is not None else None,
        time_offset=offset,
        max_gap=max_gap,
        description="segmenting",
        range_sor=range_sor,
    )
    console = Console()
    markdown = _table_markdown(table, title=f"Segmentation of {dataset}")
    console.print(markdown, markup=False, highlight=False)
    for segmenter in table.scores:
        if segmenter != REFERENCE:
            console.print(_verdict(table, segmenter))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "table.md", markdown)
        metrics = {
            "dataset": str(dataset),
            "model": str(model),
            "calibration": str(calibration),
            "working_range_m": list(limits),
            "labels": "labelCloud: " + str(labels) if labels is not None else "per-point truth of the clouds",
            "decision_thresholds": {"pointnet": decision_thresholds(document), "pointnet" + AT_HALF: 0.5},
            "min_object_top_m": min_object_top,
            **table.to_dict(),
        }
        atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        written = _write_pictures(out, table, kept, title=dataset.name)
        console.print(f"wrote {out / 'table.md'}, {out / 'metrics.json'}, " + ", ".join(p.name for p in written))


def _parse_levels(text: str) -> list[float]:
    try:
        levels = [float(part) for part in text.split(",") if part.strip()]
    except ValueError as error:
        raise typer.BadParameter(f"--levels must be comma-separated numbers, got {text!r}") from error
    if not levels or any(not math.isfinite(v) or v < 0 for v in levels):
        raise typer.BadParameter(f"--levels must be turbidities >= 0, got {text!r}")
    return levels


@app.command("sweep")
def sweep(
    model: Annotated[Path, typer.Option("--model", "-m", help="Model directory of `fls3d segment train`.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (a rerun reuses finished levels).")],
    levels: Annotated[str, typer.Option("--levels", help="Turbidities, comma-separated.")] = "0,0.5,1,2,3",
    frames: Annotated[int, typer.Option("--frames", "-n", min=1, help="Simulated clouds per level.")] = 20,
    seed: Annotated[int, typer.Option("--seed", help="Simulator seed (held out: not the training seed).")] = 1000,
    working_range: Annotated[str, typer.Option("--working-range", help=WORKING_RANGE_HELP)] = "0:6",
    baseline: Annotated[bool, typer.Option("--baseline/--no-baseline", help="Also score the baseline.")] = True,
    range_sor: RangeSorOption = True,
    min_object_top: MinObjectTopOption = None,
    world: Annotated[str, typer.Option("--world", help="Simulator world: realistic (default) or clean.")] = "realistic",
    scene: Annotated[str, typer.Option("--scene", help="Simulator scene: blocks (default), mixed or wall.")] = "blocks",
) -> None:
    """Dice of raw, SOR and FLS-filtered inputs against the simulator's turbidity."""
    from rich.console import Console

    from fls3d.cli.denoise import parse_working_range
    from fls3d.io.atomic import atomic_write_bytes, atomic_write_text
    from fls3d.segment.plots import sweep_png
    from fls3d.sim import SceneConfig, SimConfig
    from fls3d.sim import simulate as simulate_dataset

    values = _parse_levels(levels)
    min_object_top = _min_object_top(min_object_top)
    limits = parse_working_range(working_range)
    network, document = load_model(model)
    segmenters = _segmenters(network, document, baseline=baseline, min_object_top=min_object_top)
    out.mkdir(parents=True, exist_ok=True)
    (out / "levels").mkdir(exist_ok=True)
    console = Console()
    results: list[dict[str, Any]] = []
    model_key = document.get("run_key")
    for level in values:
        config = SimConfig(
            seed=seed,
            frames=frames,
            turbidity=level,
            world=world,  # type: ignore[arg-type]
            scene=SceneConfig(kind=scene),  # type: ignore[arg-type]
        )
        settings = {
            "sim": config.to_dict(),
            "model": model_key,
            "range": list(limits),
            "baseline": baseline,
            # The cuts and the check's height are part of the result: a level scored with others is not reused.
            "decision_thresholds": decision_thresholds(document),
            "min_object_top_m": min_object_top,
        }
        if range_sor:  # only when on, so the levels of earlier sweeps (without it) keep their keys
            settings["range_sor"] = True
        key = _run_key(settings)
        path = out / "levels" / f"turbidity_{level:g}.json"
        if path.is_file():
            previous = json.loads(path.read_text(encoding="utf-8"))
            if previous.get("key") == key:
                results.append(previous)
                console.print(f"turbidity {level:g}: reused {path}")
                continue
        data = simulate_dataset(config)
        assert data.truth is not None
        table, _ = _evaluate_dataset(
            data,
            segmenters,
            calibration=data.truth.calibration,
            working_range=limits,
            labels_dir=None,
            rotations="degrees",
            selection=None,
            time_offset=data.truth.time_offset_s,
            max_gap=None,
            description=f"turbidity {level:g}",
            range_sor=range_sor,
        )
        record = {"key": key, "turbidity": level, "seed": seed, "frames": frames, **table.to_dict()}
        atomic_write_text(path, json.dumps(record, indent=2) + "\n")
        results.append(record)
        console.print(
            f"turbidity {level:g}: "
            + "; ".join(
                f"{s} " + ", ".join(f"{i} {v['dice']:.3f}" for i, v in row.items() if v["dice"] is not None)
                for s, row in record["scores"].items()
            )
        )
    dice: dict[str, dict[str, list[float]]] = {}
    for record in results:
        for segmenter, row in record["scores"].items():
            for name, value in row.items():
                entry = value["dice"]
                dice.setdefault(segmenter, {}).setdefault(name, []).append(math.nan if entry is None else entry)
    lines = [
        "| turbidity | segmenter | Dice raw | Dice SOR | Dice range-normalised SOR | Dice FLS | FLS - SOR |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, record in enumerate(results):
        for segmenter, rows in dice.items():
            raw, sor, ranged, fls = (
                rows.get(name, [math.nan] * len(results))[i] for name in ("raw", "sor", "sor_range", "fls")
            )
            lines.append(
                f"| {record['turbidity']:g} | {segmenter} | {raw:.3f} | {sor:.3f} | {ranged:.3f} | {fls:.3f} | "
                f"{fls - sor:+.3f} |"
            )
    verdicts = []
    for segmenter, rows in dice.items():
        if segmenter != REFERENCE and "fls" in rows and "sor" in rows and len(results) >= 2:
            gap = [f - s for f, s in zip(rows["fls"], rows["sor"], strict=True)]
            turbid = [r["turbidity"] for r in results]
            slope = _slope(turbid, gap)
            verdicts.append(
                f"{segmenter}: FLS - SOR goes from {gap[0]:+.3f} at turbidity {turbid[0]:g} to {gap[-1]:+.3f} at "
                f"{turbid[-1]:g} (least-squares slope {slope:+.3f} per unit turbidity): the FLS advantage over SOR "
                f"{_trend(slope)} with turbidity" + ("; FLS stays behind SOR at every level" if max(gap) < 0 else "")
            )
    markdown = "\n".join([*lines, "", *verdicts]) + "\n"
    atomic_write_text(out / "sweep.md", markdown)
    atomic_write_text(out / "sweep.json", json.dumps({"levels": results, "verdicts": verdicts}, indent=2) + "\n")
    atomic_write_bytes(out / "sweep.png", sweep_png([r["turbidity"] for r in results], dice))
    console.print(markdown, markup=False, highlight=False)
    console.print(f"wrote {out / 'sweep.md'}, {out / 'sweep.json'}, {out / 'sweep.png'}")


def _trend(slope: float) -> str:
    if math.isnan(slope):
        return "cannot be judged (too few finite levels)"
    return "grows" if slope > 0 else "does not grow"


def _slope(x: list[float], y: list[float]) -> float:
    import numpy as np

    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    finite = np.isfinite(ys)
    if finite.sum() < 2 or np.ptp(xs[finite]) == 0:
        return math.nan
    return float(np.polyfit(xs[finite], ys[finite], 1)[0])
