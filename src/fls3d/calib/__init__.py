"""fls3d.calib."""
