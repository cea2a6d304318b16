"""Parsing helpers for CLI option values (degrees at the boundary, comma-separated theta)."""

from __future__ import annotations

import math

import typer

from fls3d.geometry import Calibration, GeometryError

__all__ = ["parse_theta"]


def parse_theta(text: str, *, option: str) -> Calibration:
    """Parse ``"dy,psi_deg,s_r,s_alpha"`` (metres, DEGREES, -, -) into a :class:`Calibration` (psi in radians)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise typer.BadParameter(f"expected 4 comma-separated numbers dy,psi_deg,s_r,s_alpha, got {text!r}")
    try:
        dy, psi_deg, s_r, s_alpha = (float(p) for p in parts)
    except ValueError:
        raise typer.BadParameter(f"{option}: not numbers: {text!r}") from None
    try:
        return Calibration(dy=dy, psi=math.radians(psi_deg), s_r=s_r, s_alpha=s_alpha)
    except GeometryError as error:
        raise typer.BadParameter(f"{option}: {error}") from None
