"""``fls3d export CALIBRATION --to FORMAT``: the calibration as a ROS static transform, URDF joint, YAML or JSON."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

import typer

from fls3d.cli._options import failed_verdict_warning

__all__ = ["export"]


class ExportFormat(enum.StrEnum):
    """Formats ``fls3d export`` writes."""

    ros2 = "ros2"
    ros1 = "ros1"
    urdf = "urdf"
    yaml = "yaml"
    json = "json"


def export(
    calibration: Annotated[Path, typer.Argument(help="Calibration file: TOML [calibration_params] or JSON.")],
    to: Annotated[
        ExportFormat, typer.Option("--to", help="ros2 / ros1 (static_transform_publisher), urdf, yaml, json.")
    ],
    parent: Annotated[str, typer.Option("--parent", help="Parent frame id: the FLS.")] = "fls_link",
    child: Annotated[str, typer.Option("--child", help="Child frame id: the 3D sonar.")] = "sonar3d_link",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="File to write (default: print).")] = None,
    mount: Annotated[
        str | None,
        typer.Option(
            "--mount",
            help="Measured x_m,z_m,roll_deg,pitch_deg of the 3D sonar in the FLS frame (FRD), or a YAML / URDF "
            "snippet file; merged with the estimated y and yaw (default: assumed 0, and the header says so).",
        ),
    ] = None,
) -> None:
    """Write the pose of the 3D sonar (child) in the FLS frame (parent), REP-103 FLU, with theta's scales."""
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.export import export_calibration, write_export
    from fls3d.io.mount import parse_mount

    theta = read_calibration(calibration)
    failed_verdict_warning(calibration)
    measured = parse_mount(mount) if mount is not None else None
    text = export_calibration(theta, to.value, parent=parent, child=child, mount=measured)
    if out is None:
        typer.echo(text, nl=False)
        return
    write_export(out, text)
    typer.echo(f"wrote {out} ({to.value}: {parent} -> {child})")
