"""The wall's d_y/psi valley, frame by frame: its direction, how it differs between frames, and what a fusion gives.

For each case (a scene and a seed: the accuracy benchmark's random true theta, or the default theta with a trailing
``d``) the realistic world is rendered and every frame's context built with the default settings. Per frame, a
least-squares 4-D quadratic is fitted to the frame's objective (``mi``, the default) at ``--samples`` thetas drawn
(fixed seed) in a box of +-3 cm, +-0.6 deg, +-1.5 %, +-1.5 % around the truth (the box of ``bias_ablation.py``'s
quadratic). From it:

* the (d_y, psi) block's weak direction, as the lever ``r`` of the valley ``d_y + r psi = const`` (m; the range of
  what constrains the lateral position) and the block's condition number (eigenvalue ratio in pixel units);
* the cloud's median horizontal range in the FLS frame at the truth (where the wall is);
* the frame's own vertex (cm, deg, %, %) where its quadratic is convex.

Then the fusions: the sum of the frames' quadratics (by linearity the quadratic of the mean objective: the vertex
``bias_ablation.py`` reports), its weakest direction and how long the 95 % stretch along it is, and the median of
the frames' vertices. Offsets from the truth in cm, deg, %, %.

    .venv/bin/python benchmarks/wall_valley.py --cases wall:102,wall:114,wall:100,wall:117 --frames 16
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from fls3d.calib import CalibrationSettings, FrameSkippedError, build_frame_context
from fls3d.calib.context import FrameContext
from fls3d.calib.optimize import frame_objective
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
PAIRS = [(i, j) for i in range(4) for j in range(i, 4)]
PIXEL = np.array([0.01, math.radians(0.1), 0.002, 0.005])  # cm, 0.1 deg, 0.2 %, 0.5 %: a pixel's worth


def quadratic(values: np.ndarray, unit: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gradient, Hessian) at the box centre in physical units of the least-squares quadratic through values."""
    design = np.column_stack([np.ones(len(unit)), unit, *[unit[:, i] * unit[:, j] for i, j in PAIRS]])
    coef = np.linalg.lstsq(design, values, rcond=None)[0]
    hessian = np.zeros((4, 4))
    for (i, j), c in zip(PAIRS, coef[5:], strict=True):
        hessian[i, j] += c if i != j else 2 * c
        hessian[j, i] += c if i != j else 0.0
    return coef[1:5] / half, hessian / np.outer(half, half)


def offsets(delta: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.array([100 * delta[0], math.degrees(delta[1]), 100 * delta[2] / truth[2], 100 * delta[3] / truth[3]])


def lever(hessian: np.ndarray) -> tuple[float, float]:
    """The (d_y, psi) block's weak direction as ``r`` in ``d_y + r psi = const`` (m) and its condition number in
    pixel units."""
    block = hessian[:2, :2] * np.outer(PIXEL[:2], PIXEL[:2])
    values, vectors = np.linalg.eigh(block)
    weak = vectors[:, 0] * PIXEL[:2]
    condition = float(values[1] / values[0]) if values[0] > 0 else math.inf
    return float(-weak[0] / weak[1]), condition


def median_range(context: FrameContext, truth: np.ndarray) -> float:
    xy = context.selection.xy
    d_y, psi = truth[0], truth[1]
    x = math.cos(psi) * xy[:, 0] - math.sin(psi) * xy[:, 1]
    y = math.sin(psi) * xy[:, 0] + math.cos(psi) * xy[:, 1] + d_y
    return float(np.median(np.hypot(x, y)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="wall:102", help="scene:seed[,scene:seed...]; a trailing d: default theta")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--samples", type=int, default=80)
    args = parser.parse_args()
    settings = CalibrationSettings()
    for case in args.cases.split(","):
        start = time.perf_counter()
        scene, seed_text = case.split(":")
        seed = int(seed_text.rstrip("d"))
        config = SimConfig(frames=args.frames, seed=seed, world="realistic", scene=SceneConfig(kind=scene))
        if not seed_text.endswith("d"):
            config = config.with_random_theta()
        data = simulate(config)
        assert data.truth is not None
        truth = data.truth.calibration.as_array()
        contexts = []
        for frame in data.frames():
            try:
                contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
            except FrameSkippedError:
                continue
        half = np.array([0.03, math.radians(0.6), 0.015 * truth[2], 0.015 * truth[3]])
        unit = np.random.default_rng(7).uniform(-1.0, 1.0, (args.samples, 4))
        print(f"\n{case}: truth d_y {100 * truth[0]:+.1f} cm, psi {math.degrees(truth[1]):+.2f} deg", end="")
        print(f", {len(contexts)} frames")
        print("| frame | range [m] | lever r [m] | condition | vertex d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] |")
        print("|---|---|---|---|---|---|---|---|")
        gradients, hessians, vertices = [], [], []
        for index, context in enumerate(contexts):
            values = np.array([frame_objective(context, truth + half * x, MI) for x in unit])
            gradient, hessian = quadratic(values, unit, half)
            gradients.append(gradient)
            hessians.append(hessian)
            r, condition = lever(hessian)
            convex = bool(np.all(np.linalg.eigvalsh(hessian * np.outer(PIXEL, PIXEL)) > 0))
            vertex = offsets(np.linalg.solve(hessian, -gradient), truth) if convex else np.full(4, np.nan)
            if convex:
                vertices.append(vertex)
            cells = " | ".join(f"{v:+.2f}" for v in vertex)
            print(f"| {index} | {median_range(context, truth):.2f} | {r:+.2f} | {condition:.0f} | {cells} |")
        total_g, total_h = np.sum(gradients, axis=0), np.sum(hessians, axis=0)
        r, condition = lever(total_h)
        fused = np.linalg.solve(total_h, -total_g)
        scaled = total_h * np.outer(PIXEL, PIXEL)
        eig, vec = np.linalg.eigh(scaled)
        levers = np.array([lever(h)[0] for h in hessians])
        print(
            f"sum of quadratics: vertex {np.round(offsets(fused, truth), 2).tolist()}, lever {r:+.2f} m, condition "
            f"(d_y, psi) {condition:.0f}, 4-D eigenvalues (pixel units) {np.round(eig, 5).tolist()}, weakest axis "
            f"{np.round(vec[:, 0], 3).tolist()}; median of the frames' vertices "
            f"{np.round(np.median(vertices, axis=0), 2).tolist() if vertices else 'none'} ({len(vertices)} convex); "
            f"levers: median {np.median(levers):+.2f}, spread (IQR) "
            f"{np.subtract(*np.percentile(levers, [75, 25])):.2f} m; {time.perf_counter() - start:.0f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
