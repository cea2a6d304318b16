"""``fls3d fuse DATASET --calibration FILE --out DIR``: FLS <-> 3D-sonar fusion with the full model.

Output directory (every file atomic; ``frames/NNNNNN.json`` is written last and marks the frame done, so a rerun
with the same inputs skips it):

* ``clouds/NNNNNN.ply``: the cloud's points inside the FLS aperture, with an ``fls_intensity`` float property
  (the fan's grey level where each point projects) besides the input's intensity and labels;
* ``elevation/NNNNNN.npz``: the FLS pixels' ``elevation`` (rad, FLS frame, down +), ``height`` (z in the
  3D-sonar frame, m), ``confidence`` ([0, 1)) and ``spread`` (rad), ``(H, W)`` float32, NaN / 0 where unknown;
* ``pictures/NNNNNN.png``: the fan with its elevation map and the cloud coloured by the FLS echo;
* ``run.json`` (the model used, which of its numbers were held) and ``summary.json`` (per-frame counts).
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Annotated, Any

import typer

from fls3d.cli._options import MaxGapOption, TimeOffsetOption, failed_verdict_warning
from fls3d.cli._outdir import removes_empty_output

__all__ = ["fuse"]


def _npz_bytes(arrays: dict[str, Any]) -> bytes:
    import numpy as np

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


@removes_empty_output
def fuse(
    dataset: Annotated[Path, typer.Argument(help="Native dataset directory, bag, .sonar file or paper snapshot.")],
    calibration: Annotated[
        Path,
        typer.Option(
            "--calibration", "-c", help="calibration.json / .toml; a rigid6 one carries the full mount itself."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (created; a rerun resumes).")],
    mount: Annotated[
        str | None,
        typer.Option(
            "--mount",
            help="For a 4-parameter calibration: the measured x,y,z,roll_deg,pitch_deg,yaw_deg (METRES, DEGREES) "
            "that supplies what theta cannot see (x, z, roll, pitch); default 0.",
        ),
    ] = None,
    frames: Annotated[
        str | None, typer.Option("--frames", help="Frames to fuse, START:STOP:STEP (Python slice) or an index.")
    ] = None,
    pictures: Annotated[int, typer.Option("--pictures", min=0, help="Pictures of this many frames.")] = 4,
    time_offset: TimeOffsetOption = None,
    max_gap: MaxGapOption = None,
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (paper snapshots: default 6).")
    ] = None,
) -> None:
    """Colour the 3D clouds by the FLS echo and give the FLS pixels the elevation the FLS cannot measure."""
    import numpy as np
    from rich.console import Console
    from rich.progress import Progress

    from fls3d.cli._options import parse_mount
    from fls3d.cli.evaluate import file_time_offset
    from fls3d.data import Cloud, parse_frame_slice
    from fls3d.errors import Fls3dError
    from fls3d.fusion import elevation_map, sample_fls
    from fls3d.geometry import rigid6_from_calibration
    from fls3d.io.atomic import atomic_write_bytes, atomic_write_text
    from fls3d.io.calibration_file import read_calibration
    from fls3d.io.detect import read_dataset
    from fls3d.io.ply import write_ply
    from fls3d.io.run import check_output_dir
    from fls3d.report.fusion import fusion_png

    check_output_dir(out)
    console = Console(stderr=True)
    calib = read_calibration(calibration)
    failed_verdict_warning(calibration)
    measured = parse_mount(mount, option="--mount") if mount is not None else None
    model = rigid6_from_calibration(calib, mount=measured)
    if calib.model == "rigid6":
        held = "as in the calibration file"
        if measured is not None:
            console.print("[yellow]--mount ignored: the calibration is a full (rigid6) one")
    else:
        held = "x, z, roll, pitch from --mount" if measured is not None else "x, z, roll, pitch held at 0"
        console.print(f"[yellow]{calibration} is a 4-parameter calibration: the full model's {held}")
    offset = time_offset if time_offset is not None else (file_time_offset(calibration) or 0.0)
    data = read_dataset(dataset, range_max=range_max)
    if not data.pings:
        raise Fls3dError(f"{dataset}: the dataset has no FLS images to fuse with")
    pairs = data.frames(max_gap_s=max_gap, time_offset_s=offset)
    selected = pairs[parse_frame_slice(frames)] if frames is not None else pairs
    if not selected:
        raise Fls3dError(f"{dataset}: no frame to fuse ({len(pairs)} paired frames, selection {frames!r})")
    key_source = json.dumps(
        {"dataset": str(dataset.resolve()), "model": model.as_array().tolist(), "offset": offset}, sort_keys=True
    )
    key = hashlib.sha256(key_source.encode()).hexdigest()[:16]
    for folder in ("clouds", "elevation", "pictures", "frames"):
        (out / folder).mkdir(parents=True, exist_ok=True)
    run = {
        "key": key,
        "dataset": str(dataset),
        "calibration_file": str(calibration),
        "model": calib.model,
        "pose": model.pose.to_dict(),
        "scales": {"s_r": model.s_r, "s_alpha": model.s_alpha},
        "held": held,
        "time_offset_s": offset,
    }
    atomic_write_text(out / "run.json", json.dumps(run, indent=2) + "\n")
    picture_every = max(1, len(selected) // pictures) if pictures else 0
    records: list[dict[str, Any]] = []
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("fusing", total=len(selected))
        for position, frame in enumerate(selected):
            name = f"{frame.index:06d}"
            record_path = out / "frames" / f"{name}.json"
            if record_path.is_file():
                try:
                    previous = json.loads(record_path.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    previous = {}
                if isinstance(previous, dict) and previous.get("key") == key:
                    records.append(previous)
                    progress.advance(task)
                    continue
            points = np.asarray(frame.cloud.points)
            samples = sample_fls(frame.ping.image, points, model, data.fan)
            fused = elevation_map(frame.ping.image, points, model, data.fan)
            inside = samples.inside
            cloud = frame.cloud
            kept = Cloud(
                stamp_ns=cloud.stamp_ns,
                points=cloud.points[inside],
                intensity=None if cloud.intensity is None else cloud.intensity[inside],
                labels=None if cloud.labels is None else cloud.labels[inside],
            )
            write_ply(out / "clouds" / f"{name}.ply", kept, extra={"fls_intensity": samples.intensity[inside]})
            arrays = {
                "elevation": fused.elevation,
                "height": fused.height,
                "confidence": fused.confidence,
                "spread": fused.spread,
            }
            atomic_write_bytes(out / "elevation" / f"{name}.npz", _npz_bytes(arrays))
            if picture_every and position % picture_every == 0 and position // picture_every < pictures:
                png = fusion_png(frame.ping.image, fused, points, samples, title=f"frame {frame.index}")
                atomic_write_bytes(out / "pictures" / f"{name}.png", png)
            known = fused.estimated
            record = {
                "key": key,
                "frame": frame.index,
                "fls_index": frame.fls_index,
                "points": int(points.shape[0]),
                "points_in_aperture": int(np.count_nonzero(inside)),
                "target_pixels": int(np.count_nonzero(fused.targets)),
                "pixels_with_elevation": int(np.count_nonzero(known)),
                "median_confidence": float(np.median(fused.confidence[known])) if np.any(known) else 0.0,
            }
            atomic_write_text(record_path, json.dumps(record, indent=2) + "\n")
            records.append(record)
            progress.advance(task)
    summary = {"key": key, "frames": records}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    in_aperture = sum(r["points_in_aperture"] for r in records)
    total = sum(r["points"] for r in records)
    with_elevation = sum(r["pixels_with_elevation"] for r in records)
    targets = sum(r["target_pixels"] for r in records)
    typer.echo(
        f"fused {len(records)} frames: {in_aperture} of {total} points inside the FLS aperture coloured, "
        f"{with_elevation} of {targets} target pixels given an elevation -> {out}"
    )
