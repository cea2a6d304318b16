"""The 99.5 % mask statistic (issue 10: largest patch ~136 px of ~44) on fans of other sizes, in px and in shares.

Issue 10 counts the real ARIS images' 99.5 % mask in pixels, but gives neither the images' size nor their fan's
pixel count. This renders pings 0, 3, 6 of the realistic world through the default Oculus-like fan and through an
ARIS-like fan (5 m, 30 deg, 128 beams) at several image heights, and prints per setup: the fan's pixels, the
mask's pixels (0.5 % of them), its largest patch in px and as a share of the mask, the number of patches, and the
speckle correlation (px) that says how finely the image samples the speckle grain (real: 1.3 x 1.6 px).

    .venv/bin/python benchmarks/realism_mask_setups.py --seeds 3 7 --scene blocks
"""

from __future__ import annotations

import argparse

import numpy as np

from fls3d.sim import SceneConfig, SimConfig, plan, render_ping_truth, with_setup
from fls3d.sim.stats import combine_fls, fls_statistics

PINGS = (0, 3, 6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 7])
    parser.add_argument("--scene", default="blocks", choices=("blocks", "mixed", "wall"))
    parser.add_argument("--heights", default="240,400,600,800,1200", help="ARIS-like fan heights, px")
    args = parser.parse_args()
    setups: list[tuple[str, dict[str, float | int]]] = [("default (Oculus-like 6 m, 130 deg, 512 beams)", {})]
    setups += [
        (f"ARIS-like 5 m, 30 deg, 128 beams, {h} px", {"range_max": 5.0, "hfov_deg": 30.0, "beams": 128, "height": h})
        for h in (int(text) for text in args.heights.split(","))
    ]
    print(f"realistic world, scene {args.scene}, pings {PINGS}, seeds {args.seeds} (figures: mean over the pings)")
    print(
        "| setup | seed | fan px | mask px | largest patch px | largest / mask | patches | patches per 1000 mask px "
        "| speckle correlation px (range x azimuth) | object / background |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, options in setups:
        for seed in args.seeds:
            base = SimConfig(seed=seed, frames=4, world="realistic", scene=SceneConfig(kind=args.scene))  # type: ignore[arg-type]
            config, _ = with_setup(base, **options) if options else (base, None)  # type: ignore[arg-type]
            layout = plan(config)
            fan = config.fan
            stats = []
            for index in PINGS:
                ping = render_ping_truth(layout, index)
                stats.append(fls_statistics(ping.image, fan, ping.object_mask))
            combined = combine_fls(stats)
            fan_px = int(np.count_nonzero(fan.fan_mask))
            mask_px = 0.005 * fan_px
            print(
                f"| {name} | {seed} | {fan_px} | {mask_px:.0f} | {combined.p995_largest:.0f} "
                f"| {combined.p995_largest / mask_px:.0%} | {combined.p995_patches:.0f} "
                f"| {1000 * combined.p995_patches / mask_px:.0f} "
                f"| {combined.correlation_px[0]:.2f} x {combined.correlation_px[1]:.2f} "
                f"| {combined.object_ratio:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
