"""Evaluation of a calibration (the paper's Tables I and II) and of a denoising filter (point-level scores).

Pure: takes datasets, calibrations and arrays, returns dataclasses; the CLI and the report read and write.
See ``docs/design/evaluate.md``.
"""

from fls3d.evaluate.basin import Basin, basin_extent
from fls3d.evaluate.compare import CalibrationScores, Comparison, compare_calibrations, parameter_errors
from fls3d.evaluate.contours import (
    CONTOUR_METRICS,
    EVALUATION_PERCENTILE,
    ContourFrame,
    ContourResult,
    FrameContexts,
    build_contexts,
    evaluate_contours,
    evaluation_settings,
    matched_hausdorff,
    score_context,
    stream_contours,
)
from fls3d.evaluate.errors import EvaluationError
from fls3d.evaluate.labelled import (
    LABELLED_METRICS,
    LabelledFrame,
    LabelledResult,
    SkippedLabel,
    check_labels,
    evaluate_labelled,
)
from fls3d.evaluate.metrics import (
    PolygonOverlap,
    boundary_chamfer,
    hausdorff_distance,
    polygon_overlap,
    reprojection_error,
    sample_boundary,
)
from fls3d.evaluate.points import NOISE_LABELS, LabelCounts, label_counts
from fls3d.evaluate.tables import Table, comparison_tables, comparison_to_dict, tables_markdown

__all__ = [
    "CONTOUR_METRICS",
    "EVALUATION_PERCENTILE",
    "LABELLED_METRICS",
    "NOISE_LABELS",
    "Basin",
    "CalibrationScores",
    "Comparison",
    "ContourFrame",
    "ContourResult",
    "EvaluationError",
    "FrameContexts",
    "LabelCounts",
    "LabelledFrame",
    "LabelledResult",
    "PolygonOverlap",
    "SkippedLabel",
    "Table",
    "basin_extent",
    "boundary_chamfer",
    "build_contexts",
    "check_labels",
    "compare_calibrations",
    "comparison_tables",
    "comparison_to_dict",
    "evaluate_contours",
    "evaluate_labelled",
    "evaluation_settings",
    "hausdorff_distance",
    "label_counts",
    "matched_hausdorff",
    "parameter_errors",
    "polygon_overlap",
    "reprojection_error",
    "sample_boundary",
    "score_context",
    "stream_contours",
    "tables_markdown",
]
