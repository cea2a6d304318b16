"""The full model's error budget (issue 13, session 8): the objective's bias against the optimiser and the start.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/rigid6_budget.py --cases 0,2,3,7,17 --frames 8,12,24 --pipeline-frames 12

Same cases as ``benchmarks/accuracy_rigid6.py`` (random mount, varied boxes, realistic world, physical geometry).
Mean reprojection error of the object points against the true full projection, px (100 px/m), per case:

* ``truth``: the true model itself (0 by construction: the check of the metric);
* ``LS 0`` / ``LS tape``: the best full model with ``z, roll, pitch`` held at 0 / at the tape-measured mount
  and the rest fitted by least squares to the true projections of the object points (what any image objective
  could reach with those three held there);
* the objective's own optimum, started FROM THE TRUTH (``refine_rigid6`` on every frame of the recording, the
  4-parameter path's loss, more evaluations than the pipeline's stage so that it gets to the optimum):
  ``free`` every parameter free; ``held@truth`` z, roll, pitch held at the truth; ``held@0`` held at 0 (the
  rest starting at the truth); ``held@tape`` x, z, roll, pitch at the tape mount (1 cm / 0.5 deg, seeded as in
  ``accuracy_rigid6.py``) and z, roll, pitch held there;
* per frame count of the recording (``--frames``): how the objective's optimum moves with more frames;
* the pipeline (``--pipeline-frames``): the 4-parameter calibration from identity, then the stage as
  ``calibrate --model rigid6`` runs it, held at 0 and with the tape mount (``pipe 0`` / ``pipe tape``), the
  stage's start (``start 0``); ``pipe 0 all`` the same stage on every frame instead of 6.

The gap ``held@truth - truth`` is the objective's bias with the unseen DoFs right; ``held@0 - LS 0`` what the
objective adds to the held values' cost; ``pipe - held@`` what the optimiser and the start add.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
from numpy.typing import NDArray

from accuracy_rigid6 import _fmt_mount, _object_points, _pixel_error, _tape_pose, case_dataset
from fls3d.calib import calibrate_dataset
from fls3d.calib.rigid6 import (
    Rigid6Frame,
    Rigid6Settings,
    alignment_resolution_px,
    matched_start,
    refine_rigid6,
    rigid6_frames,
    rigid6_start,
)
from fls3d.calib.settings import CalibrationSettings
from fls3d.calib.weights import LossWeights
from fls3d.data import Dataset
from fls3d.geometry import Rigid6, rigid6_from_theta
from fls3d.sim.mounts import true_model
from rigid6_floor import _least_squares_floor

TAPE = (0.01, math.radians(0.5))
FREE_ALL = (1e6,) * 8
HELD_ZRP = (1e6, 1e6, 1e-12, 1e-12, 1e-12, 1e6, 1e6, 1e6)  # z, roll, pitch always held, the rest always free
"""``visible`` thresholds that force the held set: a threshold of 1e-12 drops the parameter, 1e6 keeps it."""


def _with(model: Rigid6, **values: float) -> Rigid6:
    params = model.as_array()
    names = ("x", "y", "z", "roll", "pitch", "yaw", "s_r", "s_alpha")
    for name, value in values.items():
        params[names.index(name)] = value
    return Rigid6.from_array(params)


def _optimum(
    frames: list[Rigid6Frame], start: Rigid6, weights: LossWeights, visible: tuple[float, ...], search: str
) -> tuple[Rigid6, float, float]:
    settings = Rigid6Settings(visible=visible, max_evals=600, xtol_px=0.05, ftol=1e-9, search=search)
    result = refine_rigid6(frames, start, weights, settings=settings)
    return result.model, result.loss_start, result.loss


def budget_case(
    index: int,
    frame_counts: list[int],
    pipeline_frames: int,
    jobs: int,
    world: str = "realistic",
    search: str = "parabolic",
) -> list[str]:
    rows = []
    weights = LossWeights.equal(("mi",))
    for n in frame_counts:
        mount, _, data = case_dataset(index, frames=n, world=world)
        assert data.truth is not None
        truth = true_model(data.truth)
        objects = _object_points(data, truth)

        def error(
            model: object, objects: NDArray[np.float64] = objects, truth: Rigid6 = truth, d: Dataset = data
        ) -> float:
            return float(_pixel_error(objects, truth, model, d).mean())

        tape_pose = _tape_pose(truth, TAPE, index)
        at_zero = _with(truth, z=0.0, roll=0.0, pitch=0.0)
        at_tape = _with(truth, x=tape_pose.x, z=tape_pose.z, roll=tape_pose.roll, pitch=tape_pose.pitch)
        ls0 = _least_squares_floor(objects, truth, at_zero, [0, 1, 5, 6, 7], data.fan)
        ls_tape = _least_squares_floor(objects, truth, at_tape, [0, 1, 5, 6, 7], data.fan)
        began = time.process_time()
        frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=n)
        free, loss_truth, loss_free = _optimum(frames, truth, weights, FREE_ALL, search)
        held_truth, _, loss_held = _optimum(frames, truth, weights, HELD_ZRP, search)
        held_zero, _, _ = _optimum(frames, at_zero, weights, HELD_ZRP, search)
        held_tape, _, _ = _optimum(frames, at_tape, weights, HELD_ZRP, search)
        cpu = time.process_time() - began
        pipe = ["", "", "", "", ""]
        if n == pipeline_frames:
            result = calibrate_dataset(data, n_jobs=jobs)
            theta = result.calibration
            chosen, _ = rigid6_frames(
                data.frames(time_offset_s=result.time_offset_s), data.fan, result.settings, count=6
            )
            stage = Rigid6Settings(resolution_px=alignment_resolution_px(result.spread, chosen), search=search)
            status = result.verdict.status if result.verdict is not None else "-"
            estimate = status == "pass"
            start = rigid6_start(theta)
            pipe0 = refine_rigid6(chosen, start, result.weights, settings=stage, estimate=estimate)
            tape_start = matched_start(chosen, theta, rigid6_from_theta(theta, tape_pose))
            pipe_tape = refine_rigid6(chosen, tape_start, result.weights, settings=stage, estimate=estimate)
            every, _ = rigid6_frames(
                data.frames(time_offset_s=result.time_offset_s), data.fan, result.settings, count=n
            )
            stage_all = dataclasses.replace(stage, resolution_px=alignment_resolution_px(result.spread, every))
            pipe_all = refine_rigid6(every, start, result.weights, settings=stage_all, estimate=estimate)
            pipe = [
                f"{status} {error(theta):.2f}",
                f"{error(start):.2f}",
                f"{error(pipe0.model):.2f} ({','.join(pipe0.held) or '-'})",
                f"{error(pipe_tape.model):.2f}",
                f"{error(pipe_all.model):.2f}",
            ]
        rows.append(
            f"| {index} | {_fmt_mount(mount)} | {n} ({len(frames)}) | {error(truth):.2f} | {error(ls0):.2f} | "
            f"{error(ls_tape):.2f} | {error(free):.2f} | {error(held_truth):.2f} | {error(held_zero):.2f} | "
            f"{error(held_tape):.2f} | {' | '.join(pipe)} | {loss_truth:.5f} / {loss_free:.5f} / {loss_held:.5f} | "
            f"{cpu:.0f} |"
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=str, default="0,2,3,7,17")
    parser.add_argument("--frames", type=str, default="8,12,24")
    parser.add_argument("--pipeline-frames", type=int, default=12)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--world", choices=("realistic", "clean"), default="realistic")
    parser.add_argument("--search", choices=("parabolic", "powell"), default="parabolic", help="the minimiser")
    args = parser.parse_args()
    print(
        "| case | mount (x,y,z; roll,pitch,yaw) | frames (stage) | truth | LS 0 | LS tape | free | held@truth | "
        "held@0 | held@tape | 4p verdict px | start 0 | pipe 0 (held) | pipe tape | pipe 0 all | "
        "loss truth / free / held@truth | budget CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for index in (int(c) for c in args.cases.split(",")):
        budget_case(
            index, [int(n) for n in args.frames.split(",")], args.pipeline_frames, args.jobs, args.world, args.search
        )


if __name__ == "__main__":
    main()
