"""Which of the wall's cloud points put the objective's valley floor off the truth: the face or what stands out of it.

For each random wall seed (the accuracy benchmark's random true theta, realistic world, ``--frames`` frames, default
settings) every frame's context is built, and the selected points are split by their signed distance from the
cloud's face plane (:func:`fls3d.calib.selection.face_plane_distance`, RANSAC, 2 cm inliers): the *face* (within
``--band`` m), the *front* (more than ``--band`` m towards the 3D sonar: fenders, the pipe, the ledge, and stray
returns) and the *back* (behind the face). Variants of the frames' mean ``mi`` (the calibration's objective on the
wall) are then compared by the vertex of a least-squares 4-D quadratic through 80 samples in a box of +-3 cm,
+-0.6 deg, +-1.5 %, +-1.5 % around the truth (the measure of ``wall_valley.py`` / ``bias_ablation.py``: the valley's
ripple-averaged floor; it extrapolates where the valley is flat, so "not convex" and vertices beyond the box mean
"no curvature along the valley"), and the span of the samples (how deep the objective is over the box):

* ``plain``: the points as the calibration selects them;
* ``face``: the face only; ``front``: the front only;
* ``front x3`` / ``front x0.5``: the front points tripled (each drawn three times) / every second one dropped;
* ``near plane``: the front points farther than 0.5 m from the face (stray returns) dropped;
* ``on surface``: the isolated-return filter of the floor path (``CloudSelectionSettings.isolation_neighbours``)
  applied on the wall too;
* ``front facing``: the front points whose surface normal (12 neighbours) is more than 60 deg off the 3D sonar's
  ray dropped (a fender's grazing flanks, which the FLS hears little of);
* ``binary density``: the projected cloud's density quantised to two levels (occupied or not) in the MI.

Offsets from the truth in cm, deg, %, %.

    .venv/bin/python benchmarks/wall_points.py --seeds 102,114,106,119,100,117
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from fls3d.calib import CalibrationSettings, FrameSkippedError, build_frame_context
from fls3d.calib.context import FrameContext
from fls3d.calib.optimize import frame_objective
from fls3d.calib.selection import _on_surface, face_plane_distance
from fls3d.calib.visibility import surface_normals
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate
from wall_valley import offsets, unit_quadratic

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


def subset(context: FrameContext, chosen: np.ndarray) -> FrameContext:
    """``context`` with only the selected points ``chosen`` (a boolean mask or an index array, repeats allowed)."""
    selection = context.selection
    assert selection.z is not None
    return dataclasses.replace(
        context,
        x=np.ascontiguousarray(context.x[chosen]),
        y=np.ascontiguousarray(context.y[chosen]),
        selection=dataclasses.replace(selection, xy=selection.xy[chosen], z=selection.z[chosen]),
    )


def variants(context: FrameContext, band: float) -> tuple[dict[str, FrameContext], np.ndarray]:
    """The variants of one frame's context, and the shares of its points (face, front, back, stray, isolated)."""
    assert context.selection.z is not None
    xyz = np.column_stack([context.x, context.y, context.selection.z])
    distance = face_plane_distance(xyz)
    if distance is None:
        raise SystemExit(f"frame {context.index}: no face plane")
    face, front, back = np.abs(distance) <= band, distance < -band, distance > band
    stray = distance < -0.5
    surface = _on_surface(xyz, context.settings.selection.isolation_neighbours)
    normals = surface_normals(xyz, neighbours=12)
    facing = np.abs(np.sum(normals * xyz, axis=1)) / np.linalg.norm(xyz, axis=1) > 0.5
    index = np.arange(distance.size)
    bins = context.settings.losses.mi_bins
    binary = context.mi_levels.copy()
    binary[binary > 0] = bins - 1
    chosen = {
        "plain": context,
        "face": subset(context, face),
        "front": subset(context, front),
        "front x3": subset(context, np.concatenate([index, index[front], index[front]])),
        "front x0.5": subset(context, ~front | (np.cumsum(front) % 2 == 0)),
        "near plane": subset(context, ~stray),
        "on surface": subset(context, surface),
        "front facing": subset(context, ~front | facing),
        "binary density": dataclasses.replace(context, mi_levels=binary),
    }
    shares = np.array([face.mean(), front.mean(), back.mean(), stray.mean(), 1.0 - surface.mean()])
    return chosen, shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="102,114")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--band", type=float, default=0.06, help="half-width of the face band, metres")
    parser.add_argument("--samples", type=int, default=80)
    args = parser.parse_args()
    settings = CalibrationSettings()
    for seed in (int(s) for s in args.seeds.split(",")):
        start = time.perf_counter()
        config = SimConfig(
            frames=args.frames, seed=seed, world="realistic", scene=SceneConfig(kind="wall")
        ).with_random_theta()
        data = simulate(config)
        assert data.truth is not None
        truth = data.truth.calibration.as_array()
        contexts = []
        for frame in data.frames():
            try:
                contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
            except FrameSkippedError:
                continue
        split = [variants(context, args.band) for context in contexts]
        shares = np.mean([s for _, s in split], axis=0)
        print(
            f"\nwall:{seed}: truth d_y {100 * truth[0]:+.1f} cm, {len(contexts)} frames; shares of the points: face "
            f"{shares[0]:.3f}, front {shares[1]:.3f}, back {shares[2]:.3f}, strays (> 0.5 m in front) {shares[3]:.3f}, "
            f"isolated {shares[4]:.3f}"
        )
        print("| variant | vertex d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] | convex | span [nats] |")
        print("|---|---|---|---|---|---|---|")
        half = np.array([0.03, math.radians(0.6), 0.015 * truth[2], 0.015 * truth[3]])
        unit = np.random.default_rng(7).uniform(-1.0, 1.0, (args.samples, 4))
        for name in split[0][0]:
            values = np.array(
                [np.mean([frame_objective(v[name], truth + half * u, MI) for v, _ in split]) for u in unit]
            )
            gradient, hessian, _ = unit_quadratic(values, unit)
            convex = bool(np.all(np.linalg.eigvalsh(hessian) > 0))
            vertex = offsets(np.linalg.solve(hessian, -gradient) * half, truth)
            cells = " | ".join(f"{v:+.2f}" for v in vertex)
            print(f"| {name} | {cells} | {'yes' if convex else 'no'} | {np.ptp(values):.4f} |", flush=True)
        print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
