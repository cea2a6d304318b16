"""fls3d.cli."""
