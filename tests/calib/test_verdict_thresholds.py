"""The verdict's coverage rule on the figures of measured runs (docs/design.md, "Issue 11 verdict, session 4"):
accurate realistic runs whose Table II mask holds floor texture pass; unrelated clouds fail on either form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.calib.checks import MirrorCheck, Overlap, SetupChecks
from fls3d.calib.verdict import judge

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])


def _status(
    coverage: float, target: float, *, frames_used: int = 18, frames_estimated: int = 20
) -> tuple[str, tuple[str, ...]]:
    verdict = judge(
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(coverage=coverage, iou=0.2, n_frames=8, target_coverage=target),
        frames_used=frames_used,
        frames_estimated=frames_estimated,
        loss_start=-5.0,
        loss_final=-9.0,
        start_is_identity=True,
        checks=None,
        range_max_m=6.0,
    )
    return verdict.status, verdict.reasons


@pytest.mark.parametrize(
    ("case", "coverage", "target"),
    [("seed 108", 0.233, 0.219), ("seed 109", 0.249, 0.242), ("seed 117", 0.432, 0.134), ("clean", 0.62, 0.52)],
)
def test_accurate_runs_with_a_poor_mask_pass(case: str, coverage: float, target: float) -> None:
    status, reasons = _status(coverage, target)
    assert status == "pass", (case, reasons)


@pytest.mark.parametrize(
    ("case", "coverage", "target"),
    [
        ("realistic unrelated 200", 0.133, 0.024),
        ("realistic unrelated 201", 0.138, 0.065),
        ("clean unrelated", 0.12, 0.3),
    ],
)
def test_unrelated_clouds_fail_on_the_overlap(case: str, coverage: float, target: float) -> None:
    status, reasons = _status(coverage, target)
    assert status == "fail", (case, reasons)
    assert any("cover" in reason for reason in reasons)


def test_a_good_table_ii_coverage_does_not_hide_uncovered_targets() -> None:
    status, reasons = _status(0.45, 0.05)
    assert status == "fail"
    assert "5 % of the FLS targets" in reasons[0]


def test_few_frames_warn_and_name_the_fix() -> None:
    status, reasons = _status(0.6, 0.5, frames_used=3, frames_estimated=3)
    assert status == "warn"
    assert "more frames" in reasons[0]


def _with_mirror(mirror_ratio: float, convention_ratio: float) -> tuple[str, tuple[str, ...]]:
    checks = SetupChecks(
        control=None,
        mirror=MirrorCheck(
            score=1.0, ratio=mirror_ratio, convention_score=1.0, convention_ratio=convention_ratio, median_z_m=0.3
        ),
        range_scale=None,
        offset=None,
        seconds=0.0,
    )
    verdict = judge(
        theta=np.array([0.1, 0.05, 1.02, 0.98]),
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(coverage=0.3, iou=0.2, n_frames=8, target_coverage=0.2),
        frames_used=18,
        frames_estimated=20,
        loss_start=-5.0,
        loss_final=-9.0,
        start_is_identity=True,
        checks=checks,
        range_max_m=6.0,
    )
    return verdict.status, verdict.reasons


def test_clouds_of_another_recording_from_a_static_vehicle_never_pass() -> None:
    # realistic world, static vehicle, unrelated clouds (seed 200): Table II 0.209, target 0.124, control
    # uninformative: only the mirror / convention ratios (1.31 / 1.05) tell
    status, reasons = _with_mirror(1.308, 1.053)
    assert status != "pass"
    assert "same recording" in reasons[0]


def test_a_good_run_whose_setup_is_specific_passes() -> None:
    # the least specific good realistic run measured (seed 108): mirror 2.12, convention 1.81
    assert _with_mirror(2.122, 1.808)[0] == "pass"
