"""The vehicle's slow drift in x, y and yaw, as a closed-form function of time (exact poses at any stamp)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.sim.config import TrajectoryConfig
from fls3d.sim.errors import SimulationError

__all__ = ["Trajectory"]

_WEIGHTS = np.array([0.7, 0.3])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Vehicle pose ``T_world_vehicle(t)``: level, at constant depth, drifting in x, y and yaw.

    Attributes:
        amplitudes: ``(3,)`` drift amplitudes of x (m), y (m) and yaw (rad).
        omegas: ``(3, 2)`` angular frequencies of the two sinusoids per axis, rad/s.
        phases: ``(3, 2)`` their phases, rad.
    """

    amplitudes: NDArray[np.float64]
    omegas: NDArray[np.float64]
    phases: NDArray[np.float64]

    @classmethod
    def from_config(cls, config: TrajectoryConfig, rng: np.random.Generator) -> Trajectory:
        """Draw the periods and phases of a :class:`~fls3d.sim.TrajectoryConfig` from ``rng``."""
        low, high = config.period_s
        periods = rng.uniform(low, high, size=(3, 2))
        phases = rng.uniform(0.0, 2 * np.pi, size=(3, 2))
        amplitudes = np.array([config.drift_x, config.drift_y, config.drift_yaw], dtype=np.float64)
        return cls(amplitudes=amplitudes, omegas=2 * np.pi / periods, phases=phases)

    def offsets(self, times_s: ArrayLike) -> NDArray[np.float64]:
        """``(T, 3)`` x (m), y (m), yaw (rad) at ``times_s`` (seconds since the first acquisition); 0 at t = 0."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise SimulationError("trajectory times must be finite seconds")
        waves = np.sin(t[:, None, None] * self.omegas + self.phases) - np.sin(self.phases)
        result: NDArray[np.float64] = (waves @ _WEIGHTS) * self.amplitudes
        return result

    def poses(self, times_s: ArrayLike) -> NDArray[np.float64]:
        """``(T, 4, 4)`` vehicle poses ``T_world_vehicle`` at ``times_s`` (seconds since the first acquisition)."""
        offsets = self.offsets(times_s)
        c, s = np.cos(offsets[:, 2]), np.sin(offsets[:, 2])
        poses = np.zeros((offsets.shape[0], 4, 4))
        poses[:, 0, 0], poses[:, 0, 1] = c, -s
        poses[:, 1, 0], poses[:, 1, 1] = s, c
        poses[:, 2, 2] = 1.0
        poses[:, 3, 3] = 1.0
        poses[:, 0, 3], poses[:, 1, 3] = offsets[:, 0], offsets[:, 1]
        return poses
