"""What the T-Nets buy: the same small training with and without them, timed, then scored on held-out clouds.

Both variants see the same synthetic clouds, seeds and settings; the score is the Table III protocol on a
held-out realistic-world recording (``blocks`` scene) under the true calibration, for the three inputs.

Usage::

    .venv/bin/python benchmarks/segment_tnets.py [--clouds 120] [--epochs 4] [--frames 5]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fls3d.data import PointLabel
from fls3d.segment import evaluate_frames, synthetic_clouds
from fls3d.segment.pointnet import PointNetConfig
from fls3d.segment.train import TrainSettings, predict, train_pointnet
from fls3d.sim import SceneConfig, SimConfig, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--clouds", type=int, default=120)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--frames", type=int, default=5)
    arguments = parser.parse_args()
    clouds = [(c.points, c.labels) for c in synthetic_clouds(arguments.clouds, seed=0)]
    data = simulate(SimConfig(seed=503, frames=arguments.frames, world="realistic", scene=SceneConfig(kind="blocks")))
    assert data.truth is not None
    items = [
        (f.index, f.cloud.points, (f.cloud.labels == PointLabel.OBJECT).astype(np.uint8), f.ping.image)
        for f in data.frames()
    ]
    results = {}
    for tnets in (False, True):
        config = PointNetConfig(input_transform=tnets, feature_transform=tnets)
        settings = TrainSettings(epochs=arguments.epochs, patience=arguments.epochs)
        started = time.perf_counter()
        trained = train_pointnet(clouds, config=config, settings=settings)
        seconds = time.perf_counter() - started
        table, _ = evaluate_frames(
            items,
            {"pointnet": lambda points, model=trained.model: predict(model, points)[0]},
            fan=data.fan,
            calibration=data.truth.calibration,
        )
        best = next(r for r in trained.history if r.epoch == trained.best_epoch)
        name = "T-Nets" if tnets else "no T-Nets"
        results[name] = {
            "train_s": round(seconds, 1),
            "parameters": sum(p.numel() for p in trained.model.parameters()),
            "val_dice": round(best.val_dice, 3),
            "dice": {k: round(v.dice, 3) for k, v in table.scores["pointnet"].items()},
        }
        print(name, json.dumps(results[name]), flush=True)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
