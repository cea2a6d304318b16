"""Training clouds from the realistic world: seeded, held-out seeds and layouts, the three inputs of a frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.segment import SegmentError
from fls3d.segment.simulated import TRAINING_SEED_BASE, SimulatedSettings, random_layout, simulated_clouds
from fls3d.sim import DEFAULT_BLOCKS

ONE_FRAME = SimulatedSettings(frames=1)


@pytest.fixture(scope="module")
def clouds() -> list[tuple[np.ndarray, np.ndarray]]:
    return simulated_clouds(1, seed=3, settings=ONE_FRAME)


def test_a_frame_gives_its_raw_sor_and_fls_crops_with_labels(clouds: list[tuple[np.ndarray, np.ndarray]]) -> None:
    assert len(clouds) == 3  # raw, SOR, FLS-filtered
    (raw, raw_labels), (sor, _), (fls, fls_labels) = clouds
    for points, labels in clouds:
        assert points.dtype == np.float32
        assert points.shape[1] == 3
        assert labels.shape == (points.shape[0],)
        assert set(np.unique(labels)) <= {0, 1}
        assert np.linalg.norm(points, axis=1).max() < 7.0  # cropped to the 6 m working range (displayed range)
    assert len(fls) < len(sor) < len(raw)
    # The realistic world's dirt is there and labelled background: most of a raw crop is not object.
    assert raw_labels.mean() < 0.4
    # The FLS filter keeps the objects and drops most of the rest.
    assert fls_labels.mean() > 2 * raw_labels.mean()


def test_same_seed_same_clouds(clouds: list[tuple[np.ndarray, np.ndarray]]) -> None:
    again = simulated_clouds(1, seed=3, settings=ONE_FRAME)
    for (a, la), (b, lb) in zip(clouds, again, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(la, lb)


def test_layouts_are_random_separated_and_never_the_default_field() -> None:
    settings = SimulatedSettings()
    default = {(round(b.range_m, 3), round(b.azimuth, 3)) for b in DEFAULT_BLOCKS}
    for r in range(20):
        blocks, boxes = random_layout(settings, np.random.default_rng(r))
        assert len(blocks) == settings.n_blocks
        assert len(boxes) <= settings.extra_boxes
        xy = np.array([[d * math.cos(a), d * math.sin(a)] for d, a, _ in blocks])
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(xy), 1)]
        assert gaps.min() > 0.48
        assert not {(round(d, 3), round(a, 3)) for d, a, _ in blocks} & default
    assert TRAINING_SEED_BASE >= 100_000  # held-out recordings (benchmarks, tests) use seeds far below


def test_bad_settings_are_refused() -> None:
    with pytest.raises(SegmentError, match="recordings"):
        simulated_clouds(0)
    with pytest.raises(SegmentError, match="inputs"):
        SimulatedSettings(inputs=("raw", "cleaned"))
    with pytest.raises(SegmentError, match="altitude"):
        SimulatedSettings(altitude=(0.8, 0.5))
