"""fls3d.report.build_report: the page and its pictures come from the library, with the run's own settings."""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np
import pytest

from fls3d.calib import CalibrationSettings
from fls3d.data import Dataset
from fls3d.denoise import DenoiseSettings
from fls3d.features import MaskSettings
from fls3d.report import Report, ReportError, ReportOptions, RunRecord, build_report
from fls3d.report.html import image_sources
from fls3d.sim import SimConfig, simulate

DENOISE = DenoiseSettings(mask=MaskSettings(percentile=97.25), margin_px=3.5, sor_k=11, sor_std_ratio=1.75)
OPTIONS = ReportOptions(overlays=2, profile_frames=1, profile_px=6.0, denoise=DENOISE)


@pytest.fixture(scope="module")
def data() -> Dataset:
    return simulate(SimConfig(seed=5, frames=3))


def _build(data: Dataset, **kwargs: Any) -> Report:
    assert data.truth is not None
    return build_report(
        data,
        data.frames(),
        data.truth.calibration,
        name="truth-file",
        dataset_label="sim",
        calibration_label="truth.toml",
        **kwargs,
    )


def _intro(report: Report, title: str) -> str:
    return next(section.intro for section in report.page.sections if section.title.startswith(title))


@pytest.fixture(scope="module")
def default_report(data: Dataset) -> Report:
    return _build(data, options=OPTIONS)


def test_the_page_and_every_picture_it_references_come_back(default_report: Report) -> None:
    report = default_report
    sources = image_sources(report.html)
    assert sorted(sources) == sorted(report.images)
    for png in report.images.values():
        picture = cv2.imdecode(np.frombuffer(png, dtype=np.uint8), cv2.IMREAD_COLOR)
        assert picture is not None
        assert min(picture.shape[:2]) > 50
    assert report.page.verdict[0].startswith("theta: d_y")
    assert "the default calibration settings (the run's are not known)" in _intro(report, "Loss profiles")


def test_values_on_the_page_come_from_the_settings_used(default_report: Report) -> None:
    intro = _intro(default_report, "Denoising")
    assert "mask percentile 97.25, margin 3.5 px" in intro
    assert "SOR (k 11, 1.75 sigma)" in intro


def test_the_profiles_use_the_run_own_settings(data: Dataset, default_report: Report) -> None:
    defaults = default_report
    # a run that computed MI on every pixel with fewer levels and weighted coverage has another loss
    base = CalibrationSettings()
    settings = dataclasses.replace(
        base,
        losses=dataclasses.replace(base.losses, mi_stride=1, mi_bins=8),
        weights=dataclasses.replace(base.weights, fixed={"mi": 1.0, "coverage": 1.0}),
    )
    own = _build(data, options=OPTIONS, run=RunRecord(source="run-folder", settings=settings))
    assert "the run's own settings (run-folder)" in _intro(own, "Loss profiles")
    assert own.images["profiles.png"] != defaults.images["profiles.png"]
    settings_section = next(section for section in own.page.sections if section.title == "Settings")
    assert settings_section.details["run_settings"]["losses"]["mi_stride"] == 1


def test_a_dataset_without_targets_is_a_clear_error(data: Dataset) -> None:
    empty = [
        dataclasses.replace(f, ping=dataclasses.replace(f.ping, image=np.zeros_like(f.ping.image)))
        for f in data.frames()
    ]
    with pytest.raises(ReportError, match="no frame with an FLS target"):
        build_report(
            data,
            empty,
            data.truth.calibration,
            name="x",
            dataset_label="sim",
            calibration_label="x.toml",  # type: ignore[union-attr]
        )
