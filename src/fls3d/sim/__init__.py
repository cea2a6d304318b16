"""fls3d.sim."""
