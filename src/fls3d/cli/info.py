"""``fls3d info DATASET``: what a dataset holds, at a glance."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from fls3d.cli._options import DATASET_HELP

__all__ = ["info"]


def info(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (snapshots: default 6).")
    ] = None,
    max_gap: Annotated[
        float | None, typer.Option("--max-gap", help="Largest FLS <-> 3D stamp gap accepted when pairing, seconds.")
    ] = None,
    cloud_frame: Annotated[
        str,
        typer.Option(
            "--cloud-frame", help="Bags: PointCloud2 frame auto (known drivers' FRD frames, else FLU), flu or frd."
        ),
    ] = "auto",
) -> None:
    """Summarise a dataset: frames, rates, pairing gaps, point counts, and which ground truth exists."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from fls3d.io.detect import read_dataset

    data = read_dataset(dataset, range_max=range_max, cloud_convention=cloud_frame)
    frames = data.frames(max_gap_s=max_gap)
    console = Console()
    table = Table(title=f"{dataset}  ({data.kind})", show_header=False, title_justify="left")
    table.add_column("what", style="bold")
    table.add_column("value")

    fan = data.fan
    if data.pings:
        table.add_row(
            "FLS",
            f"{len(data.pings)} pings, {fan.w} x {fan.height} px, range {fan.range_max:g} m, "
            f"{math.degrees(fan.hfov):.0f} x {math.degrees(fan.vfov):.0f} deg, {fan.n_beams} beams",
        )
    else:  # the fan geometry of a cloud-only recording is a default, not something the data says
        table.add_row("FLS", "0 pings (no FLS images in this recording)")
    table.add_row(
        "3D sonar",
        f"{len(data.clouds)} clouds, {data.sonar3d.model}, {math.degrees(data.sonar3d.hfov):.0f} x "
        f"{math.degrees(data.sonar3d.vfov):.0f} deg, {data.sonar3d.width} x {data.sonar3d.height} px",
    )
    for name, stamps in (("FLS rate", data.fls_stamps_ns), ("3D rate", data.cloud_stamps_ns)):
        if stamps.size > 1:
            period = float(np.median(np.diff(stamps))) / 1e9
            span = float(stamps[-1] - stamps[0]) / 1e9
            rate = f"{1 / period:.2f} Hz (median period {period * 1e3:.1f} ms)" if period > 0 else "repeated stamps"
            table.add_row(name, f"{rate}, span {span:.1f} s")
    if frames:
        gaps_ms = np.abs([f.gap_ns for f in frames]) / 1e6
        table.add_row(
            "pairing",
            f"{len(frames)} frames paired; |gap| median {np.median(gaps_ms):.1f} ms, max {gaps_ms.max():.1f} ms",
        )
    else:
        table.add_row("pairing", "no frame pairs (one stream is empty or every gap exceeds --max-gap)")
    if data.clouds:
        counts = np.array([len(c) for c in data.clouds])
        dropped = sum(c.dropped_nonfinite for c in data.clouds)
        table.add_row(
            "points",
            f"min {counts.min()}, median {int(np.median(counts))}, max {counts.max()} per cloud; "
            f"{dropped} non-finite dropped",
        )
    convention = data.provenance.get("cloud_convention")
    if isinstance(convention, dict) and convention.get("frame"):
        other = f"; the other: {convention['other']}" if convention.get("other") else ""
        table.add_row("cloud frame", f"{convention['frame']}: {convention.get('reason', '')}{other}")
    zero = data.provenance.get("zero_points_dropped")
    if isinstance(zero, int) and zero:
        table.add_row("(0, 0, 0) points", f"{zero} dropped (no return)")
    truth = data.truth
    labelled = sum(c.labels is not None for c in data.clouds)
    table.add_row("point labels", f"{labelled} of {len(data.clouds)} clouds" if labelled else "none")
    table.add_row("corner labels", f"{len(data.corner_labels)} frames" if data.corner_labels else "none")
    if truth is None:
        table.add_row("ground truth", "none")
    else:
        c = truth.calibration
        table.add_row(
            "ground truth",
            f"{truth.geometry_mode} geometry; dy {c.dy:+.4f} m, psi {math.degrees(c.psi):+.3f} deg, "
            f"s_r {c.s_r:.4f}, s_alpha {c.s_alpha:.4f}; time offset {truth.time_offset_s:+.3f} s",
        )
    console.print(table)
    found = data.provenance.get("warnings")
    for warning in found if isinstance(found, list) else []:
        # what the reader noticed (a cut recording, repeated stamps, a guessed range): the table alone hides it
        typer.secho(f"warning: {warning}", fg=typer.colors.YELLOW, err=True)
