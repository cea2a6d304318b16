"""Mistakes of a field user that the verdict was not tuned on (issue 11, session 4): each gets ``fail``, ``warn``
with the fix named, or a one-line refusal, never a confident ``pass``.

Small clean-world recordings and light settings keep each run to a few seconds; the same setups at 20 frames in
both worlds are ``benchmarks/accuracy_verdict.py --broken unseen`` (docs/benchmarks.md, "Issue 11 verdict,
session 4").
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationError, CalibrationResult, CalibrationSettings, calibrate_dataset
from fls3d.calib.checks import cloud_units_hint, fan_footprint
from fls3d.calib.trend import TREND_MIN_FRAMES
from fls3d.data import Dataset
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mistakes import redrawn_with_hfov

SMALL_FAN = FanGeometry(height=300, width=544)


def _light() -> CalibrationSettings:
    settings = CalibrationSettings()
    return dataclasses.replace(
        settings,
        refine=dataclasses.replace(settings.refine, n_frames=4, max_evals=60),
        consolidation=dataclasses.replace(settings.consolidation, held_out_frames=5, n_bootstrap=200),
    )


def _calibrate(data: Dataset, **options: object) -> CalibrationResult:
    return calibrate_dataset(data, settings=_light(), **options)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def clean() -> Dataset:
    return simulate(SimConfig(frames=10, seed=4, world="clean", fan=SMALL_FAN))


def _scaled(data: Dataset, factor: float) -> Dataset:
    clouds = [dataclasses.replace(cloud, points=(cloud.points * factor).astype(np.float32)) for cloud in data.clouds]
    return dataclasses.replace(data, clouds=clouds, truth=None)


@pytest.mark.parametrize(("factor", "unit"), [(1000.0, "millimetres"), (100.0, "centimetres")])
def test_clouds_in_millimetres_are_refused_naming_the_unit(clean: Dataset, factor: float, unit: str) -> None:
    with pytest.raises(CalibrationError, match=unit) as caught:
        _calibrate(_scaled(clean, factor))
    assert "metres" in str(caught.value)


def test_clouds_in_metres_get_no_unit_hint(clean: Dataset) -> None:
    frames = clean.frames()
    assert cloud_units_hint([frames[i] for i in range(len(frames))], range_max_m=clean.fan.range_max) is None


def test_three_frames_never_pass_and_ask_for_more_frames() -> None:
    data = simulate(SimConfig(frames=3, seed=4, world="clean", fan=SMALL_FAN))
    result = _calibrate(data)
    assert result.verdict is not None
    assert result.verdict.status != "pass"
    assert any("more frames" in reason for reason in result.verdict.reasons), result.verdict.reasons
    # too few frames for a rank correlation against time: the drift check is skipped, and the figures say so
    figures = result.to_dict()["verdict"]["figures"]
    assert figures["trend_tested"] is False
    assert figures["trend_frames"] == result.frames_used < TREND_MIN_FRAMES
    assert figures["trend_rho_d_y"] is None


def test_a_130_degree_fan_read_as_70_fails_and_names_fls_hfov(clean: Dataset) -> None:
    result = _calibrate(redrawn_with_hfov(clean, np.radians(70.0)))
    assert result.verdict is not None
    assert result.verdict.status == "fail", result.verdict.reasons
    assert any("--fls-hfov" in reason for reason in result.verdict.reasons), result.verdict.reasons


def test_the_fan_footprint_tells_the_aperture_of_drawn_fan_images() -> None:
    fan = FanGeometry(height=300, hfov=np.radians(70.0))
    narrow = simulate(SimConfig(frames=2, seed=4, world="realistic", fan=fan))
    images = [ping.image for ping in narrow.pings]
    own = fan_footprint(images, narrow.fan)
    stated = fan_footprint(images, dataclasses.replace(narrow.fan, hfov=np.radians(130.0)))
    assert own is not None
    assert stated is not None
    assert abs(np.degrees(own.implied_hfov) - 70.0) <= 2.0
    assert abs(np.degrees(stated.implied_hfov) - 70.0) <= 2.0


def test_drawn_fan_images_given_the_wrong_aperture_never_pass_and_name_fls_hfov(clean: Dataset) -> None:
    result = _calibrate(dataclasses.replace(clean, fan=dataclasses.replace(clean.fan, hfov=np.radians(70.0))))
    assert result.verdict is not None
    assert result.verdict.status != "pass", result.verdict.reasons
    assert any("--fls-hfov 130" in reason for reason in result.verdict.reasons), result.verdict.reasons
