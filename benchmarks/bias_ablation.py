"""Which physics of the realistic world tilts the objective's optimum: one realism feature at a time switched off.

For each case (a scene and a seed: the accuracy benchmark's random true theta, or the default theta with a trailing
``d``) the realistic world is rendered once per variant, each variant switching off (or making ideal) one thing the
simulator draws, and the objective's own optimum is measured from the truth on the same frames:

* the joint optimum of ``mi`` (bounded Powell in the search basis, box 12 px units, 300 evaluations: the method of
  ``bias_objective.py --joint`` and ``bias_visibility.py``), offsets in cm, deg, %, %;
* the vertex of the least-squares parabola through the frames' mean ``mi`` along each parameter through the truth
  (17 steps of 0.5 cm, 0.1 deg, 0.25 %, 0.25 %): a less noisy measure than one Powell stop in a flat valley
  (session 7 saw the joint optimum move 1-2 cm on changes of the objective far too small to matter);
* the vertex of a least-squares 4-D quadratic through the mean ``mi`` at 160 thetas around the truth (a box of
  +-3 cm, +-0.6 deg, +-1.5 %, +-1.5 %): the joint optimum of the objective's smooth part, valley included.

The variants change only configuration fields of :class:`fls3d.sim.SimConfig`, except ``point echoes``, ``flat
vbeam`` and ``no seabed echo``, which patch private pieces of :mod:`fls3d.sim.fls` and :mod:`fls3d.sim.sea_fls` for
this process (the simulator itself has no switch for them and its default output is untouched): ``point echoes``
puts each ray's whole echo at its own range instead of spreading it over its footprint's range interval, ``flat
vbeam`` gives the FLS's vertical beam a flat pattern over the rays' span (``elevation_span * vfov``), ``no seabed
echo`` gives the floor's echo a gain of 0 in the realistic renderer (the display's gain point, the floor's
mean echo at the boresight, is kept).

    .venv/bin/python benchmarks/bias_ablation.py --cases wall:102,wall:114,blocks:0d --frames 16
    .venv/bin/python benchmarks/bias_ablation.py --cases wall:102 --variants "realistic,no tail,ideal FLS"
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable, Iterator

import numpy as np

import fls3d.sim.fls as sim_fls
import fls3d.sim.sea_fls as sim_sea_fls
from bias_objective import target_contexts
from fls3d.calib import CalibrationSettings
from fls3d.calib.context import FrameContext
from fls3d.calib.losses import weighted_loss
from fls3d.calib.optimize import refine_jointly
from fls3d.calib.registry import LOSSES
from fls3d.calib.settings import RefineSettings
from fls3d.calib.terms import mi_sensor
from fls3d.calib.weights import LossWeights
from fls3d.sim import SceneConfig, SimConfig, simulate

# The sensor-PSF loss is not a default loss: registered for this process only (``--loss mi_sensor``).
LOSSES[mi_sensor.SPEC.name] = mi_sensor.SPEC
MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
STEPS = (0.005, math.radians(0.1), 0.0025, 0.0025)  # d_y m, psi rad, s_r, s_alpha (relative: times the truth)


def _sea(config: SimConfig, **changes: object) -> SimConfig:
    return dataclasses.replace(config, sea_fls=dataclasses.replace(config.sea_fls, **changes))


def _fls(config: SimConfig, **changes: object) -> SimConfig:
    return dataclasses.replace(config, fls=dataclasses.replace(config.fls, **changes))


def _cloud(config: SimConfig, **changes: object) -> SimConfig:
    return dataclasses.replace(config, sea_cloud=dataclasses.replace(config.sea_cloud, **changes))


def _no_speckle(config: SimConfig) -> SimConfig:
    return _sea(config, looks=1e6, speckle_persistence=0.0, speckle_blur_px=(0.0, 0.0))


def _no_texture(config: SimConfig) -> SimConfig:
    return _sea(config, texture_db=0.0, roughness_db=0.0)


def _no_pulse(config: SimConfig) -> SimConfig:
    return _sea(config, pulse_sigma_m=1e-5, ringing_tail=0.0)


def _no_hbeam(config: SimConfig) -> SimConfig:
    return _fls(config, beam_width=1e-6, side_lobe_gain=0.0)


def _no_clutter(config: SimConfig) -> SimConfig:
    return _sea(config, particles=0.0, suspended_clumps=0.0, streaks=0.0, ghost_db=-300.0)


def _ideal_3d(config: SimConfig) -> SimConfig:
    config = _cloud(
        config,
        range_noise_m=0.0,
        range_step_m=0.0,
        flicker=0.0,
        edge_mix=0.0,
        isolated=0.0,
        dropout_fraction=0.0,
        empty_returns=0.0,
    )
    return dataclasses.replace(
        config,
        cloud=dataclasses.replace(
            config.cloud,
            fading_db=0.0,
            clutter_clumps=0.0,
            side_lobe_arcs=0.0,
            water_column_points=0.0,
            outliers=0.0,
        ),
    )


def _ideal_fls(config: SimConfig) -> SimConfig:
    config = _no_clutter(_no_hbeam(_no_pulse(_no_texture(_no_speckle(config)))))
    return _sea(config, azimuth_falloff_db=0.0, fls_lift_m=0.0)


# name -> (config change, patch of the renderer or None)
VARIANTS: dict[str, tuple[Callable[[SimConfig], SimConfig], str | None]] = {
    "realistic": (lambda c: c, None),
    "point echoes": (lambda c: c, "point echoes"),
    "no tail": (lambda c: _sea(c, ringing_tail=0.0), None),
    "no pulse": (_no_pulse, None),
    "no side lobes": (lambda c: _fls(c, side_lobe_gain=0.0), None),
    "no hbeam": (_no_hbeam, None),
    "no falloff": (lambda c: _sea(c, azimuth_falloff_db=0.0), None),
    "flat vbeam": (lambda c: c, "flat vbeam"),
    "incidence k=1": (lambda c: _sea(c, incidence_exponent=1.0), None),
    "incidence k=0": (lambda c: _sea(c, incidence_exponent=1e-6), None),
    "no speckle": (_no_speckle, None),
    "no texture": (_no_texture, None),
    "no ghost": (lambda c: _sea(c, ghost_db=-300.0), None),
    "no water column": (lambda c: _sea(c, particles=0.0, suspended_clumps=0.0, streaks=0.0), None),
    "no parallax": (lambda c: _sea(c, fls_lift_m=0.0), None),
    "no seabed echo": (lambda c: c, "no seabed echo"),
    "ideal 3D": (_ideal_3d, None),
    "ideal FLS": (_ideal_fls, None),
    "ideal FLS+3D": (lambda c: _ideal_3d(_ideal_fls(c)), None),
    "ideal+point echoes": (lambda c: _ideal_3d(_ideal_fls(c)), "point echoes"),
    "ideal+point+flat": (lambda c: _ideal_3d(_ideal_fls(c)), "point echoes+flat vbeam"),
}


@contextlib.contextmanager
def patched(name: str | None) -> Iterator[None]:
    """Patch :mod:`fls3d.sim.fls` for ``name`` (``point echoes``, ``flat vbeam``, both joined by ``+``)."""
    splat, ln2, echoes = sim_fls._splat, sim_fls._LN2, sim_sea_fls._surface_echoes
    names = set(name.split("+")) if name else set()
    if "no seabed echo" in names:

        def without_floor(*args: object, body_gain: np.ndarray, **kwargs: object) -> np.ndarray:
            gain = body_gain.copy()
            gain[0] = 0.0
            return echoes(*args, body_gain=gain, **kwargs)  # type: ignore[arg-type]

        sim_sea_fls._surface_echoes = without_floor  # type: ignore[assignment]
    if "point echoes" in names:

        def point_splat(low: np.ndarray, high: np.ndarray, *rest: object) -> np.ndarray:
            centre = 0.5 * (low + high)
            return splat(centre, centre, *rest)  # type: ignore[arg-type]

        sim_fls._splat = point_splat  # type: ignore[assignment]
    if "flat vbeam" in names:
        sim_fls._LN2 = 0.0
    try:
        yield
    finally:
        sim_fls._splat, sim_fls._LN2, sim_sea_fls._surface_echoes = splat, ln2, echoes


def joint_offset(contexts: list[FrameContext], truth: np.ndarray) -> np.ndarray:
    refine = RefineSettings(n_frames=len(contexts), box_px=12.0, xtol_px=0.05, max_evals=300)
    theta = refine_jointly(contexts, truth, MI, refine, contexts[0].settings.optimizer).theta
    return to_units(theta - truth, truth)


def to_units(error: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.array([100 * error[0], math.degrees(error[1]), 100 * error[2] / truth[2], 100 * error[3] / truth[3]])


def parabola_vertices(contexts: list[FrameContext], truth: np.ndarray) -> np.ndarray:
    """The vertex of the least-squares parabola through the frames' mean ``mi`` along each parameter (17 steps,
    the others at the truth), as (cm, deg, %, %) offsets; the best sample where the parabola opens downwards."""
    vertex = np.zeros(4)
    for parameter, step in enumerate(STEPS):
        scale = truth[parameter] if parameter >= 2 else 1.0
        offsets = step * scale * np.arange(-8, 9)
        values = []
        for offset in offsets:
            theta = truth.copy()
            theta[parameter] += offset
            values.append(np.mean([weighted_loss(context, theta, MI) for context in contexts]))
        a, b, _ = np.polyfit(offsets, np.array(values), 2)
        best = (
            float(offsets[int(np.argmin(values))]) if a <= 0 else float(np.clip(-b / (2 * a), offsets[0], offsets[-1]))
        )
        vertex[parameter] = best
    return to_units(vertex, truth)


def quadratic_vertex(contexts: list[FrameContext], truth: np.ndarray, *, samples: int = 160) -> np.ndarray:
    """The vertex of the least-squares 4-D quadratic through the frames' mean ``mi`` at ``samples`` thetas drawn
    (fixed seed) in a box of +-3 cm, +-0.6 deg, +-1.5 %, +-1.5 % around the truth, as (cm, deg, %, %) offsets: the
    joint optimum of the objective's smooth part, which a Powell stop in a flat valley's ripples is not; NaN
    where the fitted quadratic is not convex."""
    half = np.array([0.03, math.radians(0.6), 0.015 * truth[2], 0.015 * truth[3]])
    rng = np.random.default_rng(7)
    unit = rng.uniform(-1.0, 1.0, (samples, 4))
    values = np.array([np.mean([weighted_loss(c, truth + half * x, MI) for c in contexts]) for x in unit])
    pairs = [(i, j) for i in range(4) for j in range(i, 4)]
    design = np.column_stack([np.ones(samples), unit, *[unit[:, i] * unit[:, j] for i, j in pairs]])
    coef = np.linalg.lstsq(design, values, rcond=None)[0]
    gradient = coef[1:5]
    hessian = np.zeros((4, 4))
    for (i, j), c in zip(pairs, coef[5:], strict=True):
        hessian[i, j] += c if i != j else 2 * c
        hessian[j, i] += c if i != j else 0.0
    if np.any(np.linalg.eigvalsh(hessian) <= 0):
        return np.full(4, np.nan)
    return to_units(half * np.linalg.solve(hessian, -gradient), truth)


def contexts_of(config: SimConfig, patch: str | None, settings: CalibrationSettings) -> tuple[list, np.ndarray]:
    with patched(patch):
        data = simulate(config)
    assert data.truth is not None
    return target_contexts(data, settings), data.truth.calibration.as_array()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="wall:102", help="scene:seed[,scene:seed...]; a trailing d: default theta")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--joint", choices=("yes", "no"), default="yes", help="no: the parabolas only")
    parser.add_argument("--loss", default="mi", help="the objective: a registered loss (mi_psf: the pulse tail's)")
    parser.add_argument("--quadratic", choices=("yes", "no"), default="yes", help="no: skip the 4-D quadratic")
    parser.add_argument(
        "--set", default="", help="LossSettings changes, e.g. psf_tail_power=0,psf_beam_width=0.0175 (numbers)"
    )
    args = parser.parse_args()
    global MI
    MI = LossWeights((args.loss,), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    print(
        "| case | variant | joint d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] "
        "| parabola d_y [cm] | psi [deg] | s_r [%] | s_alpha [%] | quadratic d_y [cm] | psi [deg] | s_r [%] "
        "| s_alpha [%] | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    settings = CalibrationSettings()
    if args.set:
        changes = {key: float(value) for key, value in (item.split("=") for item in args.set.split(","))}
        settings = dataclasses.replace(settings, losses=dataclasses.replace(settings.losses, **changes))
        print(f"LossSettings changes: {changes}")
    for case in args.cases.split(","):
        scene, seed_text = case.split(":")
        default = seed_text.endswith("d")
        seed = int(seed_text.rstrip("d"))
        base = SimConfig(frames=args.frames, seed=seed, world="realistic", scene=SceneConfig(kind=scene))
        if not default:
            base = base.with_random_theta()
        for name in args.variants.split(","):
            change, patch = VARIANTS[name]
            start = time.perf_counter()
            contexts, truth = contexts_of(change(base), patch, settings)
            joint = joint_offset(contexts, truth) if args.joint == "yes" else np.full(4, np.nan)
            vertex = parabola_vertices(contexts, truth)
            quadratic = quadratic_vertex(contexts, truth) if args.quadratic == "yes" else np.full(4, np.nan)
            cells = " | ".join(f"{v:+.2f}" for v in (*joint, *vertex, *quadratic))
            label = f"{scene} {'default' if default else 'seed'} {seed} ({len(contexts)} frames)"
            print(f"| {label} | {name} | {cells} | {time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
