"""What PointNet's false positives on FLS-filtered clouds are, blob by blob, and one blob-level check against them
(issue 12, held-out recording 801: debris inside the FLS mask called block): development recordings only (never
the held-out 801-805 / 1400).

For each frame of each development recording (``--recordings``, default the ``blocks`` field on seed 1200, whose
FLS-filtered false positives are debris, as 801's are) the FLS-filtered crop is segmented by PointNet (``--model``)
at the model's own FLS cut; the points it labels object are grouped into blobs (6 cm links in the cloud's floor
frame, as :func:`fls3d.segment.shape.drop_low_blobs` does) and each blob is described by:

* its truth (the majority label and the object share),
* its height above the cloud's RANSAC floor (0.1 and 0.9 quantiles) and the height of the floor *around* it (the
  0.3 quantile of the FLS-kept points within 0.6 m that PointNet called background, where there are 10 or more:
  a local floor plane needs floor points, and the FLS filter leaves few beside an isolated bright piece),
* its horizontal length (extent along its principal axis) and width,
* the FLS image's intensity at its points' projections (median) against that of the FLS-kept points around it,
* its range.

With ``--by-label`` it counts, on the raw, SOR and FLS-filtered crops of every recording of ``--check-recordings``,
the points of each truth label the input holds and those PointNet (at its cut for that input) calls object: what
its false positives are, and which of them SOR removes (the paper's argument for raw < SOR).

With ``--lengths L1,L2,...`` it then scores, on the raw, SOR and FLS-filtered crops of every recording of
``--check-recordings``, PointNet at its cuts and at 0.5, with and without the height check, and with a footprint
check that relabels background every blob shorter than L metres (its extent along its principal axis).

Usage::

    .venv/bin/python benchmarks/segment_fls_false_positives.py --model MODEL_DIR --out /tmp/fls_fp.json \
        [--lengths 0.15,0.2,0.25] [--by-label] [--recordings ""]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

from segment_sor_variants import DEVELOPMENT, _dataset

LABELS = {1: "object", 2: "floor", 3: "clutter", 4: "water", 5: "outlier"}


def _blobs(aligned: NDArray[np.float32], chosen: NDArray[np.intp]) -> list[NDArray[np.intp]]:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from fls3d.segment.shape import BLOB_RADIUS

    if chosen.size == 0:
        return []
    pairs = cKDTree(aligned[chosen]).query_pairs(BLOB_RADIUS, output_type="ndarray")
    size = chosen.size
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(size, size))
    count, blob = connected_components(graph, directed=False)
    return [chosen[blob == b] for b in range(count)]


def _footprint(xy: NDArray[np.float64]) -> tuple[float, float]:
    """Length and width (metres) of points ``(M, 2)`` along their principal axes."""
    if xy.shape[0] < 2:
        return 0.0, 0.0
    centred = xy - xy.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    along = centred @ axes
    return float(np.ptp(along[:, 1])), float(np.ptp(along[:, 0]))


def drop_short_blobs(aligned: NDArray[np.float32], labels: NDArray[np.uint8], min_length: float) -> NDArray[np.uint8]:
    """``labels`` with every object blob shorter than ``min_length`` metres relabelled background."""
    out = labels.copy()
    for idx in _blobs(aligned, np.flatnonzero(out)):
        if _footprint(aligned[idx, :2].astype(np.float64))[0] < min_length:
            out[idx] = 0
    return out


def _inputs(data: Any) -> Any:
    from fls3d.data import PointLabel
    from fls3d.segment.evaluate import frame_inputs

    assert data.truth is not None
    for frame in data.frames():
        points = frame.cloud.points.astype(np.float32)
        inputs = frame_inputs(points, frame.ping.image, fan=data.fan, calibration=data.truth.calibration)
        yield frame, points, frame.cloud.labels, (frame.cloud.labels == PointLabel.OBJECT).astype(np.uint8), inputs


def describe(model: Any, document: dict[str, Any], data: Any) -> list[dict[str, Any]]:
    """One row per blob PointNet labels object on the FLS-filtered crops of ``data``."""
    from scipy.spatial import cKDTree

    from fls3d.cli.segment import decision_thresholds
    from fls3d.geometry import project_xy
    from fls3d.segment.inputs import floor_frame
    from fls3d.segment.train import predict

    cut = decision_thresholds(document)["fls"]
    rows: list[dict[str, Any]] = []
    for frame, points, labels, _, inputs in _inputs(data):
        keep = inputs.keep["fls"]
        cloud, truth = points[keep], labels[keep]
        aligned = floor_frame(cloud)[0]
        probability = predict(model, cloud, n_points=1024, aligned=aligned)[1]
        called = np.flatnonzero(probability >= cut)
        image = frame.ping.image if frame.ping.image.ndim == 2 else frame.ping.image.mean(axis=2)
        u, v, shown, _ = project_xy(
            np.ascontiguousarray(cloud[:, 0]),
            np.ascontiguousarray(cloud[:, 1]),
            data.truth.calibration.as_array(),
            data.fan,
        )
        column = np.clip(u.astype(np.intp), 0, data.fan.w - 1)
        row = np.clip(v.astype(np.intp), 0, data.fan.height - 1)
        intensity = image[row, column].astype(np.float64)
        height = -aligned[:, 2].astype(np.float64)
        plan = cKDTree(aligned[:, :2])
        for idx in _blobs(aligned, called):
            if idx.size < 5:
                continue
            near = np.setdiff1d(np.asarray(plan.query_ball_point(aligned[idx, :2].mean(axis=0), 0.6), int), called)
            length, width = _footprint(aligned[idx, :2].astype(np.float64))
            majority = int(np.bincount(truth[idx]).argmax())
            rows.append(
                {
                    "frame": int(frame.index),
                    "points": int(idx.size),
                    "truth": LABELS.get(majority, str(majority)),
                    "object_share": round(float(np.mean(truth[idx] == 1)), 2),
                    "height_p10_m": round(float(np.quantile(height[idx], 0.1)), 3),
                    "height_p90_m": round(float(np.quantile(height[idx], 0.9)), 3),
                    "local_floor_m": round(float(np.quantile(height[near], 0.3)), 3) if near.size >= 10 else None,
                    "length_m": round(length, 2),
                    "width_m": round(width, 2),
                    "fls_intensity": round(float(np.median(intensity[idx])), 1),
                    "fls_intensity_around": round(float(np.median(intensity[near])), 1) if near.size else None,
                    "range_m": round(float(np.median(shown[idx])), 2),
                }
            )
    return rows


def score_checks(model: Any, document: dict[str, Any], data: Any, lengths: list[float]) -> dict[str, list[int]]:
    """``"input|cut|variant" -> [TP, FP, FN]`` pooled over the frames of ``data``."""
    from fls3d.cli.segment import decision_thresholds
    from fls3d.segment.inputs import floor_frame
    from fls3d.segment.shape import drop_low_blobs
    from fls3d.segment.train import predict

    cuts = decision_thresholds(document)
    pooled: dict[str, list[int]] = {}
    for _, points, _, truth, inputs in _inputs(data):
        for kind in ("raw", "sor", "fls"):
            keep = inputs.keep[kind]
            cloud, labels = points[keep], truth[keep]
            aligned = floor_frame(cloud)[0]
            probability = predict(model, cloud, n_points=1024, aligned=aligned)[1]
            for cut_name, cut in (("cut", cuts[kind]), ("0.5", 0.5)):
                net = (probability >= cut).astype(np.uint8)
                variants = {"net": net, "height": drop_low_blobs(cloud, net, aligned=aligned)}
                for length in lengths:
                    variants[f"length {length}"] = drop_short_blobs(aligned, net, length)
                    variants[f"height + length {length}"] = drop_short_blobs(aligned, variants["height"], length)
                for name, predicted in variants.items():
                    counts = pooled.setdefault(f"{kind}|{cut_name}|{name}", [0, 0, 0])
                    counts[0] += int(np.sum((predicted == 1) & (labels == 1)))
                    counts[1] += int(np.sum((predicted == 1) & (labels == 0)))
                    counts[2] += int(np.sum((predicted == 0) & (labels == 1)))
    return pooled


def by_label(model: Any, document: dict[str, Any], data: Any) -> dict[str, dict[str, list[int]]]:
    """``input -> label -> [points the input holds, points PointNet calls object]``, pooled over the frames."""
    from fls3d.cli.segment import decision_thresholds
    from fls3d.segment.train import predict

    cuts = decision_thresholds(document)
    pooled: dict[str, dict[str, list[int]]] = {}
    for _, points, labels, _, inputs in _inputs(data):
        for kind in ("raw", "sor", "fls"):
            keep = inputs.keep[kind]
            called = predict(model, points[keep], n_points=1024, threshold=cuts[kind])[0] == 1
            truth = labels[keep]
            for value, label in LABELS.items():
                counts = pooled.setdefault(kind, {}).setdefault(label, [0, 0])
                counts[0] += int(np.sum(truth == value))
                counts[1] += int(np.sum(called & (truth == value)))
    return pooled


def run(arguments: argparse.Namespace) -> None:
    from fls3d.cli.segment import load_model

    model, document = load_model(arguments.model)
    recordings = {name: (scene, seed, frames) for name, scene, seed, frames in DEVELOPMENT}
    started = time.perf_counter()
    result: dict[str, Any] = {"model": str(arguments.model), "blobs": {}, "checks": {}}
    for name in arguments.recordings.split(","):
        if not name:
            continue
        rows = describe(model, document, _dataset(*recordings[name]))
        result["blobs"][name] = rows
        for row in sorted(rows, key=lambda r: (r["truth"] == "object", r["frame"])):
            print(name, json.dumps(row), flush=True)
    if arguments.by_label:
        for name in arguments.check_recordings.split(","):
            counts = by_label(model, document, _dataset(*recordings[name]))
            result.setdefault("by_label", {})[name] = counts
            for kind, row in counts.items():
                text = ", ".join(f"{label} {called} of {held}" for label, (held, called) in row.items())
                print(f"{name} {kind}: called object: {text}", flush=True)
    if arguments.lengths:
        lengths = [float(value) for value in arguments.lengths.split(",")]
        for name in arguments.check_recordings.split(","):
            pooled = score_checks(model, document, _dataset(*recordings[name]), lengths)
            result["checks"][name] = pooled
            for key, (tp, fp, fn) in pooled.items():
                print(f"{name} {key}: Dice {2 * tp / max(2 * tp + fp + fn, 1):.3f} (TP {tp}, FP {fp}, FN {fn})")
    result["seconds"] = round(time.perf_counter() - started, 1)
    arguments.out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--recordings", default="blocks_1200", help="development recordings whose blobs to list")
    parser.add_argument("--lengths", default="", help="footprint checks to score, metres (comma-separated)")
    parser.add_argument("--by-label", action="store_true", help="count the points called object per truth label")
    parser.add_argument("--check-recordings", default="blocks_1200,blocks_601,mixed_602,validation_901")
    return parser.parse_args()


if __name__ == "__main__":
    run(parse())
