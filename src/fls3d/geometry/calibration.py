"""The paper's four-parameter FLS <-> 3D-sonar model, theta = (d_y, psi, s_r, s_alpha), and its projection.

A 3D-sonar point ``p = (x, y, z)`` (FRD, metres) maps to the FLS fan image as (ARCHITECTURE.md)::

    x_f = cos(psi) x - sin(psi) y
    y_f = sin(psi) x + cos(psi) y + d_y
    r = hypot(x_f, y_f),  alpha = atan2(y_f, x_f)
    r_px = h s_r r / range_max
    u = w/2 + r_px sin(s_alpha alpha),  v = h - r_px cos(s_alpha alpha)

The model drops ``z``: it uses the horizontal range. Identity is ``theta = (0, 0, 1, 1)``. ``psi`` is in radians
(positive turns +x towards +y, i.e. to starboard), ``d_y`` in metres, the scales are dimensionless.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry._validate import as_points, as_same_shape
from fls3d.geometry.errors import GeometryError
from fls3d.geometry.fan import FanGeometry
from fls3d.geometry.mount import MountPose

__all__ = [
    "TOML_KEYS",
    "TOML_TABLE",
    "Calibration",
    "Projection",
    "ThetaBlock",
    "inside_fan",
    "project_many",
    "project_points",
    "project_xy",
]

TOML_TABLE = "calibration_params"
"""Name of the authors' TOML table that holds theta."""

TOML_KEYS = ("dy", "psi", "radius_scale", "az_scale")
"""Keys of :data:`TOML_TABLE`, in theta order."""


@dataclass(frozen=True)
class Calibration:
    """theta of the paper's model.

    Attributes:
        dy: lateral offset d_y in metres (FLS frame, starboard positive).
        psi: yaw in radians (positive turns the 3D-sonar x axis towards starboard).
        s_r: range scale (dimensionless, > 0).
        s_alpha: azimuth scale (dimensionless, > 0).
        model: ``"paper"`` (theta alone) or ``"rigid6"`` (the full model of :mod:`fls3d.geometry.rigid6`: then
            ``pose`` is the FLS mount, the scales are the full model's and ``dy``/``psi`` its in-plane part).
        pose: the FLS mount for ``model="rigid6"``, ``None`` for ``"paper"``.
        held: for ``rigid6``, the names of the full model's parameters the data could not see, held at a
            measured mount or at 0 rather than estimated (:data:`~fls3d.geometry.RIGID6_NAMES`).
    """

    dy: float = 0.0
    psi: float = 0.0
    s_r: float = 1.0
    s_alpha: float = 1.0
    model: str = field(default="paper", kw_only=True)
    pose: MountPose | None = field(default=None, kw_only=True)
    held: tuple[str, ...] = field(default=(), kw_only=True)

    def __post_init__(self) -> None:
        values = (self.dy, self.psi, self.s_r, self.s_alpha)
        names = ("dy", "psi", "s_r", "s_alpha")
        for name, value in zip(names, values, strict=True):
            if not isinstance(value, int | float | np.floating | np.integer) or not math.isfinite(value):
                raise GeometryError(f"calibration {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.s_r <= 0 or self.s_alpha <= 0:
            raise GeometryError(f"calibration scales must be positive, got s_r={self.s_r}, s_alpha={self.s_alpha}")
        if self.model not in ("paper", "rigid6"):
            raise GeometryError(f"calibration model must be 'paper' or 'rigid6', got {self.model!r}")
        if (self.model == "rigid6") != isinstance(self.pose, MountPose):
            raise GeometryError("a 'rigid6' calibration needs a MountPose pose and a 'paper' one none")
        object.__setattr__(self, "held", tuple(str(name) for name in self.held))
        if self.held and self.model != "rigid6":
            raise GeometryError("only a 'rigid6' calibration has held parameters")

    @classmethod
    def identity(cls) -> Calibration:
        """theta = (0, 0, 1, 1): the two sonars coincide and the FLS display is unscaled."""
        return cls()

    @classmethod
    def from_array(cls, theta: ArrayLike) -> Calibration:
        """Build from ``[d_y, psi, s_r, s_alpha]`` (metres, radians, -, -)."""
        values = np.asarray(theta, dtype=np.float64).reshape(-1)
        if values.shape != (4,):
            raise GeometryError(f"theta must hold 4 values (dy, psi, s_r, s_alpha), got {values.size}")
        return cls(*(float(x) for x in values))

    def as_array(self) -> NDArray[np.float64]:
        """``[d_y, psi, s_r, s_alpha]`` as a float64 array of shape ``(4,)``."""
        return np.array([self.dy, self.psi, self.s_r, self.s_alpha], dtype=np.float64)

    def project(
        self, points: ArrayLike, fan: FanGeometry, *, range_crop: tuple[float, float] | None = None
    ) -> Projection:
        """Project 3D-sonar points into ``fan`` (:func:`project_points`, or the full model for ``rigid6``)."""
        if self.model == "rigid6":
            from fls3d.geometry.rigid6 import rigid6_from_calibration

            return rigid6_from_calibration(self).project(points, fan, range_crop=range_crop)
        return project_points(points, self, fan, range_crop=range_crop)

    def unproject(
        self, u: ArrayLike, v: ArrayLike, fan: FanGeometry
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Invert the projection: pixel ``(u, v)`` to the horizontal position ``(x, y)`` in the 3D-sonar frame.

        The model ignores ``z``, so a pixel fixes only the horizontal position (metres). Exact inverse of
        :meth:`project` for azimuths within ``pi / s_alpha``.
        """
        display_range, display_azimuth = fan.pixel_to_polar(u, v)
        r = display_range / self.s_r
        alpha = display_azimuth / self.s_alpha
        x_f = r * np.cos(alpha)
        y_f = r * np.sin(alpha) - self.dy
        c, s = math.cos(self.psi), math.sin(self.psi)
        return c * x_f + s * y_f, -s * x_f + c * y_f

    # --- the authors' TOML table -------------------------------------------------------------------------

    def to_toml_table(self) -> dict[str, float]:
        """The authors' ``[calibration_params]`` table: ``dy``, ``psi``, ``radius_scale``, ``az_scale``."""
        return dict(zip(TOML_KEYS, (self.dy, self.psi, self.s_r, self.s_alpha), strict=True))

    def to_toml(self) -> str:
        """TOML text with only the authors' ``[calibration_params]`` table, in their key order."""
        lines = [f"[{TOML_TABLE}]"]
        lines += [f"{key} = {value!r}" for key, value in self.to_toml_table().items()]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml_table(cls, table: Mapping[str, Any], *, source: str = "calibration") -> Calibration:
        """Build from a parsed ``[calibration_params]`` table; ``source`` names the file in error messages."""
        missing = [key for key in TOML_KEYS if key not in table]
        if missing:
            raise GeometryError(f"{source}: [{TOML_TABLE}] lacks {', '.join(missing)}")
        values = []
        for key in TOML_KEYS:
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise GeometryError(f"{source}: [{TOML_TABLE}] {key} must be a finite number, got {value!r}")
            values.append(float(value))
        try:
            return cls(*values)
        except GeometryError as error:
            raise GeometryError(f"{source}: {error}") from error

    @classmethod
    def from_toml(cls, text: str, *, source: str = "calibration") -> Calibration:
        """Parse TOML text holding a ``[calibration_params]`` table (other tables are ignored)."""
        try:
            document = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise GeometryError(f"{source}: not valid TOML ({error})") from error
        table = document.get(TOML_TABLE)
        if not isinstance(table, Mapping):
            raise GeometryError(f"{source}: no [{TOML_TABLE}] table")
        return cls.from_toml_table(table, source=source)


@dataclass(frozen=True)
class Projection:
    """Points projected into a fan image.

    Attributes:
        u: column in pixels, ``(N,)`` float64.
        v: row in pixels, ``(N,)`` float64.
        range_m: displayed range ``s_r * r`` in metres, ``(N,)``.
        azimuth: displayed azimuth ``s_alpha * alpha`` in radians, ``(N,)``.
        inside: ``(N,)`` bool, True where the point lands inside the fan, the image and the range crop (and,
            for the full model, the vertical aperture).
        elevation: ``(N,)`` elevation in the FLS frame (radians, positive down) for the full model, else None.
    """

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    range_m: NDArray[np.float64]
    azimuth: NDArray[np.float64]
    inside: NDArray[np.bool_]
    elevation: NDArray[np.float64] | None = None

    @property
    def uv(self) -> NDArray[np.float64]:
        """``(N, 2)`` pixel coordinates ``(u, v)``."""
        return np.stack([self.u, self.v], axis=1)

    def pixel_indices(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Integer ``(rows, cols)`` of the points that are ``inside``, for indexing an ``(h, w)`` image."""
        rows = np.floor(self.v[self.inside]).astype(np.intp)
        cols = np.floor(self.u[self.inside]).astype(np.intp)
        return rows, cols


@dataclass(frozen=True)
class ThetaBlock:
    """``(T, 4)`` thetas with their distinct poses and azimuth scales factored out, for :func:`project_many`.

    The scales do not change ``(x_f, y_f)``: ``hypot``/``arctan2`` need to run once per distinct ``(d_y, psi)``
    and ``sin``/``cos`` once per distinct ``(d_y, psi, s_alpha)``, which makes a grid over the scales nearly free.
    Build once with :meth:`of` and reuse for every frame that is scored with the same thetas.

    Attributes:
        thetas: ``(T, 4)`` float64 ``[d_y m, psi rad, s_r, s_alpha]``.
        pose_keys: ``(P, 2)`` distinct ``(d_y, psi)``.
        pose_index: ``(T,)`` row of ``pose_keys`` of each theta, or ``None`` when the poses are ``thetas[:, :2]``.
        angle_scale: ``(A, 1)`` ``s_alpha`` of each distinct ``(d_y, psi, s_alpha)``.
        angle_pose: ``(A,)`` row of ``pose_keys`` of each of those, or ``None`` when it is the identity.
        angle_index: ``(T,)`` row of ``angle_scale`` of each theta, or ``None`` when it is the identity.
    """

    thetas: NDArray[np.float64]
    pose_keys: NDArray[np.float64]
    pose_index: NDArray[np.intp] | None
    angle_scale: NDArray[np.float64]
    angle_pose: NDArray[np.intp] | None
    angle_index: NDArray[np.intp] | None

    @classmethod
    def of(cls, thetas: ArrayLike) -> ThetaBlock:
        """Factor ``(T, 4)`` (or ``(4,)``) thetas; unchecked beyond the shape (inner loops call it)."""
        values = np.asarray(thetas, dtype=np.float64)
        values = values.reshape(1, 4) if values.ndim == 1 else values
        if values.ndim != 2 or values.shape[1] != 4:
            raise GeometryError(f"thetas must be a (T, 4) array, got shape {np.shape(thetas)}")
        if values.shape[0] == 1:
            return cls(values, values[:, :2], None, values[:, 3:4], None, None)
        pose_keys, pose_index = np.unique(values[:, :2], axis=0, return_inverse=True)
        angle_keys, angle_index = np.unique(values[:, [0, 1, 3]], axis=0, return_inverse=True)
        lookup = {tuple(row): i for i, row in enumerate(pose_keys.tolist())}
        angle_pose = np.array([lookup[tuple(row)] for row in angle_keys[:, :2].tolist()], dtype=np.intp)
        return cls(
            thetas=values,
            pose_keys=pose_keys,
            pose_index=pose_index.reshape(-1),
            angle_scale=angle_keys[:, 2:3],
            angle_pose=angle_pose,
            angle_index=angle_index.reshape(-1),
        )


_FloatArray = NDArray[np.floating[Any]]


def _take(values: _FloatArray, index: NDArray[np.intp] | None) -> _FloatArray:
    return values if index is None else values[index]


_Coefficient = Any  # a Python float (one theta: numpy keeps the points' dtype) or a (K, 1) array of that dtype


def _coefficients(
    block: ThetaBlock, dtype: type[np.floating[Any]]
) -> tuple[_Coefficient, _Coefficient, _Coefficient, _Coefficient, _Coefficient]:
    """``(cos psi, sin psi, d_y, s_alpha, s_r)`` of the block's distinct keys, shaped to broadcast against points."""
    if block.thetas.shape[0] == 1:
        dy, yaw, s_r, s_alpha = (float(value) for value in block.thetas[0])
        return math.cos(yaw), math.sin(yaw), dy, s_alpha, s_r
    yaws = block.pose_keys[:, 1:2]
    return (
        np.cos(yaws).astype(dtype),
        np.sin(yaws).astype(dtype),
        block.pose_keys[:, 0:1].astype(dtype),
        block.angle_scale.astype(dtype),
        block.thetas[:, 2:3].astype(dtype),
    )


def project_many(
    x: _FloatArray, y: _FloatArray, thetas: ThetaBlock | ArrayLike, fan: FanGeometry
) -> tuple[_FloatArray, _FloatArray, _FloatArray, _FloatArray]:
    """The projection of ``n`` points under ``T`` thetas: the one implementation of the model (module docstring).

    Unchecked fast path for inner loops (optimisers, grid searches); :func:`project_xy` is its one-theta case and
    :func:`project_points` its checked form.

    Args:
        x, y: ``(n,)`` horizontal coordinates of the points in the 3D-sonar frame, metres; float32 input is
            computed in float32 (faster), float64 in float64.
        thetas: a :class:`ThetaBlock` or ``(T, 4)`` thetas ``[d_y m, psi rad, s_r, s_alpha]``.
        fan: the target fan.

    Returns:
        ``(u, v, display_range_m, display_azimuth_rad)``, each ``(T, n)`` of the dtype of ``x``; test them
        with :func:`inside_fan`.
    """
    block = thetas if isinstance(thetas, ThetaBlock) else ThetaBlock.of(thetas)
    dtype: type[np.floating[Any]] = np.float32 if x.dtype == np.float32 else np.float64
    c, s, dy, scale, range_scale = _coefficients(block, dtype)
    x_f = c * x - s * y
    y_f = s * x + c * y + dy
    radius = np.hypot(x_f, y_f)
    angle = scale * _take(np.arctan2(y_f, x_f), block.angle_pose)
    sin_a = _take(np.sin(angle), block.angle_index)
    cos_a = _take(np.cos(angle), block.angle_index)
    display_range = range_scale * _take(radius, block.pose_index)
    r_px = display_range * dtype(fan.pixels_per_metre)
    u = dtype(fan.w / 2) + r_px * sin_a
    v = dtype(fan.height) - r_px * cos_a
    if block.thetas.shape[0] == 1:  # scalar coefficients: (n,) results, made (1, n)
        return u[None], v[None], display_range[None], angle[None]
    return u, v, display_range, _take(angle, block.angle_index)


def inside_fan(
    u: _FloatArray,
    v: _FloatArray,
    display_range: _FloatArray,
    display_azimuth: _FloatArray,
    fan: FanGeometry,
    *,
    border_px: float = 0.0,
) -> NDArray[np.bool_]:
    """The one fan test of a projection: inside the fan's range and aperture and inside the image.

    ``range_min <= display_range < range_max`` (metres), ``|display_azimuth| <= hfov / 2`` (radians),
    ``0 <= u < w - border_px`` and ``0 <= v < h - border_px`` (pixels; a border of 1 keeps a bilinear
    lookup's right and lower neighbours inside the image). Arrays of any one shape; NaN is never inside.
    """
    inside: NDArray[np.bool_] = (display_range >= fan.range_min) & (display_range < fan.range_max)
    inside &= np.abs(display_azimuth) <= fan.half_fov
    inside &= (u >= 0) & (u < fan.w - border_px) & (v >= 0) & (v < fan.height - border_px)
    return inside


@overload
def project_xy(  # type: ignore[overload-overlap]  # numpy's array types overlap in their shape parameter
    x: NDArray[np.float32], y: NDArray[np.float32], theta: ArrayLike, fan: FanGeometry
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]: ...


@overload
def project_xy(
    x: NDArray[np.float64], y: NDArray[np.float64], theta: ArrayLike, fan: FanGeometry
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...


def project_xy(
    x: NDArray[np.floating[Any]], y: NDArray[np.floating[Any]], theta: ArrayLike, fan: FanGeometry
) -> tuple[NDArray[np.floating[Any]], NDArray[np.floating[Any]], NDArray[np.floating[Any]], NDArray[np.floating[Any]]]:
    """The one-theta case of :func:`project_many`, for points of any shape (unchecked, for inner loops).

    Args:
        x, y: horizontal coordinates of the points in the 3D-sonar frame, metres, same shape; float32 input
            is computed in float32 (faster), float64 in float64.
        theta: ``[d_y, psi, s_r, s_alpha]``.
        fan: the target fan.

    Returns:
        ``(u, v, display_range_m, display_azimuth_rad)``, each of the shape of ``x``.
    """
    shape = np.shape(x)
    u, v, display_range, display_azimuth = project_many(
        np.ravel(x), np.ravel(y), ThetaBlock.of(np.asarray(theta, dtype=np.float64).reshape(1, 4)), fan
    )
    return u.reshape(shape), v.reshape(shape), display_range.reshape(shape), display_azimuth.reshape(shape)


def project_points(
    points: ArrayLike,
    theta: Calibration | ArrayLike,
    fan: FanGeometry,
    *,
    range_crop: tuple[float, float] | None = None,
) -> Projection:
    """Project 3D-sonar points into the fan image with the paper's model.

    Args:
        points: ``(N, 3)`` (or ``(N, 2)``) points in the 3D-sonar frame (FRD), metres; ``z`` is ignored.
        theta: a :class:`Calibration` or ``[d_y, psi, s_r, s_alpha]``.
        fan: the FLS fan geometry.
        range_crop: optional ``(min, max)`` displayed range in metres; points outside are not ``inside``.

    Returns:
        A :class:`Projection`; ``inside`` marks points inside the fan's range and aperture, the image bounds
        and the crop. Non-finite points are never ``inside``.
    """
    xy = as_points(points, min_columns=2)
    calibration = theta if isinstance(theta, Calibration) else Calibration.from_array(theta)
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite points become NaN and are never inside
        u, v, display_range, display_azimuth = project_xy(xy[:, 0], xy[:, 1], calibration.as_array(), fan)
        inside = inside_fan(u, v, display_range, display_azimuth, fan)
    if range_crop is not None:
        low, high = as_same_shape(range_crop[0], range_crop[1], names=("range_crop min", "range_crop max"))
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise GeometryError(f"range_crop must be (min, max) metres with min < max, got {range_crop}")
        inside &= (display_range >= low) & (display_range <= high)
    return Projection(u=u, v=v, range_m=display_range, azimuth=display_azimuth, inside=inside)
