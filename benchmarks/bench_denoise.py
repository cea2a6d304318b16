"""Speed and accuracy of the denoising filters.

Speed (one core): the FLS-mask lookup (projection + mask lookup of float32 points, the mask precomputed, as
when many clouds share a calibration) in million points per second, and SOR on 100 k points. Targets: >= 10
M points/s, <= 0.5 s.

Accuracy (simulated data, true calibration): object recall and clutter removal (definitions in
:mod:`fls3d.evaluate.points`) of the FLS filter over a grid of mask percentiles and margins, with SOR and
FLS+SOR on the same clouds.

    .venv/bin/python benchmarks/bench_denoise.py                  # both parts
    .venv/bin/python benchmarks/bench_denoise.py --no-accuracy    # speed only
    .venv/bin/python benchmarks/bench_denoise.py --frames 30 --seeds 0 1 2 --turbidity 1 2
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from fls3d.denoise import DenoiseSettings, denoise_frame, fls_mask_keep, sor_keep
from fls3d.evaluate import LabelCounts, label_counts
from fls3d.features import MaskSettings
from fls3d.geometry import FanGeometry
from fls3d.sim import PAPER_THETA, SimConfig, simulate

# The FLS filter's target is per core (numpy's element-wise work is single threaded; OpenCV's dilation is not by
# default). SOR is measured on one core and on all cores (its default, workers=-1).
cv2.setNumThreads(1)


def _best_of(function: object, repeats: int) -> float:
    assert callable(function)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def speed(repeats: int) -> None:
    rng = np.random.default_rng(0)
    fan = FanGeometry()
    mask = np.zeros(fan.shape, dtype=bool)
    mask[200:400, 300:800] = True
    rows = ["| step | points | best time [ms] | rate |", "|---|---|---|---|"]
    for count in (100_000, 1_000_000, 5_000_000):
        points = np.column_stack(
            [rng.uniform(0.5, 6.0, count), rng.uniform(-3.0, 3.0, count), rng.uniform(-0.5, 0.5, count)]
        ).astype(np.float32)
        seconds = _best_of(lambda p=points: fls_mask_keep(p, mask, fan, PAPER_THETA), repeats)
        rows.append(
            f"| FLS-mask lookup (margin 0) | {count:,} | {seconds * 1e3:.1f} | {count / seconds / 1e6:.1f} M/s |"
        )
        if count == 1_000_000:
            seconds = _best_of(lambda p=points: fls_mask_keep(p, mask, fan, PAPER_THETA, margin_px=2), repeats)
            rows.append(
                f"| FLS-mask lookup (margin 2 px, dilation included) | {count:,} | {seconds * 1e3:.1f} | "
                f"{count / seconds / 1e6:.1f} M/s |"
            )
    for count in (10_000, 100_000):
        points = rng.normal(0.0, 1.0, (count, 3))
        for workers, label in ((1, "1 core"), (-1, "all cores")):
            seconds = _best_of(
                lambda p=points, w=workers: sor_keep(p, k=20, std_ratio=2.0, workers=w), max(1, repeats // 2)
            )
            rows.append(
                f"| SOR k=20, 2 sigma, Gaussian blob, {label} | {count:,} | {seconds * 1e3:.1f} | "
                f"{count / seconds / 1e6:.2f} M/s |"
            )
    # Sonar-like structure: 12 simulated clouds (floor, blocks, clutter) side by side, 8.5 k points each.
    data = simulate(SimConfig(frames=12, seed=0))
    stacked = np.concatenate([cloud.points + np.float32([0.0, 20.0 * i, 0.0]) for i, cloud in enumerate(data.clouds)])
    stacked = stacked[:100_000].astype(np.float64)
    for workers, label in ((1, "1 core"), (-1, "all cores")):
        seconds = _best_of(lambda w=workers: sor_keep(stacked, k=20, std_ratio=2.0, workers=w), max(1, repeats // 2))
        rows.append(
            f"| SOR k=20, 2 sigma, simulated clouds, {label} | {stacked.shape[0]:,} | {seconds * 1e3:.1f} | "
            f"{stacked.shape[0] / seconds / 1e6:.2f} M/s |"
        )
    print("\n".join(rows))


def accuracy(frames: int, seeds: list[int], turbidities: list[float]) -> None:
    percentiles = (99.5, 99.0, 98.5, 98.0)
    margins = (0.0, 1.0, 2.0, 3.0, 4.0)
    for turbidity in turbidities:
        datasets = [simulate(SimConfig(frames=frames, seed=seed, turbidity=turbidity)) for seed in seeds]

        def pooled(settings: DenoiseSettings, datasets: list = datasets) -> LabelCounts:  # type: ignore[type-arg]
            total = LabelCounts.zeros()
            for data in datasets:
                theta = data.truth.calibration
                for frame in data.frames(time_offset_s=data.truth.time_offset_s):
                    result = denoise_frame(
                        frame.cloud.points, image=frame.ping.image, fan=data.fan, calibration=theta, settings=settings
                    )
                    total = total + label_counts(result.keep, frame.cloud.labels)
            return total

        print(f"\nturbidity {turbidity:g}, seeds {seeds}, {frames} frames each, true calibration")
        print("| method | percentile | margin [px] | object recall | clutter removal | precision | seafloor removal |")
        print("|---|---|---|---|---|---|---|")
        for percentile in percentiles:
            for margin in margins:
                settings = DenoiseSettings(method="fls", mask=MaskSettings(percentile=percentile), margin_px=margin)
                counts = pooled(settings)
                print(
                    f"| fls | {percentile} | {margin:g} | {counts.object_recall:.3f} | {counts.clutter_removal:.3f} | "
                    f"{counts.precision:.3f} | {counts.seafloor_removal:.3f} |"
                )
        for method in ("sor", "fls+sor"):
            counts = pooled(DenoiseSettings(method=method))  # type: ignore[arg-type]
            print(
                f"| {method} | {'98.5' if method != 'sor' else '-'} | {'2' if method != 'sor' else '-'} | "
                f"{counts.object_recall:.3f} | {counts.clutter_removal:.3f} | {counts.precision:.3f} | "
                f"{counts.seafloor_removal:.3f} |"
            )
        counts = pooled(DenoiseSettings(method="sor", working_range=(0.0, 6.0)))
        print(
            f"| sor, working range 0-6 m | - | - | {counts.object_recall:.3f} | {counts.clutter_removal:.3f} | "
            f"{counts.precision:.3f} | {counts.seafloor_removal:.3f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-accuracy", action="store_true")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--turbidity", type=float, nargs="+", default=[1.0, 2.0])
    args = parser.parse_args()
    speed(args.repeats)
    if not args.no_accuracy:
        accuracy(args.frames, args.seeds, args.turbidity)


if __name__ == "__main__":
    main()
