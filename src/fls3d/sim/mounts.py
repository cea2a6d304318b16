"""Real FLS mounts for the physical geometry: random mounts in the ranges of real rigs, scenes of varied object
heights, and the true full model of a simulated recording.

Issue 13 ranges: the FLS pitched up to 15 deg differently from the 3D sonar, 0-0.3 m above or below it, rolled up
to 5 deg; the lateral offset and yaw of the paper's model (up to 0.3 m and 5 deg) and a forward offset up to
0.1 m come on top.
"""

from __future__ import annotations

import math

import numpy as np

from fls3d.data import Truth
from fls3d.geometry import MountPose, Rigid6
from fls3d.sim.config import BoxSpec
from fls3d.sim.errors import SimulationError

__all__ = ["random_mount", "true_model", "varied_height_boxes"]


def random_mount(
    rng: np.random.Generator,
    *,
    pitch_max: float = math.radians(15.0),
    z_max: float = 0.3,
    roll_max: float = math.radians(5.0),
    y_max: float = 0.3,
    yaw_max: float = math.radians(5.0),
    x_max: float = 0.1,
) -> MountPose:
    """A mount drawn uniformly within the given bounds (metres, radians): each component in ``[-max, max]``."""
    bounds = np.array([x_max, y_max, z_max, roll_max, pitch_max, yaw_max], dtype=np.float64)
    if not (np.isfinite(bounds).all() and (bounds >= 0).all() and pitch_max < math.pi / 2):
        raise SimulationError(f"random_mount bounds must be finite, >= 0, pitch below pi/2, got {bounds.tolist()}")
    return MountPose.from_array(rng.uniform(-bounds, bounds))


def varied_height_boxes(rng: np.random.Generator, *, count: int = 3) -> tuple[BoxSpec, ...]:
    """``count`` boxes 0.1-0.6 m high (some raised up to 0.2 m off the floor) 1.8-3.5 m ahead, within +-35 deg, so a
    scene holds objects whose tops sit at different heights besides the cinder blocks."""
    if count < 0:
        raise SimulationError(f"varied_height_boxes count must be >= 0, got {count}")
    boxes = []
    for _ in range(count):
        distance = rng.uniform(1.8, 3.5)
        bearing = rng.uniform(math.radians(-35.0), math.radians(35.0))
        boxes.append(
            BoxSpec(
                x=float(distance * math.cos(bearing)),
                y=float(distance * math.sin(bearing)),
                length=float(rng.uniform(0.25, 0.5)),
                width=float(rng.uniform(0.2, 0.4)),
                height=float(rng.uniform(0.1, 0.6)),
                yaw=float(rng.uniform(-math.pi, math.pi)),
                elevation=float(rng.choice([0.0, rng.uniform(0.05, 0.2)])),
            )
        )
    return tuple(boxes)


def true_model(truth: Truth) -> Rigid6:
    """The exact full model of a physical-geometry recording: its mount (``truth.sonar3d_to_fls``) and the display
    scales of the simulated FLS (the settings' theta scales; ``truth.calibration`` is only the best 4-parameter fit).

    Raises:
        SimulationError: paper geometry (its FLS draws horizontal range: no full model reproduces it exactly) or
            settings without the theta scales.
    """
    if truth.geometry_mode != "physical":
        raise SimulationError(f"true_model needs a physical-geometry recording, got {truth.geometry_mode!r}")
    theta = truth.settings.get("theta")
    if not isinstance(theta, dict) or "s_r" not in theta or "s_alpha" not in theta:
        raise SimulationError("true_model: the truth settings lack theta's display scales (s_r, s_alpha)")
    pose = MountPose.from_sonar3d_to_fls(truth.sonar3d_to_fls)
    return Rigid6(pose=pose, s_r=float(theta["s_r"]), s_alpha=float(theta["s_alpha"]))
