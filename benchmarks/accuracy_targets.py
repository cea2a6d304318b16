"""Recall and precision of the FLS target detector against the simulator's object masks.

The truth is drawn by casting each beam's rays (no jitter) through the scene: a fan pixel is *object* when a ray
that hits a block (a labelled object, not the floor) lands in its range bin and beam within the vertical main
lobe (beam-pattern weight >= 0.5). Per frame, the detector's mask is compared with it:

* found: the frame was kept (non-empty mask);
* precision: share of the mask on object pixels (dilated by ``--tolerance-px`` for the blur of the pulse and
  beam); the real-image bar is >= 60 % (objects or the tank wall);
* pixel recall: share of object pixels inside the mask;
* touched: share of the objects (blocks in view) that the mask touches; the real-image bar is >= 40 %.

The old detector (99.5th percentile, 0.01 m^2) is measured on the same frames. ``--world`` is passed to the
simulator when it offers worlds (``clean`` / ``realistic``), ``--scene`` likewise.

    .venv/bin/python benchmarks/accuracy_targets.py --frames 12
    .venv/bin/python benchmarks/accuracy_targets.py --frames 12 --world realistic --scene wall
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.features import bright_mask, detect_targets
from fls3d.sim import SimConfig
from fls3d.sim.fls import fls_ray_directions
from fls3d.sim.generate import plan, render_ping
from fls3d.sim.raycast import cast_rays


def object_truth(layout: Any, index: int) -> tuple[NDArray[np.int32], int]:
    """``(H, W)`` int32 fan image of object numbers (0 = none) for ping ``index``, and the number in view."""
    config = layout.config
    fan = config.fan
    pose = layout.fls_pose(layout.fls_poses[index])
    directions, elevation, beam = fls_ray_directions(fan, layout.display, config.fls, None)
    n_cols, n_elev, _ = directions.shape
    world = directions.reshape(-1, 3) @ pose[:3, :3].T
    hits = cast_rays(layout.scene, pose[:3, 3], world)
    body = hits.body.reshape(n_cols, n_elev)
    distance = hits.distance.reshape(n_cols, n_elev)
    lobe = np.exp(-np.log(2.0) * (2.0 * elevation / fan.vfov) ** 2) >= 0.5
    horizontal = distance if layout.display.slant_range else distance * np.cos(elevation)
    shown = layout.display.range_scale * horizontal
    bin_m = fan.range_max / fan.height
    polar = np.zeros((fan.height, fan.n_beams), dtype=np.int32)
    on_object = (body > 0) & lobe & np.isfinite(shown) & (shown < fan.range_max)
    cols, rays = np.nonzero(on_object)
    bins = (shown[cols, rays] / bin_m).astype(np.intp)
    polar[bins, beam[cols]] = body[cols, rays]
    rows, pixel_cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(pixel_cols + 0.5, rows + 0.5)
    step = fan.hfov / fan.n_beams
    b = np.clip((r / bin_m).astype(np.intp), 0, fan.height - 1)
    j = np.clip(((a + fan.half_fov) / step).astype(np.intp), 0, fan.n_beams - 1)
    image = np.where(fan.fan_mask, polar[b, j], 0)
    return image.astype(np.int32), int(np.unique(image[image > 0]).size)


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
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--world", default=None, help="simulator world, when the simulator has worlds")
    parser.add_argument("--scene", default=None, help="simulator scene, when the simulator has scenes")
    parser.add_argument("--tolerance-px", type=int, default=2)
    args = parser.parse_args()
    options: dict[str, Any] = {"seed": args.seed, "frames": args.frames}
    names = {f.name for f in dataclasses.fields(SimConfig)}
    for key in ("world", "scene"):
        value = getattr(args, key)
        if value is not None:
            if key not in names:
                raise SystemExit(f"this simulator has no {key!r} option")
            options[key] = value
    config = SimConfig(**options)
    layout = plan(config)
    fan = config.fan
    results: dict[str, list[dict[str, float]]] = {"target_mask": [], "percentile 99.5": []}
    seconds = []
    count = len(layout.fls_poses)
    for index in np.linspace(0, count - 1, args.frames).round().astype(int):
        image = render_ping(layout, int(index))
        truth, _ = object_truth(layout, int(index))
        start = time.perf_counter()
        mask, _ = detect_targets(image, fan)
        seconds.append(time.perf_counter() - start)
        results["target_mask"].append(score(mask, truth, args.tolerance_px))
        results["percentile 99.5"].append(score(bright_mask(image, fan), truth, args.tolerance_px))
    world = options.get("world", "default")
    scene = options.get("scene", "default")
    print(f"world {world}, scene {scene}, {args.frames} pings, seed {args.seed}, tolerance {args.tolerance_px} px")
    print("| detector | found | precision | pixel recall | objects touched |")
    print("|---|---|---|---|---|")
    for name, rows in results.items():
        table = {key: np.nanmean([row[key] for row in rows]) for key in rows[0]}
        print(
            f"| {name} | {table['found']:.0%} | {table['precision']:.2f} | {table['recall']:.2f} "
            f"| {table['touched']:.2f} |"
        )
    print(f"target_mask: median {np.median(seconds) * 1e3:.0f} ms a ping")


if __name__ == "__main__":
    main()
