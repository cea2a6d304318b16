"""``fls3d extract RECORDING --out DATASET`` (a ROS bag or a Water Linked ``.sonar`` recording) and
``fls3d extract --fls SOURCE --cloud SOURCE --out DATASET`` (two recordings joined by time) to a native dataset,
written as it is read."""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import Annotated

import typer

from fls3d.cli._outdir import removes_empty_output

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


@removes_empty_output
def extract(
    out: Annotated[Path, typer.Option("--out", "-o", help="Native dataset directory to create.")],
    recording: Annotated[
        Path | None,
        typer.Argument(
            help="ROS 1 .bag, ROS 2 bag directory / .mcap / .db3, or Water Linked .sonar recording (or use --fls "
            "and --cloud for two recordings).",
        ),
    ] = None,
    fls: Annotated[
        Path | None,
        typer.Option(
            "--fls",
            help="FLS source recorded apart from the clouds: a bag, or a folder of fan images named <stamp_ns>.png "
            "(or listed in stamps.csv: file,stamp_ns).",
        ),
    ] = None,
    cloud: Annotated[
        Path | None, typer.Option("--cloud", help="Cloud source to join with --fls: a bag or a .sonar recording.")
    ] = None,
    time_offset: Annotated[
        float,
        typer.Option(
            "--time-offset", help="SECONDS added to the cloud stamps (cloud clock + offset = FLS clock); --fls/--cloud."
        ),
    ] = 0.0,
    fls_topic: Annotated[
        str | None, typer.Option("--fls-topic", help="FLS topic (Image, CompressedImage or ProjectedSonarImage).")
    ] = None,
    cloud_topic: Annotated[str | None, typer.Option("--cloud-topic", help="3D-sonar PointCloud2 topic.")] = None,
    max_gap: Annotated[
        float | None,
        typer.Option(
            "--max-gap",
            min=0.0,
            help="One bag: drop messages with no partner within SECONDS (reads the bag into memory). --fls/--cloud: "
            "the pairing gap of the overlap check (default 0.5).",
        ),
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
    """Extract both sonar streams (or the 3D sonar alone, for .sonar) into a native fls3d dataset, as it reads."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from fls3d.io.errors import DatasetError
    from fls3d.io.extract import DEFAULT_PAIR_GAP_S, extract_pair, extract_recording
    from fls3d.io.rosbag import BagReadOptions
    from fls3d.io.run import check_output_dir

    check_output_dir(out)
    if fls_hfov is not None and not 0 < fls_hfov < 360:
        raise DatasetError(f"--fls-hfov must lie in (0, 360) degrees, got {fls_hfov}")
    joined = fls is not None or cloud is not None
    if joined and recording is not None:
        raise DatasetError(f"give either RECORDING ({recording}) or --fls and --cloud, not both")
    if joined and (fls is None or cloud is None):
        raise DatasetError("--fls and --cloud go together: one FLS source and one cloud source")
    if not joined and recording is None:
        raise DatasetError("nothing to extract: give RECORDING, or --fls SOURCE --cloud SOURCE")
    if not joined and time_offset:
        raise DatasetError("--time-offset applies to --fls/--cloud; calibrate --time-offset takes it for one recording")
    options = BagReadOptions(
        fls_topic=fls_topic,
        cloud_topic=cloud_topic,
        range_max=range_max,
        fls_hfov=None if fls_hfov is None else math.radians(fls_hfov),
        fls_mirror=fls_mirror,
        fan_height=fan_height,
        cloud_convention=cloud_frame.value,
        max_gap_s=None if joined else max_gap,
        fls_layout=fls_layout.value,
        intensity_scaling=intensity_scaling.value,
    )
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task("extracting: 0 messages", total=None)

        def tick(done: int) -> None:
            if done % 25 == 0:
                bar.update(task, description=f"extracting: {done} messages")

        if joined:
            assert fls is not None
            assert cloud is not None
            summary = extract_pair(
                fls,
                cloud,
                out,
                options=options,
                time_offset_s=time_offset,
                pair_gap_s=DEFAULT_PAIR_GAP_S if max_gap is None else max_gap,
                overwrite=overwrite,
                progress=tick,
            )
        else:
            assert recording is not None
            if recording.is_file() and recording.suffix.lower() == ".sonar":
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
                options = BagReadOptions()
            summary = extract_recording(recording, out, options=options, overwrite=overwrite, progress=tick)
    provenance = summary.provenance
    for warning in summary.warnings:
        typer.secho(f"warning: {warning}", fg=typer.colors.YELLOW, err=True)
    typer.echo(f"wrote {out}: {summary.n_pings} FLS images, {summary.n_clouds} clouds")
    if summary.gaps_ms is not None:
        median, largest = summary.gaps_ms
        typer.echo(f"  {summary.n_pairs} clouds paired with a ping; |gap| median {median:.1f} ms, max {largest:.1f} ms")
    if joined:
        typer.echo(f"  time offset applied to the clouds: {time_offset:+.3f} s")
    sources = [provenance, provenance.get("fls_source", {}), provenance.get("cloud_source", {})]
    for key in ("fls_topic", "cloud_topic"):
        for table in sources:
            topic = table.get(key) if isinstance(table, dict) else None
            if isinstance(topic, dict):
                typer.echo(f"  {key.replace('_', ' ')}: {topic['name']} ({topic['type']}, frame {topic['frame_id']!r})")
    convention = provenance.get("cloud_convention")
    if isinstance(convention, dict) and convention.get("frame"):
        typer.echo(f"  cloud frame: {convention['frame']} ({convention.get('reason', '')})")
    zero = sum(int(t.get("zero_points_dropped", 0)) for t in sources if isinstance(t, dict))
    if zero:
        typer.echo(f"  {zero} points at (0, 0, 0) dropped (no return)")
    theta = provenance.get("initial_theta")
    if isinstance(theta, dict):
        typer.echo(
            f"  initial guess from /tf_static: dy {theta['dy']:+.4f} m, psi {math.degrees(theta['psi']):+.3f} deg"
        )
