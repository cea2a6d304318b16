"""Speed of the simulator: per frame pair (one 3D cloud and the FLS pings of its period) and per component.

Usage::

    .venv/bin/python benchmarks/bench_simulate.py [--frames 30] [--turbidity 1.0] [--mode paper|physical]
        [--world realistic|clean] [--scene blocks|mixed|wall]

Prints the median and mean time of a frame pair (one cloud and its ``fls_rate / sonar3d_rate`` pings, 2 by
default) and of each component: FLS ray casting, the whole FLS ping, the scan conversion alone, 3D-sonar ray
casting, and the whole cloud; then the wall time of ``simulate()`` for the same number of frames.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from fls3d.sim import SceneConfig, SimConfig, cast_rays, plan, simulate
from fls3d.sim.fls import fls_ray_directions, scan_convert
from fls3d.sim.generate import render_frame_cloud, render_ping
from fls3d.sim.sonar3d import pixel_directions


def _times(function: Callable[[int], object], count: int) -> list[float]:
    result = []
    for index in range(count):
        start = time.perf_counter()
        function(index)
        result.append(time.perf_counter() - start)
    return result


def _line(name: str, seconds: list[float]) -> str:
    return (
        f"{name:<28} median {1e3 * statistics.median(seconds):7.1f} ms   mean {1e3 * statistics.mean(seconds):7.1f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30, help="number of 3D clouds (default 30)")
    parser.add_argument("--turbidity", type=float, default=1.0)
    parser.add_argument("--mode", choices=("paper", "physical"), default="paper")
    parser.add_argument("--world", choices=("realistic", "clean"), default="realistic")
    parser.add_argument("--scene", choices=("blocks", "mixed", "wall"), default="blocks")
    args = parser.parse_args()

    config = SimConfig(
        frames=args.frames,
        turbidity=args.turbidity,
        geometry_mode=args.mode,
        world=args.world,
        scene=SceneConfig(kind=args.scene),
    )
    layout = plan(config)
    per_cloud = config.n_pings / config.frames
    render_ping(layout, 0)  # warm the caches (scan map, kernels, the world's speckle) outside the timings
    render_frame_cloud(layout, 0)

    fls_dirs, _, _ = fls_ray_directions(config.fan, layout.display, config.fls, np.random.default_rng(0))
    cloud_dirs = pixel_directions(config.sonar3d, subrays=config.cloud.subrays).reshape(-1, 3)
    polar = np.random.default_rng(0).integers(0, 255, (config.fan.height, config.fan.n_beams), dtype=np.uint8)

    def fls_raycast(j: int) -> object:
        pose = layout.fls_pose(layout.fls_poses[j])
        return cast_rays(layout.scene, pose[:3, 3], np.einsum("ij,kj->ik", fls_dirs.reshape(-1, 3), pose[:3, :3]))

    def cloud_raycast(k: int) -> object:
        pose = layout.sonar3d_pose(layout.cloud_poses[k])
        return cast_rays(layout.scene, pose[:3, 3], np.einsum("ij,kj->ik", cloud_dirs, pose[:3, :3]))

    pings = _times(lambda j: render_ping(layout, j), config.n_pings)
    clouds = _times(lambda k: render_frame_cloud(layout, k), config.frames)
    pairs = [per_cloud * statistics.mean(pings) + c for c in clouds]
    print(
        f"fls3d.sim benchmark: {args.world} world, {args.scene} scene, {config.frames} clouds, "
        f"{config.n_pings} pings, {args.mode} geometry, "
        f"turbidity {args.turbidity}; FLS {config.fan.n_beams} beams x {config.fan.height} px "
        f"({config.fls.elevation_rays} rays per beam), 3D {config.sonar3d.width} x {config.sonar3d.height} "
        f"({config.cloud.subrays}^2 rays per pixel)"
    )
    print(_line(f"frame pair (1 + {per_cloud:g} pings)", pairs))
    print(_line("FLS ping", pings))
    print(_line("  FLS ray casting", _times(fls_raycast, config.n_pings)))
    print(_line("  scan conversion", _times(lambda _: scan_convert(polar, config.fan), config.n_pings)))
    print(_line("3D cloud", clouds))
    print(_line("  3D ray casting", _times(cloud_raycast, config.frames)))
    start = time.perf_counter()
    simulate(config)
    total = time.perf_counter() - start
    print(
        f"simulate(): {total:.2f} s for {config.frames} clouds + {config.n_pings} pings "
        f"({total / config.frames * 1e3:.1f} ms per frame pair)"
    )


if __name__ == "__main__":
    main()
