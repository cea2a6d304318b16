"""Errors of the data subpackage (and of every reader that produces its types)."""

from fls3d.errors import Fls3dError

__all__ = ["DatasetError"]


class DatasetError(Fls3dError):
    """A dataset or recording that cannot be read, built or written: the message names the file and the problem."""
