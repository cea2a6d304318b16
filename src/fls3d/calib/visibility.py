"""How much the FLS would hear each 3D-sonar point: per-point weights for drawing the projected cloud.

The 3D-15 returns one point per pixel of its range image whatever the surface's incidence, and it sees the faces
turned towards *it*; the FLS's echo falls off with incidence (its backscatter law), it hears nothing of a face
turned away from *it*, and its vertical beam weighs what lies off its axis. Drawn unweighted, the projected cloud
is therefore brighter than the FLS image where the 3D sonar looks at a surface the FLS meets at a grazing angle
(a slanted wall below the axis), and it holds faces the FLS cannot see (the port face of a block when the FLS sits
to starboard): a bias that both sonars' geometry fixes, not the image noise (docs/design/calib.md, "Walls and
hulls, session 6" and "Issue 10 floor scenes, session 6").

Per frame (theta-independent, cached while the frame's context lives) every selected point gets a surface normal
from the principal axes of its ``k`` nearest neighbours (3D, the 3D sonar's FRD frame), turned towards the 3D sonar
(the only side it can have seen), and the area it stands for: a 3D-15 pixel covers ``r^2 / cos(i_3d)`` of surface
(``r`` its range, ``i_3d`` the 3D sonar's own incidence, capped); the ``r^2`` cancels against the FLS's time-varied
gain, so ``1 / cos(i_3d)`` remains. Per theta (cheap: dot products with cached products) the FLS's origin in the
cloud's horizontal frame follows from ``d_y`` and ``psi`` (the paper's model puts both sonars at one pitch, so the
FLS looks along the 3D sonar's horizontal axis; its height above the 3D sonar, which the model cannot estimate, is
a mount measurement, ``LossSettings.visibility_fls_height_m``, 0 by default), and the weight is

    w = area * max(0, cos i_fls)^k * b(e),   b(e) = exp(-ln 2 (2 e / vfov)^2)

with ``i_fls`` the angle between the normal and the ray back to the FLS (``cos i_fls <= 0``: a face turned away,
weight 0) and ``e`` the point's elevation seen from the FLS. ``cos^k`` is a generic backscatter law (``k = 2`` is
Lambert's law for backscatter, intensity ``mu cos^2 i``); a real sensor and seabed would need their measured
angular response (the law of the material: rough rock flatter, smooth steel steeper) and the FLS's measured
vertical beam pattern, which the vendor's data sheet gives only as a -3 dB width. Every factor lies in [0, 1]
except the area's (at most ``_MAX_AREA_FACTOR``); the loss hook (:func:`fls3d.calib.losses.loss_inputs`)
normalises them to mean 1 over the points inside the fan, so the raster keeps the unweighted one's level.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fls3d.calib.errors import CalibrationError

if TYPE_CHECKING:
    from fls3d.calib.context import FrameContext

__all__ = [
    "SurfaceSamples",
    "fls_origin",
    "frame_surface",
    "incidence_cosine",
    "surface_normals",
    "surface_samples",
    "visibility_weights",
]

# A 3D-15 pixel at grazing incidence stands for a long strip of surface; the cap keeps a few grazing points
# (whose normals are the least certain) from dominating the raster.
_MAX_AREA_FACTOR = 4.0


@dataclass(frozen=True)
class SurfaceSamples:
    """The theta-independent part of the visibility weights of one cloud.

    Attributes:
        xyz: ``(N, 3)`` float64 points (3D-sonar FRD frame, metres).
        normals: ``(N, 3)`` float64 unit surface normals, turned towards the 3D sonar (``n . p <= 0``).
        area: ``(N,)`` float64 surface each point stands for relative to a face-on pixel at the same range,
            ``1 / cos(i_3d)`` (capped at ``_MAX_AREA_FACTOR``): the ``r^2`` of the 3D-15 pixel's footprint cancels
            against the FLS's time-varied gain when the two sonars sit close together.
    """

    xyz: NDArray[np.float64]
    normals: NDArray[np.float64]
    area: NDArray[np.float64]

    @cached_property
    def normal_dot_point(self) -> NDArray[np.float64]:
        """``(N,)`` ``n . p`` of every point."""
        dot: NDArray[np.float64] = np.einsum("ni,ni->n", self.normals, self.xyz)
        return dot

    @cached_property
    def horizontal_sq(self) -> NDArray[np.float64]:
        """``(N,)`` ``x^2 + y^2`` of every point."""
        return self.xyz[:, 0] ** 2 + self.xyz[:, 1] ** 2


def surface_normals(xyz: NDArray[np.float64], *, neighbours: int = 12) -> NDArray[np.float64]:
    """``(N, 3)`` unit normals of the surface through each point of ``xyz`` (``(N, 3)`` metres, FRD).

    The normal is the direction of least spread of the point's ``neighbours`` nearest neighbours (itself
    included): principal component analysis of their covariance. It is turned towards the origin (the 3D sonar,
    which can only have seen the side facing it). A cloud with fewer than 3 points gets normals along the rays.

    Raises:
        CalibrationError: ``xyz`` is not a finite ``(N, 3)`` array or ``neighbours < 3``.
    """
    points = np.asarray(xyz, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise CalibrationError(f"surface normals need finite (N, 3) points in metres, got shape {points.shape}")
    if neighbours < 3:
        raise CalibrationError(f"surface normals need at least 3 neighbours, got {neighbours}")
    count = points.shape[0]
    towards_sonar: NDArray[np.float64] = -points / np.maximum(np.linalg.norm(points, axis=1), 1e-12)[:, None]
    if count < 3:
        return towards_sonar
    k = min(neighbours, count)
    _, index = cKDTree(points).query(points, k=k)
    local = points[index]  # (N, k, 3)
    local -= local.mean(axis=1, keepdims=True)
    # the six distinct products one by one: about twice as fast as one einsum over (N, k, 3) x (N, k, 3)
    covariance = np.empty((count, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            covariance[:, i, j] = np.einsum("nk,nk->n", local[:, :, i], local[:, :, j])
            covariance[:, j, i] = covariance[:, i, j]
    _, vectors = np.linalg.eigh(covariance)  # ascending eigenvalues: column 0 is the least spread
    normals = vectors[:, :, 0]
    flip = np.einsum("ni,ni->n", normals, towards_sonar) < 0
    normals[flip] *= -1.0
    return np.ascontiguousarray(normals)


def surface_samples(xyz: NDArray[np.float64], *, neighbours: int = 12) -> SurfaceSamples:
    """The :class:`SurfaceSamples` of a cloud (``(N, 3)`` FRD metres): normals and the area per point."""
    points = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64))
    normals = surface_normals(points, neighbours=neighbours)
    distance = np.linalg.norm(points, axis=1)
    cos_own = np.abs(np.einsum("ni,ni->n", normals, points)) / np.maximum(distance, 1e-12)
    # r^2 of the 3D-15's pixel footprint cancels against the FLS's time-varied gain (both sonars about one place)
    area = 1.0 / np.maximum(cos_own, 1.0 / _MAX_AREA_FACTOR)
    return SurfaceSamples(xyz=points, normals=normals, area=area)


def fls_origin(theta: NDArray[np.float64]) -> tuple[float, float]:
    """The FLS's origin ``(x, y)`` in the 3D sonar's horizontal frame (metres) under ``theta = [d_y, psi, ...]``.

    The paper's model maps a point to ``R(psi) (x, y) + (0, d_y)`` in the FLS's frame; the FLS's origin is the
    point mapped to ``(0, 0)``: ``-R(psi)^T (0, d_y) = (-d_y sin psi, -d_y cos psi)``.
    """
    dy, psi = float(theta[0]), float(theta[1])
    return -dy * math.sin(psi), -dy * math.cos(psi)


def incidence_cosine(samples: SurfaceSamples, origin: tuple[float, float, float]) -> NDArray[np.float64]:
    """``(N,)`` cosine of each point's incidence seen from ``origin`` (``(x, y, z)`` metres, the 3D sonar's frame):
    ``n . (origin - p) / |origin - p|``; negative for a face turned away from ``origin``."""
    ray = np.asarray(origin, dtype=np.float64)[None, :] - samples.xyz
    length = np.maximum(np.linalg.norm(ray, axis=1), 1e-12)
    cosine: NDArray[np.float64] = np.einsum("ni,ni->n", samples.normals, ray) / length
    return cosine


def visibility_weights(
    samples: SurfaceSamples,
    theta: NDArray[np.float64],
    *,
    exponent: float,
    vfov: float | None,
    area: bool = True,
    fls_height: float = 0.0,
) -> NDArray[np.float64]:
    """``(N,)`` non-negative weight of each point: how strongly the FLS under ``theta`` would hear it.

    Args:
        samples: the cloud's :class:`SurfaceSamples`.
        theta: ``[d_y m, psi rad, s_r, s_alpha]``; only ``d_y`` and ``psi`` (where the FLS sits) matter.
        exponent: ``k`` of the backscatter law ``max(0, cos i)^k`` (0: back-face cull only).
        vfov: the FLS's full vertical aperture (radians, the -3 dB width of its beam); ``None``: no beam pattern.
        area: multiply by the surface area each point stands for (``SurfaceSamples.area``).
        fls_height: how far the FLS sits above the 3D sonar (metres along the 3D sonar's ``-z``): a mount
            measurement the paper's model cannot estimate (it drops z); it moves the rays and the beam's centre.

    See the module docstring for the law and what a real sensor would need.
    """
    if not exponent >= 0 or not math.isfinite(exponent):
        raise CalibrationError(f"the backscatter exponent must be a finite number >= 0, got {exponent}")
    x0, y0 = fls_origin(theta)
    # |o - p|^2 and n . (o - p) from the frame's cached products (o = (x0, y0, 0)): a few passes over N values
    along = x0 * samples.xyz[:, 0] + y0 * samples.xyz[:, 1]
    horizontal_sq = np.maximum(samples.horizontal_sq - 2.0 * along + (x0 * x0 + y0 * y0), 1e-24)
    z0 = -fls_height
    facing = x0 * samples.normals[:, 0] + y0 * samples.normals[:, 1] + z0 * samples.normals[:, 2]
    facing -= samples.normal_dot_point
    below = samples.xyz[:, 2] - z0  # the point's depth below the FLS
    cosine = facing / np.sqrt(horizontal_sq + below * below)
    weight = np.maximum(cosine, 0.0)
    if exponent != 1.0:
        weight **= exponent
    weight[cosine <= 0] = 0.0  # 0^0 is 1: a face turned away weighs nothing whatever the law
    if vfov is not None:
        elevation = np.arctan2(np.abs(below), np.sqrt(horizontal_sq))
        weight *= np.exp((-4.0 * math.log(2.0) / (vfov * vfov)) * elevation * elevation)
    if area:
        weight *= samples.area
    return weight


_SAMPLES: dict[int, tuple[weakref.ref[FrameContext], SurfaceSamples]] = {}


def frame_surface(context: FrameContext, *, neighbours: int) -> SurfaceSamples:
    """The :class:`SurfaceSamples` of the frame's selected points (built on first use, kept while it lives)."""
    cached = _SAMPLES.get(id(context))
    if cached is not None and cached[0]() is context and cached[1].xyz.shape[0] == context.x.shape[0]:
        return cached[1]
    z = context.selection.z
    if z is None:
        raise CalibrationError(f"frame {context.index}: the visibility weights need the selected points' z")
    samples = surface_samples(np.column_stack([context.x, context.y, z]), neighbours=neighbours)
    key = id(context)
    _SAMPLES[key] = (weakref.ref(context, lambda _ref: _SAMPLES.pop(key, None)), samples)
    return samples
