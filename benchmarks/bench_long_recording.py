"""Long recordings in bounded memory: peak RSS and time per stage from 300 to 9,000 clouds (issue 8, item 5).

    .venv/bin/python benchmarks/bench_long_recording.py --clouds 300 1000 3000      # what a shared machine allows
    .venv/bin/python benchmarks/bench_long_recording.py --clouds 9000 --keep         # the 30-minute dive

A 30-minute dive at the 3D-15's 5 Hz is 9,000 clouds and about twice as many FLS pings. Simulating that many
frames would take hours, so ``--base`` frames are simulated once and repeated with new stamps (the streams keep
their own rates and the scene repeats every ``--base`` clouds). Stages, each in its own process (the ``fls3d``
commands users run), timed and with the peak resident memory of the whole process tree (the command and its
worker processes, sampled every 0.1 s):

* ``extract``: the recording written as a native dataset one message at a time (PNG + PLY per message, then
  ``frames.csv`` and ``dataset.toml``). This is a streaming native copy done by this script with fls3d's own
  encoders; ``fls3d extract`` from a bag writes the same layout once its writer streams (branch ``drivers``).
* ``calibrate``: ``fls3d calibrate DIR --jobs J --overlays 0`` (time offset given: 0);
* ``calibrate-auto``: ``fls3d calibrate DIR --time-offset auto`` on the smallest size only (``--auto``);
* ``denoise``: ``fls3d denoise DIR --calibration CAL``;
* ``evaluate``: ``fls3d evaluate DIR --calibration CAL``;
* ``report``: ``fls3d report DIR --calibration CAL``.

Prints one Markdown table per size and a summary of time per cloud, which is flat when time is linear.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import resource
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import psutil

from fls3d.io.native import FRAMES_COLUMNS, _encode_png, read_native, write_native
from fls3d.io.ply import encode_ply
from fls3d.sim import SimConfig, simulate


class PeakRss:
    """Samples the resident memory of a process and all its descendants until stopped; keeps the peak."""

    def __init__(self, pid: int, interval_s: float = 0.1) -> None:
        self.peak = 0
        self._pid = pid
        self._interval = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _total(self) -> int:
        try:
            root = psutil.Process(self._pid)
            processes = [root, *root.children(recursive=True)]
        except psutil.Error:
            return 0
        total = 0
        for process in processes:
            try:
                total += process.memory_info().rss
            except psutil.Error:
                continue
        return total

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self._total())
            self._stop.wait(self._interval)

    def stop(self) -> int:
        self.peak = max(self.peak, self._total())
        self._stop.set()
        self._thread.join()
        return self.peak


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(command: Sequence[str], *, accept: Sequence[int] = (0,)) -> tuple[float, int, float]:
    """``(wall s, peak RSS bytes of the process tree, CPU s of the process tree)`` of one stage.

    The CPU time counts the command and every descendant it waited for (its worker processes), so on a shared
    machine it says what the stage costs when the wall time is inflated by other work. ``accept``: the exit codes
    that count as done (``calibrate`` exits 1 when its verdict is "fail", after writing its result).
    """
    began, cpu_began = time.perf_counter(), _children_cpu_s()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    sampler = PeakRss(process.pid)
    _, err = process.communicate()
    peak = sampler.stop()
    if process.returncode not in accept:
        raise SystemExit(f"{' '.join(command)} failed ({process.returncode}):\n{err.decode(errors='replace')[-2000:]}")
    return time.perf_counter() - began, peak, _children_cpu_s() - cpu_began


def _verdict(out: Path) -> str:
    """The verdict ``calibrate`` wrote into ``out/calibration.json`` (the benchmark measures cost, not accuracy)."""
    try:
        document = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise SystemExit(f"{out}: calibrate wrote no readable calibration.json ({error})") from error
    verdict = document.get("verdict") or {}
    return str(verdict.get("status", "none"))


def _extract(base: Path, target: Path, n_clouds: int) -> None:
    """Write an ``n_clouds`` recording repeating ``base`` with new stamps, one message at a time."""
    source = read_native(base, lazy=True)
    cloud_stamps, ping_stamps = source.cloud_stamps_ns, source.fls_stamps_ns
    start = int(min(cloud_stamps[0], ping_stamps[0]))
    period = int(max(cloud_stamps[-1], ping_stamps[-1])) - start + int(cloud_stamps[1] - cloud_stamps[0])
    n_base, per_cloud = len(source.clouds), len(source.pings) / len(source.clouds)
    n_pings = round(n_clouds * per_cloud)
    if target.exists():
        shutil.rmtree(target)
    (target / "fls").mkdir(parents=True)
    (target / "cloud").mkdir()
    messages: list[tuple[int, int, int]] = []  # (stamp, 0 ping / 1 cloud, index): frames.csv order
    for index in range(n_pings):
        cycle, position = divmod(index, len(source.pings))
        stamp = int(ping_stamps[position]) + cycle * period
        (target / "fls" / f"{index:06d}.png").write_bytes(_encode_png(source.pings[position].image, where="bench"))
        messages.append((stamp, 0, index))
    for index in range(n_clouds):
        cycle, position = divmod(index, n_base)
        cloud = source.clouds[position]
        stamp = int(cloud_stamps[position]) + cycle * period
        (target / "cloud" / f"{index:06d}.ply").write_bytes(encode_ply(cloud))
        messages.append((stamp, 1, index))
    messages.sort()
    rows = io.StringIO()
    writer = csv.writer(rows, lineterminator="\n")
    writer.writerow(FRAMES_COLUMNS)
    for line, (stamp, kind, index) in enumerate(messages):
        if kind == 0:
            writer.writerow([line, f"fls/{index:06d}.png", stamp, "", ""])
        else:
            writer.writerow([line, "", "", f"cloud/{index:06d}.ply", stamp])
    (target / "frames.csv").write_text(rows.getvalue(), encoding="utf-8")
    shutil.copy(base / "dataset.toml", target / "dataset.toml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clouds", type=int, nargs="+", default=[300, 1000, 3000])
    parser.add_argument("--base", type=int, default=60, help="simulated clouds repeated to build the recording")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--work", type=Path, default=Path("/tmp/fls3d_long_recording"))
    parser.add_argument("--auto", action="store_true", help="also run --time-offset auto on the smallest size")
    parser.add_argument("--keep", action="store_true", help="keep the datasets (default: removed after each size)")
    options = parser.parse_args()

    options.work.mkdir(parents=True, exist_ok=True)
    base = options.work / f"base_{options.base}"
    if not (base / "dataset.toml").is_file():
        write_native(simulate(SimConfig(frames=options.base, seed=0)), base, overwrite=True)
    fls3d = str(Path(sys.executable).with_name("fls3d"))
    summary: list[tuple[int, dict[str, tuple[float, int, float]]]] = []
    for n_clouds in sorted(options.clouds):
        folder = options.work / f"rec_{n_clouds}"
        stages: dict[str, tuple[float, int, float]] = {}
        extract_code = (
            "import sys; from pathlib import Path; sys.path.insert(0, 'benchmarks'); import bench_long_recording as b; "
            f"b._extract(Path({str(base)!r}), Path({str(folder)!r}), {n_clouds})"
        )
        print(f"\n{n_clouds} clouds, --jobs {options.jobs} (each stage as it finishes: seconds, peak RSS MiB)")

        def report(stage: str, stages: dict[str, tuple[float, int, float]] = stages) -> None:
            seconds, peak, cpu = stages[stage]
            load = os.getloadavg()[0]
            print(
                f"  {stage}: {seconds:.1f} s wall, {cpu:.1f} s CPU, {peak / 2**20:.0f} MiB (load {load:.1f})",
                flush=True,
            )

        stages["extract"] = _run([sys.executable, "-c", extract_code])
        report("extract")
        calibration = folder / "cal" / "calibration.toml"
        stages["calibrate"] = _run(
            [
                fls3d,
                "calibrate",
                str(folder),
                "--out",
                str(folder / "cal"),
                "--jobs",
                str(options.jobs),
                "--overlays",
                "0",
            ],
            accept=(0, 1),
        )
        report("calibrate")
        print(f"  calibrate verdict: {_verdict(folder / 'cal')}", flush=True)
        if options.auto and n_clouds == min(options.clouds):
            stages["calibrate-auto"] = _run(
                [
                    fls3d,
                    "calibrate",
                    str(folder),
                    "--out",
                    str(folder / "cal_auto"),
                    "--jobs",
                    str(options.jobs),
                    "--overlays",
                    "0",
                    "--time-offset",
                    "auto",
                ],
                accept=(0, 1),
            )
            report("calibrate-auto")
        stages["denoise"] = _run(
            [fls3d, "denoise", str(folder), "--calibration", str(calibration), "--out", str(folder / "den")]
        )
        report("denoise")
        stages["evaluate"] = _run([fls3d, "evaluate", str(folder), "--calibration", str(calibration)])
        report("evaluate")
        stages["report"] = _run(
            [fls3d, "report", str(folder), "--calibration", str(calibration), "--out", str(folder / "rep")]
        )
        report("report")
        print(f"\n{n_clouds} clouds ({round(n_clouds * 2)} pings approx.), --jobs {options.jobs}")
        print("| stage | wall time | per cloud | CPU time (process tree) | CPU per cloud | peak RSS (process tree) |")
        print("|---|---|---|---|---|---|")
        for stage, (seconds, peak, cpu) in stages.items():
            print(
                f"| {stage} | {seconds:.1f} s | {1e3 * seconds / n_clouds:.1f} ms | {cpu:.1f} s | "
                f"{1e3 * cpu / n_clouds:.1f} ms | {peak / 2**20:.0f} MiB |"
            )
        sys.stdout.flush()
        summary.append((n_clouds, stages))
        if not options.keep:
            shutil.rmtree(folder)
    tables = (
        ("time per cloud (ms) by size; flat rows mean time linear in the recording's length", 0, 1e3, True),
        ("CPU time per cloud (ms) by size", 2, 1e3, True),
        ("peak RSS (MiB) by size", 1, 2.0**-20, False),
    )
    names = list(summary[0][1])
    for title, field, unit, per_cloud in tables:
        print(f"\n{title}")
        print("| stage | " + " | ".join(str(n) for n, _ in summary) + " |")
        print("|---|" + "---|" * len(summary))
        for stage in names:
            cells = [
                f"{unit * stages[stage][field] / (n if per_cloud else 1):.{1 if per_cloud else 0}f}"
                if stage in stages
                else "-"
                for n, stages in summary
            ]
            print(f"| {stage} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
