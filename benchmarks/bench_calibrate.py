"""Speed of the calibration on simulated data (run by hand on an otherwise idle machine).

    .venv/bin/python benchmarks/bench_calibrate.py                 # 60 frames + a 336-frame run with --jobs 2
    .venv/bin/python benchmarks/bench_calibrate.py --big-frames 0  # skip the 336-frame run

Reports: the cost of building a frame context, of one loss evaluation (all four losses from one projection),
the per-frame optimisation with one job (median wall time and evaluations per frame), the dataset-level stages,
and the end-to-end wall time of ``calibrate_dataset`` on the 336-frame dataset with two jobs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fls3d.calib import (
    CalibrationSettings,
    FrameSkippedError,
    build_frame_context,
    calibrate_dataset,
    coarse_search,
    estimate_weights,
    evaluate,
    frame_objective,
    optimize_frame,
)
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
    options = parser.parse_args()

    data = simulate(SimConfig(frames=options.frames, seed=0))
    settings = CalibrationSettings()
    frames = data.frames()
    contexts = []
    build_ms = []
    for frame in frames:
        began = time.perf_counter()
        try:
            contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
        except FrameSkippedError:
            continue
        build_ms.append(1e3 * (time.perf_counter() - began))
    theta = np.array([0.0, 0.0, 1.0, 1.0])
    began = time.perf_counter()
    coarse = coarse_search(contexts[:: max(1, len(contexts) // 6)][:6], theta, settings.coarse, settings.optimizer)
    coarse_s = time.perf_counter() - began
    began = time.perf_counter()
    weights = estimate_weights(contexts[:4], coarse.theta, settings.weights)
    weights_s = time.perf_counter() - began
    evaluation_ms = np.median([_median_ms(lambda c=c: evaluate(c, coarse.theta), 20) for c in contexts[:10]])
    objective_ms = np.median(
        [_median_ms(lambda c=c: frame_objective(c, coarse.theta, weights), 20) for c in contexts[:10]]
    )
    frame_ms, evaluations = [], []
    for context in contexts:
        began = time.perf_counter()
        estimate = optimize_frame(context, coarse.theta, weights, settings.optimizer)
        frame_ms.append(1e3 * (time.perf_counter() - began))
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
    print(f"| loss evaluations per frame | {np.median(evaluations):.0f} median, {max(evaluations)} max |")
    print(f"| coarse stage (6 frames, once per dataset) | {coarse_s:.2f} s |")
    print(f"| weights (4 frames x 32 perturbations, once per dataset) | {weights_s:.2f} s |")
    if options.big_frames > 0:
        big = simulate(SimConfig(frames=options.big_frames, seed=1))
        began = time.perf_counter()
        result = calibrate_dataset(big, n_jobs=options.jobs)
        total = time.perf_counter() - began
        print(
            f"| calibrate_dataset, {options.big_frames} frames, --jobs {options.jobs} | {total:.1f} s "
            f"({result.frames_used}/{result.frames_total} frames used) |"
        )


if __name__ == "__main__":
    main()
