"""Issue 10's FLS statistics on several seeds, each against its test band, and what forms the 99.5 % mask.

Usage::

    .venv/bin/python benchmarks/realism_mask.py [--seeds 0 3 7 11] [--composition] [SETTING=VALUE ...]

Renders pings 0, 3 and 6 of the realistic ``blocks`` scene (as ``tests/sim/test_sim_realism.py`` does, seed 3
there) for each seed, with ``SeaFlsSettings`` changed by the ``SETTING=VALUE`` arguments (e.g.
``object_gain_db=-15``), and prints every FLS statistic of issue 10's table per seed, with ``*`` where it
leaves the band the tests use. ``--height H`` renders a fan H px high (beams scaled with it) instead of the
Oculus fan, to see how the pixel-counted statistics depend on the image's sampling.

With ``--composition`` it also says which pixels form the fan's 99.5 % mask. The objects' echo before the beam
pattern and the pulse response is blurred by each part of that point-spread function apart; every pixel of the
truth mask is put in the class of the part that carries most of its echo:

- ``face main lobe``: the beam's main lobe (inside its first null) with the pulse's Gaussian main lobe, i.e. the
  object's own echo where it lands;
- ``side lobes``: the beam's side lobes (between its first and second null), with the whole pulse response;
- ``tail``: the pulse's ringing tail, through the beam's main lobe;
- ``object, other``: truth-mask pixels none of the three carries (kept for completeness: none so far);

and every other pixel by where it is: ``band`` (the seabed band's rings, as ``band_share`` defines them),
``near field`` (the nearest 10 % of range), ``other`` (clutter, the piling, ghost, water column, floor outside
the band). It prints each class's share of the mask's pixels and of its largest patch (means over the pings),
and how many of the mask's patches are 1-2 px.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from fls3d.sim import SimConfig, SimulationPlan, plan, render_ping_truth
from fls3d.sim import sea_fls as sea_module
from fls3d.sim.config import SeaFlsSettings
from fls3d.sim.sea_fls import SeaPing
from fls3d.sim.stats import FlsStatistics, _ring_profile, combine_fls, fls_statistics

PINGS = (0, 3, 6)
CLASSES = ("face main lobe", "side lobes", "tail", "object, other", "band", "near field", "other")


def _near(target: float, tolerance: float = 0.25) -> Callable[[float], bool]:
    return lambda v: (1 - tolerance) * target <= v <= (1 + tolerance) * target


# (label, getter, band test) exactly as tests/sim/test_sim_realism.py
BANDS: list[tuple[str, Callable[[FlsStatistics], float], Callable[[float], bool]]] = [
    ("object / background mean (1.7)", lambda s: s.object_ratio, _near(1.7)),
    ("object saturated (< 0.5 %)", lambda s: 100 * s.object_saturated, lambda v: v < 0.5),
    ("object > bg p99.5 (21 %)", lambda s: 100 * s.object_above_p995, _near(21.0)),
    ("grey q5 (33)", lambda s: s.quantiles[0], _near(33.0)),
    ("grey q50 (71)", lambda s: s.quantiles[1], _near(71.0)),
    ("grey q95 (140)", lambda s: s.quantiles[2], _near(140.0)),
    ("grey q99.5 (190)", lambda s: s.quantiles[3], _near(190.0)),
    ("zero pixels (0.85 %)", lambda s: 100 * s.zero_share, _near(0.85)),
    ("speckle std/mean (0.19)", lambda s: s.speckle_contrast, _near(0.19)),
    ("correlation range (1.3 px)", lambda s: s.correlation_px[0], _near(1.3)),
    ("correlation azimuth (1.6 px)", lambda s: s.correlation_px[1], _near(1.6)),
    ("correlation tail (> 0.05)", lambda s: s.correlation_tail, lambda v: v > 0.05),
    ("profile peak / median (1.9)", lambda s: s.profile_peak_ratio, _near(1.9)),
    ("band share (> 50 %)", lambda s: 100 * s.band_share, lambda v: v > 50),
    ("edge / centre (0.75-0.87)", lambda s: s.edge_centre_ratio, lambda v: 0.75 <= v <= 0.87),
    ("streak contrast (> 1.2)", lambda s: s.streak_contrast, lambda v: v > 1.2),
    ("shadow median (1.01)", lambda s: s.shadow_median, _near(1.01)),
    ("shadows < 0.6 (4-12 %)", lambda s: 100 * s.shadow_below_06, lambda v: 4 <= v <= 12),
    ("objects' share (4.2 %)", lambda s: 100 * s.object_share, _near(4.2)),
    ("99.5 % mask largest (136 px)", lambda s: s.p995_largest, _near(136.0)),
    ("99.5 % mask patches (44)", lambda s: s.p995_patches, _near(44.0)),
]


def _parse(pairs: list[str]) -> SeaFlsSettings:
    base = SeaFlsSettings()
    changes: dict[str, object] = {}
    for pair in pairs:
        name, _, text = pair.partition("=")
        current = getattr(base, name)
        if isinstance(current, bool):
            changes[name] = text.lower() in ("1", "true", "yes", "on")
        elif isinstance(current, tuple):
            changes[name] = tuple(float(t) for t in text.split(","))
        else:
            changes[name] = None if text == "none" else (float(text) if current is None else type(current)(text))
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def _classes(config: SimConfig, ping_index: int, layout: SimulationPlan) -> tuple[NDArray[np.uint8], SeaPing]:
    """Render one ping, capturing the blur's input to classify the polar cells (see the module docstring)."""
    captured: list[tuple[NDArray[np.float64], NDArray[np.float32], NDArray[np.float32]]] = []
    original = sea_module._blur

    def spy(
        power: NDArray[np.float64], beam_pow: NDArray[np.float32], pulse: NDArray[np.float32]
    ) -> NDArray[np.float64]:
        captured.append((power.copy(), beam_pow, pulse))
        return original(power, beam_pow, pulse)

    sea_module._blur = spy
    try:
        ping = render_ping_truth(layout, ping_index)
    finally:
        sea_module._blur = original
    fan = config.fan
    n_beams = fan.n_beams
    power, beam_pow, pulse = captured[0]
    stride = power.shape[1] - n_beams if power.shape[1] > n_beams else 0
    objects = power[:, stride : stride + n_beams] if stride else np.zeros((fan.height, n_beams))
    # The objects' mean echo split by the part of the point-spread function that carries it: the beam's main
    # lobe (inside its first null) with the pulse's Gaussian main lobe, the side lobes, the ringing tail.
    sea = config.sea_fls
    bin_m = fan.range_max / fan.height
    taps = (beam_pow.size - 1) // 2
    step = fan.hfov / n_beams
    x = np.abs(np.arange(-taps, taps + 1) * step / (config.fls.beam_width / 0.886))
    main_beam = np.where(x < 1.0, beam_pow, 0.0).astype(np.float32)
    side_beam = np.where(x >= 1.0, beam_pow, 0.0).astype(np.float32)
    reach = (pulse.size - 1) // 2
    offsets = np.arange(-reach, reach + 1) * bin_m
    gauss = np.exp(-0.5 * (offsets / sea.pulse_sigma_m) ** 2)
    scale = float(pulse.max()) / float(gauss.max())
    gauss_part = np.minimum(pulse, gauss * scale).astype(np.float32)
    tail_part = (pulse - gauss_part).astype(np.float32)
    parts = [
        original(objects, main_beam, gauss_part),
        original(objects, side_beam, pulse),
        original(objects, main_beam, tail_part),
    ]
    polar = np.full((fan.height, n_beams), 7, dtype=np.uint8)
    winner = np.argmax(np.stack(parts), axis=0)
    carried = np.sum(parts, axis=0) > 0
    polar[carried] = (winner[carried] + 1).astype(np.uint8)
    fixed, fraction = sea_module._nearest_maps(fan)
    image_classes = np.asarray(cv2.remap(polar, fixed, fraction, cv2.INTER_NEAREST, borderValue=0), dtype=np.uint8)
    return image_classes, ping


def _level_db(grey: NDArray[np.float64], sea: SeaFlsSettings) -> NDArray[np.float64]:
    """The echo level in dB re the floor's boresight echo that the log display drew as ``grey`` (its soft knee
    undone; levels the display pushed to within 0.1 % of 254 come back as the knee's upper end)."""
    knee = sea.display_knee_grey
    span = 254.0 - knee
    unknee = knee + span * np.arctanh(np.clip((grey - knee) / span, -0.999, 0.999))
    level: NDArray[np.float64] = (np.where(grey > knee, unknee, grey) - sea.display_ref_grey) / sea.display_grey_per_db
    return level


def _composition(
    config: SimConfig, layout: SimulationPlan
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float, NDArray[np.float64], float]:
    fan = config.fan
    totals = np.zeros(len(CLASSES))
    largest_totals = np.zeros(len(CLASSES))
    small = 0.0
    small_band = 0.0
    count = 0.0
    margins: list[NDArray[np.float64]] = []
    inside = fan.fan_mask
    v, u = np.mgrid[0 : fan.height, 0 : fan.w]
    range_m, _ = fan.pixel_to_polar(u + 0.5, v + 0.5)
    ring = np.clip((range_m / fan.range_max * fan.height).astype(np.intp), 0, fan.height - 1)
    for j in PINGS:
        classes, ping = _classes(config, j, layout)
        grey = ping.image.astype(np.float64)
        objects = ping.object_mask & inside
        background = inside & ~objects
        profile = _ring_profile(grey, background, ring, fan.height)
        usable = (np.arange(fan.height) >= 0.1 * fan.height) & np.isfinite(profile)
        peak, median = float(np.nanmax(profile[usable])), float(np.nanmedian(profile[usable]))
        band_rings = usable & (profile > median + 0.5 * (peak - median))
        bright = inside & (grey > np.percentile(grey[inside], 99.5))
        label = np.array(classes)
        label[~objects] = 7
        label[objects & (label == 7)] = 4
        label[~objects & band_rings[ring]] = 5
        label[~objects & ~band_rings[ring] & (ring < 0.1 * fan.height)] = 6
        counts = np.bincount(label[bright], minlength=8)[1:8].astype(np.float64)
        totals += counts / max(counts.sum(), 1.0)
        patches, n = ndimage.label(bright, structure=np.ones((3, 3)))
        sizes = np.bincount(patches.reshape(-1))[1:]
        if n:
            biggest = patches == (int(np.argmax(sizes)) + 1)
            lc = np.bincount(label[biggest], minlength=8)[1:8].astype(np.float64)
            largest_totals += lc / max(lc.sum(), 1.0)
            small += float(np.sum(sizes <= 2))
            count += float(n)
            tiny = np.isin(patches, np.flatnonzero(sizes <= 2) + 1)
            small_band += float(np.mean(label[tiny] == 5)) if np.any(tiny) else 0.0
            level = _level_db(grey, config.sea_fls)
            margins.append(level[biggest] - float(np.percentile(level[inside], 99.5)))
    margin_q = np.percentile(np.concatenate(margins), [10, 50, 90]) if margins else np.full(3, np.nan)
    n_p = len(PINGS)
    return totals / n_p, largest_totals / n_p, small / n_p, count / n_p, margin_q, small_band / n_p


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 3, 7, 11])
    parser.add_argument("--composition", action="store_true", help="also classify the 99.5 %% mask's pixels")
    parser.add_argument(
        "--height", type=int, default=None, help="fan height in px (beams scaled with it; default: the Oculus fan)"
    )
    parser.add_argument("settings", nargs="*", help="SeaFlsSettings changes, NAME=VALUE")
    args = parser.parse_args()
    sea = _parse(args.settings)
    changed = {f.name: getattr(sea, f.name) for f in dataclasses.fields(sea) if getattr(sea, f.name) != f.default}
    print(f"SeaFlsSettings changes: {changed or 'none (defaults)'}; blocks, pings {PINGS}\n")
    results = []
    compositions = []
    for seed in args.seeds:
        config = SimConfig(seed=seed, frames=4, sea_fls=sea)
        if args.height is not None:
            base = config.fan
            beams = round(base.n_beams * args.height / base.height)
            fan = dataclasses.replace(base, height=args.height, width=None, n_beams=beams)
            config = dataclasses.replace(config, fan=fan)
        layout = plan(config)
        if args.composition:
            compositions.append(_composition(config, layout))
        results.append(
            combine_fls(
                [
                    fls_statistics(p.image, config.fan, p.object_mask)
                    for p in (render_ping_truth(layout, j) for j in PINGS)
                ]
            )
        )
    print("| statistic (band) | " + " | ".join(f"seed {s}" for s in args.seeds) + " |")
    print("|---|" + "---|" * len(args.seeds))
    misses = 0
    for label, get, ok in BANDS:
        cells = []
        for stats in results:
            value = float(get(stats))
            good = ok(value)
            misses += not good
            cells.append(f"{value:.3g}{'' if good else ' *'}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    print(f"\n{misses} figure(s) outside their band (*)")
    if args.composition:
        print("\nShare of the 99.5 % mask's pixels (mean over pings) / of its largest patch; patches of 1-2 px\n")
        print("| seed | " + " | ".join(CLASSES) + " | 1-2 px patches / all (their px in the band) |")
        print("|---|" + "---|" * (len(CLASSES) + 1))
        for seed, (whole, largest, small, count, _, in_band) in zip(args.seeds, compositions, strict=True):
            cells = [f"{100 * a:.0f} / {100 * b:.0f} %" for a, b in zip(whole, largest, strict=True)]
            print(f"| {seed} | " + " | ".join(cells) + f" | {small:.0f} / {count:.0f} ({100 * in_band:.0f} %) |")
        print("\nLargest patch: level above the fan's 99.5 % level, dB, 10 / 50 / 90 % of its pixels (display")
        print("knee undone; the knee caps the recoverable margin at ~16 dB)\n")
        for seed, composition in zip(args.seeds, compositions, strict=True):
            q = composition[4]
            print(f"- seed {seed}: {q[0]:.1f} / {q[1]:.1f} / {q[2]:.1f} dB")


if __name__ == "__main__":
    main()
