"""How well ``--time-offset auto`` recovers a true clock offset, with slow and with lively vehicle motion.

    .venv/bin/python benchmarks/accuracy_time_offset.py

Simulates 30 frames with a true offset of 0.3 s under the default slow drift and under a livelier trajectory
(0.3 m, 10 deg, periods 8-15 s), calibrates with the offset estimated, and prints the estimate, the reported
uncertainty and the warnings.
"""

from __future__ import annotations

import math

from fls3d.calib import calibrate_dataset
from fls3d.sim import SimConfig, TrajectoryConfig, simulate

TRUE_OFFSET_S = 0.3


def main() -> None:
    trajectories = {
        "default drift": TrajectoryConfig(),
        "lively": TrajectoryConfig(drift_x=0.3, drift_y=0.3, drift_yaw=math.radians(10), period_s=(8.0, 15.0)),
    }
    print("| trajectory | seed | true offset [s] | estimate [s] | reported uncertainty [s] | warned |")
    print("|---|---|---|---|---|---|")
    for name, trajectory in trajectories.items():
        for seed in (4, 5):
            data = simulate(SimConfig(seed=seed, frames=30, time_offset_s=TRUE_OFFSET_S, trajectory=trajectory))
            result = calibrate_dataset(data, time_offset="auto", n_jobs=2)
            assert result.time_offset is not None
            warned = any("time offset" in warning for warning in result.warnings)
            print(
                f"| {name} | {seed} | {TRUE_OFFSET_S:.2f} | {result.time_offset_s:+.3f} | "
                f"{result.time_offset.uncertainty_s:.2f} | {'yes' if warned else 'no'} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
