"""The full FLS model ``rigid6``: a 6-DoF mount, slant range, a vertical aperture and the display's two scales.

A 3D-sonar point ``p`` (FRD, metres) is expressed in the FLS frame of a :class:`~fls3d.geometry.MountPose`
``(t, R)`` as ``p_f = R^T (p - t)``; the FLS measures::

    r = |p_f|                                  (slant range, metres)
    alpha = atan2(y_f, x_f)                    (azimuth, starboard positive, radians)
    e = atan2(z_f, hypot(x_f, y_f))            (elevation, positive down, radians; not resolved by the image)

and draws it at displayed range ``s_r r`` and azimuth ``s_alpha alpha`` on the fan (apex bottom centre, range
up, starboard right). A point is imaged only where ``|e| <= vfov / 2`` (the vertical aperture) and the displayed
polar position lies inside the fan.

The paper's model is the special case of a mount in the 3D sonar's horizontal plane (``z = roll = pitch = 0``)
and no forward offset, seen for points in that plane (``z = 0``), where slant and horizontal range agree:
``theta = (d_y, psi, s_r, s_alpha)`` is the mount ``yaw = -psi``, ``(x, y) = -(d_y sin psi, d_y cos psi)``
(:func:`rigid6_from_theta` with no measured mount). The paper's model ignores the aperture.

Conversions: :func:`rigid6_from_theta` (a full pose from a 4-parameter theta plus a measured mount),
:func:`theta_in_plane` (the in-plane part of a pose, exact for the special case) and :func:`fit_theta` (the best
4-parameter fit of a full model, least squares over given points).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from fls3d.geometry._validate import as_points, as_same_shape
from fls3d.geometry.calibration import Calibration, Projection, inside_fan, project_points, project_xy
from fls3d.geometry.errors import GeometryError
from fls3d.geometry.fan import FanGeometry
from fls3d.geometry.mount import POSE_NAMES, MountPose
from fls3d.geometry.transforms import rotation_rpy

__all__ = [
    "MODEL_NAMES",
    "RIGID6_NAMES",
    "Rigid6",
    "calibration_from_rigid6",
    "fit_theta",
    "project_rigid6",
    "rigid6_from_calibration",
    "rigid6_from_theta",
    "theta_in_plane",
]

MODEL_NAMES = ("paper", "rigid6")
"""Projection models a :class:`~fls3d.geometry.Calibration` can carry."""

RIGID6_NAMES = (*POSE_NAMES, "s_r", "s_alpha")
"""The eight parameters of the full model in :meth:`Rigid6.as_array` order (m, m, m, rad, rad, rad, -, -)."""


@dataclass(frozen=True)
class Rigid6:
    """The full model: the FLS mount and the display's range and azimuth scales.

    Attributes:
        pose: the FLS pose in the 3D-sonar frame (:class:`~fls3d.geometry.MountPose`).
        s_r: range scale (dimensionless, > 0): displayed range = ``s_r`` x slant range.
        s_alpha: azimuth scale (dimensionless, > 0): displayed azimuth = ``s_alpha`` x azimuth.
    """

    pose: MountPose = field(default_factory=MountPose)
    s_r: float = 1.0
    s_alpha: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.pose, MountPose):
            raise GeometryError(f"rigid6 pose must be a MountPose, got {type(self.pose).__name__}")
        for name in ("s_r", "s_alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
                raise GeometryError(f"rigid6 {name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise GeometryError(f"rigid6 {name} must be a positive finite number, got {value!r}")
            object.__setattr__(self, name, float(value))

    @classmethod
    def from_array(cls, values: ArrayLike) -> Rigid6:
        """Build from ``[x, y, z, roll, pitch, yaw, s_r, s_alpha]`` (:data:`RIGID6_NAMES`)."""
        array = np.asarray(values, dtype=np.float64).reshape(-1)
        if array.shape != (8,):
            raise GeometryError(f"rigid6 needs 8 values ({', '.join(RIGID6_NAMES)}), got {array.size}")
        return cls(MountPose.from_array(array[:6]), float(array[6]), float(array[7]))

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, z, roll, pitch, yaw, s_r, s_alpha]`` as float64 ``(8,)``."""
        return np.concatenate([self.pose.as_array(), [self.s_r, self.s_alpha]])

    def project(
        self,
        points: ArrayLike,
        fan: FanGeometry,
        *,
        range_crop: tuple[float, float] | None = None,
        aperture: float | None = None,
    ) -> Projection:
        """Project ``(N, 3)`` 3D-sonar points (FRD, metres) into ``fan``.

        ``aperture`` is the half-height of the vertical aperture in radians (default ``fan.vfov / 2``, the
        nominal -3 dB one; a sonar still hears strong echoes somewhat beyond it).

        Returns:
            A :class:`~fls3d.geometry.Projection` whose ``elevation`` holds each point's elevation in the FLS
            frame (radians, positive down); ``inside`` is True where the point lies inside the vertical aperture,
            the fan, the image and ``range_crop`` (displayed range, metres). Non-finite points are never inside.
        """
        xyz = as_points(points, min_columns=3)[:, :3]
        half_height = fan.vfov / 2 if aperture is None else float(aperture)
        if not (math.isfinite(half_height) and 0 < half_height < math.pi / 2):
            raise GeometryError(f"aperture must be a half-height in (0, pi/2) radians, got {aperture!r}")
        with np.errstate(invalid="ignore", over="ignore"):
            u, v, display_range, display_azimuth, elevation = project_rigid6(xyz, self.as_array(), fan)
            inside = inside_fan(u, v, display_range, display_azimuth, fan)
            inside &= np.abs(elevation) <= half_height
        if range_crop is not None:
            low, high = as_same_shape(range_crop[0], range_crop[1], names=("range_crop min", "range_crop max"))
            if not (np.isfinite(low) and np.isfinite(high) and low < high):
                raise GeometryError(f"range_crop must be (min, max) metres with min < max, got {range_crop}")
            inside &= (display_range >= low) & (display_range <= high)
        return Projection(u=u, v=v, range_m=display_range, azimuth=display_azimuth, inside=inside, elevation=elevation)

    def unproject(self, u: ArrayLike, v: ArrayLike, elevation: ArrayLike, fan: FanGeometry) -> NDArray[np.float64]:
        """The 3D-sonar point (FRD, metres) drawn at pixel ``(u, v)`` from elevation ``elevation`` (radians, down).

        Shapes broadcast; returns ``(..., 3)``. Exact inverse of :meth:`project` for azimuths within
        ``pi / s_alpha``.
        """
        display_range, display_azimuth = fan.pixel_to_polar(u, v)
        elev = np.asarray(elevation, dtype=np.float64)
        r = display_range / self.s_r
        alpha = display_azimuth / self.s_alpha
        r, alpha, elev = np.broadcast_arrays(r, alpha, elev)
        cos_e = np.cos(elev)
        in_fls = np.stack([r * cos_e * np.cos(alpha), r * cos_e * np.sin(alpha), r * np.sin(elev)], axis=-1)
        pose = self.pose
        rotation = rotation_rpy(pose.roll, pose.pitch, pose.yaw)
        result: NDArray[np.float64] = in_fls @ rotation.T + np.array([pose.x, pose.y, pose.z])
        return result


def project_rigid6(
    points: NDArray[np.float64], params: ArrayLike, fan: FanGeometry
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Unchecked fast path of the full projection for inner loops (optimisers).

    Args:
        points: ``(N, 3)`` float64 points in the 3D-sonar frame (FRD), metres.
        params: ``[x, y, z, roll, pitch, yaw, s_r, s_alpha]`` (:data:`RIGID6_NAMES`).
        fan: the target fan.

    Returns:
        ``(u, v, display_range_m, display_azimuth_rad, elevation_rad)``, each ``(N,)``; no inside test.
    """
    x, y, z, roll, pitch, yaw, s_r, s_alpha = (float(value) for value in np.asarray(params).reshape(8))
    rotation = rotation_rpy(roll, pitch, yaw)
    in_fls = (points - np.array([x, y, z])) @ rotation
    x_f, y_f, z_f = in_fls[:, 0], in_fls[:, 1], in_fls[:, 2]
    horizontal = np.hypot(x_f, y_f)
    display_range = s_r * np.hypot(horizontal, z_f)
    display_azimuth = s_alpha * np.arctan2(y_f, x_f)
    elevation = np.arctan2(z_f, horizontal)
    r_px = display_range * fan.pixels_per_metre
    u = fan.w / 2 + r_px * np.sin(display_azimuth)
    v = fan.height - r_px * np.cos(display_azimuth)
    return u, v, display_range, display_azimuth, elevation


def rigid6_from_theta(theta: Calibration, mount: MountPose | None = None) -> Rigid6:
    """A full model from a 4-parameter theta plus what a tape measure gives of the rest.

    theta fixes what it can see: the yaw (``-psi``), the lateral offset and the two scales. The measured
    ``mount`` supplies what the paper's model cannot see: the forward offset ``x``, the height ``z``, ``roll`` and
    ``pitch`` (its ``y`` and ``yaw`` are ignored). ``y`` is then chosen so that the in-plane part of the pose
    reproduces theta's ``d_y`` exactly (:func:`theta_in_plane` of the result returns ``theta``). Without a mount,
    ``x = -d_y sin psi`` and the result is the paper's special case.
    """
    if not isinstance(theta, Calibration):
        raise GeometryError(f"theta must be a Calibration, got {type(theta).__name__}")
    c, s = math.cos(theta.psi), math.sin(theta.psi)
    if mount is None:
        x, z, roll, pitch = -s * theta.dy, 0.0, 0.0, 0.0
    else:
        if not isinstance(mount, MountPose):
            raise GeometryError(f"mount must be a MountPose, got {type(mount).__name__}")
        x, z, roll, pitch = mount.x, mount.z, mount.roll, mount.pitch
    y = -(theta.dy + s * x) / c
    pose = MountPose(x=x, y=y, z=z, roll=roll, pitch=pitch, yaw=-theta.psi)
    return Rigid6(pose=pose, s_r=theta.s_r, s_alpha=theta.s_alpha)


def theta_in_plane(model: Rigid6) -> Calibration:
    """The in-plane part of a full model as a paper theta: ``psi = -yaw``, ``d_y = -(sin psi x + cos psi y)``.

    Exact (same pixels) for the paper's special case on points with ``z = 0``; otherwise only the start of
    :func:`fit_theta`. The forward offset, height, roll and pitch are dropped.
    """
    psi = -model.pose.yaw
    dy = -(math.sin(psi) * model.pose.x + math.cos(psi) * model.pose.y)
    return Calibration(dy=dy, psi=psi, s_r=model.s_r, s_alpha=model.s_alpha)


def fit_theta(
    model: Rigid6, points: ArrayLike, fan: FanGeometry, *, initial: Calibration | None = None
) -> tuple[Calibration, NDArray[np.float64]]:
    """The best 4-parameter theta for a full model: least squares in pixels over the points it images.

    Args:
        model: the full model (the truth being approximated).
        points: ``(N, 3)`` 3D-sonar points (FRD, metres); those ``model`` does not image are ignored, at least 4
            must remain.
        fan: the fan.
        initial: start of the fit (default :func:`theta_in_plane`).

    Returns:
        ``(theta, residual_px)``: the fitted calibration and the ``(n,)`` pixel distance between the two
        projections of each imaged point.
    """
    projection = model.project(points, fan)
    xyz = as_points(points, min_columns=3)[projection.inside, :3]
    if xyz.shape[0] < 4:
        raise GeometryError(f"fit_theta needs at least 4 points the model images, got {xyz.shape[0]}")
    target_u, target_v = projection.u[projection.inside], projection.v[projection.inside]
    start = initial if initial is not None else theta_in_plane(model)
    x, y = xyz[:, 0], xyz[:, 1]

    def residuals(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        u, v, _, _ = project_xy(x, y, theta, fan)
        return np.concatenate([u - target_u, v - target_v])

    result = least_squares(residuals, start.as_array(), method="lm", x_scale=[0.1, 0.05, 0.05, 0.05])
    fitted = Calibration.from_array(result.x)
    paper = project_points(xyz, fitted, fan)
    return fitted, np.hypot(paper.u - target_u, paper.v - target_v)


def calibration_from_rigid6(model: Rigid6, *, held: Sequence[str] = ()) -> Calibration:
    """A ``model="rigid6"`` :class:`~fls3d.geometry.Calibration`: its theta fields hold :func:`theta_in_plane`;
    ``held`` names the parameters that were held rather than estimated."""
    unknown = sorted(set(held) - set(RIGID6_NAMES))
    if unknown:
        raise GeometryError(f"held names unknown rigid6 parameters: {', '.join(unknown)}")
    plane = theta_in_plane(model)
    return Calibration(
        dy=plane.dy,
        psi=plane.psi,
        s_r=model.s_r,
        s_alpha=model.s_alpha,
        model="rigid6",
        pose=model.pose,
        held=tuple(name for name in RIGID6_NAMES if name in set(held)),
    )


def rigid6_from_calibration(calibration: Calibration, *, mount: MountPose | None = None) -> Rigid6:
    """The full model of a calibration: its own for ``model="rigid6"``, else :func:`rigid6_from_theta`."""
    if calibration.model == "rigid6":
        assert calibration.pose is not None
        return Rigid6(pose=calibration.pose, s_r=calibration.s_r, s_alpha=calibration.s_alpha)
    return rigid6_from_theta(Calibration(calibration.dy, calibration.psi, calibration.s_r, calibration.s_alpha), mount)
