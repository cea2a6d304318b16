"""The fan image of a forward-looking sonar: its size, range and aperture, and the pixel <-> polar mapping.

Convention (ARCHITECTURE.md): the apex of the fan sits at the bottom centre of the image, ``(u, v) = (w/2, h)``;
range grows upwards, ``range_max`` maps to ``h`` pixels, and positive azimuth (starboard, +y in FRD) lies to the
right of the image. Pixel coordinates are continuous: ``u`` is the column, ``v`` the row, both in pixels, with
pixel ``(i, j)`` covering ``[j, j+1) x [i, i+1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.geometry._validate import as_same_shape
from fls3d.geometry.errors import GeometryError

__all__ = ["FanGeometry"]


@dataclass(frozen=True)
class FanGeometry:
    """Geometry of an FLS fan image.

    Defaults are those of an Oculus M750d in its low-frequency mode at a 6 m display range.

    Attributes:
        height: image height in pixels; ``range_max`` maps to this many pixels.
        width: image width in pixels; ``None`` picks the narrowest width that holds the whole fan.
        range_max: display range in metres.
        hfov: horizontal (azimuth) field of view in radians.
        vfov: vertical aperture (elevation) in radians; the image does not resolve it.
        n_beams: number of beams across ``hfov``.
        range_min: the shortest displayed range in metres (the near edge of the fan).
    """

    height: int = 600
    width: int | None = None
    range_max: float = 6.0
    hfov: float = math.radians(130.0)
    vfov: float = math.radians(20.0)
    n_beams: int = 512
    range_min: float = 0.0

    def __post_init__(self) -> None:
        if self.height < 2:
            raise GeometryError(f"fan height must be at least 2 pixels, got {self.height}")
        if not (math.isfinite(self.range_max) and self.range_max > 0):
            raise GeometryError(f"fan range_max must be a positive number of metres, got {self.range_max}")
        if not (0 <= self.range_min < self.range_max):
            raise GeometryError(f"fan range_min must lie in [0, range_max), got {self.range_min}")
        if not (0 < self.hfov < 2 * math.pi):
            raise GeometryError(f"fan hfov must lie in (0, 2 pi) radians, got {self.hfov}")
        if not (0 < self.vfov < math.pi):
            raise GeometryError(f"fan vfov must lie in (0, pi) radians, got {self.vfov}")
        if self.n_beams < 2:
            raise GeometryError(f"fan n_beams must be at least 2, got {self.n_beams}")
        if self.width is None:
            object.__setattr__(self, "width", self.minimal_width(self.height, self.hfov))
        elif self.width < 2:
            raise GeometryError(f"fan width must be at least 2 pixels, got {self.width}")

    @staticmethod
    def minimal_width(height: int, hfov: float) -> int:
        """The narrowest even image width in pixels that holds a fan of ``height`` pixels and ``hfov`` radians."""
        half = height * math.sin(min(hfov / 2, math.pi / 2))
        return 2 * math.ceil(half)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)`` in pixels."""
        return (self.height, self.w)

    @property
    def w(self) -> int:
        """Image width in pixels (``width`` resolved to an int)."""
        assert self.width is not None
        return self.width

    @property
    def pixels_per_metre(self) -> float:
        """Radial image scale: pixels per metre of displayed range."""
        return self.height / self.range_max

    @property
    def half_fov(self) -> float:
        """Half the horizontal field of view, in radians."""
        return self.hfov / 2

    def beam_azimuths(self) -> NDArray[np.float64]:
        """Azimuth of each beam centre in radians, ``(n_beams,)``, ascending from port to starboard."""
        step = self.hfov / self.n_beams
        azimuths: NDArray[np.float64] = -self.half_fov + step * (np.arange(self.n_beams, dtype=np.float64) + 0.5)
        return azimuths

    def polar_to_pixel(self, range_m: ArrayLike, azimuth: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Map displayed range (metres) and azimuth (radians, starboard positive) to pixel ``(u, v)``.

        Shapes broadcast; both outputs have the broadcast shape. No clipping: points outside the fan map to
        pixels outside it (use :meth:`contains_polar` or :meth:`contains_pixel`).
        """
        r, a = as_same_shape(range_m, azimuth, names=("range_m", "azimuth"))
        r_px = r * self.pixels_per_metre
        return self.w / 2 + r_px * np.sin(a), self.height - r_px * np.cos(a)

    def pixel_to_polar(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Inverse of :meth:`polar_to_pixel`: pixel ``(u, v)`` to displayed range (metres) and azimuth (radians)."""
        uu, vv = as_same_shape(u, v, names=("u", "v"))
        du = uu - self.w / 2
        dv = self.height - vv
        return np.hypot(du, dv) / self.pixels_per_metre, np.arctan2(du, dv)

    def contains_polar(self, range_m: ArrayLike, azimuth: ArrayLike) -> NDArray[np.bool_]:
        """True where displayed range (metres) and azimuth (radians) lie inside the fan.

        Inside means ``range_min <= r < range_max`` and ``|a| <= hfov / 2``.
        """
        r, a = as_same_shape(range_m, azimuth, names=("range_m", "azimuth"))
        inside: NDArray[np.bool_] = (r >= self.range_min) & (r < self.range_max) & (np.abs(a) <= self.half_fov)
        return inside

    def contains_pixel(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        """True where pixel ``(u, v)`` lies inside the fan and inside the image."""
        uu, vv = as_same_shape(u, v, names=("u", "v"))
        r, a = self.pixel_to_polar(uu, vv)
        in_image = (uu >= 0) & (uu < self.w) & (vv >= 0) & (vv < self.height)
        inside: NDArray[np.bool_] = in_image & self.contains_polar(r, a)
        return inside

    @cached_property
    def fan_mask(self) -> NDArray[np.bool_]:
        """Boolean ``(height, width)`` image, True on pixels whose centre lies inside the fan."""
        v, u = np.mgrid[0 : self.height, 0 : self.w]
        mask = self.contains_pixel(u + 0.5, v + 0.5)
        mask.setflags(write=False)
        return mask

    def with_range_max(self, range_max: float) -> FanGeometry:
        """The same fan at another display range (same pixel size)."""
        return FanGeometry(
            height=self.height,
            width=self.width,
            range_max=range_max,
            hfov=self.hfov,
            vfov=self.vfov,
            n_beams=self.n_beams,
            range_min=min(self.range_min, range_max / 2),
        )
