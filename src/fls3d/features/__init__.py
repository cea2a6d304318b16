"""Image features shared by calibration, denoising and evaluation: the FLS bright mask and contours."""

from fls3d.features.contours import (
    REFERENCE_PIXELS_PER_METRE,
    CloudContourExtractor,
    CloudContours,
    CloudContourSettings,
    ContourSet,
    Crop,
    FlsContourSettings,
    cloud_contours,
    contours_of_mask,
    fls_contours,
    odd_kernel_px,
    rasterize_points,
)
from fls3d.features.errors import FeatureError
from fls3d.features.mask import WHOLE_TARGET_PERCENTILE, MaskSettings, as_grey, bright_mask, threshold_value

__all__ = [
    "REFERENCE_PIXELS_PER_METRE",
    "WHOLE_TARGET_PERCENTILE",
    "CloudContourExtractor",
    "CloudContourSettings",
    "CloudContours",
    "ContourSet",
    "Crop",
    "FeatureError",
    "FlsContourSettings",
    "MaskSettings",
    "as_grey",
    "bright_mask",
    "cloud_contours",
    "contours_of_mask",
    "fls_contours",
    "odd_kernel_px",
    "rasterize_points",
    "threshold_value",
]
