"""Speed of the full model: one loss evaluation on a frame (full-model projection against the paper's) and the
whole full-model stage of ``fls3d calibrate --model rigid6``.

Usage:

    .venv/bin/python benchmarks/bench_rigid6.py --frames 60 --repeat 200 [--after-calibration [--surface-samples 32]]

``--after-calibration`` also runs the 4-parameter calibration first and then times what ``calibrate --model
rigid6`` adds to it (:func:`fls3d.calib.rigid6_stage.run_rigid6_stage`, contexts included: the 4-parameter run
has built most of them already), wall and CPU time.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from fls3d.calib import CalibrationSettings, LossWeights
from fls3d.calib.losses import weighted_loss
from fls3d.calib.rigid6 import (
    aperture_search,
    recover_start,
    refine_rigid6,
    rigid6_frames,
    rigid6_loss,
    rigid6_start,
)
from fls3d.geometry import MountPose
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mounts import true_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--after-calibration", action="store_true")
    parser.add_argument(
        "--surface-samples",
        type=int,
        default=0,
        help="with --after-calibration: also time the stage with Rigid6Settings.surface_samples=N, alternating "
        "with the default three times",
    )
    parser.add_argument("--surface-radius", type=float, default=1.5, help="its surface_radius_px")
    args = parser.parse_args()
    mount = MountPose(0.05, -0.25, 0.15, math.radians(2.0), math.radians(8.0), math.radians(3.0))
    config = SimConfig(seed=1, frames=args.frames, geometry_mode="physical")
    config = dataclasses.replace(config, rig=dataclasses.replace(config.rig, mount=mount))
    data = simulate(config)
    assert data.truth is not None
    truth = true_model(data.truth)
    frames = data.frames()
    began = time.perf_counter()
    chosen, indices = rigid6_frames(frames, data.fan, CalibrationSettings(), count=6)
    contexts_s = time.perf_counter() - began
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    frame = chosen[0]
    params = truth.as_array()
    theta = data.truth.calibration.as_array()
    aperture = 1.5 * data.fan.vfov / 2
    calls = [
        ("paper loss (4 parameters)", lambda: weighted_loss(frame.context, theta, weights)),
        ("full-model loss (8 parameters, rigid6_loss)", lambda: rigid6_loss(frame, params, weights, aperture=aperture)),
    ]
    try:  # the stage's joint loss (session 9; absent from older trees, which this script also measures)
        from fls3d.calib.rigid6 import _FramesLoss

        joint = _FramesLoss(chosen, weights, aperture)
        calls.append((f"the stage's joint loss / {len(chosen)} frames", lambda: joint.per_frame(params)))
    except ImportError:
        pass
    for name, call in calls:
        call()
        share = len(chosen) if name.startswith("the stage") else 1
        began, cpu_began = time.perf_counter(), time.process_time()
        for _ in range(args.repeat):
            call()
        wall_ms = (time.perf_counter() - began) / args.repeat / share * 1000
        cpu_ms = (time.process_time() - cpu_began) / args.repeat / share * 1000
        print(
            f"{name}: {wall_ms:.2f} ms (CPU {cpu_ms:.2f} ms) per evaluation on one frame "
            f"({frame.points.shape[0]} points)"
        )
    start = rigid6_start(data.truth.calibration)
    cpu_began = time.process_time()
    result = refine_rigid6(chosen, start, weights, frame_indices=indices)
    cpu = time.process_time() - cpu_began
    total = result.seconds + contexts_s
    per_evaluation_ms = result.seconds / result.n_evaluations / result.n_frames * 1000
    print(
        f"full-model stage: {result.n_frames} frames, {result.n_evaluations} evaluations, {result.seconds:.2f} s "
        f"(CPU {cpu:.2f} s) + {contexts_s:.2f} s contexts = {total:.2f} s, {total / len(frames) * 1000:.0f} ms per "
        f"frame of a {len(frames)}-frame recording; {per_evaluation_ms:.2f} ms per frame-evaluation"
    )

    if args.after_calibration:
        from fls3d.calib import calibrate_dataset
        from fls3d.calib.rigid6_stage import run_rigid6_stage

        calibrated = calibrate_dataset(data)
        paired = data.frames(time_offset_s=calibrated.time_offset_s)
        began, cpu_began = time.perf_counter(), time.process_time()
        full = run_rigid6_stage(paired, data.fan, calibrated)
        wall, cpu = time.perf_counter() - began, time.process_time() - cpu_began
        print(
            f"after the 4-parameter run ({calibrated.verdict.status if calibrated.verdict else 'unchecked'}): the "
            f"stage adds {wall:.3f} s (CPU {cpu:.3f} s), {full.n_evaluations} evaluations = "
            f"{wall / len(frames) * 1000:.1f} ms (CPU {cpu / len(frames) * 1000:.1f} ms) per frame of a "
            f"{len(frames)}-frame recording"
        )
        if args.surface_samples:
            from fls3d.calib.rigid6 import Rigid6Settings

            surface = Rigid6Settings(surface_samples=args.surface_samples, surface_radius_px=args.surface_radius)
            for _ in range(3):
                for label, settings in (("default", None), (f"surface {args.surface_samples}", surface)):
                    began, cpu_began = time.perf_counter(), time.process_time()
                    full = run_rigid6_stage(paired, data.fan, calibrated, settings=settings)
                    wall, cpu = time.perf_counter() - began, time.process_time() - cpu_began
                    print(
                        f"  {label}: {wall:.3f} s (CPU {cpu:.3f} s), {full.n_evaluations} evaluations = "
                        f"{wall / len(frames) * 1000:.1f} ms (CPU {cpu / len(frames) * 1000:.1f} ms) per frame"
                    )

    # The recovery of a failed 4-parameter start (session 7): only where the 4-parameter verdict is not pass.
    cpu_began = time.process_time()
    search = aperture_search(frames, data.fan, CalibrationSettings())
    search_cpu = time.process_time() - cpu_began
    cpu_began = time.process_time()
    recovery = recover_start(chosen, search.pose, weights)
    recovery_cpu = time.process_time() - cpu_began
    print(
        f"recovery of a failed start: aperture search CPU {search_cpu:.2f} s ({search.n_frames} frames, "
        f"{search.scores.size} candidates), gated grid CPU {recovery_cpu:.2f} s ({recovery.n_candidates} candidates "
        f"x {recovery.n_frames} frames); with the stage {cpu + search_cpu + recovery_cpu:.2f} s CPU = "
        f"{(cpu + search_cpu + recovery_cpu + contexts_s) / len(frames) * 1000:.0f} ms per frame of a "
        f"{len(frames)}-frame recording"
    )


if __name__ == "__main__":
    main()
