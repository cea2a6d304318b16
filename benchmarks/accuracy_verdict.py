"""False-pass and false-fail rates of the calibration verdict (``fls3d.calib.verdict``) on simulated runs.

Good runs: random true thetas (as ``accuracy_calibrate.py --only random``), identity start, turbidity 1 and 2.
Broken runs (each on several seeds), the mistakes users make:

* ``range8``: the fan says 8 m while the images were drawn for 6 m (``extract --range-max 8`` on a 6 m recording);
* ``range4``: 4.5 m stated for 6 m images;
* ``mirror``: the FLS images flipped left-right;
* ``flu``: the clouds in the other convention (y and z negated);
* ``unrelated``: the FLS pings of one recording with the clouds of another (other seed, other block field);
* ``offset1s``: a true 1 s clock offset given as 0, on the simulator's lively trajectory
  (``TrajectoryConfig.lively()``: fast surge, sway and yaw).

Setups the verdict was not tuned on (``--broken unseen``), to check that none gets a confident ``pass``:

* ``shift8``: each cloud replaced by the cloud 8 frames later (1.6 s; lively trajectory), stamps kept;
* ``range72``: 7.2 m stated for 6 m images (a range scale of 1.2);
* ``halfempty``: every other FLS ping blank (the fan black: a sonar that dropped half its pings);
* ``noise``: an FLS that sees nothing (the fan filled with speckle only).

Session 4 and 5 added more (``--broken unseen`` runs them all; see ``UNSEEN``): wrong apertures, ranges and units,
time offsets, a static vehicle, three frames, an empty scene, two dives, a wall; and (session 5) the range given
in feet, the clouds in reverse order (slow and lively), thinned to a third of their points or at half the rate
(legitimate), a wrong ``--fls-hfov`` by 15 % with the beams re-drawn, and the clouds' z negated alone; (session 7)
a 3D-sonar clock drifting against the FLS's (50 ms a second on a lively and a slow run, and a drift that reaches 1 s
by the end of a lively run) and an FLS mount knocked halfway through (d_y +15 cm, psi +4 deg). The ``trend_*``
columns are the drift check's figures (:mod:`fls3d.calib.trend`).

``--world`` picks the simulator's clean or realistic world.

For every run it prints the verdict and the figures its checks rest on, then the rates:

    .venv/bin/python benchmarks/accuracy_verdict.py --frames 30 --cases 20 --broken-cases 4 --jobs 2
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from fls3d.calib import CalibrationError, calibrate_dataset
from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import Calibration, FanGeometry
from fls3d.sim import SimConfig, simulate
from fls3d.sim.config import BlockPlacement, SceneConfig, TrajectoryConfig
from fls3d.sim.mistakes import redrawn_with_hfov as wrong_fov

LIVELY = TrajectoryConfig.lively()
WORLD = "clean"
OTHER_FIELD = SceneConfig(
    blocks=(
        BlockPlacement(2.0, math.radians(-15.0), math.radians(60.0)),
        BlockPlacement(3.2, math.radians(20.0), math.radians(0.0)),
        BlockPlacement(1.6, math.radians(35.0), math.radians(-40.0)),
    )
)


def wrong_range(data: Dataset, stated_m: float) -> Dataset:
    """The same images read with a wrong display range."""
    return dataclasses.replace(data, fan=dataclasses.replace(data.fan, range_max=stated_m), truth=None)


def mirrored(data: Dataset) -> Dataset:
    pings = [dataclasses.replace(ping, image=np.ascontiguousarray(ping.image[:, ::-1])) for ping in data.pings]
    return dataclasses.replace(data, pings=pings, truth=None)


def other_convention(data: Dataset) -> Dataset:
    flip = np.array([1.0, -1.0, -1.0], dtype=np.float32)
    clouds = [dataclasses.replace(cloud, points=(cloud.points * flip).astype(np.float32)) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds, truth=None)


def unrelated(config: SimConfig) -> Dataset:
    """FLS pings of ``config`` with the clouds of another seed and another block field (same clock)."""
    images = simulate(config)
    clouds_from = simulate(dataclasses.replace(config, seed=config.seed + 1000, scene=OTHER_FIELD))
    pings: list[FlsPing] = list(images.pings)
    clouds: list[Cloud] = list(clouds_from.clouds)
    return dataclasses.replace(images, pings=pings, clouds=clouds, truth=None)


def shifted(data: Dataset, frames: int) -> Dataset:
    """Each cloud replaced by the cloud ``frames`` later (cyclically), its stamp kept."""
    clouds = [
        dataclasses.replace(cloud, points=data.clouds[(k + frames) % len(data.clouds)].points)
        for k, cloud in enumerate(data.clouds)
    ]
    return dataclasses.replace(data, clouds=clouds, truth=None)


def half_empty(data: Dataset) -> Dataset:
    """Every other FLS ping black inside the fan."""
    pings = [
        dataclasses.replace(ping, image=np.zeros_like(ping.image)) if k % 2 else ping
        for k, ping in enumerate(data.pings)
    ]
    return dataclasses.replace(data, pings=pings, truth=None)


def speckle_only(data: Dataset, seed: int) -> Dataset:
    """An FLS that sees nothing: Rayleigh speckle inside the fan, no target."""
    random = np.random.default_rng(seed)
    fan = data.fan.fan_mask
    pings = []
    for ping in data.pings:
        grey = np.clip(random.rayleigh(40.0, size=ping.image.shape[:2]), 0, 255).astype(np.uint8)
        grey[~fan] = 0
        image = grey if ping.image.ndim == 2 else np.repeat(grey[:, :, None], ping.image.shape[2], axis=2)
        pings.append(dataclasses.replace(ping, image=image))
    return dataclasses.replace(data, pings=pings, truth=None)


def scaled_clouds(data: Dataset, factor: float) -> Dataset:
    """The clouds in other units (``factor`` 1000: millimetres read as metres)."""
    clouds = [dataclasses.replace(cloud, points=(cloud.points * factor).astype(np.float32)) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds, truth=None)


def swapped_axes(data: Dataset, order: tuple[int, int, int]) -> Dataset:
    """The clouds' axes read in another order (``(1, 0, 2)``: x and y swapped, an ENU/NED-order mix-up)."""
    clouds = [dataclasses.replace(cloud, points=np.ascontiguousarray(cloud.points[:, order])) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds, truth=None)


def two_dives(config: SimConfig, *, clouds_only: bool) -> Dataset:
    """Two recordings concatenated: the first half of the frames from ``config``, the second from another dive
    (other seed and block field, same rig), on one continuous clock. With ``clouds_only`` the FLS pings are all
    from the first dive and only the clouds' second half comes from the other (a bag whose 3D-sonar topic was
    spliced from another dive)."""
    first = simulate(config)
    other = simulate(dataclasses.replace(config, seed=config.seed + 1000, scene=OTHER_FIELD))
    half_c = len(first.clouds) // 2
    half_p = len(first.pings) // 2
    clouds = [
        cloud if k < half_c else dataclasses.replace(cloud, points=other.clouds[k].points)
        for k, cloud in enumerate(first.clouds)
    ]
    pings = list(first.pings)
    if not clouds_only:
        pings = [
            ping if k < half_p else dataclasses.replace(ping, image=other.pings[k].image)
            for k, ping in enumerate(first.pings)
        ]
    truth = first.truth if not clouds_only else None
    return dataclasses.replace(first, pings=pings, clouds=clouds, truth=truth)


def empty_scene(config: SimConfig) -> Dataset:
    """A scene with nothing in view: the blocks placed 40 m behind the vehicle, only the floor in the fans."""
    far = (BlockPlacement(40.0, math.radians(179.0), 0.0),)
    return simulate(dataclasses.replace(config, scene=SceneConfig(blocks=far)))


def reversed_clouds(data: Dataset) -> Dataset:
    """The clouds of the right recording in reverse order, their stamps kept (a bag re-indexed backwards). The
    mount is unchanged, so the truth is kept: the benchmark prints how far off the calibration is (a slow run's
    reversed clouds still pair each ping with nearly its own view)."""
    clouds = [
        dataclasses.replace(cloud, points=data.clouds[len(data.clouds) - 1 - k].points)
        for k, cloud in enumerate(data.clouds)
    ]
    return dataclasses.replace(data, clouds=clouds)


def clock_drift(data: Dataset, rate: float) -> Dataset:
    """The clouds' stamps drifting against the pings' by ``rate`` seconds a second from the first cloud on (a
    3D-sonar clock running fast, never synchronised): the pairing goes wrong more and more over the recording.
    The mount is unchanged, so the truth is kept."""
    first = data.clouds[0].stamp_ns
    clouds = [
        dataclasses.replace(cloud, stamp_ns=int(cloud.stamp_ns + round(rate * (cloud.stamp_ns - first))))
        for cloud in data.clouds
    ]
    return dataclasses.replace(data, clouds=clouds)


def mount_moved(config: SimConfig, shift: tuple[float, float]) -> Dataset:
    """The FLS mount knocked halfway through the recording: the second half of the pings rendered with d_y and psi
    moved by ``shift`` (m, rad), the same vehicle path, scene and noise. No single theta is right: no truth."""
    first = simulate(config)
    theta = config.theta.as_array() + np.array([shift[0], shift[1], 0.0, 0.0])
    moved = simulate(dataclasses.replace(config, theta=Calibration.from_array(theta)))
    half = len(first.pings) // 2
    pings = [ping if k < half else moved.pings[k] for k, ping in enumerate(first.pings)]
    return dataclasses.replace(first, pings=pings, truth=None)


def thinned_clouds(data: Dataset, keep: int) -> Dataset:
    """Every ``keep``-th point of each cloud (a subsampled export): a legitimate, sparser recording."""
    clouds = [dataclasses.replace(cloud, points=np.ascontiguousarray(cloud.points[::keep])) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds)


def every_other_cloud(data: Dataset) -> Dataset:
    """Every other cloud dropped (a recording at half the 3D sonar's rate): legitimate, half the frames."""
    return dataclasses.replace(data, clouds=list(data.clouds[::2]))


def flipped_z(data: Dataset) -> Dataset:
    """The clouds' z negated alone (a driver that reports "up" for FRD's "down")."""
    flip = np.array([1.0, 1.0, -1.0], dtype=np.float32)
    clouds = [dataclasses.replace(cloud, points=(cloud.points * flip).astype(np.float32)) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds, truth=None)


def fov_redrawn(data: Dataset, stated: float) -> Dataset:
    """``data``'s images re-drawn for a stated horizontal aperture of ``stated`` radians (``redrawn_with_hfov``), the
    truth kept with its azimuth scale times ``stated / true``: a target at display azimuth ``a`` of the true fan
    shows at ``a * stated / true`` of the stated one, which is what s_alpha is there to absorb, so the benchmark
    can print how far off the calibration is."""
    assert data.truth is not None
    truth = data.truth.calibration
    kept = dataclasses.replace(truth, s_alpha=truth.s_alpha * stated / data.fan.hfov)
    return dataclasses.replace(wrong_fov(data, stated), truth=dataclasses.replace(data.truth, calibration=kept))


def range_flipped(data: Dataset) -> Dataset:
    """Each FLS image flipped in range (a driver that writes the beams' samples far to near): the pixel at range r
    and azimuth a shows what the sonar saw at range_max - r (nearest sample; the fan drawn again)."""
    fan = data.fan
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    inside = fan.contains_polar(r, a)
    u, v = fan.polar_to_pixel(np.where(inside, fan.range_max - r, 0.0), np.where(inside, a, 0.0))
    u = np.clip(np.floor(u).astype(int), 0, fan.w - 1)
    v = np.clip(np.floor(v).astype(int), 0, fan.height - 1)
    pings = []
    for ping in data.pings:
        image = np.where(inside, ping.image[v, u], 0).astype(ping.image.dtype)
        pings.append(dataclasses.replace(ping, image=np.ascontiguousarray(image)))
    return dataclasses.replace(data, pings=pings, truth=None)


def _no_truth(data: Dataset) -> Dataset:
    """A broken run whose calibration error is not the question (the benchmark then prints no error)."""
    return dataclasses.replace(data, truth=None)


def _config(seed: int, frames: int, **changes: object) -> SimConfig:
    return dataclasses.replace(SimConfig(frames=frames, seed=seed, world=WORLD), **changes)  # type: ignore[arg-type]


BROKEN: dict[str, Callable[[int, int], tuple[Dataset, float]]] = {
    "range8": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 8.0), 0.0),
    "range4": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 4.5), 0.0),
    "mirror": lambda seed, frames: (mirrored(simulate(_config(seed, frames))), 0.0),
    "flu": lambda seed, frames: (other_convention(simulate(_config(seed, frames))), 0.0),
    "unrelated": lambda seed, frames: (unrelated(_config(seed, frames)), 0.0),
    "offset1s": lambda seed, frames: (
        simulate(_config(seed, frames, time_offset_s=1.0, trajectory=LIVELY)),
        0.0,
    ),
}

UNSEEN: dict[str, Callable[[int, int], tuple[Dataset, float]]] = {
    "shift8": lambda seed, frames: (shifted(simulate(_config(seed, frames, trajectory=LIVELY)), 8), 0.0),
    "range72": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 7.2), 0.0),
    "halfempty": lambda seed, frames: (half_empty(simulate(_config(seed, frames))), 0.0),
    "noise": lambda seed, frames: (speckle_only(simulate(_config(seed, frames)), seed), 0.0),
    # session 4: mistakes of a field user that nobody tuned on
    "hfov130for70": lambda seed, frames: (
        wrong_fov(simulate(_config(seed, frames, fan=FanGeometry(hfov=math.radians(70.0)))), math.radians(130.0)),
        0.0,
    ),
    "hfov70for130": lambda seed, frames: (wrong_fov(simulate(_config(seed, frames)), math.radians(70.0)), 0.0),
    "range66": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 6.6), 0.0),
    "range54": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 5.4), 0.0),
    "millimetres": lambda seed, frames: (scaled_clouds(simulate(_config(seed, frames)), 1000.0), 0.0),
    "yxz": lambda seed, frames: (swapped_axes(simulate(_config(seed, frames)), (1, 0, 2)), 0.0),
    # an FLS mounted upside down draws starboard on the left: in the paper's model (no z) that is the mirrored
    # image (the simulator's physical mode cannot fit a 4-parameter truth to a roll of 180 deg: s_alpha < 0)
    "upsidedown": lambda seed, frames: (mirrored(simulate(_config(seed, frames, trajectory=LIVELY))), 0.0),
    # slow drift: the truth kept, so the benchmark prints how far off the calibration is
    "offset05": lambda seed, frames: (simulate(_config(seed, frames, time_offset_s=0.5)), 0.0),
    "offset05lively": lambda seed, frames: (
        _no_truth(simulate(_config(seed, frames, time_offset_s=0.5, trajectory=LIVELY))),
        0.0,
    ),
    "offset2s": lambda seed, frames: (simulate(_config(seed, frames, time_offset_s=2.0)), 0.0),
    "offset2slively": lambda seed, frames: (
        _no_truth(simulate(_config(seed, frames, time_offset_s=2.0, trajectory=LIVELY))),
        0.0,
    ),
    "static": lambda seed, frames: (simulate(_config(seed, frames, trajectory=TrajectoryConfig.static())), 0.0),
    "staticunrelated": lambda seed, frames: (
        unrelated(_config(seed, frames, trajectory=TrajectoryConfig.static())),
        0.0,
    ),
    "frames3": lambda seed, frames: (simulate(_config(seed, 3)), 0.0),
    "empty": lambda seed, frames: (empty_scene(_config(seed, frames)), 0.0),
    "twodives": lambda seed, frames: (two_dives(_config(seed, frames), clouds_only=False), 0.0),
    "splicedclouds": lambda seed, frames: (two_dives(_config(seed, frames), clouds_only=True), 0.0),
    "wall": lambda seed, frames: (simulate(_config(seed, frames, scene=SceneConfig(kind="wall"))), 0.0),
    # session 5: more mistakes of a field user that nobody tuned on
    "rangefeet": lambda seed, frames: (wrong_range(simulate(_config(seed, frames)), 6.0 / 0.3048), 0.0),
    "reversedclouds": lambda seed, frames: (reversed_clouds(simulate(_config(seed, frames))), 0.0),
    "reversedlively": lambda seed, frames: (
        reversed_clouds(simulate(_config(seed, frames, trajectory=LIVELY))),
        0.0,
    ),
    "thinnedclouds": lambda seed, frames: (thinned_clouds(simulate(_config(seed, frames)), 3), 0.0),
    "halfrateclouds": lambda seed, frames: (every_other_cloud(simulate(_config(seed, frames))), 0.0),
    "hfov110for130": lambda seed, frames: (
        fov_redrawn(simulate(_config(seed, frames)), math.radians(110.0)),
        0.0,
    ),
    "hfov150for130": lambda seed, frames: (
        fov_redrawn(simulate(_config(seed, frames)), math.radians(150.0)),
        0.0,
    ),
    "zflip": lambda seed, frames: (flipped_z(simulate(_config(seed, frames))), 0.0),
    # session 7: a 3D-sonar clock drifting against the FLS's (truth kept): 50 ms a second, and a drift that reaches
    # 1 s by the end of the recording (frames / 5 Hz seconds), both on a lively run, and 50 ms a second on a slow one
    "clockdrift": lambda seed, frames: (clock_drift(simulate(_config(seed, frames, trajectory=LIVELY)), 0.05), 0.0),
    "mountmoved": lambda seed, frames: (mount_moved(_config(seed, frames), (0.15, math.radians(4.0))), 0.0),
    # session 11: the FLS image flipped in range; the 3D sonar rolled 180 deg without telling (its y and z negated:
    # the same clouds as the other convention); a clock offset of seconds, beyond the +-2 s lag scan
    "rangeflip": lambda seed, frames: (range_flipped(simulate(_config(seed, frames))), 0.0),
    "sonar3dupsidedown": lambda seed, frames: (other_convention(simulate(_config(seed, frames))), 0.0),
    "offset5slively": lambda seed, frames: (
        _no_truth(simulate(_config(seed, frames, time_offset_s=5.0, trajectory=LIVELY))),
        0.0,
    ),
    "offset5s": lambda seed, frames: (simulate(_config(seed, frames, time_offset_s=5.0)), 0.0),
    "clockdriftslow": lambda seed, frames: (clock_drift(simulate(_config(seed, frames)), 0.05), 0.0),
    "clockdrift1s": lambda seed, frames: (
        clock_drift(simulate(_config(seed, frames, trajectory=LIVELY)), 1.0 / max(frames / 5.0 - 0.2, 0.2)),
        0.0,
    ),
}

FIGURES = (
    "coverage",
    "target_coverage",
    "contrast",
    "target_contrast",
    "agree_share",
    "control_ratio",
    "control_motion_m",
    "mirror_ratio",
    "convention_ratio",
    "zflip_ratio",
    "mirror_contrast",
    "convention_contrast",
    "zflip_contrast",
    "range_ratio",
    "range_s_r",
    "range_contrast",
    "range_own_contrast",
    "azimuth_ratio",
    "azimuth_s_alpha",
    "offset_ratio",
    "offset_best_s",
    "footprint_hfov_deg",
    "slide_ratio",
    "trend_frames",
    "trend_rho_d_y",
    "trend_rho_psi",
    "trend_rho_s_r",
    "trend_rho_s_alpha",
    "trend_drift_sigma_d_y",
    "trend_drift_sigma_psi",
    "trend_drift_interval_d_y",
    "trend_drift_interval_psi",
    "trend_drift_d_y",
    "trend_drift_psi",
    "rangeflip_ratio",
    "rangeflip_contrast",
    "check_scale_m",
    "whole_target_percentile",
)


def _line(name: str, data: Dataset, offset: float, jobs: int) -> tuple[str, str]:
    began = time.perf_counter()
    try:
        result = calibrate_dataset(data, time_offset=offset, n_jobs=jobs)
    except CalibrationError as error:  # refused: the CLI's exit 2, never a pass
        return f"| {name} | refused | " + " | ".join("" for _ in FIGURES) + f" | | | {str(error)[:80]} |", "refused"
    seconds = time.perf_counter() - began
    assert result.verdict is not None
    figures = result.verdict.figures
    cells = []
    for figure in FIGURES:
        value = figures.get(figure)
        cells.append("" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.3f}")
    checks = result.checks.seconds if result.checks is not None else math.nan
    reasons = "; ".join(reason.split(":")[0][:60] for reason in result.verdict.reasons)
    if data.truth is not None:  # good runs: is the calibration itself right? (a fail of a wrong result is right)
        error = result.calibration.as_array() - data.truth.calibration.as_array()
        reasons = (
            f"error d_y {100 * error[0]:+.1f} cm, psi {math.degrees(error[1]):+.2f} deg, "
            f"s_r {100 * error[2]:+.1f} %, s_alpha {100 * error[3]:+.1f} %"
        ) + (f"; {reasons}" if reasons else "")
    row = (
        f"| {name} | {result.verdict.status} | " + " | ".join(cells) + f" | {checks:.1f} | {seconds:.1f} | {reasons} |"
    )
    return row, result.verdict.status


def control_line(name: str, data: Dataset) -> str:
    """The negative control alone, on the coarse frames the pipeline would pick (``--only control``)."""
    from fls3d.calib import CalibrationSettings
    from fls3d.calib.checks import negative_control, setup_check_settings
    from fls3d.calib.pipeline import _probe_contexts

    settings = CalibrationSettings()
    selected = data.frames()
    wanted = max(settings.coarse.n_frames, settings.weights.n_frames)
    contexts, _ = _probe_contexts(selected, data, settings, wanted, coarse=True)
    position = {cloud: i for i, cloud in enumerate(selected.cloud_index.tolist())}
    frames = [selected[position[context.index]] for context in contexts[: settings.coarse.n_frames]]
    checks = setup_check_settings(settings)
    check_contexts, _ = _probe_contexts(frames, data, checks, len(frames), coarse=True)
    frame_of = {frame.index: frame for frame in frames}
    # the light settings of run_setup_checks
    light = dataclasses.replace(
        checks,
        coarse=dataclasses.replace(
            checks.coarse,
            n_candidates=1,
            n_points=min(checks.coarse.n_points, 100),
            dy_step_m=2 * checks.coarse.dy_step_m,
            psi_step=2 * checks.coarse.psi_step,
        ),
    )
    start = np.array([0.0, 0.0, 1.0, 1.0])
    ordered = [frame_of[context.index] for context in check_contexts]
    control = negative_control(data, ordered, check_contexts, start, None, light)  # type: ignore[arg-type]
    if control is None:
        return f"| {name} | | | no control |"
    return f"| {name} | {control.motion_m:.3f} | {control.ratio:.3f} | {control.informative} |"


def truth_coverage_line(name: str, data: Dataset) -> str:
    """The two overlaps of the verdict at the TRUE theta, on 8 frames spread over the recording (``--only truth``):
    what an exact calibration would score, without calibrating."""
    from fls3d.calib import CalibrationSettings
    from fls3d.calib.checks import overlap_at

    assert data.truth is not None
    frames = data.frames()
    chosen = [frames[i] for i in np.linspace(0, len(frames) - 1, min(8, len(frames))).round().astype(int)]
    overlap = overlap_at(data, chosen, data.truth.calibration.as_array(), CalibrationSettings())
    return f"| {name} | {overlap.coverage:.3f} | {overlap.target_coverage:.3f} | {overlap.n_frames} |"


def _kinds(spec: str) -> list[str]:
    """``--broken``: names, ``seen`` (the tuned-on setups) and ``unseen`` (every setup nobody tuned on)."""
    kinds: list[str] = []
    for name in spec.split(","):
        kinds += list(BROKEN) if name == "seen" else list(UNSEEN) if name == "unseen" else [name]
    return kinds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--cases", type=int, default=20, help="good runs per turbidity")
    parser.add_argument("--broken-cases", type=int, default=4, help="seeds per broken setup")
    parser.add_argument("--turbidities", default="1,2")
    parser.add_argument(
        "--only",
        default="good,broken",
        help="good,broken; control: the negative control alone; truth: the overlaps at the true theta (no calibration)",
    )
    parser.add_argument(
        "--broken", default=",".join(BROKEN), help=f"seen, unseen, or any of {', '.join([*BROKEN, *UNSEEN])}"
    )
    parser.add_argument("--trajectory", choices=("slow", "lively"), default="slow", help="of the good runs")
    parser.add_argument("--seed0", type=int, default=100, help="first seed of the good runs")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--world", choices=("clean", "realistic"), default="clean")
    options = parser.parse_args()
    global WORLD
    WORLD = options.world
    header = "| case | verdict | " + " | ".join(FIGURES) + " | checks s | total s | reasons |"
    rule = "|" + "---|" * (len(FIGURES) + 5)
    if "control" not in options.only and "truth" not in options.only:
        print(header)
        print(rule)
    good: dict[str, int] = {}
    if "truth" in options.only:
        print("| case | Table II coverage at truth | target coverage at truth | frames |\n|---|---|---|---|")
        for turbidity in (float(t) for t in options.turbidities.split(",")):
            for seed in range(options.seed0, options.seed0 + options.cases):
                config = _config(seed, options.frames, turbidity=turbidity).with_random_theta()
                print(truth_coverage_line(f"good t{turbidity:g} seed {seed}", simulate(config)), flush=True)
        return
    if "control" in options.only:
        print("| case | cloud motion m | control ratio | informative |\n|---|---|---|---|")
        for seed in range(options.seed0, options.seed0 + options.cases):
            for lively in (False, True):
                extra = {"trajectory": LIVELY} if lively else {}
                config = _config(seed, options.frames, **extra).with_random_theta()
                print(control_line(f"good{' lively' if lively else ''} seed {seed}", simulate(config)), flush=True)
        for kind in _kinds(options.broken):
            for seed in range(options.broken_cases):
                data, _ = {**BROKEN, **UNSEEN}[kind](200 + seed, options.frames)
                print(control_line(f"{kind} seed {200 + seed}", data), flush=True)
        return
    if "good" in options.only:
        for turbidity in (float(t) for t in options.turbidities.split(",")):
            for seed in range(options.seed0, options.seed0 + options.cases):
                extra = {"trajectory": LIVELY} if options.trajectory == "lively" else {}
                config = _config(seed, options.frames, turbidity=turbidity, **extra).with_random_theta()
                name = f"good t{turbidity:g}{' lively' if extra else ''} seed {seed}"
                row, status = _line(name, simulate(config), 0.0, options.jobs)
                print(row, flush=True)
                good[status] = good.get(status, 0) + 1
    broken: dict[str, dict[str, int]] = {}
    if "broken" in options.only:
        for kind in _kinds(options.broken):
            for seed in range(options.broken_cases):
                data, offset = {**BROKEN, **UNSEEN}[kind](200 + seed, options.frames)
                row, status = _line(f"{kind} seed {200 + seed}", data, offset, options.jobs)
                print(row, flush=True)
                broken.setdefault(kind, {}).setdefault(status, 0)
                broken[kind][status] += 1
    total_good = sum(good.values())
    if total_good:
        print(
            f"\ngood runs: pass {good.get('pass', 0)}/{total_good}, warn {good.get('warn', 0)}, "
            f"fail {good.get('fail', 0)} (false-fail rate {good.get('fail', 0) / total_good:.1%}, "
            f"not-pass rate {(total_good - good.get('pass', 0)) / total_good:.1%})"
        )
    for kind, counts in broken.items():
        n = sum(counts.values())
        print(
            f"broken {kind}: fail {counts.get('fail', 0)}/{n}, warn {counts.get('warn', 0)}, "
            f"refused {counts.get('refused', 0)}, pass {counts.get('pass', 0)} "
            f"(false-pass rate {counts.get('pass', 0) / n:.0%})"
        )


if __name__ == "__main__":
    main()
