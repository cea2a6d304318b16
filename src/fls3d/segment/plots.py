"""Pictures of the segmentation experiment as PNG bytes (paper Figs. 5 and 6, and the turbidity sweep).

matplotlib is imported inside the functions with the Agg backend (never a display); nothing here writes files.
The pictures live here rather than in :mod:`fls3d.report` because report and segment share a layer and may
not import each other.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fls3d.segment.metrics import BinaryScores

__all__ = ["confusion_png", "segmentation_png", "sweep_png"]

_TITLES = {
    "raw": "raw (cropped to 6 m)",
    "sor": "SOR-filtered",
    "sor_range": "range-normalised SOR",
    "fls": "FLS-filtered",
}


def _figure(width: float, height: float) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=110, layout="constrained")
    return figure, figure


def _png(figure: Any) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", bbox_inches="tight")
    return buffer.getvalue()


def confusion_png(scores: Mapping[str, BinaryScores], *, title: str = "") -> bytes:
    """One row-normalised confusion matrix per input (Fig. 5): rows truth, columns prediction, counts inside."""
    figure, _ = _figure(3.2 * len(scores), 3.2)
    axes = figure.subplots(1, len(scores), squeeze=False)[0]
    for ax, (name, score) in zip(axes, scores.items(), strict=True):
        matrix = score.matrix.astype(np.float64)
        rows = matrix.sum(axis=1, keepdims=True)
        normalised = np.divide(matrix, rows, out=np.zeros_like(matrix), where=rows > 0)
        ax.imshow(normalised, vmin=0.0, vmax=1.0, cmap="Blues")
        for r in range(2):
            for c in range(2):
                colour = "white" if normalised[r, c] > 0.6 else "black"
                ax.text(c, r, f"{normalised[r, c]:.2f}\n({int(matrix[r, c])})", ha="center", va="center", color=colour)
        ax.set_xticks([0, 1], ["other", "block"])
        ax.set_yticks([0, 1], ["other", "block"])
        ax.set_xlabel("predicted")
        ax.set_ylabel("truth")
        ax.set_title(f"{_TITLES.get(name, name)}\nDice {score.dice:.3f}, IoU {score.iou:.3f}", fontsize=9)
    if title:
        figure.suptitle(title)
    return _png(figure)


def segmentation_png(
    points: NDArray[np.float32],
    panels: Sequence[tuple[str, NDArray[np.bool_], NDArray[np.uint8]]],
) -> bytes:
    """Top views of one cloud (Fig. 6): one panel per ``(title, points shown, labels)``; blocks red, others grey.

    Axes: the 3D sonar's y (starboard, metres) to the right and x (forward, metres) up, as the FLS fan shows it.
    """
    figure, _ = _figure(3.6 * len(panels), 4.0)
    axes = figure.subplots(1, len(panels), squeeze=False, sharex=True, sharey=True)[0]
    for ax, (title, shown, labels) in zip(axes, panels, strict=True):
        selected = points[shown]
        block = labels[shown] != 0
        ax.scatter(selected[~block, 1], selected[~block, 0], s=0.6, c="0.55", linewidths=0)
        ax.scatter(selected[block, 1], selected[block, 0], s=1.2, c="tab:red", linewidths=0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("y starboard (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("x forward (m)")
    return _png(figure)


def sweep_png(levels: Sequence[float], dice: Mapping[str, Mapping[str, Sequence[float]]]) -> bytes:
    """Dice against turbidity: ``dice[segmenter][input]`` holds one value per level; one panel per segmenter."""
    figure, _ = _figure(4.2 * len(dice), 3.4)
    axes = figure.subplots(1, len(dice), squeeze=False, sharey=True)[0]
    for ax, (segmenter, rows) in zip(axes, dice.items(), strict=True):
        for name, values in rows.items():
            ax.plot(levels, values, marker="o", label=_TITLES.get(name, name))
        ax.set_title(segmenter)
        ax.set_xlabel("turbidity (simulator scale: 0 clear, 1 default)")
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("Dice of the object class")
    axes[0].legend(fontsize=8)
    return _png(figure)
