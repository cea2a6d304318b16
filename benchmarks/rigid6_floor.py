"""Where the full model's reprojection error comes from: the floors and the objective, per case.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/rigid6_floor.py --cases 0,2,4,7,11 --frames 8

Same cases as ``benchmarks/accuracy_rigid6.py`` (random mount, varied boxes, realistic world, 4-parameter
calibration from identity). Mean reprojection error of the object points against the true full projection, px:

* ``4p est.``: the estimated 4-parameter theta (the start of the full-model stage);
* ``best 4p``: the best 4-parameter fit to the true projections (:func:`fls3d.geometry.fit_theta`);
* ``LS held 0``: the best full model with ``z, roll, pitch`` held at 0 and the rest fitted by least squares to
  the true projections (the floor of the stage when those three are held without a measured mount);
* ``from truth``: the stage started at the true model (held parameters then sit at the truth): how far the
  image objective's own optimum lies from the truth;
* ``from 4p``: the stage as ``calibrate --model rigid6`` runs it (held at 0).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from accuracy_rigid6 import _fmt_mount, _object_points, _pixel_error, case_dataset
from fls3d.calib import calibrate_dataset
from fls3d.calib.rigid6 import Rigid6Settings, alignment_resolution_px, refine_rigid6, rigid6_frames, rigid6_start
from fls3d.data import Dataset
from fls3d.geometry import Rigid6, fit_theta, project_rigid6
from fls3d.sim.mounts import true_model


def _least_squares_floor(
    points: NDArray[np.float64], truth: Rigid6, start: Rigid6, free: list[int], fan: object
) -> Rigid6:
    target = truth.project(points, fan)  # type: ignore[arg-type]
    initial = start.as_array()

    def residuals(values: NDArray[np.float64]) -> NDArray[np.float64]:
        params = initial.copy()
        params[free] = values
        u, v, *_ = project_rigid6(points, params, fan)  # type: ignore[arg-type]
        return np.concatenate([u - target.u, v - target.v])

    params = initial.copy()
    params[free] = least_squares(residuals, initial[free]).x
    return Rigid6.from_array(params)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=str, default="0,2,4,7,11")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    print(
        "| case | mount (x,y,z; roll,pitch,yaw) | verdict | 4p est. | best 4p | LS held 0 | from truth | from 4p "
        "| held (from 4p) | stage CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for index in (int(c) for c in args.cases.split(",")):
        mount, _, data = case_dataset(index, frames=args.frames, world="realistic")
        assert data.truth is not None
        truth = true_model(data.truth)
        result = calibrate_dataset(data, n_jobs=args.jobs)
        objects = _object_points(data, truth)
        if objects.shape[0] < 10:
            print(f"| {index} | {_fmt_mount(mount)} | no object point inside the aperture | | | | | | | |")
            continue
        theta = result.calibration
        start = rigid6_start(theta)
        best, _ = fit_theta(truth, objects, data.fan, initial=theta)
        floor = _least_squares_floor(objects, truth, start, [0, 1, 5, 6, 7], data.fan)
        chosen, _ = rigid6_frames(data.frames(time_offset_s=result.time_offset_s), data.fan, result.settings, count=6)
        stage = Rigid6Settings(resolution_px=alignment_resolution_px(result.spread, chosen))
        failed = result.verdict is not None and result.verdict.status != "pass"  # as `calibrate`
        from_truth = refine_rigid6(chosen, truth, result.weights, settings=stage)
        began = time.process_time()
        from_start = refine_rigid6(chosen, start, result.weights, settings=stage, estimate=not failed)
        cpu = time.process_time() - began

        def error(
            model: object, objects: NDArray[np.float64] = objects, truth: Rigid6 = truth, data: Dataset = data
        ) -> float:
            return float(_pixel_error(objects, truth, model, data).mean())

        status = result.verdict.status if result.verdict is not None else "-"
        print(
            f"| {index} | {_fmt_mount(mount)} | {status} | {error(theta):.2f} | {error(best):.2f} | "
            f"{error(floor):.2f} | {error(from_truth.model):.2f} | {error(from_start.model):.2f} | "
            f"{','.join(from_start.held) or '-'} | {cpu:.1f} |",
            flush=True,
        )
    print(f"\nThe stage's defaults: {Rigid6Settings()}")


if __name__ == "__main__":
    main()
