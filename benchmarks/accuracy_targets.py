"""Recall and precision of the FLS target detector against the simulator's object masks.

The truth is the simulator's per-ping object mask (``fls3d.sim.render_ping_truth``: pixels where the labelled
objects' mean echo dominates everything else's). Per ping, the detector's mask is compared with it:

* found: the frame was kept (non-empty mask);
* precision: share of the mask on object pixels (dilated by ``--tolerance-px`` for the blur of the pulse and
  beam); the real-image bar is >= 60 % (objects or the tank wall);
* pixel recall: share of object pixels inside the mask;
* touched: share of the objects (blocks in view) that the mask touches; the real-image bar is >= 40 %.

The old detector (99.5th percentile, 0.01 m^2) is measured on the same frames. ``--world`` is passed to the
simulator (``clean`` / ``realistic``), ``--scene`` is the scene kind (``blocks`` / ``mixed`` / ``wall``).

    .venv/bin/python benchmarks/accuracy_targets.py --pings 12 --world clean --scene blocks
    .venv/bin/python benchmarks/accuracy_targets.py --pings 12 --world realistic --scene wall
    .venv/bin/python benchmarks/accuracy_targets.py --pings 12 --world realistic --scene wall --background structure
    .venv/bin/python benchmarks/accuracy_targets.py --pings 12 --setup m750d-20m     # another sensor setup
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
from numpy.typing import NDArray

from accuracy_setups import SETUPS, config_for
from fls3d.features import TargetSettings, bright_mask, detect_targets
from fls3d.sim import SceneConfig, SimConfig
from fls3d.sim.generate import plan, render_ping_truth


def score(mask: NDArray[np.bool_], truth: NDArray[np.int32], tolerance_px: int) -> dict[str, float]:
    objects = truth > 0
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * tolerance_px + 1, 2 * tolerance_px + 1))
    near = cv2.dilate(objects.astype(np.uint8), kernel).astype(bool)
    labels = np.unique(truth[objects])
    touched = [bool((mask & (truth == label)).any()) for label in labels]
    return {
        "found": float(mask.any()),
        "precision": float((mask & near).sum() / mask.sum()) if mask.any() else float("nan"),
        "recall": float((mask & objects).sum() / objects.sum()) if objects.any() else float("nan"),
        "touched": float(np.mean(touched)) if touched else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pings", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--world", choices=("clean", "realistic"), default="realistic")
    parser.add_argument("--scene", choices=("blocks", "mixed", "wall"), default="blocks")
    parser.add_argument("--tolerance-px", type=int, default=2)
    parser.add_argument(
        "--background",
        choices=("band", "structure"),
        default="band",
        help="the detector's background (structure: what the calibration uses where the cloud has no floor)",
    )
    parser.add_argument(
        "--range-step",
        type=int,
        default=1,
        help="TargetSettings.range_step: range bins merged for the background, threshold and patches (1: all)",
    )
    parser.add_argument(
        "--setup",
        default="default",
        choices=sorted({"default", *(setup.name for setup in SETUPS)}),
        help="a sensor setup of benchmarks/accuracy_setups.py (default, m750d-20m, aperture70-256, height1200, ...)",
    )
    args = parser.parse_args()
    config = SimConfig(
        seed=args.seed, frames=max(2, args.pings // 2), world=args.world, scene=SceneConfig(kind=args.scene)
    )
    if args.setup != "default":
        (setup,) = (s for s in SETUPS if s.name == args.setup)
        config = config_for(setup, scene=args.scene, seed=args.seed, frames=config.frames, world=args.world)
    layout = plan(config)
    fan = config.fan
    results: dict[str, list[dict[str, float]]] = {"target_mask": [], "percentile 99.5": []}
    seconds = []
    count = len(layout.fls_poses)
    for index in np.linspace(0, count - 1, args.pings).round().astype(int):
        rendered = render_ping_truth(layout, int(index))
        truth = label_objects(rendered.object_mask)
        start = time.perf_counter()
        mask, _ = detect_targets(
            rendered.image, fan, TargetSettings(background=args.background, range_step=args.range_step)
        )
        seconds.append(time.perf_counter() - start)
        results["target_mask"].append(score(mask, truth, args.tolerance_px))
        results["percentile 99.5"].append(score(bright_mask(rendered.image, fan), truth, args.tolerance_px))
    print(
        f"world {args.world}, scene {args.scene}, {args.pings} pings, seed {args.seed}, "
        f"tolerance {args.tolerance_px} px, background {args.background}, range step {args.range_step}, "
        f"setup {args.setup} ({fan.height}x{fan.w} px, {fan.range_max:g} m, {np.degrees(fan.hfov):.0f} deg, "
        f"{fan.n_beams} beams)"
    )
    print("| detector | found | precision | pixel recall | objects touched |")
    print("|---|---|---|---|---|")
    for name, rows in results.items():
        table = {key: np.nanmean([row[key] for row in rows]) for key in rows[0]}
        print(
            f"| {name} | {table['found']:.0%} | {table['precision']:.2f} | {table['recall']:.2f} "
            f"| {table['touched']:.2f} |"
        )
    print(f"target_mask: median {np.median(seconds) * 1e3:.0f} ms a ping")


def label_objects(mask: NDArray[np.bool_]) -> NDArray[np.int32]:
    """Number the connected objects of a truth mask (8-connected), 0 = background."""
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return np.asarray(labels, dtype=np.int32)


if __name__ == "__main__":
    main()
