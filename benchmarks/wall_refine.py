"""The wall path's joint refinement, piece by piece: where each step ends and what the joint loss says there.

For each random wall seed (the accuracy benchmark's ``with_random_theta``, realistic world, ``--frames`` frames)
the pipeline runs with the default settings (``calibrate_dataset``, one job, no setup checks: they do not touch
theta); at its joint refinement the inputs (the refinement's frames, the consolidated median, the accepted
frames' estimates, the loss weights) are kept, and then, on exactly those:

* the joint mean loss ``J`` (what the refinement minimises) at the median, at Powell's end, after the valley
  search, at the truth;
* Powell again from where it stopped (the restarts of ``RefineSettings.structure_restarts``), until it gains
  nothing (at most ``--restarts``), and Powell from the truth;
* ``J`` along the line through the truth in the weakest direction of a least-squares 4-D quadratic of ``J``
  (``--samples`` thetas in a box of +-3 cm, +-0.6 deg, +-1.5 %, +-1.5 % around the truth), 0.5 cm of d_y a step,
  and the quadratic's vertex (the ripple-averaged minimum);
* with ``--profiles yes``, each frame's own loss along s_alpha alone through the truth (-3 to +3 %): the vertex of
  its parabola, i.e. whether one frame sees s_alpha and where it puts it.

Offsets from the truth: cm, deg, and % of the true scale (relative, unlike the accuracy benchmark's absolute
points).

    .venv/bin/python benchmarks/wall_refine.py --seeds 114,106 --profiles yes
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from fls3d.calib import CalibrationSettings, calibrate_dataset, pipeline
from fls3d.calib.optimize import frame_objective, refine_jointly
from fls3d.sim import SceneConfig, SimConfig, simulate
from wall_valley import unit_quadratic  # the valley study's fit, reused


def relative(theta: np.ndarray, truth: np.ndarray) -> str:
    x = theta - truth
    cells = (100 * x[0], math.degrees(x[1]), 100 * x[2] / truth[2], 100 * x[3] / truth[3])
    return "[" + ", ".join(f"{c:+.3f}" for c in cells) + "]"


def capture(seed: int, frames: int, settings: CalibrationSettings) -> dict[str, Any]:
    kept: dict[str, Any] = {}
    original_refine, original_valley = pipeline._refine, pipeline._valley_search

    def refine(contexts, consolidated, estimates, weights, settings_):  # type: ignore[no-untyped-def]
        kept.update(contexts=contexts, median=consolidated.theta, estimates=estimates, weights=weights)
        return original_refine(contexts, consolidated, estimates, weights, settings_)

    def valley(mean_loss, theta, estimates, units, bounds):  # type: ignore[no-untyped-def]
        kept.update(powell=theta.copy(), units=units)
        moved = original_valley(mean_loss, theta, estimates, units, bounds)
        kept["valley"] = moved[0]
        return moved

    pipeline._refine, pipeline._valley_search = refine, valley  # type: ignore[assignment]
    try:
        config = SimConfig(frames=frames, seed=seed, world="realistic", scene=SceneConfig(kind="wall"))
        data = simulate(config.with_random_theta())
        assert data.truth is not None
        result = calibrate_dataset(data, settings=settings, n_jobs=1, checks=False)
    finally:
        pipeline._refine, pipeline._valley_search = original_refine, original_valley
    kept.update(truth=data.truth.calibration.as_array(), final=result.calibration.as_array())
    return kept


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="114", help="random wall seeds, comma-separated")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--restarts", type=int, default=4)
    parser.add_argument("--samples", type=int, default=80)
    parser.add_argument("--profiles", choices=("yes", "no"), default="no")
    args = parser.parse_args()
    settings = CalibrationSettings()
    for seed in (int(text) for text in args.seeds.split(",")):
        began = time.perf_counter()
        kept = capture(seed, args.frames, settings)
        contexts, weights, truth = kept["contexts"], kept["weights"], kept["truth"]

        def joint(theta: np.ndarray) -> float:
            return float(np.mean([frame_objective(context, theta, weights) for context in contexts]))  # noqa: B023

        print(
            f"\nwall seed {seed}: {len(contexts)} refinement frames, weights "
            f"{dict(zip(weights.names, weights.weights.tolist(), strict=True))}"
        )
        for name in ("median", "powell", "valley", "final"):
            print(f"  {name:>7}: {relative(kept[name], truth)}  J {joint(kept[name]):.4f}")
        print(f"    truth: J {joint(truth):.4f}")
        refine = settings.refine
        current = refine_jointly(contexts, kept["powell"], weights, refine, settings.optimizer)
        print(
            f"  Powell again from its end: {relative(current.theta, truth)}  J {current.loss:.4f}, "
            f"{current.n_evaluations} evaluations"
        )
        for _ in range(args.restarts - 1):
            again = refine_jointly(contexts, current.theta, weights, refine, settings.optimizer)
            if not again.loss < current.loss:
                break
            current = again
            print(
                f"     and again: {relative(current.theta, truth)}  J {current.loss:.4f}, "
                f"{current.n_evaluations} evaluations"
            )
        from_truth = refine_jointly(contexts, truth, weights, refine, settings.optimizer)
        print(f"  Powell from the truth: {relative(from_truth.theta, truth)}  J {from_truth.loss:.4f}")
        half = np.array([0.03, math.radians(0.6), 0.015 * truth[2], 0.015 * truth[3]])
        unit = np.random.default_rng(7).uniform(-1.0, 1.0, (args.samples, 4))
        values = np.array([joint(truth + half * u) for u in unit])
        gradient, hessian, residual = unit_quadratic(values, unit)
        vertex = truth + half * np.linalg.solve(hessian, -gradient)
        weak = np.linalg.eigh(hessian)[1][:, 0] * half
        weak = weak / weak[0] * 0.01
        print(
            f"  4-D quadratic of J around the truth: vertex {relative(vertex, truth)}, residual rms {residual:.3f} "
            f"(J spans {np.ptp(values):.2f}); weakest direction per cm of d_y {relative(truth + weak, truth)}"
        )
        steps = np.arange(-3.0, 5.01, 0.5)
        line = [joint(truth + step * weak) for step in steps]
        print(
            "  J along it through the truth [cm of d_y: J]: "
            + " ".join(f"{s:+.1f}: {v:.4f}" for s, v in zip(steps, line, strict=True))
        )
        if args.profiles == "yes":
            percent = np.linspace(-3.0, 3.0, 13)
            vertices = []
            for context in contexts:
                profile = []
                for p in percent:
                    theta = truth.copy()
                    theta[3] = truth[3] * (1 + p / 100)
                    profile.append(frame_objective(context, theta, weights))
                a, b, _ = np.polyfit(percent, profile, 2)
                vertices.append(-b / (2 * a) if a > 0 else math.nan)
            print(
                "  each frame's s_alpha alone through the truth, parabola vertex [%]: "
                + " ".join(f"{v:+.2f}" for v in vertices)
                + f"; median {np.nanmedian(vertices):+.2f}"
            )
        print(f"  ({time.perf_counter() - began:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
