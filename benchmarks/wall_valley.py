"""The wall's d_y/psi valley, frame by frame: its direction, how it differs between frames, and what a fusion gives.

For each case (a scene and a seed: the accuracy benchmark's random true theta, or the default theta with a trailing
``d``) the realistic world is rendered and every frame's context built with the default settings. Per frame, a
least-squares 4-D quadratic is fitted to the frame's objective (``mi``, the default) at ``--samples`` thetas drawn
(fixed seed) in a box of +-3 cm, +-0.6 deg, +-1.5 %, +-1.5 % around the truth (the box of ``bias_ablation.py``'s
quadratic). From it:

* the (d_y, psi) block's weak direction, as the lever ``r`` of the valley ``d_y + r psi = const`` (m; the range of
  what constrains the lateral position) and the block's condition number (eigenvalue ratio in pixel units);
* the cloud's median horizontal range in the FLS frame at the truth (where the wall is);
* the frame's own vertex (cm, deg, %, %) where its quadratic is convex.

Then the fusions: the sum of the frames' quadratics (by linearity the quadratic of the mean objective: the vertex
``bias_ablation.py`` reports), its weakest direction and condition, and the median of the frames' vertices.
Offsets from the truth in cm, deg, %, %.

``--along yes`` then samples the line through the truth along that weakest direction (1 cm of d_y a step, -6 to +8
cm) and gives where each candidate puts its minimum along it (the vertex of a parabola through the 7 samples
around the smallest): the mean ``mi`` as the calibration computes it; the mean ``mi`` with the FLS intensities
normalised per 0.5-degree beam (``rank``: each beam's intensities replaced by their quantile within the beam;
``gain``: divided by the beam's mean), which takes out what varies between beams and not along them (a wall's
reflectivity pattern along its length, the azimuth fall-off); the mean ``mi`` over the face band only (the grid
cut to the pixels within 0.15-1 m beyond the FLS mask's leading edge in their beam); and the coarse stage's
range-profile term (:func:`fls3d.calib.coarse._edge_term`, the cloud's front points, truncation 0.05 / 0.1 /
0.3 m), which compares only the leading edge per azimuth bin.

    .venv/bin/python benchmarks/wall_valley.py --cases wall:102,wall:114,wall:100,wall:117 --frames 16 --along yes
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
from scipy.stats import rankdata

from fls3d.calib import CalibrationSettings, FrameSkippedError, build_frame_context
from fls3d.calib.coarse import _edge_term, front_points, spans_structure
from fls3d.calib.context import FrameContext
from fls3d.calib.optimize import frame_objective
from fls3d.calib.weights import LossWeights
from fls3d.features import as_grey
from fls3d.geometry import inside_fan, project_many
from fls3d.sim import SceneConfig, SimConfig, simulate

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
PAIRS = [(i, j) for i in range(4) for j in range(i, 4)]
PIXEL = np.array([0.01, math.radians(0.1), 0.002, 0.005])  # cm, 0.1 deg, 0.2 %, 0.5 %: a pixel's worth


def unit_quadratic(values: np.ndarray, unit: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(gradient, Hessian, residual RMS) at the centre of the least-squares 4-D quadratic through ``values`` at the
    ``(N, 4)`` sample offsets ``unit`` (the box's half-widths as units)."""
    design = np.column_stack([np.ones(len(unit)), unit, *[unit[:, i] * unit[:, j] for i, j in PAIRS]])
    coef = np.linalg.lstsq(design, values, rcond=None)[0]
    hessian = np.zeros((4, 4))
    for (i, j), c in zip(PAIRS, coef[5:], strict=True):
        hessian[i, j] += c if i != j else 2 * c
        hessian[j, i] += c if i != j else 0.0
    return coef[1:5], hessian, float(np.std(values - design @ coef))


def quadratic(values: np.ndarray, unit: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gradient, Hessian) at the box centre in physical units of the least-squares quadratic through values."""
    gradient, hessian, _ = unit_quadratic(values, unit)
    return gradient / half, hessian / np.outer(half, half)


def offsets(delta: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.array([100 * delta[0], math.degrees(delta[1]), 100 * delta[2] / truth[2], 100 * delta[3] / truth[3]])


def lever(hessian: np.ndarray) -> tuple[float, float]:
    """The (d_y, psi) block's weak direction as ``r`` in ``d_y + r psi = const`` (m) and its condition number in
    pixel units."""
    block = hessian[:2, :2] * np.outer(PIXEL[:2], PIXEL[:2])
    values, vectors = np.linalg.eigh(block)
    weak = vectors[:, 0] * PIXEL[:2]
    condition = float(values[1] / values[0]) if values[0] > 0 else math.inf
    return float(-weak[0] / weak[1]), condition


def median_range(context: FrameContext, truth: np.ndarray) -> float:
    xy = context.selection.xy
    d_y, psi = truth[0], truth[1]
    x = math.cos(psi) * xy[:, 0] - math.sin(psi) * xy[:, 1]
    y = math.sin(psi) * xy[:, 0] + math.cos(psi) * xy[:, 1] + d_y
    return float(np.median(np.hypot(x, y)))


BEAM_DEG = 0.5  # the per-beam normalisation's azimuth bins
STEPS_CM = np.arange(-6.0, 9.0, 1.0)


def beam_normalised(context: FrameContext, image: np.ndarray, mode: str) -> FrameContext:
    """``context`` with the mutual information's FLS levels taken from per-beam normalised intensities."""
    crop, flat = context.crop, context.mi_flat
    raw = np.ascontiguousarray(as_grey(image)[crop.slices]).reshape(-1)[flat].astype(np.float64)
    rows, cols = np.divmod(flat, crop.width)
    _, azimuth = context.fan.pixel_to_polar(cols + crop.col0 + 0.5, rows + crop.row0 + 0.5)
    beam = np.floor(np.degrees(azimuth) / BEAM_DEG).astype(np.intp)
    beam -= beam.min()
    bins = context.settings.losses.mi_bins
    if mode == "rank":
        quantile = np.zeros(raw.shape[0])
        for b in np.unique(beam):
            chosen = beam == b
            quantile[chosen] = (rankdata(raw[chosen]) - 0.5) / chosen.sum()
    else:
        mean = np.bincount(beam, raw) / np.maximum(np.bincount(beam), 1)
        gained = raw / np.maximum(mean[beam], 1e-6)
        quantile = (rankdata(gained) - 0.5) / gained.size
    level = np.minimum((quantile * bins).astype(np.intp), bins - 1)
    return dataclasses.replace(context, mi_fls=(level * bins).astype(np.intp))


def face_band(context: FrameContext, band_m: float) -> FrameContext:
    """``context`` with the mutual information's grid cut to the pixels no farther than ``band_m`` beyond the FLS
    mask's leading edge in their 0.5-degree beam (all of a beam the mask does not reach): the wall's face, not
    the echo behind it (its elevation spread, texture and tail)."""
    crop = context.crop
    rows, cols = np.divmod(context.mi_flat, crop.width)
    rng, azimuth = context.fan.pixel_to_polar(cols + crop.col0 + 0.5, rows + crop.row0 + 0.5)
    mask_rows, mask_cols = np.nonzero(context.fls.filled)
    mask_rng, mask_azimuth = context.fan.pixel_to_polar(mask_cols + crop.col0 + 0.5, mask_rows + crop.row0 + 0.5)
    low = min(float(azimuth.min()), float(mask_azimuth.min()))
    width = math.radians(BEAM_DEG)
    beams = int((max(float(azimuth.max()), float(mask_azimuth.max())) - low) / width) + 2
    edge = np.full(beams, np.inf)
    np.minimum.at(edge, ((mask_azimuth - low) / width).astype(np.intp), mask_rng)
    keep = rng <= edge[((azimuth - low) / width).astype(np.intp)] + band_m
    return dataclasses.replace(context, mi_flat=context.mi_flat[keep], mi_fls=context.mi_fls[keep])


def line_vertex(values: np.ndarray) -> float:
    """Where along ``STEPS_CM`` the samples are smallest: a parabola's vertex through the 7 around the minimum."""
    i = int(np.argmin(values))
    low, high = max(0, i - 3), min(values.size, i + 4)
    a, b, _ = np.polyfit(STEPS_CM[low:high], values[low:high], 2)
    return float(-b / (2 * a)) if a > 0 else float(STEPS_CM[i])


def along_valley(contexts: list, images: list, truth: np.ndarray, hessian: np.ndarray) -> None:
    _, vectors = np.linalg.eigh(hessian * np.outer(PIXEL, PIXEL))
    weak = vectors[:, 0] * PIXEL
    weak = weak / weak[0] * 0.01
    thetas = truth[None, :] + STEPS_CM[:, None] * weak[None, :]
    print(
        f"along the valley (1 cm of d_y a step: psi {math.degrees(weak[1]):+.3f} deg, s_r "
        f"{100 * weak[2] / truth[2]:+.3f} %, s_alpha {100 * weak[3] / truth[3]:+.3f} %), minimum at [cm of d_y]:"
    )
    for mode in ("plain", "rank", "gain"):
        pairs = zip(contexts, images, strict=True)
        chosen = contexts if mode == "plain" else [beam_normalised(c, i, mode) for c, i in pairs]
        values = np.array([np.mean([frame_objective(c, theta, MI) for c in chosen]) for theta in thetas])
        print(f"  mi ({mode}): {line_vertex(values):+.2f}", flush=True)
    for band in (0.15, 0.3, 0.6, 1.0):
        chosen = [face_band(context, band) for context in contexts]
        values = np.array([np.mean([frame_objective(c, theta, MI) for c in chosen]) for theta in thetas])
        print(f"  mi over the face band, {band} m beyond the leading edge: {line_vertex(values):+.2f}", flush=True)
    structure = [context for context in contexts if context.coarse is not None and spans_structure(context)]
    for truncation in (0.05, 0.1, 0.3):
        total = np.zeros(STEPS_CM.size)
        for context in structure:
            front = front_points(context)
            x, y = context.x[front].astype(np.float32), context.y[front].astype(np.float32)
            u, v, rng, azimuth = project_many(x, y, thetas, context.fan)
            inside = inside_fan(u, v, rng, azimuth, context.fan, border_px=1.0)
            total += _edge_term(context, context.coarse, rng, azimuth, inside, truncation_m=truncation)
        print(f"  range-profile term, truncation {truncation} m ({len(structure)} frames): {line_vertex(total):+.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="wall:102", help="scene:seed[,scene:seed...]; a trailing d: default theta")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--samples", type=int, default=80)
    parser.add_argument("--along", choices=("yes", "no"), default="no", help="yes: the candidates along the valley")
    args = parser.parse_args()
    settings = CalibrationSettings()
    for case in args.cases.split(","):
        start = time.perf_counter()
        scene, seed_text = case.split(":")
        seed = int(seed_text.rstrip("d"))
        config = SimConfig(frames=args.frames, seed=seed, world="realistic", scene=SceneConfig(kind=scene))
        if not seed_text.endswith("d"):
            config = config.with_random_theta()
        data = simulate(config)
        assert data.truth is not None
        truth = data.truth.calibration.as_array()
        contexts, images = [], []
        coarse = args.along == "yes"
        for frame in data.frames():
            try:
                contexts.append(
                    build_frame_context(frame.ping.image, frame.cloud.points, data.fan, settings, coarse=coarse)
                )
            except FrameSkippedError:
                continue
            images.append(frame.ping.image)
        half = np.array([0.03, math.radians(0.6), 0.015 * truth[2], 0.015 * truth[3]])
        unit = np.random.default_rng(7).uniform(-1.0, 1.0, (args.samples, 4))
        print(f"\n{case}: truth d_y {100 * truth[0]:+.1f} cm, psi {math.degrees(truth[1]):+.2f} deg", end="")
        print(f", {len(contexts)} frames")
        print("| frame | range [m] | lever r [m] | condition | vertex d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] |")
        print("|---|---|---|---|---|---|---|---|")
        gradients, hessians, vertices = [], [], []
        for index, context in enumerate(contexts):
            values = np.array([frame_objective(context, truth + half * x, MI) for x in unit])
            gradient, hessian = quadratic(values, unit, half)
            gradients.append(gradient)
            hessians.append(hessian)
            r, condition = lever(hessian)
            convex = bool(np.all(np.linalg.eigvalsh(hessian * np.outer(PIXEL, PIXEL)) > 0))
            vertex = offsets(np.linalg.solve(hessian, -gradient), truth) if convex else np.full(4, np.nan)
            if convex:
                vertices.append(vertex)
            cells = " | ".join(f"{v:+.2f}" for v in vertex)
            print(f"| {index} | {median_range(context, truth):.2f} | {r:+.2f} | {condition:.0f} | {cells} |")
        total_g, total_h = np.sum(gradients, axis=0), np.sum(hessians, axis=0)
        r, condition = lever(total_h)
        fused = np.linalg.solve(total_h, -total_g)
        scaled = total_h * np.outer(PIXEL, PIXEL)
        eig, vec = np.linalg.eigh(scaled)
        levers = np.array([lever(h)[0] for h in hessians])
        print(
            f"sum of quadratics: vertex {np.round(offsets(fused, truth), 2).tolist()}, lever {r:+.2f} m, condition "
            f"(d_y, psi) {condition:.0f}, 4-D eigenvalues (pixel units) {np.round(eig, 5).tolist()}, weakest axis "
            f"{np.round(vec[:, 0], 3).tolist()}; median of the frames' vertices "
            f"{np.round(np.median(vertices, axis=0), 2).tolist() if vertices else 'none'} ({len(vertices)} convex); "
            f"levers: median {np.median(levers):+.2f}, spread (IQR) "
            f"{np.subtract(*np.percentile(levers, [75, 25])):.2f} m; {time.perf_counter() - start:.0f} s",
            flush=True,
        )
        if args.along == "yes":
            along_valley(contexts, images, truth, total_h)


if __name__ == "__main__":
    main()
