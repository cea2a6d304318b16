"""Errors of the geometry subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["GeometryError"]


class GeometryError(Fls3dError):
    """An invalid geometry or calibration: wrong shapes, non-finite values, out-of-range parameters."""
