"""Speed of the calibration on simulated data (run by hand on an otherwise idle machine).

    .venv/bin/python benchmarks/bench_calibrate.py                 # 60 frames + a 336-frame run with --jobs 2
    .venv/bin/python benchmarks/bench_calibrate.py --big-frames 0  # skip the 336-frame run
    .venv/bin/python benchmarks/bench_calibrate.py --height 800 --big-frames 0   # the 800 x 1452 px fan
    .venv/bin/python benchmarks/bench_calibrate.py --profile 20    # where the per-frame job's time goes

Reports: the cost of building a frame context, of one loss evaluation (all four losses from one projection),
the per-frame optimisation with one job (median wall time and evaluations per frame), the dataset-level stages,
and the end-to-end wall time of ``calibrate_dataset`` on the 336-frame dataset with two jobs.
"""

from __future__ import annotations

import argparse
import cProfile
import inspect
import json
import os
import pstats
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from fls3d.calib import (
    CalibrationSettings,
    FrameSkippedError,
    LossWeights,
    build_frame_context,
    calibrate_dataset,
    coarse_search,
    estimate_weights,
    evaluate,
    frame_objective,
    optimize_frame,
)
from fls3d.data import Frame
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


def _median_ms(function: object, repeats: int) -> float:
    assert callable(function)
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--big-frames", type=int, default=336)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--height", type=int, default=600, help="fan height in pixels (the width follows)")
    parser.add_argument("--profile", type=int, default=0, help="profile this many per-frame jobs (cProfile)")
    parser.add_argument(
        "--profile-big", type=int, default=0, help="cProfile the big run's main process: print this many functions"
    )
    parser.add_argument("--save", type=Path, default=None, help="write the big run's result (to_dict) as JSON here")
    options = parser.parse_args()

    fan = FanGeometry(height=options.height)
    data = simulate(SimConfig(frames=options.frames, seed=0, fan=fan))
    settings = CalibrationSettings()
    frames = data.frames()
    # the per-frame rows time fresh builds (the pipeline's per-frame stage builds every frame once)
    fresh = {"reuse": False, "keep": False} if "reuse" in inspect.signature(build_frame_context).parameters else {}
    contexts = []
    build_ms, build_cpu_ms = [], []
    for frame in frames:
        began, began_cpu = time.perf_counter(), time.process_time()
        try:
            contexts.append(
                build_frame_context(
                    frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index, **fresh
                )
            )
        except FrameSkippedError:
            continue
        build_ms.append(1e3 * (time.perf_counter() - began))
        build_cpu_ms.append(1e3 * (time.process_time() - began_cpu))
    theta = np.array([0.0, 0.0, 1.0, 1.0])
    coarse_frames = [frames[context.index] for context in contexts[:: max(1, len(contexts) // 6)][:6]]
    began = time.perf_counter()
    coarse_option = {"coarse": True} if "coarse" in inspect.signature(build_frame_context).parameters else {}
    coarse_contexts = [
        build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, **coarse_option)
        for frame in coarse_frames
    ]
    coarse = coarse_search(coarse_contexts, theta, settings.coarse, settings.optimizer)
    coarse_s = time.perf_counter() - began
    began = time.perf_counter()
    weights = estimate_weights(contexts[:4], coarse.theta, settings.weights)
    weights_s = time.perf_counter() - began
    evaluation_ms = np.median([_median_ms(lambda c=c: evaluate(c, coarse.theta), 20) for c in contexts[:10]])
    objective_ms = np.median(
        [_median_ms(lambda c=c: frame_objective(c, coarse.theta, weights), 20) for c in contexts[:10]]
    )
    frame_ms, frame_cpu_ms, evaluations = [], [], []
    for context in contexts:
        began, began_cpu = time.perf_counter(), time.process_time()
        estimate = optimize_frame(context, coarse.theta, weights, settings.optimizer)
        frame_ms.append(1e3 * (time.perf_counter() - began))
        frame_cpu_ms.append(1e3 * (time.process_time() - began_cpu))
        evaluations.append(estimate.n_evaluations)
    crop = contexts[0].crop
    print(f"fan {data.fan.height} x {data.fan.w} px, {len(contexts)} frames with targets")
    print(f"crop of the first frame {crop.height} x {crop.width} px")
    print("| step | cost |")
    print("|---|---|")
    print(f"| frame context (mask, contours, distance maps, selection) | {np.median(build_ms):.1f} ms median |")
    print(f"| one evaluation of all four losses (projection, contours, 4 losses) | {evaluation_ms:.2f} ms median |")
    print(f"| one evaluation of the objective Powell minimises (default weights) | {objective_ms:.2f} ms median |")
    print(
        f"| per-frame Powell, 1 job | {np.median(frame_ms):.1f} ms median, {np.percentile(frame_ms, 90):.1f} ms p90 |"
    )
    job_ms = np.array(build_ms[: len(frame_ms)]) + np.array(frame_ms)
    print(f"| whole per-frame job (context + Powell), 1 job | {np.median(job_ms):.1f} ms median |")
    job_cpu_ms = np.array(build_cpu_ms[: len(frame_cpu_ms)]) + np.array(frame_cpu_ms)
    print(
        f"| the same in CPU time (process_time: context {np.median(build_cpu_ms):.1f} ms, Powell "
        f"{np.median(frame_cpu_ms):.1f} ms) | {np.median(job_cpu_ms):.1f} ms median |"
    )
    print(f"| loss evaluations per frame | {np.median(evaluations):.0f} median, {max(evaluations)} max |")
    print(f"| coarse stage (6 frames, once per dataset) | {coarse_s:.2f} s |")
    print(f"| weights (4 frames x 32 perturbations, once per dataset) | {weights_s:.2f} s |")
    if options.profile > 0:
        _profile(frames[: options.profile], data.fan, settings, coarse.theta, weights)
    if options.big_frames > 0:
        big = simulate(SimConfig(frames=options.big_frames, seed=1))
        stages: dict[str, float] = {}
        finished: dict[str, float] = {}
        # CPU seconds (this process; this process and its workers) at each stage's first and last progress call
        cpu_at_start: dict[str, tuple[float, float]] = {}
        cpu_at_end: dict[str, tuple[float, float]] = {}
        began = time.perf_counter()

        def cpu_now() -> tuple[float, float]:
            return time.process_time(), sum(_tree_cpu_s().values())

        def on_progress(stage: str, done: int, total: int) -> None:
            if done == 0 and stage not in stages:
                stages[stage] = time.perf_counter()
                cpu_at_start[stage] = cpu_now()
            if done >= total:
                finished[stage] = time.perf_counter()
                cpu_at_end[stage] = cpu_now()

        cpu_began = _tree_cpu_s()
        main_began = time.process_time()
        profiler = cProfile.Profile() if options.profile_big > 0 else None
        if profiler is not None:
            profiler.enable()
        result = calibrate_dataset(big, n_jobs=options.jobs, on_progress=on_progress)
        if profiler is not None:
            profiler.disable()
        total = time.perf_counter() - began
        cpu = _tree_cpu_s(cpu_began)
        main_cpu = time.process_time() - main_began
        if options.save is not None:
            record = result.to_dict()
            record["frames"] = [
                {**frame.result.to_dict(), "accepted": frame.accepted, "reason": frame.reason}
                for frame in result.frames
            ]
            options.save.write_text(json.dumps(without_seconds(record), indent=1, sort_keys=True))
        print(
            f"| calibrate_dataset, {options.big_frames} frames, --jobs {options.jobs} | {total:.1f} s wall, "
            f"{cpu:.1f} s CPU of the process and its workers ({result.frames_used}/{result.frames_total} frames "
            f"used, load {os.getloadavg()[0]:.1f}) |"
        )
        ends = [*list(stages.values())[1:], began + total]
        print(
            "\nstages of that run (wall time from the first progress call of each stage to the next stage's, and to "
            "its own last call: stages that run side by side, the setup checks beside the joint refinement with more "
            "than one job, overlap)"
        )
        print(f"(CPU of the main process alone: {main_cpu:.1f} s; the workers' CPU counts only while they live)")
        print(
            "| stage | wall s to the next stage | wall s to its own end | CPU s to the next stage (main process; "
            "with workers) |"
        )
        print("|---|---|---|---|")
        first = next(iter(stages.values()), began)
        print(f"| before the first stage (pairing) | {first - began:.2f} | | |")
        names = list(stages)
        final_cpu = (main_began + main_cpu, sum(_tree_cpu_s().values()))
        for position, ((stage, start), end) in enumerate(zip(stages.items(), ends, strict=True)):
            own = finished.get(stage)
            here = cpu_at_start[stage]
            after = cpu_at_start[names[position + 1]] if position + 1 < len(names) else final_cpu
            print(
                f"| {stage} | {end - start:.2f} | {'' if own is None else f'{own - start:.2f}'} | "
                f"{after[0] - here[0]:.2f}; {after[1] - here[1]:.2f} |"
            )
        if profiler is not None:
            print(f"\nprofile of the main process (cumulative time, cProfile; {options.profile_big} functions)")
            pstats.Stats(profiler).sort_stats("cumulative").print_stats(options.profile_big)


def without_seconds(record: Any) -> Any:
    """``record`` without its wall-time fields (they differ from run to run), for comparing two runs' results."""
    if isinstance(record, dict):
        return {key: without_seconds(value) for key, value in record.items() if key != "seconds"}
    if isinstance(record, list):
        return [without_seconds(value) for value in record]
    return record


def _tree_cpu_s(since: dict[int, float] | None = None) -> Any:
    """CPU seconds of this process and its (worker) children: a snapshot by pid, or the seconds ``since`` one."""
    me = psutil.Process()
    snapshot: dict[int, float] = {}
    for process in [me, *me.children(recursive=True)]:
        try:
            times = process.cpu_times()
        except psutil.Error:
            continue
        snapshot[process.pid] = times.user + times.system
    if since is None:
        return snapshot
    return sum(value - since.get(pid, 0.0) for pid, value in snapshot.items())


def _profile(
    frames: Sequence[Frame], fan: FanGeometry, settings: CalibrationSettings, theta: np.ndarray, weights: LossWeights
) -> None:
    """Where the time of the per-frame job goes: cProfile's own time of the heaviest functions."""
    fresh = {"reuse": False, "keep": False} if "reuse" in inspect.signature(build_frame_context).parameters else {}
    profiler = cProfile.Profile()
    profiler.enable()
    for frame in frames:
        try:
            context = build_frame_context(frame.ping.image, frame.cloud.points, fan, settings, **fresh)
        except FrameSkippedError:
            continue
        optimize_frame(context, theta, weights, settings.optimizer)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = sum(entry[2] for entry in stats.stats.values())  # type: ignore[attr-defined]
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:14]  # type: ignore[attr-defined]
    print(f"\nprofile of {len(frames)} per-frame jobs (own time, cProfile; {total:.2f} s in all)")
    print("| function | calls per frame | own time | share |")
    print("|---|---|---|---|")
    for (path, line, name), (_, calls, own, _, _) in rows:
        where = f"{Path(path).name}:{line} {name}" if line else name
        print(f"| `{where}` | {calls / len(frames):.0f} | {own:.2f} s | {100 * own / total:.0f} % |")


if __name__ == "__main__":
    main()
