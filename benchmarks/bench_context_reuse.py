"""What the reuse of frame contexts and detector masks saves on a whole calibration (issue 8, item 6; session 7).

Runs ``calibrate_dataset(simulate(SimConfig(frames=N, seed=1)), n_jobs=1)`` twice in this process, with the reuse
on and off (:func:`fls3d.calib.context.reuse_contexts`), and prints per run the CPU time, how many contexts were
built and how many times the target detector ran, and whether the two results are the same JSON
(less their wall-clock ``seconds``).

    .venv/bin/python benchmarks/bench_context_reuse.py --frames 60
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from fls3d.calib import calibrate_dataset
from fls3d.calib import context as context_module
from fls3d.sim import SimConfig, simulate


def _counted(name: str, counts: dict[str, int]) -> Any:
    original = getattr(context_module, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        counts[name] += 1
        return original(*args, **kwargs)

    return original, wrapper


def _without_timings(value: Any) -> Any:
    """The result's document less its wall-clock figures (``seconds``), which differ from run to run."""
    if isinstance(value, dict):
        return {key: _without_timings(item) for key, item in value.items() if key != "seconds"}
    if isinstance(value, list):
        return [_without_timings(item) for item in value]
    return value


def run(frames: int, *, reuse: bool) -> tuple[str, dict[str, float]]:
    data = simulate(SimConfig(frames=frames, seed=1))
    counts = {"_build": 0, "detect_targets": 0}
    originals = {}
    for name in counts:
        originals[name], wrapper = _counted(name, counts)
        setattr(context_module, name, wrapper)
    context_module.reuse_contexts(reuse)
    context_module.clear_context_cache()
    try:
        began = time.process_time()
        result = calibrate_dataset(data, n_jobs=1)
        cpu = time.process_time() - began
    finally:
        for name, original in originals.items():
            setattr(context_module, name, original)
        context_module.reuse_contexts(True)
    document = json.dumps(_without_timings(result.to_dict()), sort_keys=True, default=str)
    return document, {"cpu_s": cpu, "contexts": counts["_build"], "detector": counts["detect_targets"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=60)
    options = parser.parse_args()
    off, off_figures = run(options.frames, reuse=False)
    on, on_figures = run(options.frames, reuse=True)
    print(f"{options.frames} frames, one job, seed 1")
    print("| reuse | CPU s | contexts built | detector runs |\n|---|---|---|---|")
    for label, figures in (("off", off_figures), ("on", on_figures)):
        print(f"| {label} | {figures['cpu_s']:.1f} | {figures['contexts']:.0f} | {figures['detector']:.0f} |")
    print(f"results identical JSON (less the seconds): {off == on}")


if __name__ == "__main__":
    main()
