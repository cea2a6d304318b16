"""The sensor rig: where the two sonars sit on the vehicle, how the FLS displays an echo, and the best theta.

Frames (all FRD): the *vehicle* frame is level; the *3D-sonar* frame sits at its origin pitched down by the
rig's tilt; the *FLS* frame follows from theta (paper geometry) or from theta plus an extra offset and rotation
(physical geometry). ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from fls3d.geometry import Calibration, FanGeometry, invert, make_pose, project_xy
from fls3d.sim.config import GeometryMode, RigConfig
from fls3d.sim.errors import SimulationError

__all__ = ["FlsDisplay", "fit_calibration", "fls_display", "sonar3d_to_fls", "vehicle_to_sonar3d"]


@dataclass(frozen=True)
class FlsDisplay:
    """How the FLS places an echo from a point ``p_f`` of its own frame on its fan.

    ``range = range_scale * (hypot(x_f, y_f) if not slant_range else |p_f|)`` and
    ``azimuth = azimuth_scale * atan2(y_f, x_f)``. The paper's model is ``slant_range=False`` with
    ``(range_scale, azimuth_scale) = (s_r, s_alpha)``.
    """

    range_scale: float = 1.0
    azimuth_scale: float = 1.0
    slant_range: bool = False

    def __post_init__(self) -> None:
        for name in ("range_scale", "azimuth_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SimulationError(f"FLS display {name} must be > 0, got {value}")

    def polar(self, points_fls: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Displayed ``(range_m, azimuth_rad)`` of ``(N, 3)`` points in the FLS frame."""
        x, y, z = points_fls[:, 0], points_fls[:, 1], points_fls[:, 2]
        distance = np.sqrt(x * x + y * y + z * z) if self.slant_range else np.hypot(x, y)
        return self.range_scale * distance, self.azimuth_scale * np.arctan2(y, x)


def vehicle_to_sonar3d(rig: RigConfig) -> NDArray[np.float64]:
    """``T_vehicle_sonar3d`` (4 x 4): the 3D sonar at the vehicle origin, pitched down by ``rig.tilt``."""
    return make_pose((0.0, 0.0, 0.0), pitch=-rig.tilt)


def sonar3d_to_fls(
    theta: Calibration, rig: RigConfig, mode: GeometryMode, *, lift_m: float = 0.0
) -> NDArray[np.float64]:
    """``T_fls_sonar3d`` (4 x 4, ``p_fls = T @ p_sonar3d``).

    Paper geometry: ``[Rz(psi) | (0, d_y, lift_m)]``, the paper's in-plane transform with the FLS lifted by
    ``lift_m`` along the 3D sonar's -z (a parallax the paper's model, which drops z, does not see). Physical
    geometry: that FLS origin moved by ``rig.physical_dz`` along the 3D sonar's z axis and its axes turned by
    ``rig.physical_roll`` and ``rig.physical_pitch``.
    """
    c, s = math.cos(theta.psi), math.sin(theta.psi)
    paper = np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, theta.dy], [0.0, 0.0, 1.0, lift_m], [0.0, 0.0, 0.0, 1.0]])
    if mode == "paper":
        return paper
    if mode != "physical":
        raise SimulationError(f"geometry mode must be 'paper' or 'physical', got {mode!r}")
    fls_in_sonar3d = invert(paper)
    fls_in_sonar3d[2, 3] += rig.physical_dz
    fls_in_sonar3d = fls_in_sonar3d @ make_pose(roll=rig.physical_roll, pitch=rig.physical_pitch)
    return invert(fls_in_sonar3d)


def fls_display(theta: Calibration, mode: GeometryMode) -> FlsDisplay:
    """The FLS display of a geometry mode: theta's scales, horizontal range (paper) or slant range (physical)."""
    return FlsDisplay(range_scale=theta.s_r, azimuth_scale=theta.s_alpha, slant_range=mode == "physical")


def fit_calibration(
    points_sonar3d: NDArray[np.float64],
    uv: NDArray[np.float64],
    fan: FanGeometry,
    *,
    initial: Calibration,
) -> Calibration:
    """The theta whose projection of ``points_sonar3d`` best matches their true pixels (least squares).

    Args:
        points_sonar3d: ``(N, 3)`` points in the 3D-sonar frame, metres (N >= 4).
        uv: ``(N, 2)`` pixels where the FLS really draws them.
        fan: the fan the pixels belong to.
        initial: starting point (the nominal theta).

    Returns:
        The calibration minimising the sum of squared pixel residuals (scipy ``least_squares``, trust region).
    """
    if points_sonar3d.ndim != 2 or points_sonar3d.shape[1] != 3 or points_sonar3d.shape[0] < 4:
        raise SimulationError(f"fit needs (N >= 4, 3) points, got shape {points_sonar3d.shape}")
    if uv.shape != (points_sonar3d.shape[0], 2):
        raise SimulationError(f"fit needs (N, 2) pixels matching the points, got shape {uv.shape}")
    x, y = points_sonar3d[:, 0], points_sonar3d[:, 1]

    def residuals(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        u, v, _, _ = project_xy(x, y, theta, fan)
        return np.concatenate([u - uv[:, 0], v - uv[:, 1]])

    result = least_squares(residuals, initial.as_array(), method="trf", x_scale=[0.1, 0.05, 0.05, 0.05])
    return Calibration.from_array(result.x)
