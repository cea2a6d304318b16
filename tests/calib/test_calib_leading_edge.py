"""The leading-edge loss (issue 10, item 4): its optimum stays at the true range under a pulse's ringing tail."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from fls3d.calib.registry import LOSSES
from fls3d.calib.terms import leading_edge
from fls3d.geometry import FanGeometry

_TARGETS = ((-20.0, -10.0, 2.0), (10.0, 25.0, 3.5))  # azimuth from, to (deg), true near range (m)
_LENGTH_M = 0.2


def _echo(distance: np.ndarray) -> np.ndarray:
    """Echo power of a 0.2 m deep target ``distance`` behind its near face: a 1 cm main lobe and a strong tail."""
    sigma, tail, decay = 0.01, 0.5, 0.15
    core = ndtr(distance / sigma) - ndtr((distance - _LENGTH_M) / sigma)
    inside = np.clip(distance, 0.0, _LENGTH_M)
    # the tail of every scatterer in [0, min(d, L)] behind the face, integrated
    ringing = tail * (np.exp(-(distance - inside) / decay) - np.exp(-np.maximum(distance, 0.0) / decay))
    return core + np.where(distance > 0, ringing, 0.0)


def _scene() -> tuple[FanGeometry, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    fan = FanGeometry()
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    range_m, azimuth = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    image = np.full(fan.shape, 30.0)
    point_r, point_a = [], []
    for start, stop, near in _TARGETS:
        sector = (azimuth >= math.radians(start)) & (azimuth <= math.radians(stop))
        image[sector] += 150.0 * _echo(range_m[sector] - near)
        grid_r, grid_a = np.meshgrid(
            np.arange(near, near + _LENGTH_M, 0.01), np.radians(np.arange(start, stop, 0.2)), indexing="ij"
        )
        point_r.append(grid_r.ravel())
        point_a.append(grid_a.ravel())
    image = np.clip(image, 0, 255).astype(np.uint8)
    mask = image > 30 + 0.1 * 150  # a detector's low, CFAR-like threshold
    return fan, image, mask, np.concatenate(point_r), np.concatenate(point_a)


def test_leading_edge_optimum_at_true_range_under_a_tail() -> None:
    fan, image, mask, point_r, point_a = _scene()
    beam = math.radians(leading_edge.BEAM_DEG)
    rows, cols = np.nonzero(mask)
    mask_r, mask_a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    mask_edges = leading_edge.leading_edges(mask_r, mask_a, beam=beam, gap_m=leading_edge.GAP_M)
    fls = leading_edge.rising_edges(image, (0, 0), fan, mask_edges, beam=beam)
    scales = 1.0 + 0.0025 * np.arange(-12, 13)
    losses = [
        leading_edge.leading_edge_loss(
            fls,
            leading_edge.leading_edges(point_r * s, point_a, beam=beam, gap_m=leading_edge.GAP_M),
            truncation_m=leading_edge.TRUNCATION_M,
        )
        for s in scales
    ]
    assert abs(scales[int(np.argmin(losses))] - 1.0) <= 0.0025
    # The tail is strong: the mask's mean range lies well behind the cloud's (a symmetric loss would be biased).
    for start, stop, near in _TARGETS:
        sector = (mask_a >= math.radians(start)) & (mask_a <= math.radians(stop))
        assert np.mean(mask_r[sector]) - (near + _LENGTH_M / 2) > 0.04
    # A cloud shifted outwards by 3 cm costs more than at the truth.
    assert losses[12] + 0.01 < min(losses[-1], losses[0])


def test_leading_edge_is_registered() -> None:
    assert LOSSES["leading_edge"] is leading_edge.SPEC
