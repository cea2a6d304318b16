"""Parsing helpers for CLI option values (degrees at the boundary, comma-separated theta)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from fls3d.geometry import Calibration, GeometryError, MountPose

__all__ = [
    "DATASET_HELP",
    "MaxGapOption",
    "TimeOffsetOption",
    "failed_verdict_warning",
    "forget_interruption",
    "interrupted_exit",
    "interruption_reported",
    "parse_mount",
    "parse_scheduler",
    "parse_theta",
]

DATASET_HELP = (
    "Native dataset directory, paper snapshot folder, ROS 1 .bag / ROS 2 bag (folder or .mcap/.db3), or Water "
    "Linked .sonar recording."
)
"""Help of every command's DATASET argument (what :func:`fls3d.io.read_dataset` opens)."""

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
        raise typer.BadParameter(
            f"{option}: expected 4 comma-separated numbers dy_m,psi_DEGREES,s_r,s_alpha, got {text!r}"
        )
    try:
        dy, psi_deg, s_r, s_alpha = (float(p) for p in parts)
    except ValueError as error:
        raise typer.BadParameter(f"{option}: not numbers: {text!r}") from error
    if not all(math.isfinite(value) for value in (dy, psi_deg, s_r, s_alpha)):
        raise typer.BadParameter(f"{option}: every value must be finite, got {text!r}")
    if s_r <= 0 or s_alpha <= 0:
        raise typer.BadParameter(f"{option}: the scales s_r and s_alpha must be positive, got {s_r:g}, {s_alpha:g}")
    try:
        return Calibration(dy=dy, psi=math.radians(psi_deg), s_r=s_r, s_alpha=s_alpha)
    except GeometryError as error:
        raise typer.BadParameter(f"{option}: {error} (psi given in degrees: {psi_deg:g})") from error


def parse_scheduler(text: str) -> str:
    """Check a Dask scheduler address ``tcp://HOST:PORT`` (or ``HOST:PORT``); typer.BadParameter otherwise."""
    from urllib.parse import urlsplit

    address = text.strip()
    parsed = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parsed.port
    except ValueError:
        port = None
    if not parsed.hostname or port is None:
        raise typer.BadParameter(f"--scheduler: expected tcp://HOST:PORT (with the port, e.g. 8786), got {text!r}")
    return address


def parse_mount(text: str, *, option: str) -> MountPose:
    """Parse ``"x,y,z,roll_deg,pitch_deg,yaw_deg"`` (METRES, DEGREES) into a :class:`MountPose` (radians)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 6:
        raise typer.BadParameter(
            f"{option}: expected 6 comma-separated numbers x,y,z,roll_deg,pitch_deg,yaw_deg, got {text!r}"
        )
    try:
        x, y, z, roll, pitch, yaw = (float(p) for p in parts)
    except ValueError as error:
        raise typer.BadParameter(f"{option}: not numbers: {text!r}") from error
    try:
        return MountPose(x, y, z, math.radians(roll), math.radians(pitch), math.radians(yaw))
    except GeometryError as error:
        raise typer.BadParameter(f"{option}: {error}") from error


class _Interruption:
    reported = False


def interrupted_exit() -> typer.Exit:
    """The ``Exit(130)`` a command raises after it has said what its interruption kept (``main`` adds nothing).

    typer turns a bare Ctrl-C into the same exit code 130 without a word, so :func:`fls3d.cli.app.main` prints
    ``interrupted`` itself unless the command reported it through this.
    """
    _Interruption.reported = True
    return typer.Exit(130)


def forget_interruption() -> None:
    """Forget an earlier command's interruption report, so that :func:`fls3d.cli.app.main` judges each run alone.

    A script or a test that calls ``main`` several times in one process would otherwise stay silent on a later
    bare Ctrl-C because an earlier command had said what its own interruption kept.
    """
    _Interruption.reported = False


def interruption_reported() -> bool:
    """Whether a command has reported its own interruption (:func:`interrupted_exit`)."""
    return _Interruption.reported


def failed_verdict_warning(path: Path) -> None:
    """Warn on stderr when the calibration file at ``path`` records a ``fail`` verdict of ``fls3d calibrate``.

    Such a file still holds numbers, and the commands that use a calibration (export, denoise, fuse, overlay)
    would apply them without a word; a robot would then carry a transform its own run called unsupported.
    A file without a verdict (the authors' TOML, a hand-made one) or one that cannot be parsed says nothing here
    (:func:`fls3d.io.read_calibration` reports unreadable files).
    """
    import json
    import tomllib

    try:
        text = path.read_text(encoding="utf-8")
        document = json.loads(text) if text.lstrip().startswith("{") else tomllib.loads(text)
    except (OSError, UnicodeDecodeError, ValueError):
        return
    verdict = document.get("verdict") if isinstance(document, dict) else None
    if not isinstance(verdict, dict) or verdict.get("status") != "fail":
        return
    reasons = verdict.get("reasons")
    why = f" ({'; '.join(str(reason) for reason in reasons)})" if isinstance(reasons, list) and reasons else ""
    typer.secho(
        f"warning: {path}: fls3d calibrate's verdict on this calibration was FAIL{why}; its numbers are not "
        "supported by the data",
        fg=typer.colors.YELLOW,
        err=True,
    )
