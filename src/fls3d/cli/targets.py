"""``fls3d targets``: what the FLS target detector sees on every ping, to check a recording before calibrating.

Writes ``targets_NN.png`` contact sheets (each ping's fan with the mask outlined in red, and below it the ping
number with the patch count and contrast, or "refused" in amber) and ``targets.csv`` with one line
per ping: kept, patches, the largest patch's share, contrast, the mask's share of the fan and the reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from fls3d.features import TargetReport

__all__ = ["targets"]

_TILE_WIDTH = 320
_COLUMNS = 6
_ROWS_PER_SHEET = 8


@removes_empty_output
def targets(
    dataset: Annotated[Path, typer.Argument(help="Native dataset directory, paper snapshot, bag or .sonar file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the contact sheets and targets.csv.")],
    pings: Annotated[
        str, typer.Option("--pings", help="Python slice over the FLS pings, e.g. 0:600:10 (default: all).")
    ] = ":",
    background_pings: Annotated[
        int,
        typer.Option(
            "--background-pings",
            help="Pool the detector's ring x sector background over this many evenly spread pings (0: per ping).",
        ),
    ] = 0,
    range_max: Annotated[
        float | None, typer.Option("--range-max", help="FLS display range in metres (snapshots: default 6).")
    ] = None,
) -> None:
    """Run the FLS target detector on every ping of DATASET and draw what it sees (contact sheets + CSV)."""
    import csv
    import io

    import cv2
    import numpy as np
    from rich.progress import track

    from fls3d.data import parse_frame_slice
    from fls3d.errors import Fls3dError
    from fls3d.features import detect_targets, ping_background
    from fls3d.io.atomic import atomic_write_bytes
    from fls3d.io.detect import read_dataset
    from fls3d.io.run import check_output_dir

    check_output_dir(out)
    if background_pings < 0:
        raise typer.BadParameter("--background-pings must be >= 0")
    data = read_dataset(dataset, range_max=range_max)
    if not data.pings:
        raise Fls3dError(f"{dataset}: the recording holds no FLS ping")
    chosen = list(range(len(data.pings)))[parse_frame_slice(pings)]
    if not chosen:
        raise Fls3dError(f"{dataset}: --pings {pings} selects no ping (of {len(data.pings)})")
    fan = data.fan
    background = None
    if background_pings > 0:
        spread = np.unique(np.linspace(0, len(chosen) - 1, min(background_pings, len(chosen))).round().astype(int))
        background = ping_background([data.pings[chosen[k]].image for k in spread], fan)
    out.mkdir(parents=True, exist_ok=True)
    lines = io.StringIO()
    writer = csv.writer(lines, lineterminator="\n")
    writer.writerow(["ping", "stamp_ns", "kept", "patches", "largest_share", "contrast", "mask_share", "reason"])
    tiles: list[NDArray[np.uint8]] = []
    kept = 0
    for number in track(chosen, description="targets", transient=True):
        ping = data.pings[number]
        mask, report = detect_targets(ping.image, fan, background=background)
        kept += report.kept
        writer.writerow(
            [
                number,
                ping.stamp_ns,
                int(report.kept),
                report.n_patches,
                f"{report.largest_share:.3f}",
                f"{report.contrast:.3f}",
                f"{report.mask_share:.4f}",
                report.reason,
            ]
        )
        tiles.append(_tile(ping.image, mask, report, number))
    sheets = 0
    per_sheet = _COLUMNS * _ROWS_PER_SHEET
    for start in range(0, len(tiles), per_sheet):
        sheet = _sheet(tiles[start : start + per_sheet])
        ok, encoded = cv2.imencode(".png", sheet)
        if not ok:
            raise Fls3dError("could not encode a contact sheet as PNG")
        sheets += 1
        atomic_write_bytes(out / f"targets_{sheets:02d}.png", encoded.tobytes())
    atomic_write_bytes(out / "targets.csv", lines.getvalue().encode())
    typer.echo(
        f"targets found on {kept} of {len(chosen)} pings ({kept / len(chosen):.0%}); "
        f"wrote {sheets} contact sheet(s) and targets.csv to {out}"
    )
    if kept == 0:
        typer.echo("no ping has a target: calibration would fail on this recording; check the display range")


def _tile(image: NDArray[np.generic], mask: NDArray[np.bool_], report: TargetReport, number: int) -> NDArray[np.uint8]:
    import cv2
    import numpy as np

    from fls3d.features import as_grey

    grey = as_grey(image)
    picture = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    outline = cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    picture[outline] = (0, 0, 255)
    height = max(1, round(picture.shape[0] * _TILE_WIDTH / picture.shape[1]))
    small = cv2.resize(picture, (_TILE_WIDTH, height), interpolation=cv2.INTER_AREA)
    caption = np.zeros((22, _TILE_WIDTH, 3), dtype=np.uint8)
    verdict = f"{number}: {report.n_patches} patch, c {report.contrast:.2f}" if report.kept else f"{number}: refused"
    colour = (255, 255, 255) if report.kept else (0, 200, 255)
    cv2.putText(caption, verdict, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    tile: NDArray[np.uint8] = np.vstack([small, caption])
    return tile


def _sheet(tiles: list[NDArray[np.uint8]]) -> NDArray[np.uint8]:
    import numpy as np

    height = max(tile.shape[0] for tile in tiles)
    padded = [np.pad(t, ((0, height - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    while len(padded) % _COLUMNS:
        padded.append(np.zeros_like(padded[0]))
    rows = [np.hstack(padded[k : k + _COLUMNS]) for k in range(0, len(padded), _COLUMNS)]
    sheet: NDArray[np.uint8] = np.vstack(rows)
    return sheet
