"""CPU time of the per-frame job (frame context + per-frame Powell), for side-by-side runs of two trees (issue 8).

    .venv/bin/python benchmarks/bench_frame_job.py --height 600 --frames 10 --rounds 3
    .venv/bin/python benchmarks/bench_frame_job.py --height 600 --frames 10 --rounds 3 --visibility all &
    PYTHONPATH=/tmp/base/src .venv/bin/python benchmarks/bench_frame_job.py --height 600 --frames 10 --rounds 3 &

CPU time (``time.process_time``) of ``build_frame_context`` and ``optimize_frame`` with the default MI-only weights
from a start 1 cm / 0.3 deg / 0.5 % off the truth, every frame of a realistic simulated recording, ``--rounds``
times; medians. Started at the same moment for two trees (an exported older commit with ``PYTHONPATH``), both see
the same load, which is what makes the comparison hold on a shared machine; the absolute figures are inflated by
the load.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import os
import time

import numpy as np

from fls3d.calib import CalibrationSettings, FrameSkippedError, LossWeights, build_frame_context, optimize_frame
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--height", type=int, default=600, help="fan height in pixels (the width follows)")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument(
        "--cv-threads", type=int, default=0, help="OpenCV threads (1: as a --jobs worker runs; 0: OpenCV's default)"
    )
    parser.add_argument("--search", default="powell", help="the per-frame search (OptimizerSettings.search)")
    parser.add_argument("--visibility", default="off", help="LossSettings.visibility (off, floor, all)")
    parser.add_argument("--quadratic-step", type=float, default=0.0, help="OptimizerSettings.quadratic_step_px")
    parser.add_argument("--range-step", type=int, default=1, help="the detector's TargetSettings.range_step")
    parser.add_argument("--background-step", type=int, default=1, help="TargetSettings.background_step")
    options = parser.parse_args()
    if options.cv_threads > 0:
        import cv2

        cv2.setNumThreads(options.cv_threads)
    data = simulate(SimConfig(frames=options.frames, seed=0, fan=FanGeometry(height=options.height)))
    assert data.truth is not None
    settings = CalibrationSettings()
    if options.search != "powell":  # only then: an older tree without the option still runs this script
        settings = dataclasses.replace(
            settings, optimizer=dataclasses.replace(settings.optimizer, search=options.search)
        )
    if options.visibility != "off":  # only then: an older tree without the option still runs this script
        settings = dataclasses.replace(
            settings, losses=dataclasses.replace(settings.losses, visibility=options.visibility)
        )
    if options.quadratic_step > 0:
        settings = dataclasses.replace(
            settings,
            optimizer=dataclasses.replace(settings.optimizer, quadratic_step_px=options.quadratic_step),
        )
    if options.range_step != 1 or options.background_step != 1:  # only then (older trees lack the fields)
        targets = dataclasses.replace(
            settings.fls.targets, range_step=options.range_step, background_step=options.background_step
        )
        settings = dataclasses.replace(settings, fls=dataclasses.replace(settings.fls, targets=targets))
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)
    start = data.truth.calibration.as_array() + np.array([0.01, 0.005, 0.005, -0.005])
    # every build a fresh one: the rounds repeat the frames, which a tree that reuses contexts would hand back
    fresh = {"reuse": False, "keep": False} if "reuse" in inspect.signature(build_frame_context).parameters else {}
    context_s, powell_s, evaluations, errors_px, losses, wall_s = [], [], [], [], [], []
    for _ in range(options.rounds):
        for frame in data.frames():
            began = time.process_time()
            began_wall = time.perf_counter()
            try:
                context = build_frame_context(
                    frame.ping.image, frame.cloud.points, data.fan, settings, index=frame.index, **fresh
                )
            except FrameSkippedError:
                continue
            built = time.process_time()
            estimate = optimize_frame(context, start, weights, settings.optimizer)
            context_s.append(built - began)
            powell_s.append(time.process_time() - built)
            wall_s.append(time.perf_counter() - began_wall)
            evaluations.append(estimate.n_evaluations)
            losses.append(estimate.loss)
            # the estimate's distance from the truth in the frame's own pixel units (the search's scale)
            error = np.linalg.solve(context.search_basis(), estimate.theta - data.truth.calibration.as_array())
            errors_px.append(float(np.sqrt(np.mean(error**2))))
    job = np.array(context_s) + np.array(powell_s)
    print(
        f"fan {data.fan.height} x {data.fan.w} px, {len(job)} jobs ({options.frames} frames x {options.rounds}): "
        f"per-frame job {1e3 * np.median(job):.1f} ms CPU median, {1e3 * np.median(wall_s):.1f} ms wall "
        f"(context {1e3 * np.median(context_s):.1f} ms, "
        f"{getattr(settings.optimizer, 'search', 'powell')} {1e3 * np.median(powell_s):.1f} ms with "
        f"{np.median(evaluations):.0f} evaluations); "
        f"estimates {np.median(errors_px):.2f} px RMS from the truth (median), mean loss {np.mean(losses):.4f}; "
        f"load {os.getloadavg()[0]:.1f}; OpenCV threads {options.cv_threads or 'default'}"
    )


if __name__ == "__main__":
    main()
