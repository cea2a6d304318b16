"""``fls3d extract RECORDING --out DATASET``: a ROS bag or a Water Linked ``.sonar`` recording to a native dataset."""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import Annotated

import typer

__all__ = ["extract"]


class FlsLayout(enum.StrEnum):
    """Order of ProjectedSonarImage samples."""

    range_major = "range-major"
    beam_major = "beam-major"


class Scaling(enum.StrEnum):
    """How FLS intensities wider than 8 bits become grey levels."""

    auto = "auto"
    linear = "linear"
    percentile = "percentile"
    log = "log"


class CloudFrame(enum.StrEnum):
    """How the PointCloud2 coordinates are to be read."""

    auto = "auto"
    flu = "flu"
    frd = "frd"


def extract(
    recording: Annotated[
        Path,
        typer.Argument(help="ROS 1 .bag, ROS 2 bag directory / .mcap / .db3, or Water Linked .sonar recording."),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Native dataset directory to create.")],
    fls_topic: Annotated[
        str | None, typer.Option("--fls-topic", help="FLS topic (Image, CompressedImage or ProjectedSonarImage).")
    ] = None,
    cloud_topic: Annotated[str | None, typer.Option("--cloud-topic", help="3D-sonar PointCloud2 topic.")] = None,
    max_gap: Annotated[
        float | None,
        typer.Option("--max-gap", min=0.0, help="Drop messages with no partner of the other sensor within SECONDS."),
    ] = None,
    range_max: Annotated[
        float | None,
        typer.Option("--range-max", help="Display range of FLS fan images in METRES (Image topics; default 6)."),
    ] = None,
    fls_hfov: Annotated[
        float | None, typer.Option("--fls-hfov", help="Aperture of FLS fan images in DEGREES (default 130).")
    ] = None,
    fls_mirror: Annotated[
        bool, typer.Option("--fls-mirror", help="Flip the FLS images left-right (starboard drawn on the left).")
    ] = False,
    fan_height: Annotated[
        int | None,
        typer.Option(
            "--fan-height", help="Pixel height of fans drawn from ProjectedSonarImage (default 1 px per bin)."
        ),
    ] = None,
    cloud_frame: Annotated[
        CloudFrame,
        typer.Option(
            "--cloud-frame",
            help="PointCloud2 frame: auto (FRD for Water Linked's drivers' frames/topics and *_frd, else FLU), flu, "
            "frd.",
        ),
    ] = CloudFrame.auto,
    fls_layout: Annotated[
        FlsLayout,
        typer.Option("--fls-layout", help="ProjectedSonarImage sample order (every reference driver: range-major)."),
    ] = FlsLayout.range_major,
    intensity_scaling: Annotated[
        Scaling,
        typer.Option(
            "--intensity-scaling",
            help="FLS samples wider than 8 bit: auto (percentile for 16/32-bit and dB), linear, percentile, log.",
        ),
    ] = Scaling.auto,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace OUT if it is a dataset.")] = False,
) -> None:
    """Extract both sonar streams (or the 3D sonar alone, for .sonar) into a native fls3d dataset."""
    from fls3d.io.errors import DatasetError
    from fls3d.io.native import write_native
    from fls3d.io.rosbag import is_bag, read_bag
    from fls3d.io.waterlinked import is_sonar_recording, read_sonar_recording

    if fls_hfov is not None and not 0 < fls_hfov < 360:
        raise DatasetError(f"--fls-hfov must lie in (0, 360) degrees, got {fls_hfov}")
    if recording.is_file() and (recording.suffix.lower() == ".sonar" or is_sonar_recording(recording)):
        bag_only = {
            "--fls-topic": fls_topic,
            "--cloud-topic": cloud_topic,
            "--max-gap": max_gap,
            "--range-max": range_max,
            "--fls-hfov": fls_hfov,
            "--fan-height": fan_height,
        }
        ignored = [name for name, value in bag_only.items() if value is not None]
        ignored += ["--fls-mirror"] if fls_mirror else []
        if ignored:
            typer.secho(f"warning: {', '.join(ignored)} ignored: a .sonar recording has no FLS", err=True)
        data = read_sonar_recording(recording)
    elif is_bag(recording) or not recording.exists():
        data = read_bag(
            recording,
            fls_topic=fls_topic,
            cloud_topic=cloud_topic,
            range_max=range_max,
            fls_hfov=None if fls_hfov is None else math.radians(fls_hfov),
            fls_mirror=fls_mirror,
            fan_height=fan_height,
            cloud_convention=cloud_frame.value,
            max_gap_s=max_gap,
            fls_layout=fls_layout.value,
            intensity_scaling=intensity_scaling.value,
        )
    else:
        raise DatasetError(
            f"{recording}: not a recording fls3d extracts (a ROS .bag, a ROS 2 bag directory, .mcap or .db3, or a "
            "Water Linked .sonar file)"
        )
    for warning in data.provenance.get("warnings", []):
        typer.secho(f"warning: {warning}", fg=typer.colors.YELLOW, err=True)
    write_native(data, out, overwrite=overwrite)
    typer.echo(f"wrote {out}: {len(data.pings)} FLS images, {len(data.clouds)} clouds")
    for key in ("fls_topic", "cloud_topic"):
        topic = data.provenance.get(key)
        if isinstance(topic, dict):
            typer.echo(f"  {key.replace('_', ' ')}: {topic['name']} ({topic['type']}, frame {topic['frame_id']!r})")
    convention = data.provenance.get("cloud_convention")
    if isinstance(convention, dict) and convention.get("frame"):
        typer.echo(f"  cloud frame: {convention['frame']} ({convention.get('reason', '')})")
    zero = data.provenance.get("zero_points_dropped")
    if isinstance(zero, int) and zero:
        typer.echo(f"  {zero} points at (0, 0, 0) dropped (no return)")
    theta = data.provenance.get("initial_theta")
    if isinstance(theta, dict):
        typer.echo(
            f"  initial guess from /tf_static: dy {theta['dy']:+.4f} m, psi {math.degrees(theta['psi']):+.3f} deg"
        )
