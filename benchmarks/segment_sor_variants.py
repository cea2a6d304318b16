"""What each SOR variant removes from the raw crop, by truth label, and the Dice PointNet then scores (issue 12,
raw < SOR): development recordings only (never the held-out 801-805 / 1400).

For each frame of each development recording (the default ``blocks`` field on seeds 1200 and 601, ``mixed`` on 602,
the development layout 901; realistic world, turbidity 1, true calibration) the raw crop (0-6 m displayed range)
is filtered by every SOR variant of ``--variants`` (``scale:k:std``; ``metric`` is PCL's / Open3D's SOR, ``range``
the range-normalised one of :mod:`fls3d.denoise.sor`); the points removed are counted per truth label (object,
seafloor, clutter = debris and unlabelled bodies, water column, outlier = the realistic world's flicker, range
jumps and far returns) and as "isolated" (at most 2 other raw-crop points within 10 cm); PointNet (``--model``)
segments the raw crop and every filtered crop (Dice over each input's own points, as in Table III), and the
raw crop's false positives a filter removes are counted.

Usage::

    .venv/bin/python benchmarks/segment_sor_variants.py --model MODEL_DIR --out /tmp/sor_variants.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

DEVELOPMENT: tuple[tuple[str, str, int, int], ...] = (
    ("blocks_1200", "blocks", 1200, 4),
    ("blocks_601", "blocks", 601, 4),
    ("mixed_602", "mixed", 602, 4),
    ("validation_901", "blocks-validation", 901, 6),
)
LABELS = {1: "object", 2: "floor", 3: "clutter", 4: "water", 5: "outlier"}


def _dataset(scene: str, seed: int, frames: int) -> Any:
    from fls3d.sim import BlockPlacement, BoxSpec, SceneConfig, SimConfig, simulate

    if scene == "blocks-validation":
        from fls3d.segment import simulated as layouts

        config = SceneConfig(
            blocks=tuple(BlockPlacement(*block) for block in layouts.VALIDATION_BLOCKS),
            kind="blocks",
            clutter_pilings=layouts.VALIDATION_PILINGS,
            clutter_boxes=tuple(BoxSpec(*slab[:5], yaw=slab[5]) for slab in layouts.VALIDATION_SLABS),
        )
    else:
        config = SceneConfig(kind=scene)  # type: ignore[arg-type]
    return simulate(SimConfig(seed=seed, frames=frames, world="realistic", scene=config))


def run(arguments: argparse.Namespace) -> None:
    from scipy.spatial import cKDTree

    from fls3d.cli.segment import load_model
    from fls3d.denoise import DenoiseSettings, denoise_frame
    from fls3d.segment.metrics import binary_scores
    from fls3d.segment.train import predict

    network, document = load_model(arguments.model)
    chunk = int(document.get("training", {}).get("n_points", 1024))
    threshold = float(document.get("threshold", 0.5))
    variants = [tuple(part.split(":")) for part in arguments.variants.split(",")]
    result: dict[str, Any] = {}
    for name, scene, seed, frames in DEVELOPMENT:
        started = time.process_time()
        data = _dataset(scene, seed, frames)
        assert data.truth is not None
        calibration = data.truth.calibration
        rows: dict[str, dict[str, Any]] = {}
        for frame in data.frames():
            points = frame.cloud.points.astype(np.float32)
            assert frame.cloud.labels is not None
            labels = frame.cloud.labels
            crop = DenoiseSettings(method="sor", working_range=(0.0, 6.0))
            raw = denoise_frame(points, image=None, fan=data.fan, calibration=calibration, settings=crop).in_range
            raw_index = np.flatnonzero(raw)
            cloud, truth = points[raw_index], labels[raw_index]
            block = (truth == 1).astype(np.uint8)
            neighbours = cKDTree(cloud).query_ball_point(cloud, 0.10, return_length=True) - 1
            isolated = neighbours <= 2
            raw_labels = predict(network, cloud, n_points=chunk, threshold=threshold)[0]
            raw_fp = (raw_labels == 1) & (block == 0)
            inputs: dict[str, np.ndarray] = {"raw": np.ones(cloud.shape[0], dtype=bool)}
            for scale, k, std in variants:
                settings = DenoiseSettings(method="sor", sor_k=int(k), sor_std_ratio=float(std), sor_scale=scale)  # type: ignore[arg-type]
                inputs[f"{scale}:{k}:{std}"] = denoise_frame(
                    cloud, image=None, fan=data.fan, calibration=calibration, settings=settings
                ).keep
            for key, keep in inputs.items():
                row = rows.setdefault(key, {"tp": 0, "fp": 0, "fn": 0, "removed": {}, "raw_fp_removed": 0})
                removed = ~keep
                for value, label in LABELS.items():
                    row["removed"][label] = row["removed"].get(label, 0) + int((removed & (truth == value)).sum())
                row["removed"]["isolated"] = row["removed"].get("isolated", 0) + int((removed & isolated).sum())
                row["removed"]["total"] = row["removed"].get("total", 0) + int(removed.sum())
                row["raw_fp_removed"] += int((removed & raw_fp).sum())
                if key == "raw":
                    predicted = raw_labels
                else:
                    predicted = predict(network, cloud[keep], n_points=chunk, threshold=threshold)[0]
                scores = binary_scores(predicted, block[keep])
                row["tp"] += scores.tp
                row["fp"] += scores.fp
                row["fn"] += scores.fn
            rows["raw"]["isolated_total"] = rows["raw"].get("isolated_total", 0) + int(isolated.sum())
            rows["raw"]["raw_fp_total"] = rows["raw"].get("raw_fp_total", 0) + int(raw_fp.sum())
            for value, label in LABELS.items():
                rows["raw"].setdefault("crop", {})
                rows["raw"]["crop"][label] = rows["raw"]["crop"].get(label, 0) + int((truth == value).sum())
        for row in rows.values():
            row["dice"] = round(2 * row["tp"] / max(2 * row["tp"] + row["fp"] + row["fn"], 1), 4)
        result[name] = rows
        print(f"== {name} ({time.process_time() - started:.0f} s CPU)", flush=True)
        print(
            f"   crop by label {rows['raw']['crop']}, isolated {rows['raw']['isolated_total']}, "
            f"raw FPs {rows['raw']['raw_fp_total']}"
        )
        for key, row in rows.items():
            print(
                f"   {key:>14}: Dice {row['dice']:.4f}  removed {row['removed']}  "
                f"raw FPs removed {row['raw_fp_removed']}"
            )
    arguments.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--variants",
        default="metric:20:2.0,range:20:2.0,range:20:1.0,range:8:1.0,range:50:1.0",
        help="comma-separated scale:k:std_ratio",
    )
    return parser.parse_args()


if __name__ == "__main__":
    run(parse())
