"""The denoising step on simulated frames: FLS-mask filter, SOR baseline, their combination, the working range."""

from __future__ import annotations

import numpy as np
import pytest

from fls3d.data import Dataset, Frame
from fls3d.denoise import DenoiseError, DenoiseSettings, denoise_frame, fls_mask_keep, sor_keep
from fls3d.evaluate import LabelCounts, label_counts
from fls3d.features import MaskSettings, bright_mask
from fls3d.geometry import project_points
from fls3d.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def data() -> Dataset:
    return simulate(SimConfig(frames=6, seed=2, world="clean"))


@pytest.fixture(scope="module")
def frames(data: Dataset) -> list[Frame]:
    return data.frames()


def pooled(data: Dataset, frames: list[Frame], settings: DenoiseSettings) -> LabelCounts:
    assert data.truth is not None
    total = LabelCounts.zeros()
    for frame in frames:
        result = denoise_frame(
            frame.cloud.points,
            image=frame.ping.image,
            fan=data.fan,
            calibration=data.truth.calibration,
            settings=settings,
        )
        assert frame.cloud.labels is not None
        total = total + label_counts(result.keep, frame.cloud.labels)
    return total


def test_fls_filter_keeps_the_objects_and_removes_the_clutter(data: Dataset, frames: list[Frame]) -> None:
    fls = pooled(data, frames, DenoiseSettings())
    assert fls.object_recall >= 0.95
    assert fls.clutter_removal >= 0.80
    assert fls.seafloor_removal >= 0.9  # the mask holds the blocks, not the floor
    sor = pooled(data, frames, DenoiseSettings(method="sor"))
    # The paper's point: clutter next to the blocks is dense enough to survive SOR, not the FLS check.
    assert sor.clutter_removal < fls.clutter_removal - 0.5
    assert sor.object_recall > 0.99


def test_the_features_default_mask_is_too_tight_without_a_margin(data: Dataset, frames: list[Frame]) -> None:
    tight = pooled(data, frames, DenoiseSettings(mask=MaskSettings(), margin_px=0.0))
    assert tight.object_recall < 0.8
    assert tight.clutter_removal > 0.95


def test_methods_compose_as_documented(data: Dataset, frames: list[Frame]) -> None:
    assert data.truth is not None
    frame = frames[3]
    theta = data.truth.calibration
    points = frame.cloud.points

    def run(**options: object) -> np.ndarray:
        settings = DenoiseSettings(**options)  # type: ignore[arg-type]
        return denoise_frame(points, image=frame.ping.image, fan=data.fan, calibration=theta, settings=settings).keep

    fls = run()
    settings = DenoiseSettings()
    mask = bright_mask(frame.ping.image, data.fan, settings.mask)
    assert np.array_equal(fls, fls_mask_keep(points, mask, data.fan, theta, margin_px=settings.margin_px))
    assert np.array_equal(run(method="sor"), sor_keep(points, k=20, std_ratio=2.0))
    both = run(method="fls+sor")
    assert not np.any(both & ~fls)
    assert np.array_equal(both[fls], sor_keep(points[fls], k=20, std_ratio=2.0))
    cropped = run(working_range=(1.5, 2.5))
    displayed = project_points(points, theta, data.fan).range_m
    assert not np.any(cropped & ((displayed < 1.5) | (displayed > 2.5)))
    assert cropped.sum() < fls.sum()
    sor_cropped = denoise_frame(
        points,
        image=None,
        fan=data.fan,
        calibration=theta,
        settings=DenoiseSettings(method="sor", working_range=(0, 3)),
    )
    assert not np.any(sor_cropped.keep & ~sor_cropped.in_range)
    assert sor_cropped.fls_keep is None


def test_bad_settings_and_input_are_refused(data: Dataset, frames: list[Frame]) -> None:
    assert data.truth is not None
    theta = data.truth.calibration
    with pytest.raises(DenoiseError, match="method"):
        DenoiseSettings(method="median")  # type: ignore[arg-type]
    with pytest.raises(DenoiseError, match="margin_px"):
        DenoiseSettings(margin_px=-1.0)
    with pytest.raises(DenoiseError, match="working_range"):
        DenoiseSettings(working_range=(3.0, 1.0))
    with pytest.raises(DenoiseError, match="needs the paired FLS image"):
        denoise_frame(frames[0].cloud.points, image=None, fan=data.fan, calibration=theta)
    with pytest.raises(DenoiseError, match=r"\(N, 3\)"):
        denoise_frame(np.zeros((4, 2)), image=frames[0].ping.image, fan=data.fan, calibration=theta)
    with pytest.raises(DenoiseError, match="finite"):
        denoise_frame(np.full((4, 3), np.nan), image=frames[0].ping.image, fan=data.fan, calibration=theta)
    with pytest.raises(DenoiseError, match="shape"):
        denoise_frame(frames[0].cloud.points, image=np.zeros((10, 10), np.uint8), fan=data.fan, calibration=theta)
