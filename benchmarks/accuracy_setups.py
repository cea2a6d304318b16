"""Accuracy of the calibration on sensor setups nobody tuned on: other ranges, apertures, beam counts, image sizes.

Every setup is simulated in the realistic world (``fls3d.sim.with_setup``, what ``fls3d simulate --range-max
--hfov --beams --height --scene-scale`` runs), identity start, and calibrated as the CLI does
(``calibrate_dataset`` with default settings, through ``accuracy_calibrate.measure``). Per case: the error
(cm, deg, %, %), whether the 95 % interval holds the truth, the verdict and the seconds per frame.

    .venv/bin/python benchmarks/accuracy_setups.py --frames 10 --seeds 0,1 --scenes blocks,mixed
    .venv/bin/python benchmarks/accuracy_setups.py --only m750d-20m,wide-30m --seeds 0
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import accuracy_calibrate
from fls3d.sim import SceneConfig, SimConfig, simulate, with_setup


@dataclasses.dataclass(frozen=True)
class Setup:
    """A sensor setup: the ``with_setup`` options (``None`` keeps the default fan's value)."""

    name: str
    what: str
    range_max: float | None = None
    hfov_deg: float | None = None
    beams: int | None = None
    height: int | None = None
    scene_scale: float | None = None


SETUPS = (
    Setup("default", "M750d-like, 6 m, 130 deg, 512 beams, 600 px"),
    Setup("m750d-10m", "the default fan at a 10 m display range", range_max=10.0),
    Setup("m750d-20m", "the default fan at a 20 m display range", range_max=20.0),
    Setup("aperture70-256", "a 70 deg aperture with 256 beams (M1200d high mode)", hfov_deg=70.0, beams=256),
    Setup("height400", "the default fan drawn 400 px high", height=400),
    Setup("height1200", "the default fan drawn 1200 px high", height=1200),
    Setup("beams128", "128 beams across 130 deg (an ARIS-like beam count)", beams=128),
    Setup("aperture30-128", "a 30 deg aperture with 128 beams (ARIS Explorer 3000)", hfov_deg=30.0, beams=128),
    Setup("wide-30m", "130 deg at 30 m, the scene 3x farther and the vehicle 3x higher", range_max=30.0, scene_scale=3),
)
"""The setups; ``default`` already has 512 beams, so the 512-beam case is the default itself."""


def config_for(setup: Setup, *, scene: str, seed: int, frames: int, world: str = "realistic") -> SimConfig:
    """The ``world``'s ``scene`` seen through ``setup``, identity start (the default true theta)."""
    base = SimConfig(seed=seed, frames=frames, world=world, scene=SceneConfig(kind=scene))  # type: ignore[arg-type]
    config, _ = with_setup(
        base,
        range_max=setup.range_max,
        hfov_deg=setup.hfov_deg,
        beams=setup.beams,
        height=setup.height,
        scene_scale=setup.scene_scale,
    )
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--scenes", default="blocks,mixed")
    parser.add_argument("--mixed-seeds", default="0", help="seeds of the scenes other than blocks")
    parser.add_argument("--only", default=",".join(s.name for s in SETUPS))
    parser.add_argument("--jobs", type=int, default=1)
    options = parser.parse_args()
    chosen = [s for s in SETUPS if s.name in options.only.split(",")]
    print(
        "| setup | fan (h x w px, range, aperture, beams) | scene | seed | d_y err [cm] | psi err [deg] | "
        "s_r err [%] | s_alpha err [%] | in 95 % | verdict | frames used | s/frame |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for setup in chosen:
        for scene in options.scenes.split(","):
            seeds = options.seeds if scene == "blocks" else options.mixed_seeds
            for seed in (int(s) for s in seeds.split(",")):
                config = config_for(setup, scene=scene, seed=seed, frames=options.frames)
                fan = config.fan
                began = time.perf_counter()
                data = simulate(config)
                simulated = time.perf_counter() - began
                m = accuracy_calibrate.measure(data, options.jobs)
                r = m.result
                verdict = "-" if r.verdict is None else r.verdict.status
                if r.verdict is not None and r.verdict.status != "pass":
                    verdict += " (" + "; ".join(reason[:60] for reason in r.verdict.reasons[:2]) + ")"
                outside = [n for n, ok in zip(("d_y", "psi", "s_r", "s_alpha"), m.within, strict=True) if not ok]
                e = m.error
                print(
                    f"| {setup.name} | {fan.height}x{fan.w}, {fan.range_max:g} m, {np.degrees(fan.hfov):.0f} deg, "
                    f"{fan.n_beams} | {scene} | {seed} | {e[0]:+.3f} | {e[1]:+.3f} | {e[2]:+.3f} | {e[3]:+.3f} | "
                    f"{'yes' if not outside else 'no (' + ', '.join(outside) + ')'} | {verdict} | "
                    f"{r.frames_used}/{r.frames_total} | {m.seconds / max(r.frames_total, 1):.2f} |",
                    flush=True,
                )
                del data, simulated


if __name__ == "__main__":
    main()
