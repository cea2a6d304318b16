"""Errors of the calibration subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["CalibrationError"]


class CalibrationError(Fls3dError):
    """A calibration that cannot run or cannot succeed: bad settings, no usable frame, no target in the data."""
