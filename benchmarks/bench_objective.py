"""CPU cost of one evaluation of the objective Powell minimises, and of a frame context (issue 8, item 6).

    .venv/bin/python benchmarks/bench_objective.py --height 600
    .venv/bin/python benchmarks/bench_objective.py --height 800

CPU time (``time.process_time``), not wall time, so that a loaded, shared machine still gives comparable
figures: each frame's evaluation is timed in 15 blocks of 20 calls of ``weighted_loss`` (default MI-only
weights, at the true theta) and the best block is kept; the median over the frames is printed. Run an older
commit's copy with ``PYTHONPATH=/path/to/old/src`` at the same time to compare.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fls3d.calib import CalibrationSettings, LossWeights, build_frame_context
from fls3d.calib.losses import weighted_loss
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--height", type=int, default=600, help="fan height in pixels (the width follows)")
    parser.add_argument("--frames", type=int, default=4)
    options = parser.parse_args()
    data = simulate(SimConfig(frames=options.frames, seed=0, fan=FanGeometry(height=options.height)))
    assert data.truth is not None
    settings = CalibrationSettings()
    weights = LossWeights(
        names=("mi",), weights=np.array([1.0]), scales=np.array([0.05]), rho=np.array([1.0]), n_samples=1
    )
    theta = data.truth.calibration.as_array()
    best, contexts = [], []
    for frame in data.frames():
        began = time.process_time()
        context = build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings)
        contexts.append(time.process_time() - began)
        weighted_loss(context, theta, weights)
        blocks = []
        for _ in range(15):
            began = time.process_time()
            for _ in range(20):
                weighted_loss(context, theta, weights)
            blocks.append((time.process_time() - began) / 20)
        best.append(min(blocks))
    print(
        f"fan {data.fan.height} x {data.fan.w} px: objective evaluation {1e3 * np.median(best):.3f} ms CPU "
        f"(best of 15 x 20, median over {len(best)} frames); frame context {1e3 * np.median(contexts):.1f} ms CPU"
    )


if __name__ == "__main__":
    main()
