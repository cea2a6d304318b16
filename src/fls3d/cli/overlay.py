"""``fls3d overlay``: PNGs of the projected 3D points drawn over the FLS fan."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from fls3d.cli._options import DATASET_HELP, failed_verdict_warning
from fls3d.cli._outdir import removes_empty_output

__all__ = ["overlay"]


@removes_empty_output
def overlay(
    dataset: Annotated[Path, typer.Argument(help=DATASET_HELP)],
    calibration: Annotated[
        Path, typer.Option("--calibration", "-c", help="Calibration file: TOML [calibration_params] or JSON.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the PNGs (created).")],
    frames: Annotated[
        str, typer.Option("--frames", help="Python slice over the paired frames, e.g. 0:60:10 (default: all).")
    ] = ":",
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (snapshots: default 6).")
    ] = None,
) -> None:
    """Draw each frame's 3D points, projected with CALIBRATION, over its FLS fan (coloured by truth label)."""
    import cv2
    from rich.progress import track

    from fls3d.data import parse_frame_slice
    from fls3d.errors import Fls3dError
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset
    from fls3d.io.run import check_output_dir
    from fls3d.report.overlay import render_overlay

    check_output_dir(out)
    theta = read_calibration(calibration)
    failed_verdict_warning(calibration)
    data = read_dataset(dataset, range_max=range_max)
    chosen = data.frames()[parse_frame_slice(frames)]
    if not chosen:
        raise Fls3dError(f"{dataset}: --frames {frames} selects no paired frame (of {len(data.frames())})")
    out.mkdir(parents=True, exist_ok=True)
    for frame in track(chosen, description="overlays", transient=True):
        projection = theta.project(frame.cloud.points, data.fan)
        title = f"frame {frame.index}  ({int(projection.inside.sum())}/{len(frame.cloud)} points in fan)"
        picture = render_overlay(frame.ping.image, projection, frame.cloud.labels, title=title)
        ok, encoded = cv2.imencode(".png", picture)
        if not ok:
            raise Fls3dError(f"could not encode the overlay of frame {frame.index} as PNG")
        atomic_write_bytes(out / f"overlay_{frame.index:06d}.png", encoded.tobytes())
    typer.echo(f"wrote {len(chosen)} overlays to {out}")
