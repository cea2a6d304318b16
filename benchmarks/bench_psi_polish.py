"""The cost of the joint refinement's psi polish (``pipeline._psi_polish``, ``RefineSettings.psi_polish_px``).

The realistic world's default theta, seed 0, 16 frames (the joint refinement's frame count) of the blocks and the
wall scene; the polish from the truth over +-1 psi pixel unit, three calls, CPU (``time.process_time``) and wall
time per call. It runs once a calibration, after the joint refinement; the per-frame job does not include it.

    .venv/bin/python benchmarks/bench_psi_polish.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from bias_objective import target_contexts
from fls3d.calib import CalibrationSettings
from fls3d.calib.coarse import theta_bounds
from fls3d.calib.optimize import frame_objective
from fls3d.calib.pipeline import _psi_polish, contexts_units
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
CALLS = 3


def main() -> None:
    settings = CalibrationSettings()
    for scene in ("blocks", "wall"):
        data = simulate(SimConfig(frames=16, seed=0, world="realistic", scene=SceneConfig(kind=scene)))
        assert data.truth is not None
        contexts = target_contexts(data, settings)
        truth = data.truth.calibration.as_array()

        def mean_loss(theta: np.ndarray, contexts: list = contexts) -> float:
            return float(np.mean([frame_objective(context, theta, MI) for context in contexts]))

        mean_loss(truth)  # the per-context caches, as after the joint refinement
        unit = float(contexts_units(contexts)[1])
        cpu, wall = time.process_time(), time.perf_counter()
        for _ in range(CALLS):
            _psi_polish(mean_loss, truth, unit, theta_bounds(settings.optimizer))
        cpu, wall = (time.process_time() - cpu) / CALLS, (time.perf_counter() - wall) / CALLS
        print(
            f"{scene} {data.fan.shape}, {len(contexts)} frames: psi polish {1e3 * cpu:.1f} ms CPU, "
            f"{1e3 * wall:.1f} ms wall a call; 1 px of psi = {math.degrees(unit):.3f} deg"
        )


if __name__ == "__main__":
    main()
