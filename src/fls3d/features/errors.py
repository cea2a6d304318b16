"""Errors of the features subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["FeatureError"]


class FeatureError(Fls3dError):
    """Invalid input to mask or contour extraction (wrong shape or dtype, impossible parameters)."""
