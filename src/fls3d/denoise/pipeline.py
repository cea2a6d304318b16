"""The denoising step as a whole: which filter, with which mask and settings, on one (FLS image, cloud) frame.

Methods (:attr:`DenoiseSettings.method`):

* ``"fls"``: the paper's filter (III.E): keep the points whose calibrated projection falls on the FLS bright
  mask (dilated by ``margin_px``), :func:`~fls3d.denoise.fls_mask_keep`;
* ``"sor"``: statistical outlier removal only (:func:`~fls3d.denoise.sor_keep`), the geometric baseline;
* ``"fls+sor"``: the FLS filter, then SOR over the points it kept (removes what is isolated inside the mask's
  footprint, e.g. water-column returns that project onto a target).

Every method first applies the optional working-range crop (displayed range under the calibration, metres),
so ``sor`` with a crop is the paper's "raw cloud cropped to the FLS working range, then SOR".

The mask is :func:`fls3d.features.bright_mask` with :attr:`DenoiseSettings.mask`. Its default here is the
98.5th percentile with a 2 px margin, not the features default of 99.5 without margin: four blocks cover about
1.5 % of a 6 m fan, and the 99.5 mask holds only their saturated front faces (it keeps 65 % of the object
points; 98.5 + 2 px keeps 98 % and still removes 92 % of the clutter; ``benchmarks/bench_denoise.py``,
``docs/design/evaluate.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.denoise.errors import DenoiseError
from fls3d.denoise.fls_mask import fls_mask_keep
from fls3d.denoise.sor import SOR_SCALES, SorScale, sor_keep
from fls3d.features import WHOLE_TARGET_PERCENTILE, MaskSettings, bright_mask
from fls3d.features.errors import FeatureError
from fls3d.geometry import Calibration, FanGeometry, project_xy

__all__ = [
    "DEFAULT_PERCENTILE",
    "DENOISE_METHODS",
    "DenoiseMethod",
    "DenoiseResult",
    "DenoiseSettings",
    "denoise_frame",
]

DEFAULT_PERCENTILE = WHOLE_TARGET_PERCENTILE
"""Default bright-mask percentile of the denoising filter (measured on the simulator; module docstring)."""

DenoiseMethod = Literal["fls", "sor", "fls+sor"]
DENOISE_METHODS: tuple[DenoiseMethod, ...] = ("fls", "sor", "fls+sor")
"""The filters :func:`denoise_frame` offers."""


@dataclass(frozen=True)
class DenoiseSettings:
    """How a cloud is denoised.

    Attributes:
        method: ``"fls"``, ``"sor"`` or ``"fls+sor"`` (module docstring).
        mask: bright-mask settings of the FLS image (default: 98.5th percentile, blobs >= 0.01 m^2).
        margin_px: the FLS mask is dilated by this many pixels (a disc) before the lookup; absorbs the
            calibration's residual error and the blocks' edges that the threshold cuts off.
        working_range: optional ``(min, max)`` displayed range in metres (under the calibration) outside which
            every point is removed.
        sor_k: neighbours per point of SOR (PCL ``setMeanK``).
        sor_std_ratio: SOR threshold in standard deviations (PCL ``setStddevMulThresh``).
        sor_scale: ``"metric"`` (PCL / Open3D, the default) or ``"range"`` (neighbour distances divided by the
            spacing the 3D sonar's angular grid gives at each point's range: :func:`~fls3d.denoise.sor_keep`).
    """

    method: DenoiseMethod = "fls"
    mask: MaskSettings = field(default_factory=lambda: MaskSettings(percentile=DEFAULT_PERCENTILE))
    margin_px: float = 2.0
    working_range: tuple[float, float] | None = None
    sor_k: int = 20
    sor_std_ratio: float = 2.0
    sor_scale: SorScale = "metric"

    def __post_init__(self) -> None:
        if self.method not in DENOISE_METHODS:
            raise DenoiseError(f"denoise method must be one of {', '.join(DENOISE_METHODS)}, got {self.method!r}")
        if not isinstance(self.mask, MaskSettings):
            raise DenoiseError(f"mask must be MaskSettings, got {type(self.mask).__name__}")
        if not (isinstance(self.margin_px, int | float) and math.isfinite(self.margin_px) and self.margin_px >= 0):
            raise DenoiseError(f"margin_px must be a non-negative number of pixels, got {self.margin_px!r}")
        if self.working_range is not None:
            low, high = self.working_range
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high):
                raise DenoiseError(
                    f"working_range must be (min, max) metres with 0 <= min < max, got {self.working_range}"
                )
        if not (isinstance(self.sor_k, int) and self.sor_k >= 1):
            raise DenoiseError(f"sor_k must be an integer >= 1, got {self.sor_k!r}")
        if not (math.isfinite(self.sor_std_ratio)):
            raise DenoiseError(f"sor_std_ratio must be finite, got {self.sor_std_ratio}")
        if self.sor_scale not in SOR_SCALES:
            raise DenoiseError(f"sor_scale must be one of {', '.join(SOR_SCALES)}, got {self.sor_scale!r}")

    @property
    def uses_fls(self) -> bool:
        """True when the method needs the FLS image."""
        return self.method in ("fls", "fls+sor")

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible settings (lists for tuples; ``sor_scale`` only when not the default, so the run keys
        of earlier runs stay the same)."""
        plain = dataclasses.asdict(self)
        if self.sor_scale == "metric":
            del plain["sor_scale"]
        if self.working_range is not None:
            plain["working_range"] = list(self.working_range)
        if self.mask.range_crop is not None:
            plain["mask"]["range_crop"] = list(self.mask.range_crop)
        return plain


@dataclass(frozen=True)
class DenoiseResult:
    """What a filter kept, and why.

    Attributes:
        keep: ``(N,)`` bool, True for the points kept, in input order.
        in_range: ``(N,)`` bool, True for the points inside the working range (all True without one).
        fls_keep: ``(N,)`` bool, the FLS-mask decision alone (``None`` for ``"sor"``).
        sor_keep: ``(N,)`` bool, the SOR decision over the points it was run on (``None`` for ``"fls"``);
            False for points it never saw.
        mask: the FLS bright mask used (``None`` for ``"sor"``).
    """

    keep: NDArray[np.bool_]
    in_range: NDArray[np.bool_]
    fls_keep: NDArray[np.bool_] | None
    sor_keep: NDArray[np.bool_] | None
    mask: NDArray[np.bool_] | None


def _working_range(
    points: NDArray[np.floating[Any]], fan: FanGeometry, calibration: Calibration, limits: tuple[float, float] | None
) -> NDArray[np.bool_]:
    if limits is None:
        return np.ones(points.shape[0], dtype=bool)
    x = np.ascontiguousarray(points[:, 0], dtype=np.float32)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float32)
    _, _, display_range, _ = project_xy(x, y, calibration.as_array(), fan)
    inside: NDArray[np.bool_] = (display_range >= limits[0]) & (display_range <= limits[1])
    return inside


def denoise_frame(
    points: ArrayLike,
    *,
    image: NDArray[np.generic] | None,
    fan: FanGeometry,
    calibration: Calibration,
    settings: DenoiseSettings | None = None,
    sor_workers: int = -1,
) -> DenoiseResult:
    """Denoise one cloud with its paired FLS image.

    Args:
        points: ``(N, 3)`` finite 3D-sonar points (FRD, metres), float32 or float64.
        image: ``(H, W)`` uint8 (or BGR) fan image of shape ``fan.shape``; may be ``None`` for ``"sor"``.
        fan: the FLS fan geometry.
        calibration: theta, mapping the 3D sonar into the fan.
        settings: the method and its settings (default :class:`DenoiseSettings`).
        sor_workers: threads of SOR's KD-tree query.

    Returns:
        The keep mask and the decisions behind it.
    """
    settings = settings or DenoiseSettings()
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] != 3 or not np.issubdtype(array.dtype, np.floating):
        raise DenoiseError(f"points must be an (N, 3) float array in metres, got {array.dtype} {array.shape}")
    if not np.isfinite(array).all():
        raise DenoiseError("points must be finite (drop NaN and infinite points first)")
    in_range = _working_range(array, fan, calibration, settings.working_range)
    keep = in_range.copy()
    fls = None
    mask = None
    if settings.uses_fls:
        if image is None:
            raise DenoiseError(f"method {settings.method!r} needs the paired FLS image")
        try:
            mask = bright_mask(image, fan, settings.mask)
        except FeatureError as error:
            raise DenoiseError(str(error)) from error
        fls = fls_mask_keep(array, mask, fan, calibration, margin_px=settings.margin_px)
        keep &= fls
    sor = None
    if settings.method in ("sor", "fls+sor"):
        sor = np.zeros(array.shape[0], dtype=bool)
        candidates = np.flatnonzero(keep)
        if candidates.size:
            sor[candidates] = sor_keep(
                array[candidates],
                k=settings.sor_k,
                std_ratio=settings.sor_std_ratio,
                scale=settings.sor_scale,
                workers=sor_workers,
            )
        keep &= sor
    return DenoiseResult(keep=keep, in_range=in_range, fls_keep=fls, sor_keep=sor, mask=mask)
