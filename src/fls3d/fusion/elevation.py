"""FLS pixels given the elevation the FLS cannot measure, from the 3D-sonar points that project onto them.

Per ping: the cloud points the full model images (inside the vertical aperture) that land on the FLS targets
(the bright mask) carry their own elevation in the FLS frame. Every target pixel takes the weighted median of
the elevations of the points near it in the fan's polar coordinates: within ``radius_px`` in units where the arc
across the beams is scaled by ``sigma_px`` and the slant range by ``range_sigma_px`` (Gaussian weights of that
distance), so the map is interpolated across the beams over the whole target while each pixel takes only the
points at its own slant range. An FLS pixel's echo comes from every surface its arc meets at that slant range;
points a few range bins nearer or farther lie on the same face at another elevation (measured: a round 6 px
neighbourhood put the median error at 3.9 cm in the realistic world, the polar one at 2.3 cm). A weighted median,
not a mean: where a block face and the floor in front of it share a pixel the median follows the majority
surface instead of averaging two. The pixel, its range and that elevation give the 3D point
(:meth:`fls3d.geometry.Rigid6.unproject`) and so its height.

Confidence in ``[0, 1)`` is ``support x agreement``: ``support = 1 - exp(-W)`` with ``W`` the sum of the
weights (one point right on the pixel gives 0.63, none gives 0), ``agreement = exp(-(s / spread_scale)^2)`` with
``s`` the weighted spread (standard deviation) of the contributing elevations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from fls3d.features import WHOLE_TARGET_PERCENTILE, MaskSettings, as_grey, bright_mask
from fls3d.features.errors import FeatureError
from fls3d.fusion.colour import APERTURE_FACTOR
from fls3d.fusion.errors import FusionError
from fls3d.geometry import FanGeometry, Rigid6

__all__ = ["ElevationMap", "ElevationSettings", "elevation_map"]


@dataclass(frozen=True)
class ElevationSettings:
    """How the elevation map is interpolated.

    Attributes:
        radius_px: a pixel uses the points within this distance of its centre, pixels of the scaled polar
            coordinates (module docstring).
        sigma_px: Gaussian weight scale of the distance across the beams (arc), pixels.
        range_sigma_px: Gaussian weight scale of the slant-range distance, pixels; None: a round neighbourhood
            in image pixels (``sigma_px`` both ways, the first version).
        neighbours: at most this many nearest points per pixel.
        spread_scale: elevation spread (radians) at which the agreement factor of the confidence falls to 1/e.
        target_percentile: bright-mask percentile of the targets when none are given (whole blocks).
        aperture_factor: points within this multiple of the nominal half aperture ``vfov / 2`` count as imaged
            (:data:`fls3d.fusion.colour.APERTURE_FACTOR`).
    """

    radius_px: float = 4.0
    sigma_px: float = 1.5
    neighbours: int = 16
    spread_scale: float = math.radians(1.0)
    target_percentile: float = WHOLE_TARGET_PERCENTILE
    aperture_factor: float = APERTURE_FACTOR
    range_sigma_px: float | None = 0.5

    def __post_init__(self) -> None:
        if self.range_sigma_px is not None and not (math.isfinite(self.range_sigma_px) and self.range_sigma_px > 0):
            raise FusionError(f"elevation range_sigma_px must be positive or None, got {self.range_sigma_px!r}")
        for name in ("radius_px", "sigma_px", "spread_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise FusionError(f"elevation {name} must be a positive number, got {value!r}")
        if not (isinstance(self.neighbours, int) and self.neighbours >= 1):
            raise FusionError(f"elevation neighbours must be an int >= 1, got {self.neighbours!r}")
        if not (math.isfinite(self.aperture_factor) and self.aperture_factor > 0):
            raise FusionError(f"elevation aperture_factor must be positive, got {self.aperture_factor}")
        if not (0 < self.target_percentile < 100):
            raise FusionError(f"elevation target_percentile must lie in (0, 100), got {self.target_percentile}")


@dataclass(frozen=True)
class ElevationMap:
    """The elevation of FLS pixels, from the 3D sonar.

    Attributes:
        elevation: ``(H, W)`` float32 elevation in the FLS frame, radians (positive down); NaN where not estimated.
        points: ``(H, W, 3)`` float32 3D-sonar-frame point (FRD, metres) of each estimated pixel; NaN elsewhere.
        spread: ``(H, W)`` float32 weighted standard deviation of the contributing elevations, radians.
        confidence: ``(H, W)`` float32 in ``[0, 1)``; 0 where not estimated (module docstring).
        targets: ``(H, W)`` bool, the pixels an elevation was asked for.
        n_points: cloud points that contributed (imaged and on a target).
    """

    elevation: NDArray[np.float32]
    points: NDArray[np.float32]
    spread: NDArray[np.float32]
    confidence: NDArray[np.float32]
    targets: NDArray[np.bool_]
    n_points: int

    @property
    def height(self) -> NDArray[np.float32]:
        """``(H, W)`` z of each pixel's point in the 3D-sonar frame, metres (down positive); NaN elsewhere."""
        height: NDArray[np.float32] = self.points[..., 2]
        return height

    @property
    def estimated(self) -> NDArray[np.bool_]:
        """``(H, W)`` bool, True where the elevation is known."""
        known: NDArray[np.bool_] = np.isfinite(self.elevation)
        return known


def _weighted_median(values: NDArray[np.float64], weights: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row-wise weighted median of ``(P, k)`` values (weights 0 for missing entries; rows with weight > 0)."""
    order = np.argsort(values, axis=1)
    sorted_values = np.take_along_axis(values, order, axis=1)
    cumulative = np.cumsum(np.take_along_axis(weights, order, axis=1), axis=1)
    half = cumulative[:, -1:] / 2
    index = np.argmax(cumulative >= half, axis=1)
    median: NDArray[np.float64] = sorted_values[np.arange(values.shape[0]), index]
    return median


def elevation_map(
    image: NDArray[np.generic],
    points: ArrayLike,
    model: Rigid6,
    fan: FanGeometry,
    *,
    targets: NDArray[np.bool_] | None = None,
    settings: ElevationSettings | None = None,
) -> ElevationMap:
    """The elevation and height of the FLS target pixels of one ping (module docstring).

    Args:
        image: ``(H, W)`` uint8 fan image (or BGR) of shape ``fan.shape``.
        points: ``(N, 3)`` 3D-sonar points of the cloud paired with the ping (FRD, metres).
        model: the full FLS model.
        fan: the FLS fan geometry.
        targets: ``(H, W)`` bool pixels to estimate; default the bright mask at ``settings.target_percentile``.
        settings: interpolation settings.

    Raises:
        FusionError: an image or mask that does not match the fan, or malformed points.
    """
    settings = settings or ElevationSettings()
    try:
        grey = as_grey(image)
        if grey.shape != fan.shape:
            raise FusionError(f"FLS image has shape {grey.shape}, the fan says {fan.shape}")
        if targets is None:
            targets = bright_mask(grey, fan, MaskSettings(percentile=settings.target_percentile))
    except FeatureError as error:
        raise FusionError(str(error)) from error
    targets = np.asarray(targets, dtype=bool)
    if targets.shape != fan.shape:
        raise FusionError(f"target mask has shape {targets.shape}, the fan says {fan.shape}")
    xyz = np.asarray(points)
    if xyz.ndim != 2 or xyz.shape[1] < 3 or not np.issubdtype(xyz.dtype, np.number):
        raise FusionError(f"points must be a numeric (N, 3) array in metres, got shape {xyz.shape}")

    height, width = fan.shape
    elevation = np.full((height, width), np.nan, dtype=np.float32)
    spread = np.full((height, width), np.nan, dtype=np.float32)
    confidence = np.zeros((height, width), dtype=np.float32)
    out_points = np.full((height, width, 3), np.nan, dtype=np.float32)

    projection = model.project(
        xyz[:, :3].astype(np.float64, copy=False), fan, aperture=settings.aperture_factor * fan.vfov / 2
    )
    assert projection.elevation is not None
    # Points on a target (the mask grown by the interpolation radius, so the edge pixels find support too).
    grown = cv2.dilate(targets.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=1).astype(bool)
    use = projection.inside.copy()
    rows = np.floor(projection.v[use]).astype(np.intp)
    cols = np.floor(projection.u[use]).astype(np.intp)
    use[use] = grown[rows, cols]
    n_points = int(np.count_nonzero(use))
    target_rows, target_cols = np.nonzero(targets)
    if n_points == 0 or target_rows.size == 0:
        return ElevationMap(elevation, out_points, spread, confidence, targets, n_points)

    if settings.range_sigma_px is None:
        tree = cKDTree(np.column_stack([projection.u[use], projection.v[use]]))
        centres = np.column_stack([target_cols + 0.5, target_rows + 0.5])
    else:
        # Polar neighbourhood: the arc across the beams in units of sigma_px, the range in units of range_sigma_px
        # (scaled back to pixels of sigma_px), so a pixel takes the points at its own slant range.
        stretch = settings.sigma_px / settings.range_sigma_px
        ppm = fan.pixels_per_metre
        point_range, point_azimuth = fan.pixel_to_polar(projection.u[use], projection.v[use])
        pixel_range, pixel_azimuth = fan.pixel_to_polar(target_cols + 0.5, target_rows + 0.5)
        tree = cKDTree(np.column_stack([point_range * ppm * point_azimuth, stretch * point_range * ppm]))
        centres = np.column_stack([pixel_range * ppm * pixel_azimuth, stretch * pixel_range * ppm])
    k = min(settings.neighbours, n_points)
    distance, index = tree.query(centres, k=k, distance_upper_bound=settings.radius_px)
    distance = distance.reshape(centres.shape[0], k)
    index = index.reshape(centres.shape[0], k)
    found = np.isfinite(distance)
    weights = np.where(found, np.exp(-0.5 * (np.where(found, distance, 0.0) / settings.sigma_px) ** 2), 0.0)
    total = weights.sum(axis=1)
    has = total > 0
    point_elevation = projection.elevation[use]
    values = np.where(found, point_elevation[np.minimum(index, n_points - 1)], np.inf)
    values, weights, total = values[has], weights[has], total[has]
    median = _weighted_median(values, weights)
    finite_values = np.where(np.isfinite(values), values, 0.0)
    mean = (weights * finite_values).sum(axis=1) / total
    deviation = np.sqrt((weights * (finite_values - mean[:, None]) ** 2).sum(axis=1) / total)
    rr, cc = target_rows[has], target_cols[has]
    elevation[rr, cc] = median
    spread[rr, cc] = deviation
    confidence[rr, cc] = (1.0 - np.exp(-total)) * np.exp(-((deviation / settings.spread_scale) ** 2))
    out_points[rr, cc] = model.unproject(cc + 0.5, rr + 0.5, median, fan)
    return ElevationMap(elevation, out_points, spread, confidence, targets, n_points)
