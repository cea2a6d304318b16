"""Errors of the simulator subpackage."""

from fls3d.errors import Fls3dError

__all__ = ["SimulationError"]


class SimulationError(Fls3dError):
    """An invalid simulator setting or renderer input: the message names the setting and the accepted range."""
