"""The fusion method's own accuracy (true full model) against each definition of the true elevation.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/fusion_truth_rigid6.py --cases 20 --frames 12 [--only 0,2,13]

Same cases as ``benchmarks/accuracy_rigid6.py`` (random mount, varied boxes, realistic world, physical geometry),
but no calibration: every 4th frame's elevation map (:func:`fls3d.fusion.elevation_map`) is made with the *true*
full model, so only the fusion method is measured. Per object pixel, the distance ``slant x |elevation error|``
against (docs/design/fullmodel.md, "What the fused elevation's truth is"):

* ``mean``: the mean elevation of the box surfaces the pixel's arc meets at its slant range (sessions 3-5);
* ``significant``: the nearest point of those surfaces that give the pixel >= 10 % of its echo (the truth);
* ``dominant``: the echo-weighted elevation of the surface that gives the pixel most of its echo;
* ``single``: the pixels whose arc meets one surface only (every definition agrees there).
"""

from __future__ import annotations

import argparse

import numpy as np

from accuracy_rigid6 import _surface_truth, _true_elevation, case_dataset
from fls3d.fusion import elevation_map
from fls3d.sim.generate import plan
from fls3d.sim.mounts import true_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--only", type=str, default="", help="comma-separated case numbers instead of a range")
    args = parser.parse_args()
    keys = ("mean", "significant", "dominant")
    pooled: dict[str, list[np.ndarray]] = {key: [] for key in (*keys, "single", "confident")}
    print("| case | object pixels | mean | significant | dominant | one-surface pixels: significant |")
    print("|---|---|---|---|---|---|")
    cases = [int(c) for c in args.only.split(",")] if args.only else range(args.cases)
    for index in cases:
        _, config, data = case_dataset(index, frames=args.frames, world="realistic")
        assert data.truth is not None
        truth = true_model(data.truth)
        layout = plan(config)
        case: dict[str, list[np.ndarray]] = {key: [] for key in (*keys, "single", "confident")}
        for frame in data.frames(time_offset_s=data.truth.time_offset_s)[::4]:  # the true pairing
            fused = elevation_map(frame.ping.image, np.asarray(frame.cloud.points, dtype=np.float64), truth, data.fan)
            rows, cols = np.nonzero(fused.estimated)
            estimate = fused.elevation[rows, cols].astype(np.float64)
            mean, slant = _true_elevation(layout, frame.fls_index, truth, rows, cols)
            surfaces = _surface_truth(layout, frame.fls_index, truth, rows, cols, estimate)
            known = np.isfinite(surfaces.dominant)
            case["mean"].append(slant[known] * np.abs(estimate[known] - mean[known]))
            case["significant"].append(slant[known] * np.abs(estimate[known] - surfaces.nearest[known]))
            case["dominant"].append(slant[known] * np.abs(estimate[known] - surfaces.dominant[known]))
            case["single"].append(surfaces.n_surfaces[known] == 1)
            case["confident"].append(fused.confidence[rows, cols][known] >= 0.5)
        joined = {key: np.concatenate(value) if value else np.zeros(0) for key, value in case.items()}
        for key, value in joined.items():
            pooled[key].append(value)
        n = joined["mean"].size
        if n == 0:
            print(f"| {index} | 0 | - | - | - | - |", flush=True)
            continue
        one = joined["single"].astype(bool)
        text = " | ".join(f"{np.median(joined[key]) * 100:.2f}" for key in keys)
        single = f"{np.median(joined['significant'][one]) * 100:.2f} ({one.mean() * 100:.0f} %)" if one.any() else "-"
        print(f"| {index} | {n} | {text} | {single} |", flush=True)
    every = {key: np.concatenate(value) for key, value in pooled.items()}
    one = every["single"].astype(bool)
    sure = every["confident"].astype(bool)
    print(
        f"\nobject pixels: {every['mean'].size}; one surface: {one.mean() * 100:.0f} %; confidence >= 0.5: "
        f"{sure.mean() * 100:.0f} %"
    )
    for key in keys:
        values = every[key]
        print(
            f"{key}: median {np.median(values) * 100:.2f} cm, within 2 cm {np.mean(values <= 0.02) * 100:.0f} %; "
            f"one-surface pixels median {np.median(values[one]) * 100:.2f} cm; confident pixels median "
            f"{np.median(values[sure]) * 100:.2f} cm"
        )


if __name__ == "__main__":
    main()
