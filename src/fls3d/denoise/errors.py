"""Errors of the denoise subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["DenoiseError"]


class DenoiseError(Fls3dError):
    """Invalid input to a point-cloud filter (wrong shapes, impossible parameters)."""
