"""PointNet part segmentation (Qi et al. 2017) in plain PyTorch, with a width multiplier.

Per point: an optional input T-Net (3 x 3) aligns the cloud; a shared MLP lifts each point to local features; an
optional feature T-Net (C x C) aligns those; a second shared MLP lifts them to the global width and a max-pool
over the points gives the global feature; the global feature is concatenated to every point's local feature and
a per-point MLP scores the two classes (0 background, 1 block).

Layout: ``(B, C, N)`` in (``C`` = :attr:`PointNetConfig.in_channels`: the three coordinates, then any per-point
features), ``(B, 2, N)`` logits out (``Conv1d`` with kernel 1 is the shared MLP). A cloud of any
size can be fed; the network never mixes points but through the max-pool.

:func:`orthogonality_loss` is the paper's regulariser ``|| I - A A^T ||_F^2`` on the feature transform.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor, nn

from fls3d.segment.errors import SegmentError

__all__ = ["PointNetConfig", "PointNetSeg", "orthogonality_loss"]


@dataclass(frozen=True)
class PointNetConfig:
    """Architecture of :class:`PointNetSeg`.

    Attributes:
        width: multiplier of every hidden width (1.0 = the paper's 64-128-1024 network with ``global_features``
            1024); tests use 0.125.
        global_features: width of the max-pooled global feature at ``width`` 1 (1024 in the paper).
        input_transform: use the 3 x 3 input T-Net.
        feature_transform: use the feature T-Net (and its orthogonality regulariser).
        n_classes: output classes (2: background, block).
        input_frame: the frame the points are given to the network in (:mod:`fls3d.segment.inputs`): ``floor``
            (default: the cloud's own RANSAC floor) or ``sensor`` (the 3D sonar's frame, the models saved before
            the floor frame existed).
        point_features: what each point carries besides its coordinates (:data:`fls3d.segment.inputs.POINT_FEATURES`):
            ``column`` (default: the height of the column of points around it and their count) or ``xyz`` (the
            coordinates only: the models saved before session 5).
    """

    width: float = 1.0
    global_features: int = 256
    input_transform: bool = False
    feature_transform: bool = False
    n_classes: int = 2
    input_frame: str = "floor"
    point_features: str = "column"

    def __post_init__(self) -> None:
        if self.point_features not in ("xyz", "column"):
            raise SegmentError(f"point_features must be xyz or column, got {self.point_features!r}")
        if self.point_features == "column" and self.input_frame != "floor":
            raise SegmentError("point_features column needs input_frame floor (a column stands on the floor)")
        if self.input_frame not in ("sensor", "floor"):
            raise SegmentError(f"input_frame must be sensor or floor, got {self.input_frame!r}")
        if not (isinstance(self.width, int | float) and math.isfinite(self.width) and 0 < self.width <= 8):
            raise SegmentError(f"width must be a multiplier in (0, 8], got {self.width!r}")
        if not (isinstance(self.global_features, int) and self.global_features >= 8):
            raise SegmentError(f"global_features must be an integer >= 8, got {self.global_features!r}")
        if not (isinstance(self.n_classes, int) and self.n_classes >= 2):
            raise SegmentError(f"n_classes must be an integer >= 2, got {self.n_classes!r}")

    @property
    def in_channels(self) -> int:
        """Channels per input point: 3 coordinates, plus 2 column features with ``point_features`` ``column``."""
        return 5 if self.point_features == "column" else 3

    def channels(self, base: int) -> int:
        """``base`` scaled by the width multiplier (at least 4)."""
        return max(4, round(base * self.width))

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible architecture."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PointNetConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error. A description without ``input_frame`` is a
        model saved before the floor frame existed: it saw sensor-frame points; one without ``point_features`` saw
        coordinates only."""
        known = {"width", "global_features", "input_transform", "feature_transform", "n_classes", "input_frame"}
        known.add("point_features")
        unknown = set(data) - known
        if unknown:
            raise SegmentError(f"unknown PointNet settings {sorted(unknown)}")
        return cls(**{"input_frame": "sensor", "point_features": "xyz", **data})


def _shared_mlp(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for inputs, outputs in itertools.pairwise(widths):
        layers += [nn.Conv1d(inputs, outputs, 1), nn.BatchNorm1d(outputs), nn.ReLU()]
    return nn.Sequential(*layers)


class TNet(nn.Module):
    """Predicts a ``k x k`` transform of a ``(B, k, N)`` point set, initialised to the identity."""

    def __init__(self, k: int, config: PointNetConfig) -> None:
        super().__init__()
        self.k = k
        pooled = config.channels(config.global_features)
        self.features = _shared_mlp([k, config.channels(64), config.channels(128), pooled])
        hidden = config.channels(256)
        self.head = nn.Sequential(
            nn.Linear(pooled, config.channels(512)),
            nn.BatchNorm1d(config.channels(512)),
            nn.ReLU(),
            nn.Linear(config.channels(512), hidden),
            nn.BatchNorm1d(hidden),
            nn.ReLU(),
            nn.Linear(hidden, k * k),
        )
        last = self.head[-1]
        assert isinstance(last, nn.Linear)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)

    def forward(self, x: Tensor) -> Tensor:
        pooled = self.features(x).max(dim=2).values
        identity = torch.eye(self.k, dtype=x.dtype, device=x.device).flatten()
        transform: Tensor = (self.head(pooled) + identity).view(-1, self.k, self.k)
        return transform


class PointNetSeg(nn.Module):
    """PointNet per-point segmentation network (module docstring)."""

    def __init__(self, config: PointNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or PointNetConfig()
        c = self.config
        local = c.channels(64)
        global_width = c.channels(c.global_features)
        self.input_tnet = TNet(3, c) if c.input_transform else None
        self.local_mlp = _shared_mlp([c.in_channels, local, local])
        self.feature_tnet = TNet(local, c) if c.feature_transform else None
        self.global_mlp = _shared_mlp([local, c.channels(128), global_width])
        head_widths = [local + global_width, c.channels(256), c.channels(128)]
        self.head = nn.Sequential(_shared_mlp(head_widths), nn.Conv1d(head_widths[-1], c.n_classes, 1))

    def forward(self, points: Tensor) -> tuple[Tensor, Tensor | None]:
        """``(B, C, N)`` points -> ``(B, n_classes, N)`` logits and the feature transform (or ``None``)."""
        channels = self.config.in_channels
        if points.ndim != 3 or points.shape[1] != channels:
            raise SegmentError(f"PointNet takes (B, {channels}, N) points, got {tuple(points.shape)}")
        x = points
        if self.input_tnet is not None:  # the T-Net turns the coordinates; per-point features are not a direction
            xyz = x[:, :3, :]
            x = torch.cat([torch.bmm(self.input_tnet(xyz).transpose(1, 2), xyz), x[:, 3:, :]], dim=1)
        local = self.local_mlp(x)
        transform = None
        if self.feature_tnet is not None:
            transform = self.feature_tnet(local)
            local = torch.bmm(transform.transpose(1, 2), local)
        pooled = self.global_mlp(local).max(dim=2, keepdim=True).values
        features = torch.cat([local, pooled.expand(-1, -1, local.shape[2])], dim=1)
        logits: Tensor = self.head(features)
        return logits, transform


def orthogonality_loss(transform: Tensor) -> Tensor:
    """Mean over the batch of ``|| I - A A^T ||_F^2`` for ``(B, k, k)`` transforms ``A``."""
    k = transform.shape[1]
    identity = torch.eye(k, dtype=transform.dtype, device=transform.device)
    gram = torch.bmm(transform, transform.transpose(1, 2))
    return ((gram - identity) ** 2).sum(dim=(1, 2)).mean()
