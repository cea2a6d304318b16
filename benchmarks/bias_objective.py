"""Where each loss has its optimum on 1-D profiles through the truth, and which physics moves it.

For the realistic world (every scene) and variants with the pulse's ringing tail or the FLS/3D-sonar parallax
(``fls_lift_m``) switched off, and the clean world (``--variants clean``), the losses are profiled through the
true theta along each parameter over the same frames; the table gives each loss's best offset from the truth
(0 = unbiased at this step size). This is the check of issue 10, item 4 ("the truth sits at the loss optimum").

    .venv/bin/python benchmarks/bias_objective.py --frames 10 --scenes blocks,wall,mixed
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from fls3d.calib import CalibrationSettings, FrameSkippedError, build_frame_context, loss_profile
from fls3d.calib.registry import LOSSES, loss_names
from fls3d.calib.terms import mi_tail
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate

STEPS = {"dy": 0.005, "psi": math.radians(0.1), "s_r": 0.0025, "s_alpha": 0.0025}
FACTORS = {"dy": 100.0, "psi": 180.0 / math.pi, "s_r": 100.0, "s_alpha": 100.0}
UNITS = {"dy": "cm", "psi": "deg", "s_r": "%", "s_alpha": "%"}


def variant(scene: str, name: str, frames: int, seed: int) -> SimConfig:
    world = "clean" if name == "clean" else "realistic"
    config = SimConfig(frames=frames, seed=seed, world=world, scene=SceneConfig(kind=scene))
    if name == "no tail":
        config = dataclasses.replace(config, sea_fls=dataclasses.replace(config.sea_fls, ringing_tail=0.0))
    elif name == "no parallax":
        config = dataclasses.replace(config, sea_fls=dataclasses.replace(config.sea_fls, fls_lift_m=0.0))
    return config


# The experimental tail-aware loss is registered for this process only (not a default loss).
LOSSES[mi_tail.SPEC.name] = mi_tail.SPEC
LOSS_NAMES = loss_names()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", default="blocks,wall,mixed")
    parser.add_argument("--variants", default="realistic,no tail,no parallax")
    args = parser.parse_args()
    settings = CalibrationSettings()
    weights = LossWeights.equal(LOSS_NAMES)
    print("best offset of each loss from the truth along 1-D profiles (17 steps of 0.5 cm, 0.1 deg, 0.25 %)")
    print("| scene | world | parameter | " + " | ".join(LOSS_NAMES) + " |")
    print("|---|---|---|" + "---|" * len(LOSS_NAMES))
    for scene in args.scenes.split(","):
        for name in args.variants.split(","):
            data = simulate(variant(scene, name, args.frames, args.seed))
            assert data.truth is not None
            truth = data.truth.calibration.as_array()
            contexts = []
            for frame in data.frames():
                try:
                    contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
                except FrameSkippedError:
                    continue
            for parameter, step in STEPS.items():
                offsets = step * np.arange(-8, 9)
                curve = loss_profile(contexts, truth, weights, parameter=parameter, offsets=offsets)
                best = [
                    offsets[int(np.argmin(curve.losses[:, m]))] * FACTORS[parameter] for m in range(len(LOSS_NAMES))
                ]
                cells = " | ".join(f"{value:+.2f} {UNITS[parameter]}" for value in best)
                print(f"| {scene} | {name} ({len(contexts)} frames) | {parameter} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
