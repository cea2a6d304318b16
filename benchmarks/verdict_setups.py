"""The verdict on sensor setups nobody tuned on: its figures, end to end and at the true theta.

``run``: each setup of ``accuracy_setups.py`` simulated (realistic world, identity start) and calibrated as there
(``accuracy_calibrate.measure``); prints the error, the verdict and the figures the verdict rests on, with the
check scale (``fls3d.calib.checks.check_scale_m``) and the whole-target percentile
(``fls3d.calib.checks.whole_target_percentile``).

``truth``: no calibration; the Table II coverage of the TRUE theta on 8 frames spread over the recording, with the
default fan's percentile (98.5) and with the one kept to the default fan's square metres, and the median target
range of the run's own target contexts (what ``check_scale_m`` reads).

    .venv/bin/python benchmarks/verdict_setups.py --only run --setups m750d-10m,beams128 --seeds 0,1
    .venv/bin/python benchmarks/verdict_setups.py --only truth --setups m750d-10m,m750d-20m,wide-30m --seeds 0,1

``unrelated``: the negative control on a setup: its FLS pings with the clouds of another recording and block field
(``accuracy_verdict.unrelated``), calibrated with default settings; prints the verdict and its figures (it must
never pass).

    .venv/bin/python benchmarks/verdict_setups.py --only unrelated --setups m750d-20m --seeds 200,201 --frames 20
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import accuracy_calibrate
import accuracy_setups
import accuracy_verdict
from fls3d.calib import CalibrationSettings, calibrate_dataset
from fls3d.calib.checks import overlap_at, whole_target_percentile
from fls3d.calib.verdict import Verdict
from fls3d.features import WHOLE_TARGET_PERCENTILE
from fls3d.sim import simulate

FIGURES = (
    "check_scale_m",
    "whole_target_percentile",
    "coverage",
    "target_coverage",
    "contrast",
    "target_contrast",
    "slide_ratio",
    "mirror_ratio",
    "convention_ratio",
    "rangeflip_ratio",
    "rangeflip_contrast",
    "setup_specificity",
    "control_ratio",
)


def _setup(name: str) -> accuracy_setups.Setup:
    for setup in accuracy_setups.SETUPS:
        if setup.name == name:
            return setup
    raise SystemExit(f"unknown setup {name!r}; known: {', '.join(s.name for s in accuracy_setups.SETUPS)}")


def run(setup: accuracy_setups.Setup, scene: str, seed: int, frames: int) -> None:
    data = simulate(accuracy_setups.config_for(setup, scene=scene, seed=seed, frames=frames))
    measured = accuracy_calibrate.measure(data, 1)
    assert measured.result.verdict is not None
    error = np.round(measured.error, 3).tolist()
    _print(f"{setup.name} {scene} seed {seed}: error {error} (cm, deg, %, %)", measured.result.verdict)


def unrelated(setup: accuracy_setups.Setup, scene: str, seed: int, frames: int) -> None:
    data = accuracy_verdict.unrelated(accuracy_setups.config_for(setup, scene=scene, seed=seed, frames=frames))
    verdict = calibrate_dataset(data).verdict
    assert verdict is not None
    _print(f"{setup.name} {scene} seed {seed}, clouds of another recording:", verdict)


def _print(heading: str, verdict: Verdict) -> None:
    figures = {
        name: round(value, 3) if isinstance(value, float) else value
        for name in FIGURES
        if (value := verdict.figures.get(name)) is not None
    }
    print(f"{heading} -> {verdict.status} {json.dumps(figures)}")
    for reason in verdict.reasons:
        print(f"    - {reason[:160]}")


def truth(setup: accuracy_setups.Setup, scene: str, seed: int, frames: int) -> None:
    data = simulate(accuracy_setups.config_for(setup, scene=scene, seed=seed, frames=frames))
    assert data.truth is not None
    sequence = data.frames()
    chosen = [sequence[i] for i in np.linspace(0, len(sequence) - 1, min(8, len(sequence))).round().astype(int)]
    theta = data.truth.calibration.as_array()
    settings = CalibrationSettings()
    kept = overlap_at(data, chosen, theta, settings)
    import fls3d.calib.checks as checks

    original = checks.whole_target_percentile
    checks.whole_target_percentile = lambda fan: WHOLE_TARGET_PERCENTILE  # the fan-share mask of before
    try:
        share = overlap_at(data, chosen, theta, settings, scale_m=data.fan.range_max)
    finally:
        checks.whole_target_percentile = original
    print(
        f"{setup.name} {scene} seed {seed}: Table II at the truth {share.coverage:.3f} (percentile "
        f"{WHOLE_TARGET_PERCENTILE}) -> {kept.coverage:.3f} (percentile {whole_target_percentile(data.fan):.3f}); "
        f"target coverage {kept.target_coverage:.3f}, target contrast {share.target_contrast:.2f} (shifts of the "
        f"display range) -> {kept.target_contrast:.2f} (check scale {kept.scale_m:.2f} m)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", choices=("run", "truth", "unrelated"), default="run")
    parser.add_argument("--setups", default="default,m750d-10m,beams128,m750d-20m")
    parser.add_argument("--scenes", default="blocks")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--frames", type=int, default=10)
    options = parser.parse_args()
    for name in options.setups.split(","):
        setup = _setup(name)
        for scene in options.scenes.split(","):
            for seed in (int(s) for s in options.seeds.split(",")):
                {"run": run, "truth": truth, "unrelated": unrelated}[options.only](setup, scene, seed, options.frames)


if __name__ == "__main__":
    main()
