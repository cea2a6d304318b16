"""Errors of the fusion subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["FusionError"]


class FusionError(Fls3dError):
    """Invalid input to FLS <-> 3D fusion (wrong shapes, an image that does not match the fan, bad settings)."""
