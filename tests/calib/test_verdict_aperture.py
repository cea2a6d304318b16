"""A fan narrower than the 3D sonar's view warns (docs/design/calib.md, "Setups nobody tuned on, session 10"): on
a 70 deg fan over the blocks scene the calibration passed 11-17 cm and 3.5-5.4 deg off with every other check
content, and the share of the cloud beside the fan is what tells such a setup."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fls3d.calib.checks import Overlap, beyond_aperture_share
from fls3d.calib.verdict import VerdictThresholds, judge
from fls3d.sim import SimConfig, simulate, with_setup

LOWER = np.array([-1.5, -math.radians(45.0), 0.7, 0.7])
UPPER = np.array([1.5, math.radians(45.0), 1.4, 1.4])


def _verdict(beyond: float) -> tuple[str, tuple[str, ...], dict[str, float | bool | None]]:
    verdict = judge(
        theta=np.array([-0.26, 0.0, 1.03, 1.03]),
        lower=LOWER,
        upper=UPPER,
        overlap=Overlap(coverage=0.34, iou=0.2, n_frames=8, target_coverage=0.19, target_contrast=9.5),
        frames_used=10,
        frames_estimated=10,
        loss_start=-7.0,
        loss_final=-14.0,
        start_is_identity=True,
        checks=None,
        range_max_m=6.0,
        hfov=math.radians(70.0),
        beyond_aperture=beyond,
    )
    return verdict.status, verdict.reasons, verdict.figures


def test_a_cloud_beside_the_fan_warns() -> None:
    status, reasons, figures = _verdict(0.19)
    assert status == "warn"
    assert "19 % of the 3D sonar's points fall beside the FLS's 70 deg aperture" in reasons[0]
    assert figures["beyond_aperture"] == pytest.approx(0.19)


@pytest.mark.parametrize("beyond", [0.0, math.nan, 0.1])
def test_a_cloud_inside_the_fan_changes_nothing(beyond: float) -> None:
    status, reasons, figures = _verdict(beyond)
    assert status == "pass", reasons
    assert ("beyond_aperture" in figures) == math.isfinite(beyond)


@pytest.fixture(scope="module")
def blocks() -> SimConfig:
    return SimConfig(frames=2, seed=3, world="clean")


def test_the_default_fan_holds_the_whole_cloud_and_a_70_degree_fan_does_not(blocks: SimConfig) -> None:
    wide = simulate(blocks)
    assert wide.truth is not None
    theta = wide.truth.calibration.as_array()
    assert beyond_aperture_share(wide.frames(), theta, wide.fan) == 0.0
    # the extreme theta of the random benchmark's draws (d_y 0.5 m, psi 15 deg, scales 1.1) turns some of the
    # near points out of the default fan, but stays below the warning's 12 %
    extreme = beyond_aperture_share(wide.frames(), np.array([0.5, math.radians(15.0), 1.1, 1.1]), wide.fan)
    assert 0.0 < extreme < VerdictThresholds().beyond_aperture_warn
    narrow_config, _ = with_setup(blocks, hfov_deg=70.0)
    narrow = simulate(narrow_config)
    share = beyond_aperture_share(narrow.frames(), theta, narrow.fan)
    assert 0.1 < share < 0.4  # the 3D-15 sees 90 deg: about a fifth of its points lie beyond +-35 deg
