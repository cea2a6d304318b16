"""Does drawing the cloud as the FLS would hear it move the objective's own optimum toward the truth?

For each case (a scene and a seed, the accuracy benchmark's random true theta, or the default theta with
``--default``) the frames' contexts are built once and the joint optimum of ``mi`` from the truth (bounded Powell in
the search basis, box 12 px units, 300 evaluations: the same as ``bias_objective.py --joint``) is found for each
variant of ``LossSettings.visibility`` (:mod:`fls3d.calib.visibility`). Offsets from the truth in cm, deg, %, %.

    .venv/bin/python benchmarks/bias_visibility.py --cases wall:102,wall:114,blocks:0d --frames 16 \
        --variants "off,k2,k2 nobeam,cull"
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from bias_objective import target_contexts
from fls3d.calib import CalibrationSettings
from fls3d.calib.context import FrameContext
from fls3d.calib.losses import weighted_loss
from fls3d.calib.optimize import refine_jointly
from fls3d.calib.settings import RefineSettings
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate

# name -> LossSettings changes (the beam named where a variant has it: the option is off by default since
# 65aad50, and the session-7 figures of these variants were taken with it on)
VARIANTS: dict[str, dict[str, object]] = {
    "off": {},
    "k2": {"visibility": "all", "visibility_beam": True},
    "k2 nobeam": {"visibility": "all", "visibility_beam": False},
    "k2 noarea": {"visibility": "all", "visibility_beam": True, "visibility_area": False},
    "k1": {"visibility": "all", "visibility_beam": True, "visibility_exponent": 1.0},
    "k4": {"visibility": "all", "visibility_beam": True, "visibility_exponent": 4.0},
    "cull": {"visibility": "all", "visibility_exponent": 0.0, "visibility_beam": False, "visibility_area": False},
    "k2 gain0.3": {"visibility": "all", "visibility_beam": True, "visibility_gain": 0.3},
    "k2 gain3": {"visibility": "all", "visibility_beam": True, "visibility_gain": 3.0},
    "k2 raw": {"visibility": "all", "visibility_beam": True, "visibility_normalise": False},
    "cull raw": {
        "visibility": "all",
        "visibility_exponent": 0.0,
        "visibility_beam": False,
        "visibility_area": False,
        "visibility_normalise": False,
    },
    "cull area": {"visibility": "all", "visibility_exponent": 0.0, "visibility_beam": False},
    "k2 lift": {"visibility": "all", "visibility_beam": True, "visibility_fls_height_m": 0.1},
    "beam lift": {
        "visibility": "all",
        "visibility_beam": True,
        "visibility_exponent": 0.0,
        "visibility_area": False,
        "visibility_fls_height_m": 0.1,
    },
    "beam": {"visibility": "all", "visibility_beam": True, "visibility_exponent": 0.0, "visibility_area": False},
    "k2 nobeam lift": {"visibility": "all", "visibility_beam": False, "visibility_fls_height_m": 0.1},
}


def joint_offset(contexts: list[FrameContext], truth: np.ndarray) -> np.ndarray:
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    refine = RefineSettings(n_frames=len(contexts), box_px=12.0, xtol_px=0.05, max_evals=300)
    theta = refine_jointly(contexts, truth, weights, refine, contexts[0].settings.optimizer).theta
    error = theta - truth
    return np.array([100 * error[0], math.degrees(error[1]), 100 * error[2] / truth[2], 100 * error[3] / truth[3]])


def parabola_vertex(contexts: list[FrameContext], truth: np.ndarray, parameter: int, step: float) -> float:
    """The vertex (offset from the truth, in ``parameter``'s own unit) of the least-squares parabola through the
    frames' mean ``mi`` along one parameter (17 steps of ``step``, the others at the truth): a less noisy measure of
    the objective's tilt than one Powell stop in a flat valley."""
    offsets = step * np.arange(-8, 9)
    values = []
    for offset in offsets:
        theta = truth.copy()
        theta[parameter] += offset
        values.append(np.mean([weighted_loss(context, theta, MI) for context in contexts]))
    a, b, _ = np.polyfit(offsets, np.array(values), 2)
    if a <= 0:
        return float(offsets[int(np.argmin(values))])
    return float(np.clip(-b / (2 * a), offsets[0], offsets[-1]))


MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="wall:102", help="scene:seed[,scene:seed...]; a trailing d: default theta")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--variants", default="off,k2")
    parser.add_argument("--joint", choices=("yes", "no"), default="yes", help="no: the d_y parabola only")
    args = parser.parse_args()
    print(
        "| case | variant | d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] | d_y parabola [cm] | psi parabola [deg] | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for case in args.cases.split(","):
        scene, seed_text = case.split(":")
        default = seed_text.endswith("d")
        seed = int(seed_text.rstrip("d"))
        config = SimConfig(frames=args.frames, seed=seed, world="realistic", scene=SceneConfig(kind=scene))
        if not default:
            config = config.with_random_theta()
        data = simulate(config)
        assert data.truth is not None
        truth = data.truth.calibration.as_array()
        settings = CalibrationSettings()
        contexts = target_contexts(data, settings)
        for name in args.variants.split(","):
            changed = dataclasses.replace(settings, losses=dataclasses.replace(settings.losses, **VARIANTS[name]))
            variant_contexts = [dataclasses.replace(context, settings=changed) for context in contexts]
            start = time.perf_counter()
            offset = joint_offset(variant_contexts, truth) if args.joint == "yes" else np.full(4, np.nan)
            cells = " | ".join(f"{value:+.2f}" for value in offset)
            dy = 100 * parabola_vertex(variant_contexts, truth, 0, 0.005)
            psi = math.degrees(parabola_vertex(variant_contexts, truth, 1, math.radians(0.1)))
            cells += f" | {dy:+.2f} | {psi:+.3f}"
            label = f"{scene} {'default' if default else 'seed'} {seed} ({len(contexts)} frames)"
            print(f"| {label} | {name} | {cells} | {time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
