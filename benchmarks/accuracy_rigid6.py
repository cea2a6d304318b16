"""The full model (issue 13) on the simulator's physical geometry: calibration, export, fusion.

Usage (prints markdown for docs/benchmarks.md):

    .venv/bin/python benchmarks/accuracy_rigid6.py --cases 20 --frames 12 --jobs 2 [--world clean]

Per case: a random mount (:func:`fls3d.sim.mounts.random_mount`: pitch up to 15 deg, height up to 0.3 m, roll up to
5 deg, lateral 0.3 m, yaw 5 deg, forward 0.1 m) and a scene with extra boxes of varied heights
(:func:`fls3d.sim.mounts.varied_height_boxes`); the 4-parameter calibration from identity
(:func:`fls3d.calib.calibrate_dataset`), then the full-model stage (:func:`fls3d.calib.rigid6.refine_rigid6`,
no measured mount: unseen parameters held at 0).

Measured:

* reprojection error of the object points (labelled OBJECT, inside the FLS aperture) against the true full
  projection, pixels: the estimated 4-parameter theta, the best 4-parameter fit to the truth (the floor of the
  paper's model, :func:`fls3d.geometry.fit_theta`) and the full model;
* the error of every estimated parameter, and which were held;
* the export round trip of the full transform (every format: largest pose difference);
* fusion: the 3D point given to each FLS object pixel (:func:`fls3d.fusion.elevation_map`, estimated model),
  its elevation seen from the true FLS against the elevation of the box surface the true FLS rays of that
  pixel meet at its range (ray cast in the simulator's scene at the ping's pose), as a distance in metres
  (``range x elevation error``);
* per-point FLS intensity against the binary FLS mask for telling object points from everything else (ROC AUC;
  the mask's AUC is its balanced accuracy);
* the time of the full-model stage.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.calib import calibrate_dataset
from fls3d.calib.rigid6 import (
    HELD_AT_ZERO_UNCERTAINTY,
    Rigid6Settings,
    alignment_resolution_px,
    matched_start,
    recover_start,
    refine_rigid6,
    rigid6_frames,
    rigid6_start,
    rigid6_verdict,
)
from fls3d.calib.rigid6_stage import run_rigid6_stage
from fls3d.data import Dataset, PointLabel
from fls3d.features import WHOLE_TARGET_PERCENTILE, MaskSettings, bright_mask
from fls3d.fusion import elevation_map, sample_fls
from fls3d.geometry import (
    RIGID6_NAMES,
    Calibration,
    GeometryError,
    MountPose,
    Rigid6,
    calibration_from_rigid6,
    fit_theta,
    frd_to_flu,
    project_points,
    rigid6_from_theta,
)
from fls3d.io.export import EXPORT_TARGETS, export_calibration, parse_export
from fls3d.sim import SimConfig, simulate
from fls3d.sim.generate import SimulationPlan, plan
from fls3d.sim.mounts import random_mount, true_model, varied_height_boxes
from fls3d.sim.raycast import cast_rays

APERTURE_FACTOR = 1.5


def _object_points(data: Dataset, truth: Rigid6, step: int = 2) -> NDArray[np.float64]:
    chunks = []
    for frame in data.frames()[::step]:
        cloud = frame.cloud
        assert cloud.labels is not None
        chunks.append(np.asarray(cloud.points[cloud.labels == PointLabel.OBJECT], dtype=np.float64))
    points = np.concatenate(chunks)
    projection = truth.project(points, data.fan, aperture=APERTURE_FACTOR * data.fan.vfov / 2)
    result: NDArray[np.float64] = points[projection.inside]
    return result


def _pixel_error(points: NDArray[np.float64], truth: Rigid6, estimate: object, data: Dataset) -> NDArray[np.float64]:
    true_projection = truth.project(points, data.fan)
    if isinstance(estimate, Rigid6):
        other = estimate.project(points, data.fan)
    else:
        other = project_points(points, estimate, data.fan)  # type: ignore[arg-type]
    return np.asarray(np.hypot(other.u - true_projection.u, other.v - true_projection.v))


def _export_round_trip(model: Rigid6) -> float:
    calibration = calibration_from_rigid6(model, held=("roll",))
    worst = 0.0
    for fmt in EXPORT_TARGETS:
        back = parse_export(export_calibration(calibration, fmt), fmt)
        pose = MountPose.from_sonar3d_to_fls(frd_to_flu(back.matrix))
        worst = max(worst, float(np.max(np.abs(pose.as_array() - model.pose.as_array()))))
    return worst


@dataclasses.dataclass(frozen=True)
class _PixelRays:
    """The true FLS rays of each pixel's slant range and azimuth, fanned over 1.6 x the vertical aperture:
    ``(n, n_elev)`` hit distances and bodies, ``match`` where a ray meets a box at the pixel's slant range."""

    elevations: NDArray[np.float64]
    slant: NDArray[np.float64]
    world: NDArray[np.float64]
    pose: NDArray[np.float64]
    hits: Any
    body: NDArray[np.intp]
    match: NDArray[np.bool_]


def _pixel_rays(
    layout: SimulationPlan, fls_index: int, truth: Rigid6, rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> _PixelRays:
    fan = layout.config.fan
    display_range, display_azimuth = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    slant = display_range / truth.s_r
    azimuth = display_azimuth / truth.s_alpha
    span = 1.6 * fan.vfov / 2
    elevations = np.linspace(-span, span, 241)
    cos_e = np.cos(elevations)[None, :]
    directions = np.stack(
        [
            cos_e * np.cos(azimuth)[:, None],
            cos_e * np.sin(azimuth)[:, None],
            np.broadcast_to(np.sin(elevations)[None, :], (azimuth.size, elevations.size)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    pose = layout.fls_pose(layout.fls_poses[fls_index])
    world = directions @ pose[:3, :3].T
    hits = cast_rays(layout.scene, pose[:3, 3], world)
    shape = (azimuth.size, elevations.size)
    distance = hits.distance.reshape(shape)
    body = hits.body.reshape(shape)
    bin_m = fan.range_max / fan.height / truth.s_r
    match = (body > 0) & (np.abs(distance - slant[:, None]) <= bin_m)
    return _PixelRays(elevations, slant, world, pose, hits, body, match)


def _distance_summary(values: NDArray[np.float64]) -> str:
    """Median, mean, p95 and the share within 2 cm of elevation errors given as distances in metres."""
    return (
        f"median {np.median(values) * 100:.2f} cm, mean {values.mean() * 100:.2f} cm, p95 "
        f"{np.percentile(values, 95) * 100:.2f} cm, within 2 cm {np.mean(values <= 0.02) * 100:.0f} %"
    )


def _true_elevation(
    layout: SimulationPlan,
    fls_index: int,
    truth: Rigid6,
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    *,
    nearest_to: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per pixel: the elevation of the box surfaces the true FLS rays of that range and azimuth meet (NaN where
    none), and the slant range. The mean elevation of those hits, or with ``nearest_to`` (an elevation per pixel)
    the hit elevation nearest it: a pixel's arc may meet two surfaces (a block's face and its top) at the same
    slant range, and its echo holds both."""
    rays = _pixel_rays(layout, fls_index, truth, rows, cols)
    elevations, slant, match = rays.elevations, rays.slant, rays.match
    with np.errstate(invalid="ignore"):
        weights = match.astype(np.float64)
        count = weights.sum(axis=1)
        mean = (weights * elevations[None, :]).sum(axis=1) / np.where(count > 0, count, 1)
    if nearest_to is not None:
        gap = np.where(match, np.abs(elevations[None, :] - np.asarray(nearest_to)[:, None]), np.inf)
        mean = elevations[np.argmin(gap, axis=1)]
    return np.where(count > 0, mean, np.nan), slant


@dataclasses.dataclass(frozen=True)
class SurfaceTruth:
    """Per pixel, the box surfaces the true FLS rays of its slant range and azimuth meet.

    A *surface* is a run of consecutive matched elevation rays on one body. ``dominant`` is the echo-weighted
    mean elevation of the surface that gives the pixel most of its echo (beam pattern x reflectivity x
    cos(incidence), as :mod:`fls3d.sim.fls` renders it); ``n_surfaces`` how many surfaces there are (1: the
    pixel's elevation is unambiguous and every truth definition agrees)."""

    dominant: NDArray[np.float64]
    n_surfaces: NDArray[np.intp]
    dominant_share: NDArray[np.float64]
    slant: NDArray[np.float64]
    nearest: NDArray[np.float64]


SIGNIFICANT_SHARE = 0.1
"""A surface counts in the ``nearest`` truth when it gives the pixel at least this share of its echo."""


def _surface_truth(
    layout: SimulationPlan,
    fls_index: int,
    truth: Rigid6,
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    estimate: NDArray[np.float64],
) -> SurfaceTruth:
    """``nearest``: per pixel, the elevation nearest ``estimate`` (``(n,)`` radians) of the rays that meet a
    surface giving the pixel at least :data:`SIGNIFICANT_SHARE` of its echo (NaN where none)."""
    fan = layout.config.fan
    rays = _pixel_rays(layout, fls_index, truth, rows, cols)
    elevations, slant, world, pose, hits, body, match = (
        rays.elevations,
        rays.slant,
        rays.world,
        rays.pose,
        rays.hits,
        rays.body,
        rays.match,
    )
    n_elev = elevations.size
    shape = (slant.size, n_elev)
    energy = np.zeros(hits.distance.size)
    flat = match.reshape(-1)
    if flat.any():
        points = pose[:3, 3] + world[flat] * hits.distance[flat, None]
        cos_inc = np.clip(-np.einsum("ij,ij->i", world[flat], hits.normal[flat]), 0.0, 1.0)
        incidence = layout.config.fls.incidence_exponent
        energy[flat] = layout.scene.reflectivity(hits.body[flat], points) * cos_inc**incidence
    energy = energy.reshape(shape) * np.exp(-math.log(2) * (2.0 * elevations / fan.vfov) ** 2)[None, :]
    # Runs: a matched ray starts a new surface unless its lower neighbour is matched on the same body.
    starts = match.copy()
    starts[:, 1:] &= ~(match[:, :-1] & (body[:, :-1] == body[:, 1:]))
    run_id = np.cumsum(starts, axis=1) * match  # 1.. per row, 0 where unmatched
    n_surfaces = starts.sum(axis=1)
    dominant = np.full(slant.size, np.nan)
    share = np.full(slant.size, np.nan)
    nearest = np.full(slant.size, np.nan)
    for i in np.flatnonzero(n_surfaces):
        ids = run_id[i]
        totals = np.bincount(ids, weights=energy[i], minlength=int(n_surfaces[i]) + 1)[1:]
        if totals.sum() <= 0:
            totals = np.bincount(ids, minlength=int(n_surfaces[i]) + 1)[1:].astype(np.float64)
        best = int(np.argmax(totals)) + 1
        on = ids == best
        w = np.maximum(energy[i][on], 1e-12)
        dominant[i] = float(np.sum(w * elevations[on]) / np.sum(w))
        share[i] = float(totals[best - 1] / totals.sum())
        significant = np.flatnonzero(totals >= SIGNIFICANT_SHARE * totals.sum()) + 1
        candidates = elevations[np.isin(ids, significant)]
        nearest[i] = candidates[np.argmin(np.abs(candidates - estimate[i]))]
    return SurfaceTruth(dominant=dominant, n_surfaces=n_surfaces, dominant_share=share, slant=slant, nearest=nearest)


def _auc(scores: NDArray[np.float64], positive: NDArray[np.bool_]) -> float:
    from scipy.stats import rankdata

    n_pos = int(np.count_nonzero(positive))
    n_neg = positive.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def _tape_pose(truth: Rigid6, tape: tuple[float, float], index: int) -> MountPose:
    """A tape-measured mount: the true x, z, roll and pitch with Gaussian errors of ``tape = (sigma_m,
    sigma_rad)`` (what ``calibrate --mount`` gives), seeded per case; y and yaw 0 (the data estimates them)."""
    rng = np.random.default_rng([index, 77])
    error = rng.normal(0.0, [tape[0], tape[0], tape[1], tape[1]])
    pose = truth.pose
    return MountPose(x=pose.x + error[0], z=pose.z + error[1], roll=pose.roll + error[2], pitch=pose.pitch + error[3])


def _tape_measured(theta: object, truth: Rigid6, tape: tuple[float, float] | None, index: int) -> Rigid6:
    """The start of the full-model stage: theta alone (x, z, roll, pitch at 0), or with ``tape`` theta plus a
    tape-measured mount (:func:`_tape_pose`; y and yaw still come from theta)."""
    assert isinstance(theta, Calibration)
    if tape is None:
        return rigid6_start(theta)
    return rigid6_from_theta(theta, _tape_pose(truth, tape, index))


def _tape_uncertainty(tape: tuple[float, float]) -> tuple[float, ...]:
    """One-sigma uncertainty of held parameters with a tape-measured mount: the tape's for x, z, roll, pitch."""
    values = list(HELD_AT_ZERO_UNCERTAINTY)
    values[0], values[2], values[3], values[4] = tape[0], tape[0], tape[1], tape[1]
    return tuple(values)


def case_dataset(index: int, *, frames: int, world: str) -> tuple[MountPose, SimConfig, Dataset]:
    """Case ``index``'s random mount, its simulator configuration and recording (physical geometry, varied heights)."""
    rng = np.random.default_rng([index, 13])
    mount = random_mount(rng)
    boxes = varied_height_boxes(rng)
    config = SimConfig(seed=index, frames=frames, geometry_mode="physical", world=world)  # type: ignore[arg-type]
    config = dataclasses.replace(
        config,
        rig=dataclasses.replace(config.rig, mount=mount),
        scene=dataclasses.replace(config.scene, extra_boxes=boxes),
    )
    return mount, config, simulate(config)


def run_case(
    index: int, *, frames: int, jobs: int, world: str = "realistic", tape: tuple[float, float] | None = None
) -> dict[str, object]:
    mount, config, data = case_dataset(index, frames=frames, world=world)
    assert data.truth is not None
    truth = true_model(data.truth)
    began = time.perf_counter()
    result = calibrate_dataset(data, n_jobs=jobs)
    seconds_4p = time.perf_counter() - began
    theta = result.calibration
    all_frames = data.frames(time_offset_s=result.time_offset_s)
    began = time.perf_counter()
    chosen, indices = rigid6_frames(all_frames, data.fan, result.settings, count=6)  # as `calibrate` does
    seconds_contexts = time.perf_counter() - began
    stage = Rigid6Settings(resolution_px=alignment_resolution_px(result.spread, chosen))
    failed = result.verdict is not None and result.verdict.status != "pass"
    # Held at 0: exactly what `fls3d calibrate --model rigid6` runs without --mount (its contexts are the ones
    # just built, from the context cache).
    full = run_rigid6_stage(all_frames, data.fan, result)
    search, recovery = full.search, full.recovery

    taped = tape_recovery = None
    if tape is not None:  # the same stage with a tape-measured mount holding what the data cannot see
        if result.verdict is not None and result.verdict.status == "fail":
            tape_recovery = recover_start(chosen, _tape_pose(truth, tape, index), result.weights)
            tape_estimate = tape_recovery.status == "pass"
            tape_start = (
                tape_recovery.start
                if tape_estimate
                else matched_start(chosen, theta, _tape_measured(theta, truth, tape, index))
            )
        else:
            tape_start = matched_start(chosen, theta, _tape_measured(theta, truth, tape, index))  # calibrate --mount
            tape_estimate = not failed  # a warned 4-parameter result is held whole
        taped = refine_rigid6(
            chosen,
            tape_start,
            result.weights,
            held_source="--mount",
            settings=stage,
            frame_indices=indices,
            estimate=tape_estimate,
            held_uncertainty=_tape_uncertainty(tape),
        )
    status = result.verdict.status if result.verdict is not None else "pass"
    full_verdict = full.verdict.status if full.verdict is not None else rigid6_verdict(status, full).status
    tape_verdict = (
        rigid6_verdict(status, dataclasses.replace(taped, recovery=tape_recovery)).status if taped is not None else "-"
    )
    objects = _object_points(data, truth)
    if objects.shape[0] >= 4:
        try:  # the best fit uses the points inside the nominal aperture; there may be none
            best_theta, _ = fit_theta(truth, objects, data.fan, initial=theta)
            best = float(_pixel_error(objects, truth, best_theta, data).mean())
        except GeometryError:
            best = math.nan
        errors = {
            "4p": _pixel_error(objects, truth, theta, data).mean(),
            "start": _pixel_error(objects, truth, full.start, data).mean(),
            "recovered": (
                _pixel_error(objects, truth, recovery.start, data).mean() if recovery is not None else math.nan
            ),
            "best4p": best,
            "rigid6": _pixel_error(objects, truth, full.model, data).mean(),
            "tape": _pixel_error(objects, truth, taped.model, data).mean() if taped is not None else math.nan,
        }
    else:  # the mount looks past every object: nothing to score
        errors = {
            "4p": math.nan,
            "start": math.nan,
            "recovered": math.nan,
            "best4p": math.nan,
            "rigid6": math.nan,
            "tape": math.nan,
        }
    difference = full.model.as_array() - truth.as_array()
    observable = full.observability.observable

    # Fusion and intensity on every 4th frame, with the estimated full model.
    layout = plan(config)
    fusion_errors = []
    confident = []
    auc_intensity, auc_mask = [], []
    fusion_true_model, confident_true_model = [], []
    nearest_errors: list[NDArray[np.float64]] = []
    nearest_true_model: list[NDArray[np.float64]] = []
    dominant_errors: list[NDArray[np.float64]] = []
    significant_errors: list[NDArray[np.float64]] = []
    significant_true_model: list[NDArray[np.float64]] = []
    dominant_true_model: list[NDArray[np.float64]] = []
    single: list[NDArray[np.bool_]] = []
    single_true_model: list[NDArray[np.bool_]] = []
    for frame in all_frames[::4]:
        image = frame.ping.image
        points = np.asarray(frame.cloud.points, dtype=np.float64)
        # The fusion method's own accuracy: the same, with the true full model.
        exact = elevation_map(image, points, truth, data.fan)
        rows, cols = np.nonzero(exact.estimated)
        true_e, slant = _true_elevation(layout, frame.fls_index, truth, rows, cols)
        on_object = np.isfinite(true_e)
        fusion_true_model.append(slant[on_object] * np.abs(exact.elevation[rows, cols][on_object] - true_e[on_object]))
        fused_e = exact.elevation[rows, cols].astype(np.float64)
        near_e, _ = _true_elevation(layout, frame.fls_index, truth, rows, cols, nearest_to=fused_e)
        nearest_true_model.append(slant[on_object] * np.abs(fused_e[on_object] - near_e[on_object]))
        confident_true_model.append(exact.confidence[rows, cols][on_object] >= 0.5)
        surfaces = _surface_truth(layout, frame.fls_index, truth, rows, cols, fused_e)
        known = np.isfinite(surfaces.dominant)
        dominant_true_model.append(surfaces.slant[known] * np.abs(fused_e[known] - surfaces.dominant[known]))
        significant_true_model.append(surfaces.slant[known] * np.abs(fused_e[known] - surfaces.nearest[known]))
        single_true_model.append(surfaces.n_surfaces[known] == 1)
        fused = elevation_map(image, points, full.model, data.fan)
        rows, cols = np.nonzero(fused.estimated)
        true_e, slant = _true_elevation(layout, frame.fls_index, truth, rows, cols)
        on_object = np.isfinite(true_e)
        # The fused 3D point of each pixel, seen from the true FLS: its elevation there against the true one.
        seen = truth.project(fused.points[rows, cols].astype(np.float64), data.fan).elevation
        assert seen is not None
        fusion_errors.append(slant[on_object] * np.abs(seen[on_object] - true_e[on_object]))
        near_e, _ = _true_elevation(layout, frame.fls_index, truth, rows, cols, nearest_to=seen)
        nearest_errors.append(slant[on_object] * np.abs(seen[on_object] - near_e[on_object]))
        confident.append(fused.confidence[rows, cols][on_object] >= 0.5)
        surfaces = _surface_truth(layout, frame.fls_index, truth, rows, cols, seen)
        known = np.isfinite(surfaces.dominant)
        dominant_errors.append(surfaces.slant[known] * np.abs(seen[known] - surfaces.dominant[known]))
        significant_errors.append(surfaces.slant[known] * np.abs(seen[known] - surfaces.nearest[known]))
        single.append(surfaces.n_surfaces[known] == 1)
        samples = sample_fls(image, points, full.model, data.fan)
        inside = samples.inside
        labels = frame.cloud.labels
        assert labels is not None
        positive = labels[inside] == PointLabel.OBJECT
        auc_intensity.append(_auc(samples.intensity[inside].astype(np.float64), positive))
        mask = bright_mask(image, data.fan, MaskSettings(percentile=WHOLE_TARGET_PERCENTILE))
        import cv2

        grown = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        on_mask = grown[np.floor(samples.v[inside]).astype(int), np.floor(samples.u[inside]).astype(int)]
        tpr = float(np.mean(on_mask[positive])) if positive.any() else float("nan")
        fpr = float(np.mean(on_mask[~positive])) if (~positive).any() else float("nan")
        auc_mask.append((tpr + 1 - fpr) / 2)
    fusion = np.concatenate(fusion_errors) if fusion_errors else np.zeros(0)
    return {
        "dominant": _joined(dominant_errors),
        "significant": _joined(significant_errors),
        "significant_true_model": _joined(significant_true_model),
        "dominant_true_model": _joined(dominant_true_model),
        "single": _joined(single, dtype=bool),
        "single_true_model": _joined(single_true_model, dtype=bool),
        "nearest": np.concatenate(nearest_errors) if nearest_errors else np.zeros(0),
        "nearest_true_model": np.concatenate(nearest_true_model) if nearest_true_model else np.zeros(0),
        "fusion_true_model": np.concatenate(fusion_true_model) if fusion_true_model else np.zeros(0),
        "confident_true_model": np.concatenate(confident_true_model) if confident_true_model else np.zeros(0, bool),
        "confident": np.concatenate(confident) if confident else np.zeros(0, dtype=bool),
        "case": index,
        "mount": mount,
        "errors": errors,
        "difference": difference,
        "tape_difference": taped.model.as_array() - truth.as_array() if taped is not None else None,
        "tape_observable": taped.observability.observable if taped is not None else None,
        "verdict": result.verdict.status if result.verdict is not None else "-",
        "search": search,
        "recovery": recovery.status if recovery is not None else "-",
        "rigid6_verdict": f"{full_verdict} / {tape_verdict}",
        "tape_recovery": tape_recovery.status if tape_recovery is not None else "-",
        "interval": full.interval,
        "tape_interval": taped.interval if taped is not None else None,
        "seconds_recovery": (recovery.seconds if recovery is not None else 0.0),
        "observable": observable,
        "sigma": full.observability.sigma,
        "export": _export_round_trip(full.model),
        "fusion": fusion,
        "auc_intensity": float(np.nanmean(auc_intensity)),
        "auc_mask": float(np.nanmean(auc_mask)),
        "seconds_4p": seconds_4p,
        "seconds_rigid6": full.seconds,
        "seconds_contexts": seconds_contexts,
        "n_frames_stage": full.n_frames,
        "n_frames": len(all_frames),
        "evaluations": full.n_evaluations,
        "resolution": full.resolution_px,
    }


def _joined(chunks: list[NDArray[np.float64]] | list[NDArray[np.bool_]], dtype: type = float) -> NDArray[np.generic]:
    return np.concatenate(chunks) if chunks else np.zeros(0, dtype=dtype)


def _fmt_mount(mount: MountPose) -> str:
    return (
        f"{mount.x * 100:+.0f},{mount.y * 100:+.0f},{mount.z * 100:+.0f} cm; "
        f"{math.degrees(mount.roll):+.1f},{math.degrees(mount.pitch):+.1f},{math.degrees(mount.yaw):+.1f} deg"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--only", type=str, default="", help="comma-separated case numbers instead of a range")
    parser.add_argument("--world", choices=("realistic", "clean"), default="realistic")
    parser.add_argument(
        "--tape",
        type=str,
        default="1,0.5",
        help="cm,deg: also run the stage holding unseen parameters at a tape-measured mount (the truth with "
        "Gaussian errors of these sizes in x, z, roll, pitch) instead of 0; 'none' skips it",
    )
    args = parser.parse_args()
    rows = []
    print(
        "| case | mount (x,y,z; roll,pitch,yaw) | 4p verdict | recovery (0 / tape) | rigid6 verdict (0 / tape) | "
        "4p est. px | best 4p px | "
        "recovered start px | rigid6 start px | rigid6 px | rigid6 tape px | held (at 0) | "
        "observable errors +- interval (held at 0; cm / deg / %) | tape: observable errors +- interval | "
        "fusion median / p95 cm (nearest significant surface) | AUC intensity / mask | stage s | resolution px |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    cases = [int(c) for c in args.only.split(",")] if args.only else range(args.first, args.first + args.cases)
    for index in cases:
        tape = None
        if args.tape and args.tape != "none":
            cm, deg = (float(part) for part in args.tape.split(","))
            tape = (cm / 100, math.radians(deg))
        row = run_case(index, frames=args.frames, jobs=args.jobs, world=args.world, tape=tape)
        rows.append(row)
        errors = row["errors"]
        assert isinstance(errors, dict)
        observable = np.asarray(row["observable"])
        held = [name for name, seen in zip(RIGID6_NAMES, observable, strict=True) if not seen]
        shown = _shown(np.asarray(row["difference"]), observable, row["interval"])
        tape_shown = (
            _shown(np.asarray(row["tape_difference"]), np.asarray(row["tape_observable"]), row["tape_interval"])
            if row["tape_observable"] is not None
            else "-"
        )
        fusion = np.asarray(row["significant"])  # the truth of docs/design/fullmodel.md
        fusion_text = (
            f"{np.median(fusion) * 100:.1f} / {np.percentile(fusion, 95) * 100:.1f} (n={fusion.size})"
            if fusion.size
            else "-"
        )
        mount = row["mount"]
        assert isinstance(mount, MountPose)
        search = row["search"]
        recovery = f"{row['recovery']} / {row['tape_recovery']}"
        if search is not None:
            recovery += f" (search pitch {math.degrees(search.pitch):+.0f} deg, z {search.z * 100:+.0f} cm)"  # type: ignore[attr-defined]
        print(
            f"| {index} | {_fmt_mount(mount)} | {row['verdict']} | {recovery} | {row['rigid6_verdict']} | "
            f"{errors['4p']:.2f} | "
            f"{errors['best4p']:.2f} | {errors['recovered']:.2f} | {errors['start']:.2f} | "
            f"{errors['rigid6']:.2f} | {errors['tape']:.2f} | {','.join(held) or '-'} | {shown or '-'} | "
            f"{tape_shown or '-'} | {fusion_text} | "
            f"{row['auc_intensity']:.3f} / {row['auc_mask']:.3f} | {row['seconds_rigid6']:.1f} | "
            f"{row['resolution']:.2f} |",
            flush=True,
        )
    _summary(rows)


def _shown(difference: NDArray[np.float64], observable: NDArray[np.bool_], interval: object) -> str:
    """``name error +- interval`` of the estimated parameters (cm, deg, % of scale)."""
    widths = np.asarray(interval, dtype=np.float64) if interval is not None else np.full(8, np.nan)
    shown = []
    for i, name in enumerate(RIGID6_NAMES):
        if not observable[i]:
            continue
        scale, unit = (100.0, "") if name in ("x", "y", "z", "s_r", "s_alpha") else (180 / math.pi, "")
        digits = 2 if name in ("roll", "pitch", "yaw", "s_r", "s_alpha") else 1
        shown.append(f"{name} {difference[i] * scale:+.{digits}f}+-{widths[i] * scale:.{digits}f}{unit}")
    return "; ".join(shown)


def _summary(rows: list[dict[str, object]]) -> None:
    four = np.array([r["errors"]["4p"] for r in rows])  # type: ignore[index]
    best = np.array([r["errors"]["best4p"] for r in rows])  # type: ignore[index]
    full = np.array([r["errors"]["rigid6"] for r in rows])  # type: ignore[index]
    scored = np.isfinite(four)
    four, best, full = four[scored], best[scored], full[scored]
    best = np.where(np.isfinite(best), best, 0.0)  # no best fit where no point is inside the nominal aperture
    hard = four >= 0.8
    print()
    print(
        f"cases: {len(rows)}; mean object-point error: 4p estimate {four.mean():.2f} px, best 4p fit "
        f"{best.mean():.2f} px, rigid6 {full.mean():.2f} px"
    )
    if hard.any():
        print(
            f"cases where the 4p estimate leaves >= 0.8 px: {int(hard.sum())}; there rigid6 mean "
            f"{full[hard].mean():.2f} px, <= 0.5 px in {int(np.sum(full[hard] <= 0.5))}"
        )
    hard_best = best >= 0.8
    if hard_best.any():
        print(
            f"cases where the best 4p fit leaves >= 0.8 px: {int(hard_best.sum())}; there rigid6 mean "
            f"{full[hard_best].mean():.2f} px, <= 0.5 px in {int(np.sum(full[hard_best] <= 0.5))}"
        )
    tape = np.array([r["errors"]["tape"] for r in rows])[scored]  # type: ignore[index]
    estimated = np.array([bool(np.asarray(r["observable"]).any()) for r in rows])[scored]
    if estimated.any():
        print(
            f"cases where the stage estimates (the 4p verdict not fail): {int(estimated.sum())}; there 4p "
            f"{four[estimated].mean():.2f} px -> rigid6 {full[estimated].mean():.2f} px (<= 0.5 px in "
            f"{int(np.sum(full[estimated] <= 0.5))}, better than 4p in "
            f"{int(np.sum(full[estimated] < four[estimated]))})"
            + (
                f"; with the tape mount {tape[estimated].mean():.2f} px (<= 0.5 px in "
                f"{int(np.sum(tape[estimated] <= 0.5))})"
                if np.isfinite(tape).any()
                else ""
            )
        )
    if np.isfinite(tape).any():
        print(
            f"with a tape-measured mount for the held parameters: rigid6 mean {np.nanmean(tape):.2f} px over all; "
            f"where the 4p estimate leaves >= 0.8 px: {np.nanmean(tape[hard]):.2f} px, <= 0.5 px in "
            f"{int(np.sum(tape[hard] <= 0.5))} of {int(hard.sum())}"
        )
    limits = {
        "x": 0.01,
        "y": 0.01,
        "z": 0.01,
        "roll": math.radians(0.3),
        "pitch": math.radians(0.3),
        "yaw": math.radians(0.3),
        "s_r": 0.003,
        "s_alpha": 0.003,
    }
    recovered = [r for r in rows if r["recovery"] != "-"]
    if recovered:
        print(
            "recovery (4p not pass; aperture search then gated in-plane grid): "
            + ", ".join(f"case {r['case']} {r['recovery']} / tape {r['tape_recovery']}" for r in recovered)
        )
    variants = (
        ("", "difference", "observable", "interval"),
        ("tape ", "tape_difference", "tape_observable", "tape_interval"),
    )
    for prefix, diff_key, seen_key, interval_key in variants:
        if any(r[seen_key] is None for r in rows):
            continue
        _parameter_summary(rows, limits, prefix, diff_key, seen_key)
        inside = total = 0
        for r in rows:
            seen = np.asarray(r[seen_key])
            width = np.asarray(r[interval_key], dtype=float)
            error = np.abs(np.asarray(r[diff_key], dtype=float))
            total += int(seen.sum())
            inside += int(np.sum(seen & (error <= 2 * width)))
        print(
            f"{prefix}estimated parameters within 2 x their interval (held values' uncertainty included): "
            f"{inside} of {total}"
        )


def _parameter_summary(
    rows: list[dict[str, object]], limits: dict[str, float], prefix: str, diff_key: str, seen_key: str
) -> None:
    for i, name in enumerate(RIGID6_NAMES):
        seen = [abs(float(np.asarray(r[diff_key])[i])) for r in rows if np.asarray(r[seen_key])[i]]
        held = sum(1 for r in rows if not np.asarray(r[seen_key])[i])
        if seen:
            within = sum(value <= limits[name] for value in seen)
            scale = 100 if name in ("x", "y", "z", "s_r", "s_alpha") else 180 / math.pi
            print(
                f"{prefix}{name}: estimated in {len(seen)}, held in {held}; |error| median "
                f"{np.median(seen) * scale:.2f}, "
                f"max {max(seen) * scale:.2f} ({'cm' if name in ('x', 'y', 'z') else 'deg' if scale != 100 else '%'})"
                f"; within tolerance in {within} of {len(seen)}"
            )
        else:
            print(f"{prefix}{name}: held in all {held} cases")
    if prefix:
        return
    fusion = np.concatenate([np.asarray(r["fusion"]) for r in rows])
    sure = np.concatenate([np.asarray(r["confident"]) for r in rows])
    if sure.any():
        print(
            f"fusion, confidence >= 0.5 ({sure.mean() * 100:.0f} % of the object pixels): median "
            f"{np.median(fusion[sure]) * 100:.2f} cm, p95 {np.percentile(fusion[sure], 95) * 100:.2f} cm, "
            f"within 2 cm {np.mean(fusion[sure] <= 0.02) * 100:.0f} %"
        )
    exact = np.concatenate([np.asarray(r["fusion_true_model"]) for r in rows])
    exact_sure = np.concatenate([np.asarray(r["confident_true_model"]) for r in rows])
    if exact.size:
        print(
            f"fusion with the TRUE model: object pixels {exact.size}; median {np.median(exact) * 100:.2f} cm, "
            f"within 2 cm {np.mean(exact <= 0.02) * 100:.0f} %; confidence >= 0.5 ({exact_sure.mean() * 100:.0f} "
            f"%): median {np.median(exact[exact_sure]) * 100:.2f} cm, within 2 cm "
            f"{np.mean(exact[exact_sure] <= 0.02) * 100:.0f} %"
        )
    if fusion.size:
        print(
            f"fusion: object pixels {fusion.size}; elevation error as distance median {np.median(fusion) * 100:.2f} "
            f"cm, mean {fusion.mean() * 100:.2f} cm, p95 {np.percentile(fusion, 95) * 100:.2f} cm, within 2 cm "
            f"{np.mean(fusion <= 0.02) * 100:.0f} %"
        )
    for label, key in (("estimated model", "nearest"), ("TRUE model", "nearest_true_model")):
        near = np.concatenate([np.asarray(r[key]) for r in rows])
        if near.size:
            print(
                f"fusion, {label}, against the nearest object surface the pixel's arc meets at its slant range: "
                + _distance_summary(near)
            )
    for label, key in (("estimated model", "significant"), ("TRUE model", "significant_true_model")):
        near = np.concatenate([np.asarray(r[key]) for r in rows])
        if near.size:
            print(
                f"fusion, {label}, against the nearest point of the surfaces the pixel's arc meets at its slant "
                f"range that give it >= {SIGNIFICANT_SHARE * 100:.0f} % of its echo (THE TRUTH, "
                f"docs/design/fullmodel.md): " + _distance_summary(near)
            )
    for label, key, one in (
        ("estimated model", "dominant", "single"),
        ("TRUE model", "dominant_true_model", "single_true_model"),
    ):
        errors_m = np.concatenate([np.asarray(r[key]) for r in rows])
        alone = np.concatenate([np.asarray(r[one]) for r in rows]).astype(bool)
        if errors_m.size:
            text = (
                f"fusion, {label}, against the surface giving the pixel most of its echo: median "
                f"{np.median(errors_m) * 100:.2f} cm, mean {errors_m.mean() * 100:.2f} cm, within 2 cm "
                f"{np.mean(errors_m <= 0.02) * 100:.0f} % (n={errors_m.size})"
            )
            if alone.any():
                text += (
                    f"; on the {alone.mean() * 100:.0f} % of pixels whose arc meets one surface: median "
                    f"{np.median(errors_m[alone]) * 100:.2f} cm, within 2 cm "
                    f"{np.mean(errors_m[alone] <= 0.02) * 100:.0f} %"
                )
            print(text)
    print(
        f"AUC object vs rest: FLS intensity {np.nanmean([r['auc_intensity'] for r in rows]):.3f}, binary mask "
        f"{np.nanmean([r['auc_mask'] for r in rows]):.3f}"
    )
    print(f"export round trip: largest pose difference {max(float(r['export']) for r in rows):.2e} (m or rad)")  # type: ignore[arg-type]
    stage = np.array([r["seconds_rigid6"] for r in rows], dtype=float)
    contexts = np.array([r["seconds_contexts"] for r in rows], dtype=float)
    n_frames = np.array([r["n_frames"] for r in rows], dtype=float)
    four_s = np.array([r["seconds_4p"] for r in rows], dtype=float)
    print(
        f"time: full-model stage {stage.mean():.2f} s + contexts {contexts.mean():.2f} s per run, i.e. "
        f"{((stage + contexts) / n_frames).mean() * 1000:.0f} ms per frame of the recording "
        f"({n_frames.mean():.0f} frames); the 4-parameter calibration {four_s.mean():.1f} s"
    )


if __name__ == "__main__":
    main()
