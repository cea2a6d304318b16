"""Blob-level decisions on PointNet's output (issue 12, held-out recording 801: debris inside the FLS mask called
block), scored on the development recordings only (never the held-out 801-805 / 1400).

PointNet labels points one by one; what it gets wrong on FLS-filtered clouds is small, bright debris that it calls
block point by point. A blob is a judgement about a whole object, so for every input of every frame the points
PointNet calls object (at the model's cut for that input) are linked into blobs at ``--radii`` metres (in the
cloud's floor frame), and each blob is described by its point count, its length along its principal axis, its top
(0.9 quantile of heights above the floor) and the quantiles of PointNet's block probability over its points. Every
rule of the grid (a blob is kept when all its conditions hold) is scored, pooled over the frames of each recording:
Dice of the object class over each input's own points, as in Table III.

The network's probabilities, the floor frames and the truth are cached in ``--cache`` (one ``.npz`` per recording),
so a second run scores new rules in seconds. ``--datasets NAME=DIR,...`` scores native datasets (with
``DIR/truth/calibration.toml``) instead of the development recordings: for the one evaluation of a rule already
chosen on the development recordings.

Usage::

    .venv/bin/python benchmarks/segment_blob_vote.py --model MODEL_DIR --cache /tmp/blob_cache --out /tmp/blob.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

from segment_sor_variants import DEVELOPMENT, _dataset

KINDS = ("raw", "sor", "fls")


def _frames(data: Any, calibration: Any) -> Any:
    from fls3d.data import PointLabel
    from fls3d.segment.evaluate import frame_inputs

    for frame in data.frames():
        points = frame.cloud.points.astype(np.float32)
        assert frame.cloud.labels is not None
        truth = (frame.cloud.labels == PointLabel.OBJECT).astype(np.uint8)
        yield points, truth, frame_inputs(points, frame.ping.image, fan=data.fan, calibration=calibration)


def cache_recording(model: Any, document: dict[str, Any], data: Any, calibration: Any, path: Path) -> None:
    """Write ``path`` (npz): per frame and input, the cloud in its floor frame, the block probability, the truth."""
    from fls3d.segment.inputs import floor_frame
    from fls3d.segment.train import predict

    chunk = int(document.get("training", {}).get("n_points", 1024))
    arrays: dict[str, NDArray[Any]] = {}
    for index, (points, truth, inputs) in enumerate(_frames(data, calibration)):
        for kind in KINDS:
            keep = inputs.keep[kind]
            cloud = points[keep]
            aligned = floor_frame(cloud)[0]
            arrays[f"{index}_{kind}_aligned"] = aligned
            arrays[f"{index}_{kind}_probability"] = predict(model, cloud, n_points=chunk, aligned=aligned)[1]
            arrays[f"{index}_{kind}_truth"] = truth[keep]
            arrays[f"{index}_{kind}_points"] = cloud
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def blob_stats(
    aligned: NDArray[np.float32], probability: NDArray[np.float32], called: NDArray[np.bool_], radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], dict[str, NDArray[np.float64]]]:
    """Blobs of the ``called`` points linked at ``radius``: ``(chosen, blob id per chosen point, per-blob stats)``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    chosen = np.flatnonzero(called)
    if chosen.size == 0:
        return chosen, chosen, {}
    pairs = cKDTree(aligned[chosen]).query_pairs(radius, output_type="ndarray")
    size = chosen.size
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(size, size))
    count, blob = connected_components(graph, directed=False)
    stats: dict[str, list[float]] = {"points": [], "length": [], "top": [], "p50": [], "p90": [], "pmax": []}
    height = -aligned[:, 2].astype(np.float64)
    for b in range(count):
        idx = chosen[blob == b]
        xy = aligned[idx, :2].astype(np.float64)
        if idx.size >= 2:
            centred = xy - xy.mean(axis=0)
            _, axes = np.linalg.eigh(centred.T @ centred)
            length = float(np.ptp((centred @ axes)[:, 1]))
        else:
            length = 0.0
        stats["points"].append(idx.size)
        stats["length"].append(length)
        stats["top"].append(float(np.quantile(height[idx], 0.9)))
        p = probability[idx]
        stats["p50"].append(float(np.quantile(p, 0.5)))
        stats["p90"].append(float(np.quantile(p, 0.9)))
        stats["pmax"].append(float(p.max()))
    return chosen, blob, {k: np.asarray(v, dtype=np.float64) for k, v in stats.items()}


def rules(grid: dict[str, list[float]]) -> list[dict[str, float]]:
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(grid[k] for k in keys))]


def score(
    cache: Path, cuts: dict[str, float], radii: list[float], grid: dict[str, list[float]]
) -> dict[str, list[int]]:
    """``"kind|radius|rule" -> [TP, FP, FN]`` pooled over the frames of one cached recording."""
    data = np.load(cache)
    frames = sorted({int(key.split("_")[0]) for key in data.files})
    pooled: dict[str, list[int]] = {}
    candidates = rules(grid)

    def add(key: str, predicted: NDArray[np.bool_], truth: NDArray[np.bool_]) -> None:
        counts = pooled.setdefault(key, [0, 0, 0])
        counts[0] += int(np.sum(predicted & truth))
        counts[1] += int(np.sum(predicted & ~truth))
        counts[2] += int(np.sum(~predicted & truth))

    for index, kind in itertools.product(frames, KINDS):
        aligned = data[f"{index}_{kind}_aligned"]
        probability = data[f"{index}_{kind}_probability"]
        truth = data[f"{index}_{kind}_truth"] == 1
        called = probability >= cuts[kind]
        add(f"{kind}|net", called, truth)
        for radius in radii:
            chosen, blob, stats = blob_stats(aligned, probability, called, radius)
            for rule in candidates:
                keep_blob = np.ones(len(stats.get("points", [])), dtype=bool)
                for name, bound in rule.items():
                    keep_blob &= stats[name] >= bound
                predicted = np.zeros(truth.shape, dtype=bool)
                if chosen.size:
                    predicted[chosen[keep_blob[blob]]] = True
                add(f"{kind}|{radius}|{json.dumps(rule, sort_keys=True)}", predicted, truth)
    return pooled


def score_baseline(cache: Path, grid: dict[str, list[float]]) -> dict[str, list[int]]:
    """``"kind|baseline|settings" -> [TP, FP, FN]``: the training-free baseline with every setting of ``grid``."""
    import dataclasses

    from fls3d.segment.baseline import BaselineSettings, segment_baseline

    data = np.load(cache)
    frames = sorted({int(key.split("_")[0]) for key in data.files})
    pooled: dict[str, list[int]] = {}
    for index, kind in itertools.product(frames, KINDS):
        points = data[f"{index}_{kind}_points"]
        truth = data[f"{index}_{kind}_truth"] == 1
        for rule in rules(grid):
            values: dict[str, Any] = dict(rule)
            if "top_min" in values:
                values["top_height"] = (values.pop("top_min"), 0.45)
            if "min_points" in values:
                values["min_points"] = int(values["min_points"])
            predicted = segment_baseline(points, dataclasses.replace(BaselineSettings(), **values)) == 1
            counts = pooled.setdefault(f"{kind}|baseline|{json.dumps(rule, sort_keys=True)}", [0, 0, 0])
            counts[0] += int(np.sum(predicted & truth))
            counts[1] += int(np.sum(predicted & ~truth))
            counts[2] += int(np.sum(~predicted & truth))
    return pooled


def score_ensemble(cache: Path, cuts: dict[str, float]) -> dict[str, list[int]]:
    """``"kind|ensemble|and" / "...|or" -> [TP, FP, FN]``: PointNet at its cut combined with the baseline (defaults)."""
    from fls3d.segment.baseline import segment_baseline

    data = np.load(cache)
    frames = sorted({int(key.split("_")[0]) for key in data.files})
    pooled: dict[str, list[int]] = {}
    for index, kind in itertools.product(frames, KINDS):
        network = data[f"{index}_{kind}_probability"] >= cuts[kind]
        baseline = segment_baseline(data[f"{index}_{kind}_points"]) == 1
        truth = data[f"{index}_{kind}_truth"] == 1
        for name, predicted in (("and", network & baseline), ("or", network | baseline)):
            counts = pooled.setdefault(f"{kind}|ensemble|{name}", [0, 0, 0])
            counts[0] += int(np.sum(predicted & truth))
            counts[1] += int(np.sum(predicted & ~truth))
            counts[2] += int(np.sum(~predicted & truth))
    return pooled


def dice(counts: list[int]) -> float:
    tp, fp, fn = counts
    return 2 * tp / max(2 * tp + fp + fn, 1)


def run(arguments: argparse.Namespace) -> None:
    from fls3d.cli.segment import decision_thresholds, load_model

    model, document = load_model(arguments.model)
    cuts = decision_thresholds(document)
    started = time.perf_counter()
    recordings: dict[str, Any] = {}
    if arguments.datasets:
        from fls3d.io.calibration_file import read_calibration
        from fls3d.io.native import read_native

        for item in arguments.datasets.split(","):
            name, directory = item.split("=")
            recordings[name] = (Path(directory), None)
    else:
        for name, scene, seed, frames in DEVELOPMENT:
            recordings[name] = (None, (scene, seed, frames))
    for name, (directory, spec) in recordings.items():
        path = arguments.cache / f"{name}.npz"
        if path.is_file():
            continue
        if directory is not None:
            data = read_native(directory)
            calibration = read_calibration(directory / "truth" / "calibration.toml")
        else:
            data = _dataset(*spec)
            assert data.truth is not None
            calibration = data.truth.calibration
        cache_recording(model, document, data, calibration, path)
        print(f"cached {name} ({time.perf_counter() - started:.0f} s)", flush=True)
    grid = json.loads(arguments.grid)
    radii = [float(r) for r in arguments.radii.split(",")]
    result: dict[str, Any] = {"model": str(arguments.model), "cuts": cuts, "grid": grid, "radii": radii, "counts": {}}
    for name in recordings:
        result["counts"][name] = score(arguments.cache / f"{name}.npz", cuts, radii, grid)
        if arguments.baseline_grid:
            baseline = score_baseline(arguments.cache / f"{name}.npz", json.loads(arguments.baseline_grid))
            result["counts"][name].update(baseline)
        if arguments.ensemble:
            result["counts"][name].update(score_ensemble(arguments.cache / f"{name}.npz", cuts))
    # One line per (kind, radius, rule): Dice per recording, then the mean and the minimum.
    keys = list(next(iter(result["counts"].values())))
    table = []
    for key in keys:
        values = [dice(result["counts"][name][key]) for name in recordings]
        table.append((key, values, float(np.mean(values)), float(np.min(values))))
    result["table"] = [{"key": k, "dice": v, "mean": m, "min": lo} for k, v, m, lo in table]
    result["seconds"] = round(time.perf_counter() - started, 1)
    arguments.out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    names = list(recordings)
    print("key | " + " | ".join(names) + " | mean | min")
    for kind in KINDS:
        rows = [row for row in table if row[0].startswith(kind + "|")]
        net = next(row for row in rows if row[0] == f"{kind}|net")
        network_rows = [row for row in rows if "|baseline|" not in row[0] and "|ensemble|" not in row[0]]
        baseline_rows = [row for row in rows if "|baseline|" in row[0]]
        best = sorted(network_rows, key=lambda row: -row[2])[: arguments.top]
        best += sorted(baseline_rows, key=lambda row: -row[2])[: arguments.top]
        best += [row for row in rows if "|ensemble|" in row[0]]
        for key, values, mean, low in [net, *best]:
            print(f"{key} | " + " | ".join(f"{v:.3f}" for v in values) + f" | {mean:.3f} | {low:.3f}")


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--datasets", default="", help="NAME=DIR,...: score these native datasets instead")
    parser.add_argument("--radii", default="0.06,0.09,0.12")
    parser.add_argument(
        "--grid",
        default='{"points": [0, 10, 20, 40], "length": [0, 0.15, 0.2], "top": [0, 0.075], "p90": [0, 0.9, 0.95]}',
        help="JSON: blob statistic -> lower bounds to try (points, length, top, p50, p90, pmax)",
    )
    parser.add_argument(
        "--baseline-grid",
        default="",
        help='JSON: BaselineSettings field -> values (top_min: the lower top height), e.g. {"min_points": [8]}',
    )
    parser.add_argument("--ensemble", action="store_true", help="also PointNet AND / OR the baseline (point by point)")
    parser.add_argument("--top", type=int, default=12, help="rules printed per input (best mean Dice)")
    return parser.parse_args()


if __name__ == "__main__":
    run(parse())
