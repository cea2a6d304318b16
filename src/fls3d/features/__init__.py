"""Image features shared by calibration, denoising and evaluation: the FLS bright mask and contours."""

from fls3d.features.errors import FeatureError
from fls3d.features.mask import MaskSettings, as_grey, bright_mask, threshold_value

__all__ = ["FeatureError", "MaskSettings", "as_grey", "bright_mask", "threshold_value"]
