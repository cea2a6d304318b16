"""How honest ``--time-offset auto`` is, with slow and with lively vehicle motion.

    .venv/bin/python benchmarks/accuracy_time_offset.py --frames 30 --seeds 4,5 --offsets 0,0.3

For each trajectory (the simulator's default slow drift and ``TrajectoryConfig.lively()``), true offset and
seed it simulates a clean-world recording, calibrates with the offset estimated and with the offset kept at 0,
and prints the scan's estimate, its reported 95 % uncertainty, whether it was applied (an estimate whose
uncertainty exceeds its threshold is reported but not applied), whether the offset used lies within the
reported uncertainty of the truth ("covered"), and the d_y error of both runs: on slow runs ``auto`` must never
be worse than keeping 0.
"""

from __future__ import annotations

import argparse
import math

from fls3d.calib import calibrate_dataset
from fls3d.sim import SimConfig, TrajectoryConfig, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--seeds", default="4,5")
    parser.add_argument("--offsets", default="0,0.3")
    parser.add_argument("--jobs", type=int, default=2)
    options = parser.parse_args()
    trajectories = {"slow drift": TrajectoryConfig(), "lively": TrajectoryConfig.lively()}
    print(
        "| trajectory | seed | true offset [s] | estimate [s] | uncertainty [s] | applied | offset used [s] | "
        "covered | d_y err auto [cm] | d_y err kept 0 [cm] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, trajectory in trajectories.items():
        for true in (float(value) for value in options.offsets.split(",")):
            for seed in (int(value) for value in options.seeds.split(",")):
                data = simulate(
                    SimConfig(
                        seed=seed, frames=options.frames, time_offset_s=true, trajectory=trajectory, world="clean"
                    )
                )
                assert data.truth is not None
                auto = calibrate_dataset(data, time_offset="auto", n_jobs=options.jobs, checks=False)
                zero = calibrate_dataset(data, time_offset=0.0, n_jobs=options.jobs, checks=False)
                assert auto.time_offset is not None
                uncertainty = auto.time_offset.uncertainty_s
                applied = auto.time_offset_s != 0.0 or auto.time_offset.offset_s == 0.0
                covered = abs(auto.time_offset_s - true) <= (uncertainty if math.isfinite(uncertainty) else math.inf)
                dy = data.truth.calibration.dy
                print(
                    f"| {name} | {seed} | {true:.2f} | {auto.time_offset.offset_s:+.3f} | {uncertainty:.2f} | "
                    f"{'yes' if applied else 'no'} | {auto.time_offset_s:+.3f} | {'yes' if covered else 'no'} | "
                    f"{100 * (auto.calibration.dy - dy):+.2f} | {100 * (zero.calibration.dy - dy):+.2f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
