"""Parsing helpers for CLI option values (degrees at the boundary, comma-separated theta)."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from fls3d.geometry import Calibration, GeometryError, MountPose

__all__ = ["MaxGapOption", "TimeOffsetOption", "parse_mount", "parse_theta"]

TimeOffsetOption = Annotated[
    float | None,
    typer.Option(
        "--time-offset", help="Seconds added to the 3D-sonar stamps (default: the calibration file's, else 0)."
    ),
]
"""``--time-offset`` of the commands that apply a calibration (its file may carry the offset)."""

MaxGapOption = Annotated[
    float | None, typer.Option("--max-gap", min=0.0, help="Skip clouds with no FLS ping within SECONDS.")
]
"""``--max-gap`` of the commands that pair frames."""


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


def parse_mount(text: str, *, option: str) -> MountPose:
    """Parse ``"x,y,z,roll_deg,pitch_deg,yaw_deg"`` (METRES, DEGREES) into a :class:`MountPose` (radians)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 6:
        raise typer.BadParameter(
            f"{option}: expected 6 comma-separated numbers x,y,z,roll_deg,pitch_deg,yaw_deg, got {text!r}"
        )
    try:
        x, y, z, roll, pitch, yaw = (float(p) for p in parts)
    except ValueError:
        raise typer.BadParameter(f"{option}: not numbers: {text!r}") from None
    try:
        return MountPose(x, y, z, math.radians(roll), math.radians(pitch), math.radians(yaw))
    except GeometryError as error:
        raise typer.BadParameter(f"{option}: {error}") from None
