"""Clouds coloured by the FLS echo: each 3D-sonar point gets the FLS intensity where the full model draws it.

A point gets an intensity only where the FLS can have seen it: inside the vertical aperture (by default 1.5 x
the nominal -3 dB one, :data:`APERTURE_FACTOR`), the fan and the image (:meth:`fls3d.geometry.Rigid6.project`).
The image is sampled bilinearly at the projected pixel, so the value is the fan's grey level (0-255, float) at
the point's continuous position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.features import as_grey
from fls3d.features.errors import FeatureError
from fls3d.fusion.errors import FusionError
from fls3d.geometry import FanGeometry, Rigid6

__all__ = ["APERTURE_FACTOR", "FlsSamples", "sample_fls", "sample_image"]


@dataclass(frozen=True)
class FlsSamples:
    """The FLS echo at each point of a cloud.

    Attributes:
        intensity: ``(N,)`` float32 grey level (0-255) at each point's projection; NaN where ``inside`` is False.
        inside: ``(N,)`` bool, True where the point lies inside the FLS aperture, fan and image.
        u, v: ``(N,)`` float64 projected pixel coordinates (meaningful where ``inside``).
        elevation: ``(N,)`` float64 elevation of each point in the FLS frame, radians, positive down.
    """

    intensity: NDArray[np.float32]
    inside: NDArray[np.bool_]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    elevation: NDArray[np.float64]


def sample_image(image: NDArray[np.generic], u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float32]:
    """Bilinear sample of a ``(H, W)`` image at continuous pixels ``(u, v)`` (pixel ``(i, j)`` spans
    ``[j, j+1) x [i, i+1)``, its value sits at the centre); positions are clamped to the image."""
    grey = np.asarray(image, dtype=np.float32)
    height, width = grey.shape
    x = np.clip(u - 0.5, 0.0, width - 1.0)
    y = np.clip(v - 0.5, 0.0, height - 1.0)
    col0 = np.minimum(np.floor(x).astype(np.intp), width - 2)
    row0 = np.minimum(np.floor(y).astype(np.intp), height - 2)
    fx = (x - col0).astype(np.float32)
    fy = (y - row0).astype(np.float32)
    top = grey[row0, col0] * (1 - fx) + grey[row0, col0 + 1] * fx
    bottom = grey[row0 + 1, col0] * (1 - fx) + grey[row0 + 1, col0 + 1] * fx
    result: NDArray[np.float32] = (top * (1 - fy) + bottom * fy).astype(np.float32)
    return result


APERTURE_FACTOR = 1.5
"""Default fusion aperture as a multiple of the nominal (-3 dB) half-height ``vfov / 2``: a Gaussian beam is at
about -7 dB there, and the strong echoes of objects still reach the image from that far off the axis."""


def sample_fls(
    image: NDArray[np.generic],
    points: ArrayLike,
    model: Rigid6,
    fan: FanGeometry,
    *,
    aperture_factor: float = APERTURE_FACTOR,
) -> FlsSamples:
    """The FLS intensity at each 3D-sonar point.

    Args:
        image: ``(H, W)`` uint8 fan image (or ``(H, W, 3)`` BGR) of shape ``fan.shape``.
        points: ``(N, 3)`` points in the 3D-sonar frame (FRD, metres).
        model: the full FLS model (:func:`fls3d.geometry.rigid6_from_calibration` turns any calibration into one).
        fan: the FLS fan geometry.
        aperture_factor: points within ``aperture_factor * vfov / 2`` of the FLS's horizontal plane count as
            imaged (:data:`APERTURE_FACTOR`).

    Returns:
        :class:`FlsSamples`; the intensity is NaN for points the FLS cannot image.

    Raises:
        FusionError: an image that does not match the fan, or malformed points.
    """
    try:
        grey = as_grey(image)
    except FeatureError as error:
        raise FusionError(str(error)) from error
    if grey.shape != fan.shape:
        raise FusionError(f"FLS image has shape {grey.shape}, the fan says {fan.shape}")
    xyz = np.asarray(points)
    if xyz.ndim != 2 or xyz.shape[1] < 3 or not np.issubdtype(xyz.dtype, np.number):
        raise FusionError(f"points must be a numeric (N, 3) array in metres, got shape {xyz.shape}")
    if not (math.isfinite(aperture_factor) and 0 < aperture_factor * fan.vfov < math.pi):
        raise FusionError(f"aperture_factor must be positive (and the aperture below 180 deg), got {aperture_factor}")
    projection = model.project(xyz[:, :3].astype(np.float64, copy=False), fan, aperture=aperture_factor * fan.vfov / 2)
    assert projection.elevation is not None
    intensity = np.full(xyz.shape[0], np.nan, dtype=np.float32)
    inside = projection.inside
    intensity[inside] = sample_image(grey, projection.u[inside], projection.v[inside])
    return FlsSamples(
        intensity=intensity, inside=inside, u=projection.u, v=projection.v, elevation=projection.elevation
    )
