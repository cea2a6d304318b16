"""CPU time of the pieces of one realistic 600 px per-frame job (the profile table of issue 8, item 6).

    .venv/bin/python benchmarks/bench_frame_pieces.py
    PYTHONPATH=/tmp/base/src .venv/bin/python benchmarks/bench_frame_pieces.py &   # an older tree, side by side

Best of 5 rounds of ``time.process_time`` over N calls of each piece, on the first frame of a realistic simulated
recording (seed 0), start 1 cm / 0.3 deg / 0.5 % off the truth. Rows the older tree lacks are left out.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import time
from collections.abc import Callable

import numpy as np

from fls3d.calib import CalibrationSettings, LossWeights, build_frame_context
from fls3d.calib.losses import project_inside, weighted_loss
from fls3d.calib.terms import mi
from fls3d.features import detect_targets, rasterize_points
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


def _cpu_ms(function: Callable[[], object], calls: int) -> float:
    best = []
    for _ in range(5):
        began = time.process_time()
        for _ in range(calls):
            function()
        best.append((time.process_time() - began) / calls)
    return 1e3 * min(best)


def main() -> None:
    data = simulate(SimConfig(frames=1, seed=0, fan=FanGeometry(height=600)))
    assert data.truth is not None
    settings = CalibrationSettings()
    weights = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)
    theta = data.truth.calibration.as_array() + np.array([0.01, 0.005, 0.005, -0.005])
    frame = next(iter(data.frames()))
    image, points = frame.ping.image, frame.cloud.points
    context = build_frame_context(image, points, data.fan, settings, index=frame.index)
    # the whole context's row times a fresh build (a tree that reuses contexts would hand the same one back)
    fresh = {"reuse": False, "keep": False} if "reuse" in inspect.signature(build_frame_context).parameters else {}
    u, v = project_inside(context, theta)
    raster = rasterize_points(u, v, context.crop, subpixel=True)
    grid = mi.mi_grid(context)
    blurred = context.extractor.blur(raster)
    rows: list[tuple[str, Callable[[], object], int]] = [
        ("target detector", lambda: detect_targets(image, data.fan), 5),
        (
            "whole context",
            lambda: build_frame_context(image, points, data.fan, settings, index=frame.index, **fresh),
            5,
        ),
        ("one objective evaluation (MI only, `weighted_loss`)", lambda: weighted_loss(context, theta, weights), 100),
        ("- projection and fan test", lambda: project_inside(context, theta), 100),
        ("- sub-pixel splat", lambda: rasterize_points(u, v, context.crop, subpixel=True), 100),
        ("- GaussianBlur of the crop", lambda: context.extractor.blur(raster), 100),
        ("- sparse joint table from the blurred crop", lambda: mi.sparse_joint_counts(grid, blurred), 100),
    ]
    if importlib.util.find_spec("fls3d.calib.boxed_mi") is not None:  # session 8's form; older trees lack it
        boxed = importlib.import_module("fls3d.calib.boxed_mi").boxed_objective(context, weights)
        rows.insert(
            3,
            ("one objective evaluation on the points' box (`boxed_mi`, what Powell calls)", lambda: boxed(theta), 100),
        )
    if hasattr(context.extractor, "blur_sampled"):
        rows.append(("- the grid's blur (blur_sampled)", lambda: context.extractor.blur_sampled(raster, 2), 100))
    print(f"crop {context.crop.height} x {context.crop.width} px, {context.x.size} points")
    for name, function, calls in rows:
        print(f"| {name} | {_cpu_ms(function, calls):.3f} ms |")
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
