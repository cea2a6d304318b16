"""The FLS target detector on ARIS-like tank images: issue 10's three bars on images we simulate, not the real ones.

The project owners will run ``fls3d.features.target_mask(image, fan)`` on 99 real ARIS Explorer 3000 images
(3 MHz, 128 beams, 30 deg, a tank with debris on a floor and a tank wall, hand-labelled). We do not have them, so
this benchmark simulates their setup in the realistic world and scores the bars against the simulator's object
masks:

* found: share of the images where the detector keeps a target (bar: >= 80 %);
* on target: share of the mask's pixels within ``--tolerance-px`` of a labelled object OR the tank wall (bar:
  >= 60 %), pooled over the case's images (the mean of the per-image shares is printed too);
* touched: share of the labelled objects in view (at least ``--min-object-px`` truth pixels; the wall not counted)
  that the mask touches (bar: >= 40 %).

The real fan's pixel size is unknown, so every scene is drawn at several image heights, down to a fan with about
one pixel a beam at its far edge. Cases (``--cases``):

* ``tank``: the ``blocks`` scene's floor with 24 pieces of debris (about a third of them inside the 30 deg fan),
  its cinder blocks and piling, and a tank wall (a 6 m long, 1.5 m high concrete slab) 4.4 m ahead; 5 m range;
* ``mixed``, ``wall``: those scenes through the same 30 deg, 128-beam fan at 5 m;
* ``bare``: the realistic floor with no body at all (no block, debris or piling): "found" should be 0, and
  "mask share of fan" says how much of the floor the detector takes for targets;
* variants of ``tank`` at 600 px as a user passes them: ``float`` (the image / 255 as float64 in [0, 1]),
  ``uint16`` (the image x 257), ``border`` (a black band of 4 px inside the fan's edge, as exported images
  have), ``lowgain`` (objects 8 dB dimmer: object / background about 1.3x instead of the real 1.7x).

    .venv/bin/python benchmarks/detector_realike.py --pings 8 --seeds 0,1,2
    .venv/bin/python benchmarks/detector_realike.py --pings 8 --cases tank --heights 240,400,800,1200
    .venv/bin/python benchmarks/detector_realike.py --pings 8 --seeds 0,1,2 --cases bare --heights 240,600,1200
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Iterator

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.features import FeatureError, TargetSettings, detect_targets
from fls3d.geometry import FanGeometry
from fls3d.sim import SceneConfig, SimConfig, with_setup
from fls3d.sim.config import BoxSpec
from fls3d.sim.generate import plan, render_ping_truth

WALL = BoxSpec(x=4.4, y=0.0, length=0.3, width=6.0, height=1.5, reflectivity=1.0)
"""The tank wall: a concrete slab across the fan, labelled as an object so that the truth mask holds it."""

ARIS = {"range_max": 5.0, "hfov_deg": 30.0, "beams": 128}
LOWER_GAIN_DB = 8.0
"""How much dimmer the objects are in the ``lowgain`` variant."""
VARIANTS = ("uint8", "float", "uint16", "border", "lowgain")


@dataclasses.dataclass
class Tally:
    """Pooled counts of one case."""

    images: int = 0
    found: int = 0
    mask_px: int = 0
    on_target_px: int = 0
    shares: list[float] = dataclasses.field(default_factory=list)
    objects: int = 0
    touched: int = 0
    ratios: list[float] = dataclasses.field(default_factory=list)
    mask_share: list[float] = dataclasses.field(default_factory=list)
    seconds: list[float] = dataclasses.field(default_factory=list)


def scene_config(
    scene: str, *, seed: int, frames: int, height: int, lowgain: bool, beam_width_deg: float | None = None
) -> SimConfig:
    """The realistic world's ``scene`` through an ARIS-like fan ``height`` px high (``tank``: blocks, debris, wall)."""
    if scene == "tank":
        scene_config = SceneConfig(kind="blocks", debris=24, extra_boxes=(WALL,))
    elif scene == "bare":
        scene_config = SceneConfig(kind="blocks", blocks=(), debris=0, clutter_pilings=())
    else:
        scene_config = SceneConfig(kind=scene)  # type: ignore[arg-type]
    base = SimConfig(seed=seed, frames=frames, world="realistic", scene=scene_config)
    if lowgain:
        base = dataclasses.replace(
            base, sea_fls=dataclasses.replace(base.sea_fls, object_gain_db=base.sea_fls.object_gain_db - LOWER_GAIN_DB)
        )
    if beam_width_deg is not None:
        base = dataclasses.replace(base, fls=dataclasses.replace(base.fls, beam_width=math.radians(beam_width_deg)))
    if scene == "bare":  # nothing for the scene coverage check to see: set the fan alone
        fan = with_setup(dataclasses.replace(base, scene=SceneConfig()), height=height, **ARIS)[0].fan  # type: ignore[arg-type]
        return dataclasses.replace(base, fan=fan)
    config, _ = with_setup(base, height=height, **ARIS)  # type: ignore[arg-type]
    return config


def as_user_passes(image: NDArray[np.uint8], fan: FanGeometry, variant: str) -> NDArray[np.generic]:
    """The simulated uint8 image as a user might hand it over (see the module docstring)."""
    if variant == "float":
        return image.astype(np.float64) / 255.0
    if variant == "uint16":
        return image.astype(np.uint16) * 257
    if variant == "border":
        inner = cv2.erode(fan.fan_mask.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        return np.where(inner, image, 0).astype(np.uint8)
    return image


def pings(config: SimConfig, count: int) -> Iterator[tuple[NDArray[np.uint8], NDArray[np.int32], NDArray[np.bool_]]]:
    """``count`` evenly spread pings: the image, the truth's body numbers, and which body numbers are the wall."""
    layout = plan(config)
    bodies = layout.scene.bodies
    wall = np.zeros(len(bodies) + 1, dtype=bool)
    for number, body in enumerate(bodies, start=1):
        size = getattr(body, "size", None)
        wall[number] = size is not None and abs(size[1] - WALL.width) < 1e-9 and abs(size[0] - WALL.length) < 1e-9
    n = len(layout.fls_poses)
    for index in np.linspace(0, n - 1, count).round().astype(int):
        if not bodies:  # render_ping_truth(instances=True) fails on a scene without bodies (IndexError in sea_fls)
            image = render_ping_truth(layout, int(index)).image
            yield image, np.zeros(image.shape, dtype=np.int32), wall
            continue
        rendered = render_ping_truth(layout, int(index), instances=True)
        assert rendered.object_ids is not None
        yield rendered.image, rendered.object_ids, wall


def score(
    tally: Tally,
    mask: NDArray[np.bool_],
    image: NDArray[np.uint8],
    ids: NDArray[np.int32],
    wall: NDArray[np.bool_],
    fan: FanGeometry,
    *,
    tolerance_px: int,
    min_object_px: int,
) -> None:
    inside = fan.fan_mask
    target = ids > 0
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * tolerance_px + 1, 2 * tolerance_px + 1))
    near = cv2.dilate(target.astype(np.uint8), kernel).astype(bool)
    tally.images += 1
    tally.found += int(mask.any())
    tally.mask_px += int(mask.sum())
    tally.on_target_px += int((mask & near).sum())
    if mask.any():
        tally.shares.append(float((mask & near).sum() / mask.sum()))
    labels, counts = np.unique(ids[target & ~wall[ids]], return_counts=True)
    for label in labels[counts >= min_object_px]:
        tally.objects += 1
        tally.touched += int((mask & (ids == label)).any())
    objects = target & ~wall[ids] & inside
    background = inside & ~cv2.dilate(target.astype(np.uint8), kernel).astype(bool)
    if objects.any():
        tally.ratios.append(float(image[objects].mean() / max(image[background].mean(), 1e-6)))
    tally.mask_share.append(float(mask[inside].mean()))


def run_case(scene: str, height: int, variant: str, args: argparse.Namespace, settings: TargetSettings) -> Tally:
    tally = Tally()
    for seed in (int(s) for s in args.seeds.split(",")):
        config = scene_config(
            scene,
            seed=seed,
            frames=max(2, args.pings // 2),
            height=height,
            lowgain=variant == "lowgain",
            beam_width_deg=args.beam_width_deg,
        )
        run_seed(tally, config, variant, args, settings)
    return tally


def run_seed(tally: Tally, config: SimConfig, variant: str, args: argparse.Namespace, settings: TargetSettings) -> None:
    fan = config.fan
    for image, ids, wall in pings(config, args.pings):
        given = as_user_passes(image, fan, variant)
        start = time.process_time()
        mask, _ = detect_targets(given, fan, settings)
        tally.seconds.append(time.process_time() - start)
        score(tally, mask, image, ids, wall, fan, tolerance_px=args.tolerance_px, min_object_px=args.min_object_px)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pings", type=int, default=8)
    parser.add_argument("--seeds", default="0", help="comma-separated world seeds; a case pools their pings")
    parser.add_argument("--cases", default="tank,mixed,wall,variants")
    parser.add_argument("--heights", default="240,400,800,1200")
    parser.add_argument("--tolerance-px", type=int, default=2)
    parser.add_argument("--min-object-px", type=int, default=10)
    parser.add_argument("--background", choices=("band", "structure"), default="band")
    parser.add_argument(
        "--beam-width-deg",
        type=float,
        default=None,
        help="the FLS's -3 dB horizontal beam width (default: the simulator's, 1 deg, an Oculus M750d's)",
    )
    args = parser.parse_args()
    settings = TargetSettings(background=args.background)
    heights = [int(h) for h in args.heights.split(",")]
    runs: list[tuple[str, int, str]] = []
    for case in args.cases.split(","):
        if case == "variants":
            runs += [("tank", 600, variant) for variant in VARIANTS]
        else:
            runs += [(case, height, "uint8") for height in heights]
    print(
        f"realistic world, ARIS-like fan (5 m, 30 deg, 128 beams), {args.pings} pings a seed, seeds {args.seeds}, "
        f"tolerance {args.tolerance_px} px, objects of >= {args.min_object_px} px, background {args.background}, "
        f"beam width {args.beam_width_deg or 1.0:g} deg"
    )
    print(
        "| scene | fan h x w px | passed as | object / background | found | on objects or wall (pooled; mean) "
        "| objects touched | mask share of fan | CPU ms a ping |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for scene, height, variant in runs:
        try:
            tally = run_case(scene, height, variant, args, settings)
        except FeatureError as error:
            print(f"| {scene} | {height} px | {variant} | refused: {error} |", flush=True)
            continue
        fan = scene_config(scene, seed=0, frames=2, height=height, lowgain=False).fan
        pooled = tally.on_target_px / tally.mask_px if tally.mask_px else float("nan")
        mean = float(np.mean(tally.shares)) if tally.shares else float("nan")
        touched = tally.touched / tally.objects if tally.objects else float("nan")
        ratio = float(np.median(tally.ratios)) if tally.ratios else float("nan")
        print(
            f"| {scene} | {fan.height} x {fan.w} | {variant} | {ratio:.2f} | {tally.found}/{tally.images} "
            f"| {pooled:.2f}; {mean:.2f} | {touched:.2f} ({tally.touched}/{tally.objects}) "
            f"| {np.mean(tally.mask_share):.1%} | {np.median(tally.seconds) * 1e3:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
