"""What the spread of object height does to the full model's observability (issue 13, session 8, item 2).

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/rigid6_heights.py --cases 0,2,7,17 --frames 6 --scenes flat,varied,stacked

Per case the mount of ``benchmarks/accuracy_rigid6.py`` (same seed), realistic world, physical geometry, and the
scene's extra boxes replaced by one of:

* ``flat``: three boxes 0.2 m high on the floor (the cinder blocks' height: every top at one height);
* ``varied``: the benchmark's own :func:`fls3d.sim.mounts.varied_height_boxes` (0.1-0.6 m, some raised 0.05-0.2 m);
* ``stacked``: three boxes 0.3 m high whose bases sit 0, 0.25 and 0.5 m off the floor (tops at 0.3, 0.55, 0.8 m:
  objects on a frame or a rack, spanning the vertical aperture at 2-3 m);
* ``ranges``: ``varied``'s heights at 1.5, 2.6 and 3.8 m ahead (a wider spread of range as well).

Measured at the truth, on the selected (target) points of the frames' contexts, as the stage reads them:

* the Fisher ``sigma`` of z, roll and pitch at the pipeline's typical resolution (``--resolution``, px) with every
  other parameter free, and which parameters :func:`fls3d.calib.rigid6.observability` would estimate;
* the bias of a held-at-0 height and pitch: the least-squares best x, y, yaw with z, roll, pitch at 0 (the true
  projections of the selected points), their errors;
* the objective's own optimum from the truth with every parameter free (the 4-parameter path's loss): its z and
  pitch errors and the object points' px (does the image objective see what the geometry could?).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from accuracy_rigid6 import _fmt_mount, _object_points, _pixel_error
from fls3d.calib.rigid6 import observability, rigid6_frames
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.weights import LossWeights
from fls3d.geometry import RIGID6_NAMES
from fls3d.sim import SimConfig, simulate
from fls3d.sim.config import BoxSpec
from fls3d.sim.mounts import random_mount, true_model, varied_height_boxes
from rigid6_budget import FREE_ALL, _optimum, _with
from rigid6_floor import _least_squares_floor


def _boxes(kind: str, rng: np.random.Generator) -> tuple[BoxSpec, ...]:
    varied = varied_height_boxes(rng)
    if kind == "varied":
        return varied
    if kind == "flat":
        return tuple(dataclasses.replace(box, height=0.2, elevation=0.0) for box in varied)
    if kind == "stacked":
        return tuple(
            dataclasses.replace(box, height=0.3, elevation=base)
            for box, base in zip(varied, (0.0, 0.25, 0.5), strict=True)
        )
    if kind == "ranges":
        out = []
        for box, distance in zip(varied, (1.5, 2.6, 3.8), strict=True):
            bearing = math.atan2(box.y, box.x)
            out.append(dataclasses.replace(box, x=distance * math.cos(bearing), y=distance * math.sin(bearing)))
        return tuple(out)
    raise SystemExit(f"unknown scene {kind!r}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=str, default="0,2,7,17")
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--scenes", type=str, default="flat,varied,stacked,ranges")
    parser.add_argument("--resolution", type=float, default=0.7)
    parser.add_argument("--no-objective", action="store_true", help="skip the objective's optimum (the slow part)")
    args = parser.parse_args()
    print(
        "| case | mount (x,y,z; roll,pitch,yaw) | scene | selected points' elevation spread deg (p5-p95) | "
        "sigma z cm / roll deg / pitch deg | estimated (Fisher) | held at 0: LS x, y cm, yaw deg errors (px) | "
        "objective free from truth: z cm, pitch deg errors (px) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    weights = LossWeights.equal(("mi",))
    for index in (int(c) for c in args.cases.split(",")):
        for kind in args.scenes.split(","):
            rng = np.random.default_rng([index, 13])
            mount = random_mount(rng)
            config = SimConfig(seed=index, frames=args.frames, geometry_mode="physical", world="realistic")
            config = dataclasses.replace(
                config,
                rig=dataclasses.replace(config.rig, mount=mount),
                scene=dataclasses.replace(config.scene, extra_boxes=_boxes(kind, rng)),
            )
            data = simulate(config)
            assert data.truth is not None
            truth = true_model(data.truth)
            frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=args.frames)
            aperture = 1.5 * data.fan.vfov / 2
            seen = observability(frames, truth.as_array(), resolution_px=args.resolution, aperture=aperture)
            points = np.concatenate(
                [f.points[np.abs(truth.project(f.points, data.fan).elevation) <= aperture] for f in frames]  # type: ignore[operator]
            )
            elevation = np.degrees(truth.project(points, data.fan).elevation)  # type: ignore[arg-type]
            span = np.percentile(elevation, 95) - np.percentile(elevation, 5)
            # The Fisher sigma of z, roll, pitch with everything free (observability drops the worst first).
            full = observability(
                frames, truth.as_array(), resolution_px=args.resolution, visible=FREE_ALL, aperture=aperture
            )
            estimated = ",".join(n for n, s in zip(RIGID6_NAMES, seen.observable, strict=True) if s) or "-"
            held0 = _least_squares_floor(
                points, truth, _with(truth, z=0.0, roll=0.0, pitch=0.0), [0, 1, 5, 6, 7], data.fan
            )
            objects = _object_points(data, truth)
            d = held0.as_array() - truth.as_array()
            px0 = float(_pixel_error(objects, truth, held0, data).mean())
            objective = "-"
            if not args.no_objective:
                free, _, _ = _optimum(frames, truth, weights, FREE_ALL)
                f = free.as_array() - truth.as_array()
                objective = (
                    f"{f[2] * 100:+.1f}, {math.degrees(f[4]):+.2f} "
                    f"({float(_pixel_error(objects, truth, free, data).mean()):.2f})"
                )
            print(
                f"| {index} | {_fmt_mount(mount)} | {kind} | {span:.1f} | {full.sigma[2] * 100:.1f} / "
                f"{math.degrees(full.sigma[3]):.2f} / {math.degrees(full.sigma[4]):.2f} | {estimated} | "
                f"{d[0] * 100:+.1f}, {d[1] * 100:+.1f}, {math.degrees(d[5]):+.2f} ({px0:.2f}) | {objective} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
