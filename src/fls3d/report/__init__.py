"""fls3d.report."""
