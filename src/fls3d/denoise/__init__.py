"""Point-cloud denoising: the paper's FLS-mask filter and the statistical outlier removal baseline."""

from fls3d.denoise.errors import DenoiseError
from fls3d.denoise.fls_mask import dilate_mask, fls_mask_keep
from fls3d.denoise.pipeline import (
    DEFAULT_PERCENTILE,
    DENOISE_METHODS,
    DenoiseMethod,
    DenoiseResult,
    DenoiseSettings,
    denoise_frame,
)
from fls3d.denoise.sor import SOR_SCALES, SorScale, mean_neighbour_distances, sor_keep

__all__ = [
    "DEFAULT_PERCENTILE",
    "DENOISE_METHODS",
    "SOR_SCALES",
    "DenoiseError",
    "DenoiseMethod",
    "DenoiseResult",
    "DenoiseSettings",
    "SorScale",
    "denoise_frame",
    "dilate_mask",
    "fls_mask_keep",
    "mean_neighbour_distances",
    "sor_keep",
]
