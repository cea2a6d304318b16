"""What users hand the target detector: other pixel types than uint8, and a black border inside the fan.

Two things real images do that the simulator's uint8 fans never did (issue 10, docs/design/detector.md,
"Real-like setups, session 11"):

* **Pixel type.** Readers of sonar recordings give float images in [0, 1] or raw uint16 intensities. The detector
  only compares each place with its surroundings (ratios), so any linear scale of the echo will do; such an image
  is converted to float32 grey levels scaled so that its in-fan maximum is 255 (no quantisation to 8 bits).
  Negative values (an image in dB) and non-finite values are refused with a message.
* **A black border.** Exported images often draw the fan with a black band a few pixels wide inside its edges
  (or a blanked far arc). A beam whose pixels are half zero has a median (its background) near zero, so its lit
  half stands thousands of times above it: on an ARIS-like fan with a 4 px border, 0.89 -> 0.62 of the mask on
  targets. :func:`blank_border` finds such zero areas (zero pixels in connected areas that touch the fan's edge,
  beyond the near field); the detector fills them in its polar grid with the mirror image of the echo beside
  them (keeping the speckle's statistics) and never marks them as targets. Scattered zero pixels (0.85 % of a real
  fan) and the simulator's zero apex are not a border, so a fan without one is processed exactly as before.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.features.errors import FeatureError
from fls3d.features.mask import as_grey
from fls3d.geometry import FanGeometry

__all__ = [
    "BLANK_MIN_AREA_PX",
    "BLANK_MIN_EDGE_SHARE",
    "BLANK_MIN_SHARE",
    "as_intensity",
    "blank_border",
    "mirror_fill",
]

BLANK_MIN_AREA_PX = 20
"""A zero area touching the fan's edge must hold this many pixels to be a border (dropouts are single pixels)."""

BLANK_MIN_EDGE_SHARE = 0.1
"""A border blanks at least this share of the fan's edge pixels beyond the near field (a 4 px border all of
them, a blanked far arc alone 20-50 %); below it the fan has no border and nothing else is tested."""

BLANK_MIN_SHARE = 0.002
"""The border areas beyond the near field must cover this share of the fan before they are filled; the
realistic world's default fans have at most 0.02 % (a dark patch at a fan edge), so their path is unchanged."""


def as_intensity(image: NDArray[np.generic], fan: FanGeometry) -> NDArray[np.uint8] | NDArray[np.float32]:
    """``(H, W)`` grey image of ``image`` for the detector: uint8 (and BGR uint8) as :func:`as_grey` gives it,
    uint16 or float scaled to float32 grey levels whose in-fan maximum is 255.

    Raises:
        FeatureError: another pixel type, NaN or infinite values, or negative values (an image in dB: convert it
            to linear intensity first).
    """
    array: NDArray[np.generic] = np.asarray(image)
    if array.dtype == np.uint8:
        return as_grey(array)
    if array.dtype != np.uint16 and not np.issubdtype(array.dtype, np.floating):
        raise FeatureError(f"FLS image must be uint8, uint16 or float, got {array.dtype}")
    if array.ndim != 2:
        raise FeatureError(f"a {array.dtype} FLS image must be (H, W) grey, got shape {array.shape}")
    # checked and scaled in float64: a float32 cast first would turn finite values above 3.4e38 into infinities
    # and a peak below ~1e-37 into an infinite scale
    values = array.astype(np.float64)
    if values.shape != fan.shape:
        raise FeatureError(f"FLS image has shape {values.shape}, but the fan geometry says {fan.shape}")
    inside = values[fan.fan_mask]
    if not np.isfinite(inside).all():
        raise FeatureError(f"FLS image holds {int(np.count_nonzero(~np.isfinite(inside)))} NaN or infinite pixels")
    if inside.size and float(inside.min()) < 0:
        raise FeatureError(
            f"FLS image holds negative values (down to {float(inside.min()):g}): a float image must be linear "
            "intensity (e.g. in [0, 1]), not dB"
        )
    peak = float(inside.max()) if inside.size else 0.0
    scaled = np.where(fan.fan_mask, values, 0.0)
    if peak > 0:
        scaled = scaled / peak * 255.0
    return scaled.astype(np.float32)


def blank_border(
    grey: NDArray[np.uint8] | NDArray[np.float32], fan: FanGeometry, *, near_field_fraction: float
) -> NDArray[np.bool_] | None:
    """``(H, W)`` True on the fan's blank border (see the module docstring), or ``None`` when it has none.

    Zero in-fan pixels in 8-connected areas of at least :data:`BLANK_MIN_AREA_PX` pixels that touch the fan's
    edge; ``None`` unless those beyond ``near_field_fraction`` of the range cover :data:`BLANK_MIN_SHARE` of the fan.
    """
    edge = _outer_edge(fan, near_field_fraction)
    # A cheap first test: a border blanks a good share of the fan's edge beyond the near field; scattered
    # dropouts and the simulator's dark apex blank almost none of it.
    if np.count_nonzero(np.take(grey.reshape(-1), edge) == 0) < BLANK_MIN_EDGE_SHARE * edge.size:
        return None
    inside = fan.fan_mask
    zero = ((grey == 0) & inside).view(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(zero, connectivity=8)
    touching = np.zeros(count, dtype=bool)
    touching[np.unique(np.take(labels.reshape(-1), edge))] = True
    touching &= stats[:, cv2.CC_STAT_AREA] >= BLANK_MIN_AREA_PX
    touching[0] = False
    if not touching.any():
        return None
    blank = touching[labels]
    beyond = _pixel_range(fan) > near_field_fraction * fan.range_max
    if np.count_nonzero(blank & beyond) < BLANK_MIN_SHARE * max(1, int(np.count_nonzero(inside))):
        return None
    return blank


@lru_cache(maxsize=16)
def _outer_edge(fan: FanGeometry, near_field_fraction: float) -> NDArray[np.intp]:
    """Flat indices of the fan's outermost in-fan pixels (8-connected to one outside it) beyond the near field."""
    inside = fan.fan_mask
    edge = inside & ~cv2.erode(inside.view(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    edge &= _pixel_range(fan) > near_field_fraction * fan.range_max
    return np.flatnonzero(edge)


@lru_cache(maxsize=8)
def _pixel_range(fan: FanGeometry) -> NDArray[np.float64]:
    """``(H, W)`` displayed range of every pixel's centre, metres."""
    rows, cols = np.mgrid[0 : fan.height, 0 : fan.w]
    distance, _ = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    return np.asarray(distance, dtype=np.float64)


def mirror_fill(polar: NDArray[np.float32], blank: NDArray[np.bool_]) -> NDArray[np.float32]:
    """``(bins, beams)`` polar image with its ``blank`` cells replaced by the mirror image of the echo beside them.

    Along each range bin, blank beams before the first (after the last) lit beam take the lit beams reflected
    about that edge; blank cells between lit ones take the bin's median lit value; bins with no lit beam take the
    nearest lit bins reflected in range. The speckle beside a border so continues into it, and the background and
    spread the detector measures over a ring are those of the lit part.
    """
    beams = polar.shape[1]
    lit = ~blank
    filled = polar.copy()
    rows_lit: NDArray[np.bool_] = np.asarray(lit.any(axis=1), dtype=bool)
    if not rows_lit.any():
        return filled
    beam = np.arange(beams)[None, :]
    first = np.argmax(lit, axis=1)[:, None]
    last = (beams - 1 - np.argmax(lit[:, ::-1], axis=1))[:, None]
    source = np.where(beam < first, 2 * first - 1 - beam, np.where(beam > last, 2 * last + 1 - beam, beam))
    source = np.clip(source, first, last)
    mirrored = np.take_along_axis(polar, source, axis=1)
    filled = np.where(blank & rows_lit[:, None], mirrored, filled)
    interior = blank & rows_lit[:, None] & (beam >= first) & (beam <= last)
    if interior.any():
        for row in np.flatnonzero(interior.any(axis=1)):
            filled[row, interior[row]] = np.median(polar[row, lit[row]])
    lit_rows = np.flatnonzero(rows_lit)
    dark_rows = np.flatnonzero(~rows_lit)
    if dark_rows.size:
        low, high = lit_rows[0], lit_rows[-1]
        source_rows = np.where(dark_rows < low, 2 * low - 1 - dark_rows, 2 * high + 1 - dark_rows)
        between = (dark_rows > low) & (dark_rows < high)
        nearest = lit_rows[np.clip(np.searchsorted(lit_rows, dark_rows), 0, lit_rows.size - 1)]
        source_rows = np.clip(np.where(between, nearest, source_rows), low, high)
        filled[dark_rows] = filled[source_rows]
    return np.asarray(filled, dtype=np.float32)
