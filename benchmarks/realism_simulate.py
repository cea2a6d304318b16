"""How close the simulated worlds come to real sonar: issue 10's two tables, measured with fls3d.sim.stats.

Usage::

    .venv/bin/python benchmarks/realism_simulate.py [--pings 6] [--clouds 6] [--seed 3] [--images docs/images]

FLS: the mean of the per-image statistics over ``--pings`` pings (every third ping of a run) of the default
``blocks`` scene, in the clean and the realistic world, plus the realistic ``mixed`` scene; the real column is
the issue's (99 ARIS images we do not have). 3D sonar: ``--clouds`` consecutive clouds of the ``wall`` scene
(the real recording looks at a ship's hull) and of ``blocks``, against the real Water Linked recording in
``tests/data/waterlinked/ship_short.sonar`` measured by the same code (the issue's figures beside it).
Prints a Markdown table; with ``--images`` also writes one small PNG per world and scene there.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from fls3d.sim import SceneConfig, SimConfig, plan, render_ping_truth
from fls3d.sim.generate import render_frame_cloud
from fls3d.sim.stats import CloudStatistics, FlsStatistics, cloud_statistics, combine_fls, fls_statistics

RECORDING = Path(__file__).resolve().parents[1] / "tests" / "data" / "waterlinked" / "ship_short.sonar"

FLS_ROWS: list[tuple[str, str, str]] = [
    # (label, issue's real value, attribute or expression)
    ("object mean / background mean", "1.7", "object_ratio"),
    ("object pixels saturated", "0 %", "pct:object_saturated"),
    ("object pixels above the background's 99.5th percentile", "21 %", "pct:object_above_p995"),
    ("grey quantiles 5 / 50 / 95 / 99.5", "33 / 71 / 140 / 190", "quantiles"),
    ("zero pixels in the fan", "0.85 %", "pct2:zero_share"),
    ("speckle local std / mean (7 x 7, background)", "0.19", "speckle_contrast"),
    ("speckle correlation half-length, range x azimuth (px)", "1.3 x 1.6", "correlation"),
    ("correlation at 4-6 px (texture tail)", "long-tailed", "correlation_tail"),
    ("background range profile, peak / median", "1.9", "profile_peak_ratio"),
    ("bright non-object pixels in the seabed band", "> 50 %", "pct:band_share"),
    ("brightness at the fan edges / centre", "0.80-0.84", "edge_centre_ratio"),
    ("near-field streak contrast (nearest 10 % / mid range)", "bright streaks", "streak_contrast"),
    ("object shadow ratio, median (share below 0.6)", "1.01 (8 %)", "shadow"),
    ("objects' share of the fan", "4.2 %", "pct:object_share"),
    ("largest patch of the 99.5 % mask (px), patches", "~136, ~44", "patches"),
]

CLOUD_ROWS: list[tuple[str, str, str]] = [
    ("noise on smooth surfaces (mm)", "5", "mm:surface_noise_m"),
    ("range quantisation step (mm)", "0.76", "mm:range_step_m"),
    ("horizontal neighbours differing > 0.5 m", "7.5 %", "pct:neighbour_jump"),
    ("pixels jumping > 0.3 m between frames (all / smooth)", "22 % / 9 %", "jumps"),
    ("isolated points (> 0.3 m off the 5 x 5 median)", "10.5 %", "pct:isolated"),
    ("share of the isolated points at far range", "14 %", "pct:isolated_far"),
]


def _format(stats: FlsStatistics | CloudStatistics, key: str) -> str:
    if key == "quantiles":
        assert isinstance(stats, FlsStatistics)
        return " / ".join(f"{q:.0f}" for q in stats.quantiles)
    if key == "correlation":
        assert isinstance(stats, FlsStatistics)
        return f"{stats.correlation_px[0]:.2f} x {stats.correlation_px[1]:.2f}"
    if key == "shadow":
        assert isinstance(stats, FlsStatistics)
        return f"{stats.shadow_median:.2f} ({100 * stats.shadow_below_06:.0f} %)"
    if key == "patches":
        assert isinstance(stats, FlsStatistics)
        return f"{stats.p995_largest:.0f}, {stats.p995_patches:.0f}"
    if key == "jumps":
        assert isinstance(stats, CloudStatistics)
        return f"{100 * stats.frame_jump:.1f} % / {100 * stats.frame_jump_smooth:.1f} %"
    unit, _, name = key.rpartition(":")
    value = float(getattr(stats, name))
    if math.isnan(value):
        return "n/a"
    if unit == "pct":
        return f"{100 * value:.1f} %"
    if unit == "pct2":
        return f"{100 * value:.2f} %"
    if unit == "mm":
        return f"{1000 * value:.2f}"
    return f"{value:.2f}"


def _fls(world: str, kind: str, seed: int, pings: int, images: Path | None) -> FlsStatistics:
    config = SimConfig(seed=seed, frames=max(2, 3 * pings // 2 + 1), world=world, scene=SceneConfig(kind=kind))
    layout = plan(config)
    rendered = [render_ping_truth(layout, 3 * j) for j in range(pings)]
    if images is not None:
        import cv2

        picture = rendered[0].image
        small = cv2.resize(picture, (picture.shape[1] // 2, picture.shape[0] // 2), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(images / f"sim_world_{world}_{kind}.png"), small)
    return combine_fls([fls_statistics(p.image, config.fan, p.object_mask) for p in rendered])


def _clouds(world: str, kind: str, seed: int, clouds: int) -> CloudStatistics:
    config = SimConfig(seed=seed, frames=clouds, world=world, scene=SceneConfig(kind=kind), corner_labels=0)
    layout = plan(config)
    return cloud_statistics([render_frame_cloud(layout, k) for k in range(clouds)], config.sonar3d)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pings", type=int, default=6, help="FLS pings per world (default 6)")
    parser.add_argument("--clouds", type=int, default=6, help="3D clouds per world (default 6)")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--images", type=Path, default=None, help="write one PNG per world and scene here")
    args = parser.parse_args()
    if args.images is not None:
        args.images.mkdir(parents=True, exist_ok=True)

    columns = [("clean, blocks", "clean", "blocks"), ("realistic, blocks", "realistic", "blocks")]
    columns.append(("realistic, mixed", "realistic", "mixed"))
    fls = [_fls(world, kind, args.seed, args.pings, args.images) for _, world, kind in columns]
    if args.images is not None:
        _fls("realistic", "wall", args.seed, 1, args.images)
    print(f"FLS, {args.pings} pings per column, seed {args.seed}\n")
    print("| statistic | real (issue 10) | " + " | ".join(name for name, _, _ in columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for label, real, key in FLS_ROWS:
        print(f"| {label} | {real} | " + " | ".join(_format(s, key) for s in fls) + " |")

    from fls3d.io import read_dataset

    real = cloud_statistics(read_dataset(RECORDING).clouds, read_dataset(RECORDING).sonar3d)
    cloud_columns = [
        ("clean, wall", "clean", "wall"),
        ("realistic, wall", "realistic", "wall"),
        ("realistic, blocks", "realistic", "blocks"),
    ]
    sims = [_clouds(world, kind, args.seed, args.clouds) for _, world, kind in cloud_columns]
    print(f"\n3D sonar, {args.clouds} clouds per column, seed {args.seed}; real: ship_short.sonar (6 clouds)\n")
    print("| statistic | issue 10 | real, measured here | " + " | ".join(n for n, _, _ in cloud_columns) + " |")
    print("|---|---|---|" + "---|" * len(cloud_columns))
    for label, issue, key in CLOUD_ROWS:
        print(f"| {label} | {issue} | {_format(real, key)} | " + " | ".join(_format(s, key) for s in sims) + " |")
    np.set_printoptions(precision=3)


if __name__ == "__main__":
    main()
