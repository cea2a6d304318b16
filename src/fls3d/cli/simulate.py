"""``fls3d simulate OUT``: a simulated recording of both sonars with its ground truth."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from fls3d.cli._outdir import removes_empty_output

if TYPE_CHECKING:
    import numpy as np

    from fls3d.data import Dataset
    from fls3d.geometry import Calibration
    from fls3d.sim import SimConfig

__all__ = ["simulate", "tape_measured"]


class DatasetFormat(enum.StrEnum):
    """On-disk layouts ``fls3d simulate`` can write."""

    native = "native"
    paper = "paper"
    bag = "bag"


class World(enum.StrEnum):
    """Which simulated world: tuned to real sonar statistics, or the first, easier one."""

    realistic = "realistic"
    clean = "clean"


class SceneKind(enum.StrEnum):
    """What stands in front of the sonars."""

    blocks = "blocks"
    mixed = "mixed"
    wall = "wall"


class TrajectoryKind(enum.StrEnum):
    """How the vehicle moves."""

    drift = "drift"
    lively = "lively"
    static = "static"


class GeometryMode(enum.StrEnum):
    """How the simulated FLS relates to the 3D sonar."""

    paper = "paper"
    physical = "physical"


@removes_empty_output
def simulate(
    out: Annotated[Path, typer.Argument(help="Directory to create for the dataset.")],
    frames: Annotated[int, typer.Option("--frames", "-n", min=1, help="Number of 3D-sonar clouds.")] = 60,
    seed: Annotated[int, typer.Option("--seed", help="Seed: the same seed gives the same dataset.")] = 0,
    turbidity: Annotated[float, typer.Option("--turbidity", min=0.0, help="0 clear, 1 default, 3+ very turbid.")] = 1.0,
    theta: Annotated[
        str | None,
        typer.Option("--theta", help="True calibration dy_m,psi_deg,s_r,s_alpha (default near the paper's)."),
    ] = None,
    random_theta: Annotated[
        bool, typer.Option("--random-theta", help="Draw the true calibration from the seed within the bounds.")
    ] = False,
    time_offset: Annotated[
        float, typer.Option("--time-offset", help="True offset added to 3D-sonar stamps to reach the FLS clock, s.")
    ] = 0.0,
    geometry: Annotated[
        GeometryMode, typer.Option("--geometry", help="paper: exact 4-parameter model; physical: 6-DoF, slant range.")
    ] = GeometryMode.paper,
    mount: Annotated[
        str | None,
        typer.Option(
            "--mount",
            help="Physical geometry: the FLS pose relative to the 3D sonar, x,y,z,roll_deg,pitch_deg,yaw_deg "
            "(METRES, DEGREES; FRD, yaw-pitch-roll, positive pitch raises the nose); theta then sets only the "
            "display scales.",
        ),
    ] = None,
    dataset_format: Annotated[
        DatasetFormat,
        typer.Option(
            "--format",
            help="native (fls3d layout), paper (the authors' snapshot) or bag (a ROS 2 mcap bag as the real drivers "
            "record: OUT/recording holds an APL-style ProjectedSonarImage and a Water Linked PointCloud2).",
        ),
    ] = DatasetFormat.native,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace OUT if it exists.")] = False,
    world: Annotated[
        World,
        typer.Option("--world", help="realistic: tuned to real sonar statistics (default); clean: the easy world."),
    ] = World.realistic,
    scene: Annotated[
        SceneKind,
        typer.Option("--scene", help="blocks: the paper's four cinder blocks; mixed: pipes, tyre, boulders; wall."),
    ] = SceneKind.blocks,
    trajectory: Annotated[
        TrajectoryKind,
        typer.Option("--trajectory", help="drift: slow drift (default); lively: fast motion, a time offset shows."),
    ] = TrajectoryKind.drift,
    range_max: Annotated[
        float | None,
        typer.Option(
            "--range-max",
            help="FLS display range, METRES (default 6, an Oculus M750d's low-frequency mode); the objects stay where "
            "they are unless --scene-scale moves them.",
        ),
    ] = None,
    hfov: Annotated[
        float | None,
        typer.Option("--hfov", help="FLS horizontal aperture, DEGREES (default 130; an M1200d's high mode is 70)."),
    ] = None,
    beams: Annotated[int | None, typer.Option("--beams", help="FLS beams across the aperture (default 512).")] = None,
    height: Annotated[
        int | None,
        typer.Option("--height", help="FLS image height in PIXELS, the display range's length (default 600)."),
    ] = None,
    scene_scale: Annotated[
        float | None,
        typer.Option(
            "--scene-scale",
            help="Move the scene's objects this many times farther out, and fly the vehicle this many times higher, "
            "so the view keeps its angles (objects keep their size; default 1). Use it with a longer --range-max.",
        ),
    ] = None,
) -> None:
    """Simulate an FLS and a 3D sonar looking at a scene on (or beside) a seafloor, with known ground truth.

    The FLS defaults to an Oculus M750d at a 6 m range; --range-max, --hfov, --beams and --height describe
    another fan, and --scene-scale moves the scene out to meet a longer range.

    Besides the dataset, OUT/truth/ holds the true calibration, a tape-measured one, and (native format) one
    PNG per ping under truth/fls_masks/ marking the pixels the objects' echo dominates (255) for scoring a
    detector.
    """
    import dataclasses
    import math

    import numpy as np
    from rich.progress import Progress

    from fls3d.cli._options import parse_mount, parse_theta
    from fls3d.io.calibration_file import write_calibration_toml
    from fls3d.sim import SceneConfig, SimConfig, TrajectoryConfig
    from fls3d.sim import simulate as simulate_dataset

    if theta is not None and random_theta:
        raise typer.BadParameter("give either --theta or --random-theta, not both")
    motion = {
        TrajectoryKind.drift: TrajectoryConfig(),
        TrajectoryKind.lively: TrajectoryConfig.lively(),
        TrajectoryKind.static: TrajectoryConfig.static(),
    }[trajectory]
    config = SimConfig(
        seed=seed,
        frames=frames,
        turbidity=turbidity,
        time_offset_s=time_offset,
        geometry_mode=geometry.value,
        world=world.value,
        scene=SceneConfig(kind=scene.value),
        trajectory=motion,
    )
    if dataset_format is DatasetFormat.paper and (hfov is not None or beams is not None):
        # the snapshot layout stores images and clouds only: its readers assume the paper's 130 deg, 512-beam fan
        raise typer.BadParameter(
            "the paper snapshot format stores no aperture or beam count (its readers assume the paper's 130 deg, "
            "512 beams): use --format native or bag for --hfov / --beams"
        )
    config = _with_setup(config, range_max=range_max, hfov=hfov, beams=beams, height=height, scene_scale=scene_scale)
    if theta is not None:
        config = dataclasses.replace(config, theta=parse_theta(theta, option="--theta"))
    elif random_theta:
        config = config.with_random_theta()
    if mount is not None:
        if geometry is not GeometryMode.physical:
            raise typer.BadParameter("--mount needs --geometry physical")
        config = dataclasses.replace(
            config, rig=dataclasses.replace(config.rig, mount=parse_mount(mount, option="--mount"))
        )

    masks: dict[int, np.ndarray] = {}

    def keep_mask(index: int, mask: np.ndarray) -> None:
        masks[index] = np.packbits(mask, axis=1)  # 1/8 of the memory until they are written

    with Progress(transient=True) as progress:
        task = progress.add_task("simulating", total=frames)
        data = simulate_dataset(
            config,
            on_frame=lambda done: progress.update(task, completed=done),
            on_ping=keep_mask if dataset_format is DatasetFormat.native else None,
        )
    if dataset_format is DatasetFormat.native:
        from fls3d.io.native import write_native

        write_native(data, out, overwrite=overwrite)
        _write_masks(out / "truth" / "fls_masks", masks, width=config.fan.w)
    elif dataset_format is DatasetFormat.bag:
        _write_sample_bag(data, out, overwrite=overwrite)
    else:
        from fls3d.io.reference import write_snapshot

        write_snapshot(data, out, overwrite=overwrite)
    assert data.truth is not None
    truth = data.truth
    truth_tables: dict[str, dict[str, object]] = {
        "truth": {"time_offset_s": truth.time_offset_s, "geometry_mode": truth.geometry_mode}
    }
    if truth.geometry_mode == "physical":
        from fls3d.sim.mounts import true_model

        model = true_model(truth)
        truth_tables["rigid6"] = {
            "pose": model.pose.to_dict(),
            "scales": {"s_r": model.s_r, "s_alpha": model.s_alpha},
            "note": "the exact full model (pose in metres and radians); calibration_params is its best 4-parameter fit",
        }
    write_calibration_toml(out / "truth" / "calibration.toml", truth.calibration, extra_tables=truth_tables)
    manual = tape_measured(truth.calibration, seed=seed)
    write_calibration_toml(
        out / "truth" / "manual.toml",
        manual,
        extra_tables={
            "provenance": {"what": "the truth as a tape measure gives it: d_y off by 1-2 cm, psi 0, scales 1"}
        },
    )
    c = truth.calibration
    typer.echo(
        f"wrote {len(data.clouds)} clouds and {len(data.pings)} FLS pings to "
        f"{out / 'recording' if dataset_format is DatasetFormat.bag else out} ({dataset_format.value} format)\n"
        f"true theta: dy {c.dy:+.4f} m, psi {math.degrees(c.psi):+.3f} deg, s_r {c.s_r:.4f}, "
        f"s_alpha {c.s_alpha:.4f}; time offset {truth.time_offset_s:+.3f} s -> {out / 'truth' / 'calibration.toml'}\n"
        f"a tape-measured 'manual' calibration for comparison -> {out / 'truth' / 'manual.toml'}"
    )
    if dataset_format is DatasetFormat.paper and range_max is not None:
        # the snapshot stores no display range: its readers take 6 m unless told
        typer.echo(f"note: the snapshot stores no range: read it back with --range-max {range_max:g}")


def _with_setup(
    config: SimConfig,
    *,
    range_max: float | None,
    hfov: float | None,
    beams: int | None,
    height: int | None,
    scene_scale: float | None,
) -> SimConfig:
    """``config`` with the fan and scene distance the options ask for; a clear error for a setup that cannot work."""
    from fls3d.sim.setups import SetupError, with_setup

    try:
        config, coverage = with_setup(
            config, range_max=range_max, hfov_deg=hfov, beams=beams, height=height, scene_scale=scene_scale
        )
    except SetupError as error:
        raise typer.BadParameter(str(error)) from error
    if coverage.outside:
        typer.echo(f"note: {coverage.describe()}", err=True)
    return config


def _write_sample_bag(data: Dataset, out: Path, *, overwrite: bool) -> None:
    # OUT/recording is the bag (a ROS 2 directory), OUT/truth the ground truth, as for the other formats.
    import shutil

    from fls3d.io.errors import DatasetError
    from fls3d.io.ros.writer import write_driver_bag

    if out.exists():
        if not overwrite:
            raise DatasetError(f"{out}: already exists (use --overwrite)")
        if not (out / "recording" / "metadata.yaml").is_file():
            raise DatasetError(f"{out}: exists and is not a sample bag fls3d wrote; not replacing it")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    write_driver_bag(data, out / "recording", flavour="mcap", fls_style="projected", cloud_frame="sonar_frame")


def _write_masks(folder: Path, masks: dict[int, np.ndarray], *, width: int) -> None:
    """One PNG per ping (NNNNNN.png, the ping's index in the FLS stream): 255 on the objects, 0 elsewhere."""
    import cv2
    import numpy as np

    from fls3d.io.atomic import atomic_write_bytes

    folder.mkdir(parents=True, exist_ok=True)
    for index, packed in sorted(masks.items()):
        mask = np.unpackbits(packed, axis=1, count=width).astype(bool)
        ok, encoded = cv2.imencode(".png", np.where(mask, np.uint8(255), np.uint8(0)))
        if not ok:
            raise typer.BadParameter(f"could not encode the object mask of ping {index}")
        atomic_write_bytes(folder / f"{index:06d}.png", encoded.tobytes())


def tape_measured(truth: Calibration, *, seed: int) -> Calibration:
    """What a tape measure gives for ``truth``: d_y off by 1-2 cm (seeded sign and size), psi 0, both scales 1.

    A tape measure reaches the lateral offset between the two sonars to a centimetre or two, cannot see a yaw of
    a fraction of a degree, and knows nothing of the FLS display scales.
    """
    import numpy as np

    from fls3d.geometry import Calibration

    rng = np.random.default_rng([seed, 0x7A9E])
    error = rng.uniform(0.01, 0.02) * rng.choice([-1.0, 1.0])
    return Calibration(dy=truth.dy + float(error), psi=0.0, s_r=1.0, s_alpha=1.0)
