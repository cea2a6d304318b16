"""Pictures and pages for people: the overlay renderer, plots and the HTML report (the only layer that draws).

:func:`build_report` builds the calibration report (page and pictures) from a dataset and a calibration; the CLI
writes it.
"""

from fls3d.report.build import Report, ReportOptions, RunRecord, build_report, summary_lines
from fls3d.report.errors import ReportError
from fls3d.report.overlay import (
    LABEL_COLOURS_BGR,
    OVERLAY_COLOURS_BGR,
    OVERLAY_NAMES,
    draw_contours,
    draw_overlay,
    draw_points,
    encode_png,
    fan_to_bgr,
    render_overlay,
)

__all__ = [
    "LABEL_COLOURS_BGR",
    "OVERLAY_COLOURS_BGR",
    "OVERLAY_NAMES",
    "Report",
    "ReportError",
    "ReportOptions",
    "RunRecord",
    "build_report",
    "draw_contours",
    "draw_overlay",
    "draw_points",
    "encode_png",
    "fan_to_bgr",
    "render_overlay",
    "summary_lines",
]
