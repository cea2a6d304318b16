"""Auto-calibration of the FLS against the 3D sonar (paper III.A-D): contours, losses, weights, Powell, medians.

Entry points: :func:`calibrate_dataset` for a whole recording; :func:`build_frame_context`, :func:`evaluate`,
:func:`optimize_frame` and :func:`loss_profile` for one frame. See ``docs/design/calib.md``.
"""

from fls3d.calib.coarse import CoarseResult, cheap_score, coarse_search, theta_bounds
from fls3d.calib.consolidate import Consolidated, consolidate
from fls3d.calib.context import FrameContext, FrameSkippedError, build_frame_context
from fls3d.calib.errors import CalibrationError
from fls3d.calib.lossbase import LossInputs, LossSpec
from fls3d.calib.losses import (
    Evaluation,
    chamfer_loss,
    combined_loss,
    coverage_loss,
    evaluate,
    iou_loss,
    loss_vector,
    mutual_information,
)
from fls3d.calib.optimize import FrameEstimate, JointEstimate, frame_objective, optimize_frame, refine_jointly
from fls3d.calib.parallel import (
    FrameJob,
    FrameResult,
    ScoreJob,
    ScoreResult,
    run_frame_job,
    run_parallel,
    score_frame_job,
)
from fls3d.calib.pipeline import CalibrationResult, FrameRecord, calibrate_dataset, contexts_units, run_key
from fls3d.calib.profile import LossProfile, loss_profile
from fls3d.calib.registry import LOSSES, PAPER_LOSSES, loss_names, loss_spec
from fls3d.calib.selection import SelectedCloud, fit_floor_plane, select_points
from fls3d.calib.settings import (
    LOSS_NAMES,
    PARAMETER_NAMES,
    CalibrationSettings,
    CloudSelectionSettings,
    CoarseSettings,
    ConsolidationSettings,
    LossSettings,
    OptimizerSettings,
    RefineSettings,
    TimeOffsetSettings,
    WeightSettings,
)
from fls3d.calib.timeoffset import TimeOffsetResult, estimate_time_offset
from fls3d.calib.weights import LossWeights, estimate_weights

__all__ = [
    "LOSSES",
    "LOSS_NAMES",
    "PAPER_LOSSES",
    "PARAMETER_NAMES",
    "CalibrationError",
    "CalibrationResult",
    "CalibrationSettings",
    "CloudSelectionSettings",
    "CoarseResult",
    "CoarseSettings",
    "Consolidated",
    "ConsolidationSettings",
    "Evaluation",
    "FrameContext",
    "FrameEstimate",
    "FrameJob",
    "FrameRecord",
    "FrameResult",
    "FrameSkippedError",
    "JointEstimate",
    "LossInputs",
    "LossProfile",
    "LossSettings",
    "LossSpec",
    "LossWeights",
    "OptimizerSettings",
    "RefineSettings",
    "ScoreJob",
    "ScoreResult",
    "SelectedCloud",
    "TimeOffsetResult",
    "TimeOffsetSettings",
    "WeightSettings",
    "build_frame_context",
    "calibrate_dataset",
    "chamfer_loss",
    "cheap_score",
    "coarse_search",
    "combined_loss",
    "consolidate",
    "contexts_units",
    "coverage_loss",
    "estimate_time_offset",
    "estimate_weights",
    "evaluate",
    "fit_floor_plane",
    "frame_objective",
    "iou_loss",
    "loss_names",
    "loss_profile",
    "loss_spec",
    "loss_vector",
    "mutual_information",
    "optimize_frame",
    "refine_jointly",
    "run_frame_job",
    "run_key",
    "run_parallel",
    "score_frame_job",
    "select_points",
    "theta_bounds",
]
