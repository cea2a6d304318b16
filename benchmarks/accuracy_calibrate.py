"""Accuracy of ``fls3d.calib.calibrate_dataset`` on simulated data with known truth.

Usage (prints markdown tables for docs/design/calib.md):

    .venv/bin/python benchmarks/accuracy_calibrate.py --frames 60 --cases 20 --jobs 2
    .venv/bin/python benchmarks/accuracy_calibrate.py --only default,profile     # a subset
    .venv/bin/python benchmarks/accuracy_calibrate.py --only random --weights spearman --refine-frames 0
                                                  # the paper's weights, no joint refinement (design notes)

Sections: ``default`` (default scene and turbidity, identity start, plus the corner reprojection error),
``random`` (random true thetas, identity start; turbidity 1 and 2: within-bounds count and interval coverage),
``turbidity`` (default scene at turbidity 2), ``snapshot`` (the same data through a paper snapshot),
``physical`` (slant-range geometry against its best 4-parameter fit), ``profile`` (1-D loss profiles through the
truth).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from fls3d.calib import (
    CalibrationResult,
    CalibrationSettings,
    FrameSkippedError,
    build_frame_context,
    calibrate_dataset,
    loss_profile,
)
from fls3d.data import Dataset
from fls3d.geometry import project_points
from fls3d.sim import SceneConfig, SimConfig, simulate

FACTORS = np.array([100.0, 180.0 / math.pi, 100.0, 100.0])
HEADER = "| case | d_y err [cm] | psi err [deg] | s_r err [%] | s_alpha err [%] | in 95 % interval | frames used | s |"


# The settings every section calibrates with; ``main`` replaces them from --weights / --refine-frames, so the
# design notes' comparisons (Spearman weights, no joint refinement) can be rerun.
SETTINGS = CalibrationSettings()
# The simulated world and scene every section uses (--world, --scene).
WORLD = "realistic"
SCENE = "blocks"


def _config(**options: object) -> SimConfig:
    return SimConfig(world=WORLD, scene=SceneConfig(kind=SCENE), **options)  # type: ignore[arg-type]


# |error| / per-frame robust spread of every random case, the evidence behind the interval's width.
SPREAD_RATIOS: list[np.ndarray] = []
# Half the width of every random case's 95 % interval (cm, deg, %, %): how useful the interval is.
HALF_WIDTHS: list[np.ndarray] = []


@dataclasses.dataclass(frozen=True)
class Measured:
    """One calibration against the truth: the result, its error (cm, deg, %, %), which parameters the 95 %
    interval holds, and the seconds it took."""

    result: CalibrationResult
    error: np.ndarray
    within: np.ndarray
    seconds: float


def measure(data: Dataset, jobs: int) -> Measured:
    """Calibrate ``data`` as every section does (``SETTINGS``) and compare with its truth."""
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    began = time.perf_counter()
    result = calibrate_dataset(data, settings=SETTINGS, n_jobs=jobs)
    seconds = time.perf_counter() - began
    error = (result.calibration.as_array() - truth) * FACTORS
    within = (result.interval95[:, 0] <= truth) & (truth <= result.interval95[:, 1])
    return Measured(result=result, error=error, within=within, seconds=seconds)


def _row(name: str, data: Dataset, jobs: int) -> tuple[str, np.ndarray, bool, float]:
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    measured = measure(data, jobs)
    result, seconds, error, within = measured.result, measured.seconds, measured.error, measured.within
    SPREAD_RATIOS.append(np.abs(result.calibration.as_array() - truth) / np.maximum(result.spread, 1e-12))
    HALF_WIDTHS.append(0.5 * (result.interval95[:, 1] - result.interval95[:, 0]) * FACTORS)
    inside = bool(np.all(within))
    outside = ", ".join(name for name, ok in zip(("d_y", "psi", "s_r", "s_alpha"), within, strict=True) if not ok)
    corners = _corner_error(data, result.calibration.as_array())
    line = (
        f"| {name} | {error[0]:+.3f} | {error[1]:+.3f} | {error[2]:+.3f} | {error[3]:+.3f} | "
        f"{'yes' if inside else f'no ({outside})'} | {result.frames_used}/{result.frames_total} | {seconds:.1f} |"
    )
    return line, error, inside, corners


def _corner_error(data: Dataset, theta: np.ndarray) -> float:
    """Mean pixel distance between labelled corners projected with ``theta`` and with the true theta."""
    if not data.corner_labels or data.truth is None:
        return math.nan
    distances = []
    for label in data.corner_labels:
        estimate = project_points(label.points, theta, data.fan).uv
        true = project_points(label.points, data.truth.calibration, data.fan).uv
        distances.append(np.hypot(*(estimate - true).T))
    return float(np.mean(np.concatenate(distances)))


def default(frames: int, jobs: int, turbidity: float = 1.0) -> None:
    data = simulate(_config(frames=frames, seed=0, turbidity=turbidity))
    line, _, _, corners = _row(f"default, turbidity {turbidity:g}, {frames} frames", data, jobs)
    print(HEADER + " corners [px] |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(line + f" {corners:.3f} |")


FIRST_SEED = 100  # --first-seed: the random cases are seeds FIRST_SEED, FIRST_SEED + 1, ...


def random_cases(frames: int, cases: int, jobs: int, turbidity: float) -> None:
    print(
        "\nrandom true thetas (|d_y| <= 0.5 m, |psi| <= 15 deg, scales 0.9-1.1), identity start, "
        f"turbidity {turbidity:g}"
    )
    print(HEADER)
    print("|---|---|---|---|---|---|---|---|")
    errors, inside = [], []
    SPREAD_RATIOS.clear()
    HALF_WIDTHS.clear()
    for seed in range(FIRST_SEED, FIRST_SEED + cases):
        data = simulate(_config(frames=frames, seed=seed, turbidity=turbidity).with_random_theta())
        line, error, covered, _ = _row(f"seed {seed}", data, jobs)
        print(line, flush=True)
        errors.append(error)
        inside.append(covered)
    array = np.abs(np.array(errors))
    within = np.sum((array[:, 0] <= 2.0) & (array[:, 1] <= 0.5) & (array[:, 2] <= 1.5) & (array[:, 3] <= 1.5))
    print(
        f"\nwithin 2 cm, 0.5 deg, 1.5 %: {within}/{cases}; interval contains the truth: {sum(inside)}/{cases}; "
        f"median |error| {np.round(np.median(array, axis=0), 3).tolist()} (cm, deg, %, %); "
        f"largest |error| / per-frame spread {np.max(SPREAD_RATIOS):.2f}; "
        f"median 95 % half-width {np.round(np.median(HALF_WIDTHS, axis=0), 3).tolist()} (cm, deg, %, %)"
    )


def physical(frames: int, jobs: int) -> None:
    """Physical geometry (slant range, 6-DoF mount): errors against the best 4-parameter fit the simulator reports."""
    print("\nphysical geometry (slant range, 8 cm height and 3 deg pitch between the sonars), identity start")
    print(HEADER + " corners [px] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for seed in (3, 8):
        data = simulate(_config(frames=frames, seed=seed, geometry_mode="physical"))
        line, _, _, corners = _row(f"physical, seed {seed}, {frames} frames", data, jobs)
        print(f"{line} {corners:.3f} |", flush=True)


def snapshot(frames: int, jobs: int) -> None:
    from fls3d.io.reference import read_snapshot, write_snapshot

    data = simulate(_config(frames=frames, seed=0))
    native_line, _, _, _ = _row("in memory / native", data, jobs)
    with tempfile.TemporaryDirectory() as folder:
        path = write_snapshot(data, Path(folder) / "snapshot")
        paper = read_snapshot(path)
        paper.truth = data.truth
        paper_line, _, _, _ = _row("paper snapshot", paper, jobs)
    print(HEADER)
    print("|---|---|---|---|---|---|---|---|")
    print(native_line)
    print(paper_line)


def profile(frames: int) -> None:
    data = simulate(_config(frames=frames, seed=0))
    assert data.truth is not None
    settings = SETTINGS
    truth = data.truth.calibration.as_array()
    result = calibrate_dataset(data, settings=SETTINGS, frames=slice(0, min(frames, 12)))
    contexts = []
    for frame in data.frames()[: min(frames, 20)]:
        try:
            contexts.append(build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings))
        except FrameSkippedError:
            continue
    print(f"\n1-D profiles of the weighted loss through the truth ({len(contexts)} frames)")
    print("| parameter | offsets | best offset | loss at truth | min loss elsewhere | rise at +-2 steps |")
    print("|---|---|---|---|---|---|")
    steps = {"dy": 0.005, "psi": math.radians(0.1), "s_r": 0.0025, "s_alpha": 0.0025}
    best_per_loss: dict[str, list[float]] = {}
    loss_columns: tuple[str, ...] = ()
    for name, step in steps.items():
        offsets = step * np.arange(-8, 9)
        curve = loss_profile(contexts, truth, result.weights, parameter=name, offsets=offsets)
        centre = int(np.argmin(np.abs(offsets)))
        others = np.delete(curve.combined, centre)
        rise = 0.5 * (curve.combined[centre - 2] + curve.combined[centre + 2]) - curve.combined[centre]
        unit = "deg" if name == "psi" else ("cm" if name == "dy" else "%")
        factor = 180 / math.pi if name == "psi" else 100.0
        print(
            f"| {name} | +-{8 * step * factor:.2f} {unit} | {curve.best_offset * factor:+.3f} {unit} | "
            f"{curve.combined[centre]:.4f} | {others.min():.4f} | {rise:+.4f} |"
        )
        best_per_loss[name] = [float(offsets[int(np.argmin(curve.column(loss)))] * factor) for loss in curve.names]
        loss_columns = curve.names
    print("\nwhere each loss alone has its optimum along the same profiles (offset from the truth)")
    print("| parameter | " + " | ".join(loss_columns) + " |")
    print("|---|" + "---|" * len(loss_columns))
    for name, best in best_per_loss.items():
        print(f"| {name} | " + " | ".join(f"{value:+.3f}" for value in best) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--random-frames", type=int, default=30)
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--only", default="default,turbidity,random,random2,physical,snapshot,profile")
    parser.add_argument(
        "--weights",
        choices=("mi", "spearman", "mi_sensor"),
        default="mi",
        help="loss weights to calibrate with (mi_sensor: the cloud through the sensor PSF, registered here, --jobs 1)",
    )
    parser.add_argument("--refine-frames", type=int, default=None, help="joint-refinement frames (0: off)")
    parser.add_argument(
        "--psi-polish",
        type=float,
        default=None,
        help="RefineSettings.psi_polish_px, the last polish along psi (0: off)",
    )
    parser.add_argument(
        "--structure-restarts",
        type=int,
        default=None,
        help="RefineSettings.structure_restarts, more joint Powell runs on the wall / hull path (0: one, main's)",
    )
    parser.add_argument(
        "--structure-face-only",
        action="store_true",
        help="RefineSettings.structure_face_only: the wall path's joint refinement reads the face's points only",
    )
    parser.add_argument(
        "--face-front-keep",
        type=float,
        default=None,
        help="CloudSelectionSettings.face_front_keep, the share of the points in front of a wall's face kept (1: all)",
    )
    parser.add_argument(
        "--detector", choices=("targets", "percentile"), default="targets", help="FLS detector to calibrate with"
    )
    parser.add_argument("--world", choices=("clean", "realistic"), default="realistic", help="simulated world")
    parser.add_argument("--scene", choices=("blocks", "mixed", "wall"), default="blocks", help="simulated scene")
    parser.add_argument("--first-seed", type=int, default=100, help="seed of the first random case")
    parser.add_argument(
        "--visibility",
        choices=("off", "floor", "all"),
        default="off",
        help="draw the cloud as the FLS hears it (LossSettings.visibility)",
    )
    options = parser.parse_args()
    global SETTINGS, WORLD, SCENE, FIRST_SEED
    WORLD, SCENE, FIRST_SEED = options.world, options.scene, options.first_seed
    print(f"world {WORLD}, scene {SCENE}, detector {options.detector}")
    weights = dataclasses.replace(SETTINGS.weights, fixed=None) if options.weights == "spearman" else SETTINGS.weights
    if options.weights == "mi_sensor":
        from fls3d.calib.registry import LOSSES
        from fls3d.calib.terms import mi_sensor

        LOSSES[mi_sensor.SPEC.name] = mi_sensor.SPEC  # not a default loss: this process only (workers lack it)
        weights = dataclasses.replace(SETTINGS.weights, fixed={"mi_sensor": 1.0})
        print("objective: mi_sensor (the cloud through the sensor's beam and pulse, fls3d.calib.terms.mi_sensor)")
    refine = SETTINGS.refine
    if options.refine_frames is not None:
        refine = dataclasses.replace(refine, n_frames=options.refine_frames)
    if options.psi_polish is not None:
        refine = dataclasses.replace(refine, psi_polish_px=options.psi_polish)
        print(f"psi polish: +-{options.psi_polish:g} px (RefineSettings.psi_polish_px)")
    if options.structure_restarts is not None:
        refine = dataclasses.replace(refine, structure_restarts=options.structure_restarts)
        print(f"structure restarts: {options.structure_restarts} (RefineSettings.structure_restarts)")
    if options.structure_face_only:
        refine = dataclasses.replace(refine, structure_face_only=True)
        print("structure face only: the joint refinement on the face's points (RefineSettings.structure_face_only)")
    fls = dataclasses.replace(SETTINGS.fls, detector=options.detector)
    losses = dataclasses.replace(SETTINGS.losses, visibility=options.visibility)
    selection = SETTINGS.selection
    if options.face_front_keep is not None:
        selection = dataclasses.replace(selection, face_front_keep=options.face_front_keep)
        print(f"face front keep: {options.face_front_keep:g} (CloudSelectionSettings.face_front_keep)")
    SETTINGS = dataclasses.replace(
        SETTINGS, weights=weights, refine=refine, fls=fls, losses=losses, selection=selection
    )
    if options.visibility != "off":
        print(f"visibility weights: {options.visibility} (LossSettings.visibility)")
    sections = set(options.only.split(","))
    if "default" in sections:
        default(options.frames, options.jobs)
    if "turbidity" in sections:
        default(options.frames, options.jobs, turbidity=2.0)
    if "random" in sections:
        random_cases(options.random_frames, options.cases, options.jobs, 1.0)
    if "random2" in sections:
        random_cases(options.random_frames, options.cases, options.jobs, 2.0)
    if "physical" in sections:
        physical(options.random_frames, options.jobs)
    if "snapshot" in sections:
        snapshot(options.frames, options.jobs)
    if "profile" in sections:
        profile(options.frames)


if __name__ == "__main__":
    main()
