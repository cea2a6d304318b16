"""Paired frames per second extracted from an mcap bag (target: >= 100 with 512-beam fans and 16 k-point clouds).

Writes a ROS 2 mcap bag with one FLS message and one PointCloud2 per frame (the fixture writer of the tests),
then times :func:`fls3d.io.rosbag.read_bag` (bag -> in-memory Dataset) and, separately,
:func:`fls3d.io.native.write_native` (Dataset -> native directory, PNG + PLY), for each FLS message type; and
:func:`fls3d.io.extract.extract_recording`, what ``fls3d extract`` does now: read and write message by message
(bounded memory), end to end.

``--memory`` instead measures the peak resident memory of one extraction in a fresh process, streamed
(``extract_recording``) against whole (``read_bag`` + ``write_native``), for the ``projected`` bag at two sizes:
a streamed peak that does not grow with the frame count is what "bounded memory" means.

Usage::

    .venv/bin/python benchmarks/bench_extract.py [--frames 100] [--points 16384] [--beams 512] [--ranges 600]
    .venv/bin/python benchmarks/bench_extract.py --memory [--frames 100]
"""

from __future__ import annotations

import argparse
import subprocess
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


# VmHWM (peak resident set of this process image), not ru_maxrss: Linux keeps ru_maxrss across execve, so a child
# started by the benchmark (which holds the bag it wrote) would report the parent's peak.
_CHILD = """
import sys
from pathlib import Path
bag, out, mode = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
if mode == "streamed":
    from fls3d.io.extract import extract_recording
    extract_recording(bag, out)
else:
    from fls3d.io.native import write_native
    from fls3d.io.rosbag import read_bag
    write_native(read_bag(bag), out)
for line in open("/proc/self/status"):
    if line.startswith("VmHWM:"):
        print(int(line.split()[1]) / 1024)
"""


def _peak_mb(bag: Path, out: Path, mode: str) -> float:
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(bag), str(out), mode], check=True, capture_output=True, text=True
    )
    return float(done.stdout.strip().splitlines()[-1])


def _memory(args: argparse.Namespace, fan: FanGeometry) -> None:
    print(f"{'frames':>8}{'bag MB':>8}{'whole peak MB':>15}{'streamed peak MB':>18}")
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        for frames in (args.frames, 3 * args.frames):
            bag = root / f"memory_{frames}"
            write_bag(
                bag,
                kind="mcap",
                fls="projected",
                n_pings=frames,
                n_clouds=frames,
                n_points=args.points,
                fan=fan,
                n_beams=args.beams,
                n_ranges=args.ranges,
            )
            size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            whole = _peak_mb(bag, root / f"whole_{frames}", "whole")
            streamed = _peak_mb(bag, root / f"streamed_{frames}", "streamed")
            print(f"{frames:>8}{size_mb:>8.1f}{whole:>15.0f}{streamed:>18.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--points", type=int, default=16_384)
    parser.add_argument("--beams", type=int, default=512)
    parser.add_argument("--ranges", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--memory", action="store_true", help="peak memory, streamed against whole")
    args = parser.parse_args()
    fan = FanGeometry()  # 600 x 1088 px, 130 deg, 6 m: the default Oculus M750d fan
    if args.memory:
        _memory(args, fan)
        return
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
