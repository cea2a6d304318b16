"""The whole segmentation experiment (issue 12, paper Table III): train, evaluate on held-out recordings, sweep.

Runs the CLI exactly as a user would and times every stage:

1. ``fls3d segment train`` (default ``--source simulated``: realistic-world recordings on training-only seeds from
   1 000 000 and random layouts; ``--source synthetic`` for the paper's IV.A clouds, ``both`` for both);
2. ``fls3d simulate`` of held-out recordings in the realistic world (seeds ``--eval-seeds``, default 701 and 702,
   never used in development: the paper's ``blocks`` scene and the ``mixed`` scene with its other block
   positions and other objects), then ``fls3d segment evaluate`` on each under the simulator's true calibration;
3. ``fls3d segment sweep`` over turbidity (seed ``--sweep-seed``, default 1300).

Usage::

    .venv/bin/python benchmarks/segment_experiment.py --out /tmp/segment_experiment [--tnets] [--recordings 40]

Writes ``OUT/timings.json`` and leaves every command's output under OUT (model/, eval_*/, sweep/).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

from fls3d.cli.app import main


def _cpu_s() -> float:
    times = os.times()
    return times.user + times.system


def _run(argv: list[str], timings: dict[str, float], name: str) -> None:
    # Wall time, and this process's CPU time (user + system): on a shared machine the wall time depends on the
    # others' load, while the CPU time over the 2 cores bounds what an idle machine needs.
    started, cpu = time.perf_counter(), _cpu_s()
    code = main(argv)
    timings[name] = round(time.perf_counter() - started, 1)
    timings[f"{name}_cpu"] = round(_cpu_s() - cpu, 1)
    print(f"[{name}] {' '.join(argv)} -> exit {code} in {timings[name]} s ({timings[name + '_cpu']} s CPU)", flush=True)
    if code != 0:
        raise SystemExit(f"{name} failed with exit code {code}")


def run(arguments: argparse.Namespace) -> None:
    out: Path = arguments.out
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    model = out / "model"
    if arguments.model is None:
        train = ["segment", "train", "--out", str(model), "--source", arguments.source]
        train += ["--clouds", str(arguments.clouds), "--recordings", str(arguments.recordings)]
        train += ["--epochs", str(arguments.epochs), "--width", str(arguments.width), "--seed", "0"]
        if arguments.tnets:
            train.append("--tnets")
        _run(train, timings, "train")
    else:
        model = arguments.model
    for scene, seed in (("blocks", arguments.eval_seeds[0]), ("mixed", arguments.eval_seeds[1])):
        dataset = out / f"sim_{scene}"
        if dataset.exists():
            shutil.rmtree(dataset)
        simulate = ["simulate", str(dataset), "--frames", str(arguments.frames), "--seed", str(seed)]
        _run([*simulate, "--world", "realistic", "--scene", scene], timings, f"simulate_{scene}")
        evaluate = ["segment", "evaluate", str(dataset), "--model", str(model)]
        evaluate += ["--calibration", str(dataset / "truth" / "calibration.toml"), "--out", str(out / f"eval_{scene}")]
        _run(evaluate, timings, f"evaluate_{scene}")
    if not arguments.skip_sweep:
        sweep = ["segment", "sweep", "--model", str(model), "--out", str(out / "sweep"), "--levels", arguments.levels]
        _run([*sweep, "--frames", str(arguments.sweep_frames), "--seed", str(arguments.sweep_seed)], timings, "sweep")
    timings["total"] = round(time.perf_counter() - started, 1)
    timings["total_cpu"] = round(sum(v for k, v in timings.items() if k.endswith("_cpu")), 1)
    (out / "timings.json").write_text(json.dumps(timings, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(timings, indent=2))


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--model", type=Path, default=None, help="evaluate this model instead of training one")
    parser.add_argument("--source", default="simulated", choices=("synthetic", "simulated", "both"))
    parser.add_argument("--clouds", type=int, default=300, help="synthetic (paper IV.A) training clouds")
    parser.add_argument("--recordings", type=int, default=40, help="simulated training recordings")
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--width", type=float, default=1.0)
    parser.add_argument("--tnets", action="store_true")
    parser.add_argument("--frames", type=int, default=20, help="clouds per held-out recording")
    parser.add_argument(
        "--eval-seeds", type=int, nargs=2, default=(701, 702), help="simulator seeds of the blocks and mixed recordings"
    )
    parser.add_argument("--sweep-seed", type=int, default=1300)
    parser.add_argument("--levels", default="0,0.5,1,2,3")
    parser.add_argument("--sweep-frames", type=int, default=10)
    parser.add_argument("--skip-sweep", action="store_true")
    return parser.parse_args()


if __name__ == "__main__":
    run(parse())
