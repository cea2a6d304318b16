"""The losses keyed by name: adding a loss is one module in :mod:`fls3d.calib.terms` and one line here.

The order of :data:`LOSSES` is the order of every loss vector (:func:`fls3d.calib.losses.evaluate`), of the
weight tables and of the reports; weights, scales and fixed weights are keyed by these names
(:class:`~fls3d.calib.weights.LossWeights`), so a new loss needs no other edit. Losses registered at run time
(``LOSSES[spec.name] = spec``) are seen by every later evaluation in this process; worker processes of a
parallel run import this module afresh, so a loss meant for them belongs in the table below.
"""

from __future__ import annotations

from collections.abc import Mapping

from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossSpec
from fls3d.calib.terms import chamfer, coverage, iou, leading_edge, mi, mi_psf

__all__ = ["LOSSES", "PAPER_LOSSES", "check_loss_weights", "loss_names", "loss_spec"]

LOSSES: dict[str, LossSpec] = {
    spec.name: spec
    for spec in (
        chamfer.SPEC,
        mi.SPEC,
        iou.SPEC,
        coverage.SPEC,
        leading_edge.SPEC,
        mi_psf.SPEC,
    )
}
"""Every loss, by name, in vector order."""

PAPER_LOSSES = ("chamfer", "mi", "iou", "coverage")
"""The paper's four losses (III.C), the order of the legacy ``--weights a,b,c,d`` form."""


def loss_names() -> tuple[str, ...]:
    """The registered losses' names, in vector order."""
    return tuple(LOSSES)


def loss_spec(name: str) -> LossSpec:
    """The registered loss ``name``, or :class:`CalibrationError` naming the known ones."""
    try:
        return LOSSES[name]
    except KeyError as error:
        raise CalibrationError(f"unknown loss {name!r}; known: {', '.join(LOSSES)}") from error


def check_loss_weights(weights: Mapping[str, float], *, what: str = "loss weights") -> dict[str, float]:
    """``weights`` as a plain ``{name: float}`` of registered losses, non-negative and not all zero."""
    plain: dict[str, float] = {}
    for name, value in weights.items():
        loss_spec(str(name))
        if isinstance(value, bool) or not isinstance(value, int | float) or not (value >= 0 and value < float("inf")):
            raise CalibrationError(f"{what}: the weight of {name!r} must be a finite number >= 0, got {value!r}")
        plain[str(name)] = float(value)
    if sum(plain.values()) <= 0:
        raise CalibrationError(f"{what}: the weights must be not all 0, got {dict(weights)}")
    return plain
