"""Where the full-model stage's remaining error comes from, with a tape-measured mount: the search or the objective.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/rigid6_minima.py --cases 3,8,13 --frames 12

Per case of ``accuracy_rigid6.py`` (realistic world): the 4-parameter calibration, then the stage's tape path (a
1 cm / 0.5 deg mount drawn from the truth, as ``accuracy_rigid6.py``), and beside it

* the stage's result polished by a deep Powell (600 evaluations, ``xtol`` 0.05 px) over the same free parameters:
  is the result at a minimum of its loss?
* the objective's optimum started at the truth with the tape's x, z, roll and pitch (z, roll, pitch held; the rest
  free), on the stage's 6 frames and on all the recording's frames: the minimum nearest the truth;

each as its mean object-point error against the true projection (px) and as its mean loss on the stage's 6 frames
and on all frames (the points the stage's start images, as the stage scores them). A stage result deeper than the
near-truth optimum on the stage's frames but not on all of them says the 6 frames' objective prefers a wrong point;
a near-truth optimum deeper on both says the search stopped in a local minimum.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from accuracy_rigid6 import (
    APERTURE_FACTOR,
    _object_points,
    _pixel_error,
    _tape_measured,
    _tape_pose,
    _tape_uncertainty,
    case_dataset,
)
from fls3d.calib import calibrate_dataset
from fls3d.calib.rigid6 import (
    Rigid6Frame,
    Rigid6Settings,
    _FramesLoss,
    _imaged,
    alignment_resolution_px,
    matched_start,
    refine_rigid6,
    rigid6_frames,
)
from fls3d.geometry import Rigid6
from fls3d.sim.mounts import true_model
from rigid6_budget import HELD_ZRP, _with

TAPE = (0.01, math.radians(0.5))
DEEP = {"max_evals": 600, "xtol_px": 0.05, "ftol": 1e-9, "search": "powell"}


def minima_case(index: int, frames: int, jobs: int) -> str:
    """One markdown row (module docstring)."""
    _, _, data = case_dataset(index, frames=frames, world="realistic")
    assert data.truth is not None
    truth = true_model(data.truth)
    objects = _object_points(data, truth)

    def error(model: Rigid6) -> float:
        return float(_pixel_error(objects, truth, model, data).mean())

    result = calibrate_dataset(data, n_jobs=jobs)
    paired = data.frames(time_offset_s=result.time_offset_s)
    chosen, _ = rigid6_frames(paired, data.fan, result.settings, count=6)
    every, _ = rigid6_frames(paired, data.fan, result.settings, count=len(paired))
    theta = result.calibration
    stage = Rigid6Settings(resolution_px=alignment_resolution_px(result.spread, chosen))
    start = matched_start(chosen, theta, _tape_measured(theta, truth, TAPE, index))
    pipe = refine_rigid6(chosen, start, result.weights, settings=stage, held_uncertainty=_tape_uncertainty(TAPE))
    held = tuple(1e6 if seen else 1e-12 for seen in pipe.observability.observable)
    polished = refine_rigid6(chosen, pipe.model, result.weights, settings=Rigid6Settings(visible=held, **DEEP))
    tape = _tape_pose(truth, TAPE, index)
    at_tape = _with(truth, x=tape.x, z=tape.z, roll=tape.roll, pitch=tape.pitch)
    near6 = refine_rigid6(chosen, at_tape, result.weights, settings=Rigid6Settings(visible=HELD_ZRP, **DEEP)).model
    near_all = refine_rigid6(every, at_tape, result.weights, settings=Rigid6Settings(visible=HELD_ZRP, **DEEP)).model
    aperture = APERTURE_FACTOR * data.fan.vfov / 2

    def scored(group: list[Rigid6Frame]) -> _FramesLoss:
        fixed = [
            Rigid6Frame(context=f.context, points=f.points[_imaged(f, start.as_array(), aperture)[2]]) for f in group
        ]
        return _FramesLoss(fixed, result.weights, math.inf)

    six, all_frames = scored(chosen), scored(every)

    def loss(frames_loss: _FramesLoss, model: Rigid6) -> float:
        return float(np.mean(frames_loss.per_frame(model.as_array())))

    status = result.verdict.status if result.verdict is not None else "-"
    return (
        f"| {index} | {status} | {','.join(pipe.held) or '-'} | {error(pipe.model):.2f} ({pipe.n_evaluations}) | "
        f"{error(polished.model):.2f} | {error(at_tape):.2f} | {error(near6):.2f} / {error(near_all):.2f} | "
        f"{loss(six, pipe.model):.4f} / {loss(six, polished.model):.4f} / {loss(six, near6):.4f} / "
        f"{loss(six, near_all):.4f} | {loss(all_frames, pipe.model):.4f} / {loss(all_frames, near_all):.4f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=str, default="3,8,13")
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    print(
        "| case | 4p | held | stage (tape) px (evaluations) | polished px | tape values, rest true px | "
        "optimum near the truth, 6 / all frames px | 6-frame loss: stage / polished / near 6 / near all | "
        "all-frame loss: stage / near all |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for index in (int(c) for c in args.cases.split(",")):
        print(minima_case(index, args.frames, args.jobs), flush=True)


if __name__ == "__main__":
    main()
