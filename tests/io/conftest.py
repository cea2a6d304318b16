"""Small synthetic datasets for the io tests (no simulator: random fans, clouds, labels and a truth)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from fls3d.data import Cloud, CornerLabel, Dataset, FlsPing, PointLabel, Sonar3DInfo, Truth
from fls3d.geometry import Calibration, FanGeometry, make_pose

FLS_PERIOD_NS = 100_000_000  # 10 Hz
CLOUD_PERIOD_NS = 250_000_000  # 4 Hz
START_NS = 1_700_000_000_000_000_000


def random_fan_image(rng: np.random.Generator, fan: FanGeometry) -> np.ndarray:
    image = rng.integers(0, 256, size=fan.shape, dtype=np.uint8)
    image[~fan.fan_mask] = 0
    return image


def random_cloud(rng: np.random.Generator, stamp_ns: int, n: int, *, extras: bool) -> Cloud:
    points = rng.normal(scale=3.0, size=(n, 3)).astype(np.float32)
    return Cloud(
        stamp_ns=stamp_ns,
        points=points,
        intensity=rng.random(n, dtype=np.float32) * 100 if extras else None,
        labels=rng.integers(0, len(PointLabel), size=n).astype(np.uint8) if extras else None,
    )


def build_dataset(
    *,
    seed: int = 0,
    n_pings: int = 6,
    n_clouds: int = 3,
    extras: bool = True,
    truth: bool = True,
    labels: bool = True,
    fan: FanGeometry | None = None,
) -> Dataset:
    rng = np.random.default_rng(seed)
    fan = fan or FanGeometry(height=120)
    pings = [FlsPing(stamp_ns=START_NS + k * FLS_PERIOD_NS, image=random_fan_image(rng, fan)) for k in range(n_pings)]
    # Clouds start between two pings, so the two streams interleave in frames.csv.
    clouds = [
        random_cloud(rng, START_NS + 30_000_000 + m * CLOUD_PERIOD_NS, int(rng.integers(5, 60)), extras=extras)
        for m in range(n_clouds)
    ]
    corner_labels = []
    if labels:
        corner_labels = [
            CornerLabel(
                cloud_index=n_clouds - 1,
                fls_index=n_pings - 1,
                fls_uv=rng.uniform(0, 100, size=(4, 2)),
                points=rng.normal(size=(4, 3)),
            )
        ]
    dataset_truth = None
    if truth:
        dataset_truth = Truth(
            calibration=Calibration(dy=-0.2645, psi=-0.0004, s_r=1.0294, s_alpha=1.0304),
            time_offset_s=0.0123,
            geometry_mode="physical",
            sonar3d_to_fls=make_pose([0.1, -0.26, 0.05], roll=0.01, pitch=0.02, yaw=-0.0004),
            cloud_poses=np.tile(np.eye(4), (n_clouds, 1, 1)) + rng.normal(scale=1e-3, size=(n_clouds, 4, 4)),
            fls_poses=np.tile(np.eye(4), (n_pings, 1, 1)),
            settings={"seed": seed, "noise": {"sigma_m": 0.05, "dropout": None}, "targets": ["block", "block"]},
        )
    return Dataset(
        fan=fan,
        pings=pings,
        clouds=clouds,
        sonar3d=Sonar3DInfo(range_max=12.5),
        truth=dataset_truth,
        corner_labels=corner_labels,
        provenance={"generator": "tests", "seed": seed, "nested": {"list": [1, 2, 3]}},
    )


@pytest.fixture
def make_dataset() -> Callable[..., Dataset]:
    return build_dataset


@pytest.fixture
def small_dataset() -> Dataset:
    return build_dataset()
