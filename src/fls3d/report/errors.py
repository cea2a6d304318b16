"""The report's exception type."""

from __future__ import annotations

from fls3d.errors import Fls3dError

__all__ = ["ReportError"]


class ReportError(Fls3dError):
    """A picture or page of the report could not be made (malformed input, nothing to show)."""
