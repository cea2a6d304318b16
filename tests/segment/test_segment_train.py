"""Training on a tiny configuration: the loss falls, runs are reproducible, a resumed run equals a whole one."""

from __future__ import annotations

import io
import pickle
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from fls3d.segment import SegmentError, binary_scores, synthetic_clouds  # noqa: E402
from fls3d.segment.pointnet import PointNetConfig  # noqa: E402
from fls3d.segment.train import (  # noqa: E402
    TrainSettings,
    best_threshold,
    best_thresholds,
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


def _dice_maximiser(probability: np.ndarray, labels: np.ndarray) -> float:
    # Brute force over the grid, written out: TP, FP, FN by hand, first best cut on ties.
    best, best_dice = 0.5, -1.0
    for cut in np.round(np.arange(0.05, 0.951, 0.05), 2):
        predicted = probability >= cut
        tp = int((predicted & (labels == 1)).sum())
        fp = int((predicted & (labels == 0)).sum())
        fn = int((~predicted & (labels == 1)).sum())
        dice = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 0.0
        if dice > best_dice:
            best, best_dice = float(cut), dice
    return best


def test_a_cut_per_input_kind_maximises_each_kinds_validation_dice() -> None:
    # A hand-made validation set of two kinds with different class balances, as a raw crop (few blocks, many
    # background points with middling probability) and an FLS-filtered one (half blocks, lower block
    # probabilities: the network was trained on a mixture of balances).
    raw_p = np.array([[0.95, 0.9, 0.6, 0.6, 0.55, 0.5, 0.4, 0.3], [0.92, 0.65, 0.6, 0.58, 0.45, 0.2, 0.1, 0.1]])
    raw_l = np.array([[1, 1, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0]])
    fls_p = np.array([[0.5, 0.45, 0.42, 0.4, 0.2, 0.15, 0.1, 0.05], [0.6, 0.44, 0.41, 0.3, 0.25, 0.1, 0.1, 0.05]])
    fls_l = np.array([[1, 1, 1, 1, 0, 0, 0, 0], [1, 1, 1, 0, 0, 0, 0, 0]])
    probability = np.concatenate([raw_p, fls_p])
    labels = np.concatenate([raw_l, fls_l])
    kinds = ["raw", "raw", "fls", "fls"]
    cuts = best_thresholds(probability, labels, kinds)
    assert set(cuts) == {"raw", "fls"}
    assert cuts["raw"] == pytest.approx(_dice_maximiser(raw_p.ravel(), raw_l.ravel()))
    assert cuts["fls"] == pytest.approx(_dice_maximiser(fls_p.ravel(), fls_l.ravel()))
    assert cuts["raw"] == pytest.approx(0.7)  # above every background point, below every block
    assert cuts["fls"] == pytest.approx(0.35)
    # One pooled cut cannot serve both: the pooled points choose FLS's cut, which floods the raw crop.
    pooled = best_threshold(probability.ravel(), labels.ravel())
    assert pooled == pytest.approx(0.35)
    raw_at = {cut: binary_scores((raw_p >= cut).ravel(), raw_l.ravel()).dice for cut in (pooled, cuts["raw"])}
    assert raw_at[cuts["raw"]] == pytest.approx(1.0)
    assert raw_at[pooled] == pytest.approx(2 * 3 / (2 * 3 + 9))  # 9 background points at 0.35 or above
    with pytest.raises(SegmentError, match="C kinds"):
        best_thresholds(probability, labels, kinds[:3])


def test_training_with_kinds_gives_a_cut_per_kind_and_the_same_weights(
    clouds: list[tuple[np.ndarray, np.ndarray]], trained: Any
) -> None:
    kinds = ["raw" if i % 2 else "fls" for i in range(len(clouds))]
    result = train_pointnet(clouds, config=CONFIG, settings=SETTINGS, kinds=kinds)
    # The kinds change no weight, only what is chosen after training.
    for key, value in trained.model.state_dict().items():
        assert torch.equal(value, result.model.state_dict()[key])
    assert result.threshold == trained.threshold
    assert trained.thresholds == {}
    assert result.thresholds
    assert set(result.thresholds) <= {"raw", "fls"}
    assert all(0.05 <= cut <= 0.95 for cut in result.thresholds.values())
    with pytest.raises(SegmentError, match="one input kind per cloud"):
        train_pointnet(clouds, config=CONFIG, settings=SETTINGS, kinds=kinds[:-1])
