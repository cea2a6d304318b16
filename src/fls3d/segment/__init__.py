"""PointNet segmentation of 3D-sonar clouds (paper section IV, Table III), and a training-free baseline beside it.

The modules that need torch (the ``segment`` extra) are imported on demand: :mod:`fls3d.segment.pointnet` (the
network), :mod:`fls3d.segment.train` (training, inference, state-dict bytes). What is exported here is numpy
only: synthetic training clouds, the baseline, labelCloud labels, metrics and the Table III protocol, so the
baseline runs without torch. :mod:`fls3d.segment.plots` draws the pictures (matplotlib, imported lazily).
"""

from fls3d.segment.baseline import BaselineSettings, FloorPlane, fit_floor, segment_baseline
from fls3d.segment.errors import SegmentError
from fls3d.segment.evaluate import (
    INPUTS,
    SOR_RANGE,
    FrameInputs,
    FrameSegmentation,
    PerInputSegmenter,
    SegmentationTable,
    Segmenter,
    evaluate_frames,
    frame_inputs,
)
from fls3d.segment.labelcloud import LabelBox, labels_from_boxes, parse_labelcloud
from fls3d.segment.metrics import BinaryScores, binary_scores
from fls3d.segment.synthetic import SyntheticCloud, SyntheticSettings, synthetic_cloud, synthetic_clouds

__all__ = [
    "INPUTS",
    "SOR_RANGE",
    "BaselineSettings",
    "BinaryScores",
    "FloorPlane",
    "FrameInputs",
    "FrameSegmentation",
    "LabelBox",
    "PerInputSegmenter",
    "SegmentError",
    "SegmentationTable",
    "Segmenter",
    "SyntheticCloud",
    "SyntheticSettings",
    "binary_scores",
    "evaluate_frames",
    "fit_floor",
    "frame_inputs",
    "labels_from_boxes",
    "parse_labelcloud",
    "segment_baseline",
    "synthetic_cloud",
    "synthetic_clouds",
]
