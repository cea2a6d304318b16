"""Write a calibration's whole result as JSON, to hold two code versions or two orchestrations equal (by hand).

    .venv/bin/python benchmarks/bench_result_json.py --scene wall --frames 20 --jobs 2 --out /tmp/wall_2.json
    PYTHONPATH=/tmp/main/src .venv/bin/python benchmarks/bench_result_json.py --scene wall --jobs 1 --out /tmp/m.json
    cmp /tmp/wall_2.json /tmp/m.json
    .venv/bin/python benchmarks/bench_result_json.py --scene blocks --frames 10 --height 800 --out /tmp/b800.json

The case is ``benchmarks/accuracy_calibrate.py``'s default case (``--world realistic --only default``: seed 0,
identity start, turbidity 1). The file holds ``CalibrationResult.to_dict()`` (the content of ``calibration.json``)
and every frame's record, without the wall times; the errors from the truth are printed (cm, deg, %, %) beside
the wall and CPU seconds (this process and its workers).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import psutil

from bench_calibrate import without_seconds  # the same comparison as bench_calibrate --save
from fls3d.calib import calibrate_dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SceneConfig, SimConfig, simulate

_FACTORS = np.array([100.0, 180.0 / math.pi, 100.0, 100.0])


def _tree_cpu_s() -> float:
    me = psutil.Process()
    total = 0.0
    for process in [me, *me.children(recursive=True)]:
        try:
            times = process.cpu_times()
        except psutil.Error:
            continue
        total += times.user + times.system
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", choices=("clean", "realistic"), default="realistic")
    parser.add_argument("--scene", choices=("blocks", "mixed", "wall"), default="blocks")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--height", type=int, default=0, help="fan height in pixels (0: the simulator's default fan)")
    options = parser.parse_args()
    fan = {"fan": FanGeometry(height=options.height)} if options.height > 0 else {}
    data = simulate(
        SimConfig(
            world=options.world,
            scene=SceneConfig(kind=options.scene),
            frames=options.frames,
            seed=options.seed,
            **fan,
        )
    )
    began, cpu = time.perf_counter(), _tree_cpu_s()
    result = calibrate_dataset(data, n_jobs=options.jobs)
    wall, cpu = time.perf_counter() - began, _tree_cpu_s() - cpu
    record = result.to_dict()
    record["frames"] = [
        {**frame.result.to_dict(), "accepted": frame.accepted, "reason": frame.reason} for frame in result.frames
    ]
    options.out.write_text(json.dumps(without_seconds(record), indent=1, sort_keys=True))
    assert data.truth is not None
    error = (result.calibration.as_array() - data.truth.calibration.as_array()) * _FACTORS
    print(
        f"{options.world} {options.scene}, {options.frames} frames, --jobs {options.jobs}: errors "
        f"{error[0]:+.3f} cm, {error[1]:+.3f} deg, {error[2]:+.3f} %, {error[3]:+.3f} %; "
        f"{result.frames_used}/{result.frames_total} frames; {wall:.1f} s wall, {cpu:.1f} s CPU"
    )


if __name__ == "__main__":
    main()
