"""Training on a tiny configuration: the loss falls, runs are reproducible, a resumed run equals a whole one."""

from __future__ import annotations

import io
import pickle
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from fls3d.segment import SegmentError, synthetic_clouds  # noqa: E402
from fls3d.segment.pointnet import PointNetConfig  # noqa: E402
from fls3d.segment.train import (  # noqa: E402
    TrainSettings,
    best_threshold,
    from_bytes,
    model_from_state,
    predict,
    to_bytes,
    train_pointnet,
)

CONFIG = PointNetConfig(width=0.125, global_features=32)
SETTINGS = TrainSettings(epochs=4, batch_size=4, n_points=128, patience=10, learning_rate=0.01, seed=3, threads=1)


@pytest.fixture(scope="module")
def clouds() -> list[tuple[np.ndarray, np.ndarray]]:
    return [(c.points, c.labels) for c in synthetic_clouds(14, seed=2)]


@pytest.fixture(scope="module")
def trained(clouds: list[tuple[np.ndarray, np.ndarray]]) -> Any:
    return train_pointnet(clouds, config=CONFIG, settings=SETTINGS)


def test_training_lowers_the_loss(trained: Any) -> None:
    losses = [record.train_loss for record in trained.history]
    assert len(losses) == SETTINGS.epochs
    assert losses[-1] < losses[0]
    assert 1 <= trained.best_epoch <= SETTINGS.epochs


def test_same_seed_same_model_and_a_resumed_run_equals_a_whole_one(
    clouds: list[tuple[np.ndarray, np.ndarray]], trained: Any
) -> None:
    saved: dict[int, bytes] = {}
    first = train_pointnet(
        clouds,
        config=CONFIG,
        settings=SETTINGS,
        on_epoch=lambda record, state: saved.__setitem__(record.epoch, to_bytes(state)),
    )
    for key, value in trained.model.state_dict().items():
        torch.testing.assert_close(first.model.state_dict()[key], value, rtol=0, atol=0)
    resumed = train_pointnet(clouds, config=CONFIG, settings=SETTINGS, resume=from_bytes(saved[2]))
    assert [r.epoch for r in resumed.history] == [1, 2, 3, 4]
    for key, value in trained.model.state_dict().items():
        torch.testing.assert_close(resumed.model.state_dict()[key], value, rtol=0, atol=0)


def test_a_saved_model_predicts_the_same_labels_in_input_order(trained: Any) -> None:
    weights = from_bytes(to_bytes(trained.model.state_dict()))
    model = model_from_state(CONFIG, weights)
    points = synthetic_clouds(1, seed=9)[0].points[:700]
    labels, probability = predict(model, points, n_points=128)
    again, _ = predict(trained.model, points, n_points=128)
    np.testing.assert_array_equal(labels, again)
    assert labels.shape == (700,)
    assert probability.shape == (700,)
    np.testing.assert_array_equal(labels, (probability >= 0.5).astype(np.uint8))
    assert predict(model, np.zeros((0, 3)))[0].shape == (0,)


class _Payload:
    def __reduce__(self) -> tuple[Any, ...]:
        return (print, ("this must never run",))


def test_a_file_holding_code_is_refused() -> None:
    buffer = io.BytesIO()
    pickle.dump({"model": _Payload()}, buffer, protocol=2)
    with pytest.raises(SegmentError, match="can load safely"):
        from_bytes(buffer.getvalue(), source="evil.pt")
    with pytest.raises(SegmentError, match="do not fit"):
        model_from_state(PointNetConfig(width=0.25, global_features=32), from_bytes(to_bytes({"x": torch.zeros(1)})))


def test_bad_training_input_is_refused() -> None:
    with pytest.raises(SegmentError, match="at least 2 clouds"):
        train_pointnet([(np.zeros((5, 3)), np.zeros(5))], config=CONFIG, settings=SETTINGS)
    with pytest.raises(SegmentError, match="labels must be"):
        train_pointnet([(np.zeros((5, 3)), np.zeros(4))] * 3, config=CONFIG, settings=SETTINGS)


def test_the_decision_threshold_maximises_dice_on_a_hand_made_case(trained: Any) -> None:
    # Blocks have probabilities 0.78-0.9, background 0.1-0.7: 0.75 is the only step that separates them.
    probability = np.array([0.9, 0.85, 0.8, 0.78, 0.7, 0.6, 0.55, 0.1, 0.2, 0.3])
    labels = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    assert best_threshold(probability, labels) == pytest.approx(0.75)  # 4 / 4 blocks, no false positive
    assert best_threshold(probability, np.zeros(10, dtype=int)) == 0.5
    assert 0.05 <= trained.threshold <= 0.95
    with pytest.raises(SegmentError, match="lr_decay"):
        TrainSettings(lr_decay=0.0)
