"""fls3d.denoise."""
