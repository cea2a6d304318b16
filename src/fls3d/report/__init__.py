"""Pictures and pages for people: overlays, plots and the HTML report (the only layer that draws)."""

from fls3d.report.overlay import LABEL_COLOURS_BGR, draw_contours, draw_points, fan_to_bgr, render_overlay

__all__ = ["LABEL_COLOURS_BGR", "draw_contours", "draw_points", "fan_to_bgr", "render_overlay"]
