"""fls3d.evaluate."""
