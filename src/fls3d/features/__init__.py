"""Image features shared by calibration, denoising and evaluation: the FLS target detector, masks and contours."""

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
    fls_mask,
    odd_kernel_px,
    rasterize_points,
    splat_weighted,
)
from fls3d.features.errors import FeatureError
from fls3d.features.mask import WHOLE_TARGET_PERCENTILE, MaskSettings, as_grey, bright_mask, threshold_value
from fls3d.features.targets import (
    TargetBackground,
    TargetPatch,
    TargetReport,
    TargetSettings,
    detect_targets,
    ping_background,
    target_mask,
)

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
    "TargetBackground",
    "TargetPatch",
    "TargetReport",
    "TargetSettings",
    "as_grey",
    "bright_mask",
    "cloud_contours",
    "contours_of_mask",
    "detect_targets",
    "fls_contours",
    "fls_mask",
    "odd_kernel_px",
    "ping_background",
    "rasterize_points",
    "splat_weighted",
    "target_mask",
    "threshold_value",
]
