"""The wide range-scale check on targets near the sonar (docs/design.md, "Near targets and the range check"): a
scale that lays the cloud on the seabed band beyond near targets scores better without covering the targets
where they are, so the verdict names ``--range-max`` only when the wide optimum's target contrast reaches
``range_contrast`` and the run's own."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from verdict_cases import judge_checks

from fls3d.calib import CalibrationSettings
from fls3d.calib.checks import Overlap, RangeCheck, SetupChecks, range_check, setup_check_settings
from fls3d.calib.coarse import coarse_search
from fls3d.calib.context import build_frame_context
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SceneConfig, SimConfig, simulate


def _reasons(wide: RangeCheck) -> tuple[str, ...]:
    checks = SetupChecks(control=None, mirror=None, range_scale=wide, offset=None, seconds=0.0)
    verdict = judge_checks(
        checks,
        theta=np.array([-0.24, -0.01, 1.03, 1.04]),
        overlap=Overlap(coverage=0.45, iou=0.3, n_frames=8, target_coverage=0.32, target_contrast=5.0),
    )
    return verdict.reasons


def test_a_wide_scale_that_does_not_cover_the_targets_names_no_range() -> None:
    # realistic, blocks 1.5-2.5 m ahead (distance_scale 0.6, seed 4, session 11): s_r 1.81 scores 0.70 of the
    # run's own, with target contrast 1.18 against the run's 2.09; the run's error was ~2 cm
    near = RangeCheck(s_r=1.81, score=2.3, ratio=0.70, implied_range_m=3.3, contrast=1.18, own_contrast=2.09)
    assert not any("--range-max" in reason for reason in _reasons(near))
    # the same scale with contrast beside the targets everywhere (below the floor of 1.5) names nothing either
    unspecific = dataclasses.replace(near, contrast=1.3, own_contrast=0.5)
    assert not any("--range-max" in reason for reason in _reasons(unspecific))
    # a wrong --range-max (realistic range8 seed 200): the wide optimum covers the targets, the run's does not
    wrong = dataclasses.replace(near, s_r=1.38, implied_range_m=4.3, contrast=6.8, own_contrast=0.37)
    reasons = _reasons(wrong)
    assert "--range-max" in reasons[0], reasons
    assert "target contrast 6.8" in reasons[0], reasons
    # checks that did not measure the contrasts keep the score rule
    unmeasured = dataclasses.replace(near, contrast=math.nan, own_contrast=math.nan)
    assert "--range-max" in _reasons(unmeasured)[0]


def _range_check(data: Dataset) -> RangeCheck:
    base = setup_check_settings(CalibrationSettings())
    light = dataclasses.replace(
        base,
        coarse=dataclasses.replace(
            base.coarse,
            n_candidates=1,
            n_points=100,
            dy_step_m=2 * base.coarse.dy_step_m,
            psi_step=2 * base.coarse.psi_step,
        ),
    )
    frames = [data.frames()[i] for i in (1, 4, 7, 9)]
    contexts = [
        build_frame_context(f.ping.image, f.cloud.points, data.fan, light, index=f.index, coarse=True) for f in frames
    ]
    start = np.array([0.0, 0.0, 1.0, 1.0])
    normal = coarse_search(contexts, start, base.coarse, base.optimizer)
    wide = range_check(contexts, start, normal, light)
    assert wide is not None
    return wide


def _recording(distance_scale: float) -> Dataset:
    scene = SceneConfig(distance_scale=distance_scale)
    fan = FanGeometry(height=300, width=544)
    return simulate(SimConfig(frames=10, seed=4, world="realistic", scene=scene, fan=fan))


def test_near_targets_wide_optimum_scores_better_without_covering_them() -> None:
    # a real computation: with the blocks 1.5-2.5 m ahead the wide search prefers a far scale (the seabed band
    # beyond the blocks), yet covers the blocks less specifically there than the run's own theta does
    wide = _range_check(_recording(0.6))
    assert wide.s_r > 1.4, wide
    assert wide.contrast < wide.own_contrast, wide


def test_a_wrong_display_range_is_still_specific_at_the_wide_optimum() -> None:
    # 8 m stated for 6 m images on the default scene: the wide optimum (s_r ~1.38, 8/6 = 1.33) covers the targets
    # where they are, the run's own window cannot reach it
    data = _recording(1.0)
    wide = _range_check(dataclasses.replace(data, fan=dataclasses.replace(data.fan, range_max=8.0)))
    assert 1.25 < wide.s_r < 1.45, wide
    assert wide.contrast >= 1.5, wide
    assert wide.contrast > wide.own_contrast, wide
