"""Paired frames per second extracted from an mcap bag (target: >= 100 with 512-beam fans and 16 k-point clouds).

Writes a ROS 2 mcap bag with one FLS message and one PointCloud2 per frame (the fixture writer of the tests),
then times :func:`fls3d.io.rosbag.read_bag` (bag -> in-memory Dataset) and, separately,
:func:`fls3d.io.native.write_native` (Dataset -> native directory, PNG + PLY), for each FLS message type; and
:func:`fls3d.io.extract.extract_recording`, what ``fls3d extract`` does now: read and write message by message
(bounded memory), end to end.

Usage::

    .venv/bin/python benchmarks/bench_extract.py [--frames 100] [--points 16384] [--beams 512] [--ranges 600]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "io"))

from _bagfixtures import write_bag

from fls3d.geometry import FanGeometry
from fls3d.io.extract import extract_recording
from fls3d.io.native import write_native
from fls3d.io.rosbag import read_bag


def _best_of(repeats: int, run: Callable[[int], object]) -> float:
    """Shortest wall time of ``repeats`` calls ``run(attempt)``, seconds."""
    best = float("inf")
    for attempt in range(repeats):
        start = time.perf_counter()
        run(attempt)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--points", type=int, default=16_384)
    parser.add_argument("--beams", type=int, default=512)
    parser.add_argument("--ranges", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    fan = FanGeometry()  # 600 x 1088 px, 130 deg, 6 m: the default Oculus M750d fan
    print(
        f"{args.frames} paired frames, clouds of {args.points} points (x, y, z, intensity float32); "
        f"ProjectedSonarImage {args.beams} beams x {args.ranges} bins; Image fans {fan.w} x {fan.height} px"
    )
    print(
        f"{'FLS message':<22}{'bag MB':>8}{'read_bag s':>12}{'frames/s':>10}{'write_native s':>16}{'frames/s':>10}"
        f"{'read+write frames/s':>21}{'streamed extract frames/s':>27}"
    )
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        for fls in ("projected", "image", "compressed"):
            bag = root / f"bench_{fls}"
            write_bag(
                bag,
                kind="mcap",
                fls=fls,  # type: ignore[arg-type]
                n_pings=args.frames,
                n_clouds=args.frames,
                n_points=args.points,
                fan=fan,
                n_beams=args.beams,
                n_ranges=args.ranges,
            )
            size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            read_bag(bag)  # warm-up: imports and the type store
            read_s = _best_of(args.repeats, lambda _, bag=bag: read_bag(bag))
            data = read_bag(bag)
            assert len(data.frames()) == args.frames
            write_s = _best_of(
                args.repeats, lambda attempt, data=data, name=fls: write_native(data, root / f"{name}_{attempt}")
            )
            stream_s = _best_of(
                args.repeats, lambda attempt, bag=bag, name=fls: extract_recording(bag, root / f"{name}_s{attempt}")
            )
            print(
                f"{fls:<22}{size_mb:>8.1f}{read_s:>12.3f}{args.frames / read_s:>10.0f}{write_s:>16.3f}"
                f"{args.frames / write_s:>10.0f}{args.frames / (read_s + write_s):>21.0f}"
                f"{args.frames / stream_s:>27.0f}"
            )


if __name__ == "__main__":
    main()
