"""Point-cloud denoising: the paper's FLS-mask filter and the statistical outlier removal baseline."""

from fls3d.denoise.errors import DenoiseError
from fls3d.denoise.fls_mask import dilate_mask, fls_mask_keep
from fls3d.denoise.sor import mean_neighbour_distances, sor_keep

__all__ = ["DenoiseError", "dilate_mask", "fls_mask_keep", "mean_neighbour_distances", "sor_keep"]
