"""Training and inference of :class:`~fls3d.segment.pointnet.PointNetSeg`: deterministic on the CPU, resumable.

Training: class-weighted cross-entropy (weights inverse to the class frequencies of the training split, so the
few block points weigh as much as the many others), Adam, fixed seeds, ``torch.use_deterministic_algorithms``
and a fixed thread count, a validation split with early stopping on its loss; the model kept is the one of the
best validation epoch. Each epoch resamples ``n_points`` points per cloud from ``SeedSequence(seed, epoch)``, so
a run resumed from its checkpoint after epoch ``e`` continues exactly as the uninterrupted run would.

Nothing here touches a file: :func:`to_bytes` and :func:`from_bytes` turn state dicts into bytes and back
(``torch.load(weights_only=True)``, so a model file can never run code), and the caller writes them.

Inference (:func:`predict`) splits a cloud into random chunks of about ``n_points`` points, the density the
network was trained at, and segments each chunk on its own.
"""

from __future__ import annotations

import io
import math
import pickle
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor, nn

from fls3d.segment.baseline import as_points
from fls3d.segment.errors import SegmentError
from fls3d.segment.inputs import column_features, to_input_frame
from fls3d.segment.metrics import binary_scores
from fls3d.segment.pointnet import PointNetConfig, PointNetSeg, orthogonality_loss

__all__ = [
    "COLUMN_COUNT_SCALE",
    "COLUMN_SCALE",
    "HEIGHT_SCALE",
    "INPUT_OFFSET",
    "INPUT_SCALE",
    "EpochRecord",
    "TrainResult",
    "TrainSettings",
    "best_threshold",
    "best_thresholds",
    "configure_determinism",
    "from_bytes",
    "model_from_state",
    "network_input",
    "predict",
    "to_bytes",
    "train_pointnet",
]

INPUT_OFFSET = (3.0, 0.0, 0.0)
"""Subtracted from sensor-frame points (metres) before the network: the middle of the 6 m working range."""
INPUT_SCALE = 3.0
"""Sensor-frame points are divided by this (metres) after the offset, so the working range maps to about [-1, 1]."""
HEIGHT_SCALE = 0.03
"""Floor frame: the height coordinate is ``asinh(z / HEIGHT_SCALE)`` (metres in), see ``_normalise``."""
COLUMN_SCALE = 0.3
"""The column's top height (metres) is divided by this: linear, so a 0.45 m crate and a 0.6 m slab stay apart."""
COLUMN_COUNT_SCALE = 3.0
"""The column's point count enters as ``log1p(count) / COLUMN_COUNT_SCALE``."""


@dataclass(frozen=True)
class TrainSettings:
    """How :func:`train_pointnet` trains.

    Attributes:
        epochs: the most epochs to run.
        batch_size: clouds per Adam step.
        learning_rate: Adam's step size in the first epoch.
        lr_decay: the step size is multiplied by this after every epoch (epoch ``e`` runs at
            ``learning_rate * lr_decay ** e``), which calms the late epochs' validation loss.
        n_points: points sampled per cloud and epoch (with repetition when a cloud has fewer).
        val_fraction: share of the clouds held out for validation (at least one cloud).
        patience: stop after this many epochs without a lower validation loss.
        seed: seeds the initial weights, the split and every epoch's sampling.
        threads: torch CPU threads (results are reproducible for a given thread count).
        orthogonality_weight: weight of the feature-transform regulariser (the paper's 0.001).
    """

    epochs: int = 20
    batch_size: int = 8
    learning_rate: float = 1e-3
    lr_decay: float = 0.85
    n_points: int = 1024
    val_fraction: float = 0.15
    patience: int = 4
    seed: int = 0
    threads: int = 2
    orthogonality_weight: float = 0.001

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "n_points", "patience", "threads"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise SegmentError(f"{name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise SegmentError(f"learning_rate must be > 0, got {self.learning_rate}")
        if not 0.0 < self.lr_decay <= 1.0:
            raise SegmentError(f"lr_decay must lie in (0, 1], got {self.lr_decay}")
        if not 0.0 < self.val_fraction < 1.0:
            raise SegmentError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible settings."""
        return asdict(self)


@dataclass(frozen=True)
class EpochRecord:
    """Losses and validation scores after one epoch (``epoch`` counts from 1)."""

    epoch: int
    train_loss: float
    val_loss: float
    val_dice: float
    val_iou: float

    def to_dict(self) -> dict[str, float]:
        """JSON-compatible record."""
        return {key: float(value) for key, value in asdict(self).items()}


@dataclass
class TrainResult:
    """What :func:`train_pointnet` returns.

    Attributes:
        model: the network of the best validation epoch, in eval mode.
        history: one record per epoch run (resumed epochs included).
        best_epoch: the epoch whose weights ``model`` holds.
        stopped_early: True when the patience ran out before ``epochs``.
        threshold: the block-probability threshold that maximises the pooled Dice of ``model`` on the validation
            split (class weighting pulls the network toward the rare class, so 0.5 over-predicts blocks); pass
            it to :func:`predict`.
        state: the resumable training state (see :func:`train_pointnet`'s ``resume``).
        thresholds: one threshold per input kind (``kinds`` of :func:`train_pointnet`: ``raw``, ``sor``,
            ``fls``, ...), each maximising the Dice of ``model`` on the validation clouds of that kind alone: the
            kinds have different class balances (about 10 % block in a raw crop, about half in an FLS-filtered
            one), so one pooled cut is miscalibrated on each. Empty without ``kinds``; a kind with no validation
            cloud has no entry.
    """

    model: PointNetSeg
    history: list[EpochRecord]
    best_epoch: int
    stopped_early: bool
    state: dict[str, Any]
    threshold: float = 0.5
    thresholds: dict[str, float] = field(default_factory=dict)


def configure_determinism(threads: int) -> None:
    """Deterministic kernels and a fixed CPU thread count (global torch settings)."""
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(threads)


def _normalise(points: NDArray[np.floating[Any]], frame: str) -> NDArray[np.float32]:
    """Points of the input frame (metres) as the network's coordinates: x and y shifted and scaled so the 6 m
    working range maps to about [-1, 1]; in the floor frame z (minus the height above the floor) through
    ``asinh(z / HEIGHT_SCALE)``, linear over the first few centimetres and logarithmic above, so the centimetres
    that part a block's foot from the floor are not drowned by the metres of range (Adam moves a weight by about
    its step size per step, and a run has a few hundred steps)."""
    shifted = (np.asarray(points, dtype=np.float32) - np.asarray(INPUT_OFFSET, dtype=np.float32)) / INPUT_SCALE
    if frame == "floor":
        shifted[..., 2] = np.arcsinh(np.asarray(points, dtype=np.float32)[..., 2] / HEIGHT_SCALE)
    return np.ascontiguousarray(shifted, dtype=np.float32)


def network_input(
    points: NDArray[np.floating[Any]], config: PointNetConfig, *, aligned: NDArray[np.float32] | None = None
) -> NDArray[np.float32]:
    """A whole sensor-frame cloud ``(N, 3)`` (FRD, metres) as the network's ``(N, config.in_channels)`` inputs:
    put in its input frame, normalised (``_normalise``) and, with ``point_features`` ``column``, given its
    column features (:func:`fls3d.segment.inputs.column_features`: top height / ``COLUMN_SCALE``, ``log1p``
    of the count / ``COLUMN_COUNT_SCALE``). Computed on the whole cloud, before any sampling or chunking, in
    training and inference alike. ``aligned``: the cloud already in the input frame (``(N, 3)``, e.g.
    :func:`fls3d.segment.inputs.floor_frame`'s first output), so a caller that needs the floor frame itself
    fits the floor once."""
    if aligned is None:
        aligned = to_input_frame(points, config.input_frame)
    elif aligned.shape != np.shape(points):
        raise SegmentError(f"aligned points must have the shape {np.shape(points)} of the cloud, got {aligned.shape}")
    coordinates = _normalise(aligned, config.input_frame)
    if config.point_features == "xyz":
        return coordinates
    column = column_features(aligned)
    extra = np.stack([column[:, 0] / COLUMN_SCALE, np.log1p(column[:, 1]) / COLUMN_COUNT_SCALE], axis=1)
    return np.ascontiguousarray(np.concatenate([coordinates, extra.astype(np.float32)], axis=1))


def _check_clouds(clouds: Sequence[tuple[NDArray[np.floating[Any]], NDArray[np.integer[Any]]]]) -> None:
    if len(clouds) < 2:
        raise SegmentError(f"training needs at least 2 clouds (one for validation), got {len(clouds)}")
    for i, (points, labels) in enumerate(clouds):
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise SegmentError(f"training cloud {i}: points must be a non-empty (N, 3) array, got {points.shape}")
        if labels.shape != (points.shape[0],):
            raise SegmentError(f"training cloud {i}: labels must be ({points.shape[0]},), got {labels.shape}")
        if not np.isfinite(points).all():
            raise SegmentError(f"training cloud {i}: points must be finite")


def _sample(
    clouds: Sequence[tuple[NDArray[np.floating[Any]], NDArray[np.integer[Any]]]],
    indices: Sequence[int],
    n_points: int,
    rng: np.random.Generator,
) -> tuple[Tensor, Tensor]:
    channels = clouds[indices[0]][0].shape[1]
    batch_points = np.empty((len(indices), channels, n_points), dtype=np.float32)
    batch_labels = np.empty((len(indices), n_points), dtype=np.int64)
    for row, index in enumerate(indices):
        points, labels = clouds[index]
        count = points.shape[0]
        chosen = rng.choice(count, size=n_points, replace=count < n_points)
        batch_points[row] = points[chosen].T
        batch_labels[row] = labels[chosen]
    return torch.from_numpy(batch_points), torch.from_numpy(batch_labels)


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def train_pointnet(
    clouds: Sequence[tuple[ArrayLike, ArrayLike]],
    *,
    config: PointNetConfig | None = None,
    settings: TrainSettings | None = None,
    resume: dict[str, Any] | None = None,
    on_epoch: Callable[[EpochRecord, dict[str, Any]], None] | None = None,
    on_step: Callable[[int, int], None] | None = None,
    kinds: Sequence[str] | None = None,
) -> TrainResult:
    """Train a PointNet segmentation network on labelled clouds.

    Args:
        clouds: ``(points, labels)`` pairs: ``(N, 3)`` sensor-frame points (FRD, metres) and ``(N,)`` labels
            (1 block, 0 anything else).
        kinds: the input kind of each cloud (``raw``, ``sor``, ``fls``, ...; one per cloud), or ``None``. With
            kinds, :attr:`TrainResult.thresholds` holds a decision threshold per kind chosen on the validation
            split. The kinds change nothing in the training itself (the split, the loss, the weights).
        config: the architecture (default :class:`PointNetConfig`: the light variant).
        settings: the training settings.
        resume: a ``state`` from an earlier run with the same clouds, config and settings (after loading with
            :func:`from_bytes`); training continues after its last finished epoch.
        on_epoch: called after every epoch with its record and the resumable state (to save a checkpoint).
        on_step: called after every Adam step with ``(steps done, total steps)`` of the whole run.

    Returns:
        The best model, the history and the final state.
    """
    config = config or PointNetConfig()
    settings = settings or TrainSettings()
    data = [
        (np.asarray(points, dtype=np.float32), np.asarray(labels).astype(np.int64, copy=False))
        for points, labels in clouds
    ]
    _check_clouds(data)
    if kinds is not None and len(kinds) != len(data):
        raise SegmentError(f"kinds must give one input kind per cloud: {len(kinds)} kinds for {len(data)} clouds")
    # Each whole cloud becomes network inputs once, before any sampling, as predict does.
    data = [(network_input(points, config), labels) for points, labels in data]
    if any(((labels < 0) | (labels >= config.n_classes)).any() for _, labels in data):
        raise SegmentError(f"training labels must lie in 0..{config.n_classes - 1}")
    configure_determinism(settings.threads)
    torch.manual_seed(settings.seed)
    model = PointNetSeg(config)
    optimiser = torch.optim.Adam(model.parameters(), lr=settings.learning_rate)

    order = _rng(settings.seed, 0).permutation(len(data))
    n_val = max(1, round(settings.val_fraction * len(data)))
    val_idx, train_idx = order[:n_val].tolist(), order[n_val:].tolist()
    if not train_idx:
        raise SegmentError(f"no training cloud left after holding out {n_val} for validation")
    counts = np.bincount(np.concatenate([data[i][1] for i in train_idx]), minlength=config.n_classes)
    weights = counts.sum() / (config.n_classes * np.maximum(counts, 1))
    criterion = nn.CrossEntropyLoss(weight=torch.tensor(weights, dtype=torch.float32))
    val_points, val_labels = _sample(data, val_idx, settings.n_points, _rng(settings.seed, 1))

    history: list[EpochRecord] = []
    best_loss, best_epoch, bad_epochs, start = math.inf, 0, 0, 0
    best_model = {key: value.clone() for key, value in model.state_dict().items()}
    if resume is not None:
        try:
            model.load_state_dict(resume["model"])
            optimiser.load_state_dict(resume["optimizer"])
            best_model = resume["best_model"]
            best_loss, best_epoch = float(resume["best_loss"]), int(resume["best_epoch"])
            bad_epochs, start = int(resume["bad_epochs"]), int(resume["epoch"])
            history = [EpochRecord(**record) for record in resume["history"]]
        except (KeyError, TypeError, RuntimeError, ValueError) as error:
            raise SegmentError(f"the checkpoint does not match this model or run: {error}") from error

    steps_per_epoch = math.ceil(len(train_idx) / settings.batch_size)
    total_steps = steps_per_epoch * settings.epochs
    stopped_early = bad_epochs >= settings.patience
    for epoch in range(start, settings.epochs):
        if stopped_early:
            break
        # Step size decays per epoch, a function of the epoch alone, so a resumed run needs no scheduler state.
        for group in optimiser.param_groups:
            group["lr"] = settings.learning_rate * settings.lr_decay**epoch
        rng = _rng(settings.seed, 2, epoch)
        shuffled = rng.permutation(train_idx).tolist()
        model.train()
        losses = []
        for step in range(steps_per_epoch):
            batch = shuffled[step * settings.batch_size : (step + 1) * settings.batch_size]
            if len(batch) < 2:  # BatchNorm needs two clouds; fold a lone last cloud into the previous step
                continue
            points, labels = _sample(data, batch, settings.n_points, rng)
            logits, transform = model(points)
            loss = criterion(logits, labels)
            if transform is not None:
                loss = loss + settings.orthogonality_weight * orthogonality_loss(transform)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
            if on_step is not None:
                on_step(epoch * steps_per_epoch + step + 1, total_steps)
        model.eval()
        with torch.inference_mode():
            logits, _ = model(val_points)
            val_loss = float(criterion(logits, val_labels))
            predicted = logits.argmax(dim=1).numpy()
        scores = binary_scores(predicted.ravel(), val_labels.numpy().ravel())
        record = EpochRecord(
            epoch=epoch + 1,
            train_loss=float(np.mean(losses)) if losses else math.nan,
            val_loss=val_loss,
            val_dice=scores.dice,
            val_iou=scores.iou,
        )
        history.append(record)
        if val_loss < best_loss:
            best_loss, best_epoch, bad_epochs = val_loss, epoch + 1, 0
            best_model = {key: value.clone() for key, value in model.state_dict().items()}
        else:
            bad_epochs += 1
        stopped_early = bad_epochs >= settings.patience
        state = {
            "model": model.state_dict(),
            "optimizer": optimiser.state_dict(),
            "best_model": best_model,
            "best_loss": best_loss,
            "best_epoch": best_epoch,
            "bad_epochs": bad_epochs,
            "epoch": epoch + 1,
            "history": [r.to_dict() for r in history],
        }
        if on_epoch is not None:
            on_epoch(record, state)
    final = PointNetSeg(config)
    final.load_state_dict(best_model)
    final.eval()
    with torch.inference_mode():
        logits, _ = final(val_points)
        probability = torch.softmax(logits, dim=1)[:, 1, :].numpy().ravel()
    threshold = best_threshold(probability, val_labels.numpy().ravel())
    thresholds: dict[str, float] = {}
    if kinds is not None:
        val_kinds = [kinds[i] for i in val_idx]
        per_cloud = probability.reshape(len(val_idx), -1)
        thresholds = best_thresholds(per_cloud, val_labels.numpy(), val_kinds)
    state = {
        "model": model.state_dict(),
        "optimizer": optimiser.state_dict(),
        "best_model": best_model,
        "best_loss": best_loss,
        "best_epoch": best_epoch,
        "bad_epochs": bad_epochs,
        "epoch": history[-1].epoch if history else start,
        "history": [r.to_dict() for r in history],
    }
    return TrainResult(
        model=final,
        history=history,
        best_epoch=best_epoch,
        stopped_early=stopped_early,
        state=state,
        threshold=threshold,
        thresholds=thresholds,
    )


def best_thresholds(
    probability: NDArray[np.floating[Any]], labels: NDArray[np.integer[Any]], kinds: Sequence[str]
) -> dict[str, float]:
    """One :func:`best_threshold` per input kind: ``probability`` and ``labels`` are ``(C, n)`` (C clouds of
    ``n`` points each, or any ``(C, ...)`` shape), ``kinds`` the kind of each cloud; each kind's threshold is
    chosen on the pooled points of that kind's clouds alone. Returns ``{kind: threshold}``, kinds sorted."""
    values = np.asarray(probability)
    truth = np.asarray(labels)
    if values.shape != truth.shape or values.ndim < 1 or values.shape[0] != len(kinds):
        raise SegmentError(
            f"best_thresholds needs probability and labels of one shape (C, ...) and C kinds; got "
            f"{values.shape}, {truth.shape} and {len(kinds)} kinds"
        )
    names = np.asarray(list(kinds), dtype=object)
    return {
        str(kind): best_threshold(values[names == kind].ravel(), truth[names == kind].ravel())
        for kind in sorted(set(kinds))
    }


def best_threshold(probability: NDArray[np.floating[Any]], labels: NDArray[np.integer[Any]]) -> float:
    """The threshold in 0.05..0.95 (steps of 0.05) whose labels ``probability >= t`` give the highest pooled
    Dice of class 1 against ``labels`` (``(N,)`` each); 0.5 when ``labels`` holds no positive."""
    truth = np.asarray(labels).ravel() != 0
    if not truth.any():
        return 0.5
    values = np.asarray(probability, dtype=np.float64).ravel()
    candidates = np.round(np.arange(0.05, 0.951, 0.05), 2)
    dice = [binary_scores((values >= t).astype(np.uint8), truth.astype(np.uint8)).dice for t in candidates]
    return float(candidates[int(np.nanargmax(dice))])


def predict(
    model: PointNetSeg,
    points: ArrayLike,
    *,
    n_points: int = 1024,
    seed: int = 0,
    threshold: float = 0.5,
    aligned: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Segment one cloud.

    Args:
        model: a trained network.
        points: ``(N, 3)`` sensor-frame points (FRD, metres); may be empty.
        n_points: chunk size (the training ``n_points``): the cloud is split into ``ceil(N / n_points)`` random
            chunks of nearly equal size, each padded by repeating its own points (which leaves the max-pool
            unchanged) and segmented on its own.
        seed: seeds the split into chunks.
        threshold: a point is labelled block when its block probability is at least this
            (:attr:`TrainResult.threshold`).
        aligned: the cloud already in the model's input frame (:func:`network_input`), or ``None``.

    Returns:
        ``(N,)`` uint8 predicted labels (1 block) and ``(N,)`` float32 block probabilities, in input order.
    """
    array = as_points(points, np.float32)
    count = array.shape[0]
    if count == 0:
        return np.zeros(0, dtype=np.uint8), np.zeros(0, dtype=np.float32)
    # Floor and columns from the whole cloud, before it is split.
    features = network_input(array, model.config, aligned=aligned)
    n_chunks = math.ceil(count / n_points)
    order = _rng(seed, 3).permutation(count)
    chunks = np.array_split(order, n_chunks)
    size = max(len(chunk) for chunk in chunks)
    padded = np.stack([np.resize(chunk, size) for chunk in chunks])
    batch = torch.from_numpy(np.ascontiguousarray(features[padded].transpose(0, 2, 1)))
    model.eval()
    with torch.inference_mode():
        logits, _ = model(batch)
        probability = torch.softmax(logits, dim=1)[:, 1, :].numpy()
    block = np.zeros(count, dtype=np.float32)
    for row, chunk in enumerate(chunks):
        block[chunk] = probability[row, : len(chunk)]
    return (block >= threshold).astype(np.uint8), block


def to_bytes(state: dict[str, Any]) -> bytes:
    """A state dict (tensors, numbers, lists, dicts) as ``torch.save`` bytes."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def from_bytes(data: bytes, *, source: str = "model file") -> dict[str, Any]:
    """Inverse of :func:`to_bytes`, with ``weights_only=True``: a file holding code is refused, never run."""
    try:
        state = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as error:
        raise SegmentError(f"{source}: not a torch state dict fls3d can load safely ({error})") from error
    if not isinstance(state, dict):
        raise SegmentError(f"{source}: expected a state dict, got {type(state).__name__}")
    return state


def model_from_state(config: PointNetConfig, weights: dict[str, Any], *, source: str = "model file") -> PointNetSeg:
    """A network of ``config`` holding ``weights`` (a state dict from :func:`from_bytes`), in eval mode."""
    model = PointNetSeg(config)
    try:
        model.load_state_dict(weights)
    except (RuntimeError, TypeError, KeyError) as error:
        raise SegmentError(f"{source}: the weights do not fit the architecture in model.json ({error})") from error
    model.eval()
    return model
