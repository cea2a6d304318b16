"""Where each loss has its optimum on 1-D profiles through the truth, and which physics moves it.

For the realistic world (every scene) and variants with the pulse's ringing tail or the FLS/3D-sonar parallax
(``fls_lift_m``) switched off, and the clean world (``--variants clean``), the losses are profiled through the
true theta along each parameter over the same frames; the table gives each loss's best offset from the truth
(0 = unbiased at this step size). This is the check of issue 10, item 4 ("the truth sits at the loss optimum").

More variants: ``co-located`` (d_y = psi = 0, no lift, no tail: both sonars at one place), ``no piling`` (the
realistic scene's unlabelled piling removed), ``no gate`` (the point selection's elevation gate off,
``CloudSelectionSettings.elevation_margin = None``). ``--joint`` adds each variant's joint optimum of ``mi`` over
the frames from the truth (bounded Powell in the search basis, box 12 px units): the 1-D profiles miss the
d_y/psi valley, the joint optimum does not. ``--random-theta`` draws the true theta as the accuracy benchmark's
random cases do (with ``--seed``).

    .venv/bin/python benchmarks/bias_objective.py --frames 10 --scenes blocks,wall,mixed
    .venv/bin/python benchmarks/bias_objective.py --frames 8 --scenes blocks --joint --profiles none \
        --variants "realistic,no gate,no piling,no tail,co-located"
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

import fls3d.sim.scene as sim_scene
from fls3d.calib import CalibrationSettings, FrameSkippedError, build_frame_context, loss_profile
from fls3d.calib.context import FrameContext
from fls3d.calib.optimize import refine_jointly
from fls3d.calib.registry import LOSSES, loss_names
from fls3d.calib.settings import RefineSettings
from fls3d.calib.terms import mi_tail
from fls3d.calib.weights import LossWeights
from fls3d.data import Dataset
from fls3d.geometry import Calibration
from fls3d.sim import SceneConfig, SimConfig, simulate

STEPS = {"dy": 0.005, "psi": math.radians(0.1), "s_r": 0.0025, "s_alpha": 0.0025}
FACTORS = {"dy": 100.0, "psi": 180.0 / math.pi, "s_r": 100.0, "s_alpha": 100.0}
UNITS = {"dy": "cm", "psi": "deg", "s_r": "%", "s_alpha": "%"}


def variant(scene: str, name: str, frames: int, seed: int, *, random_theta: bool = False) -> SimConfig:
    world = "clean" if name == "clean" else "realistic"
    config = SimConfig(frames=frames, seed=seed, world=world, scene=SceneConfig(kind=scene))
    if random_theta:
        config = config.with_random_theta()
    if name == "no tail":
        config = dataclasses.replace(config, sea_fls=dataclasses.replace(config.sea_fls, ringing_tail=0.0))
    elif name == "no parallax":
        config = dataclasses.replace(config, sea_fls=dataclasses.replace(config.sea_fls, fls_lift_m=0.0))
    elif name == "co-located":
        theta = config.theta
        config = dataclasses.replace(
            config,
            theta=Calibration(dy=0.0, psi=0.0, s_r=theta.s_r, s_alpha=theta.s_alpha),
            sea_fls=dataclasses.replace(config.sea_fls, fls_lift_m=0.0, ringing_tail=0.0),
        )
    return config


_REALISTIC_BODIES = sim_scene._realistic_bodies


def _without_clutter(*args: object, **kwargs: object) -> object:
    boxes, cylinders, spheres = _REALISTIC_BODIES(*args, **kwargs)  # type: ignore[arg-type]
    return boxes, [c for c in cylinders if not c.clutter], spheres


def simulate_variant(config: SimConfig, name: str) -> object:
    """Simulate ``config``; the ``no piling`` variant with the realistic scene's clutter bodies removed."""
    if name != "no piling":
        return simulate(config)
    sim_scene._realistic_bodies = _without_clutter  # type: ignore[assignment]
    try:
        return simulate(config)
    finally:
        sim_scene._realistic_bodies = _REALISTIC_BODIES


def target_contexts(data: Dataset, settings: CalibrationSettings) -> list[FrameContext]:
    """The frame contexts of every frame of ``data`` whose FLS shows a target, in order."""
    contexts = []
    for frame in data.frames():
        try:
            contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
        except FrameSkippedError:
            continue
    return contexts


def joint_optimum(contexts: list, truth: np.ndarray, settings: CalibrationSettings) -> np.ndarray:
    """The joint optimum of ``mi`` over ``contexts`` from the truth, as (cm, deg, %, %) offsets."""
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    refine = RefineSettings(n_frames=len(contexts), box_px=12.0, xtol_px=0.05, max_evals=300)
    theta = refine_jointly(contexts, truth, weights, refine, settings.optimizer).theta
    error = theta - truth
    return np.array([100 * error[0], math.degrees(error[1]), 100 * error[2] / truth[2], 100 * error[3] / truth[3]])


# The experimental tail-aware loss is registered for this process only (not a default loss).
LOSSES[mi_tail.SPEC.name] = mi_tail.SPEC
LOSS_NAMES = loss_names()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", default="blocks,wall,mixed")
    parser.add_argument("--variants", default="realistic,no tail,no parallax")
    parser.add_argument("--joint", action="store_true", help="also the joint optimum of mi from the truth")
    parser.add_argument("--profiles", default="all", choices=["all", "none"], help="none: the joint optima only")
    parser.add_argument("--random-theta", action="store_true", help="a random true theta drawn from --seed")
    args = parser.parse_args()
    weights = LossWeights.equal(LOSS_NAMES)
    print("best offset of each loss from the truth along 1-D profiles (17 steps of 0.5 cm, 0.1 deg, 0.25 %)")
    print("| scene | world | parameter | " + " | ".join(LOSS_NAMES) + " |")
    print("|---|---|---|" + "---|" * len(LOSS_NAMES))
    joint_rows = []
    for scene in args.scenes.split(","):
        for name in args.variants.split(","):
            settings = CalibrationSettings()
            if name == "no gate":
                settings = dataclasses.replace(
                    settings, selection=dataclasses.replace(settings.selection, elevation_margin=None)
                )
            config = variant(scene, name, args.frames, args.seed, random_theta=args.random_theta)
            data = simulate_variant(config, name)
            assert data.truth is not None
            truth = data.truth.calibration.as_array()
            contexts = target_contexts(data, settings)
            if args.joint:
                offset = joint_optimum(contexts, truth, settings)
                cells = " | ".join(f"{value:+.2f}" for value in offset)
                joint_rows.append(f"| {scene} | {name} ({len(contexts)} frames) | {cells} |")
            if args.profiles == "none":
                continue
            for parameter, step in STEPS.items():
                offsets = step * np.arange(-8, 9)
                curve = loss_profile(contexts, truth, weights, parameter=parameter, offsets=offsets)
                best = [
                    offsets[int(np.argmin(curve.losses[:, m]))] * FACTORS[parameter] for m in range(len(LOSS_NAMES))
                ]
                cells = " | ".join(f"{value:+.2f} {UNITS[parameter]}" for value in best)
                print(f"| {scene} | {name} ({len(contexts)} frames) | {parameter} | {cells} |", flush=True)
    if joint_rows:
        print(f"\njoint optimum of mi from the truth (seed {args.seed}{', random theta' if args.random_theta else ''})")
        print("| scene | variant | d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] |")
        print("|---|---|---|---|---|---|")
        print("\n".join(joint_rows), flush=True)


if __name__ == "__main__":
    main()
