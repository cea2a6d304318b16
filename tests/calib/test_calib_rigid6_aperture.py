"""The failed-start recovery of the full-model stage: the aperture search, the gated clouds, the gated grid, and
the intervals widened by the held values' uncertainty."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, LossWeights
from fls3d.calib.rigid6 import (
    HELD_AT_ZERO_UNCERTAINTY,
    Rigid6Settings,
    aperture_search,
    gate_dataset,
    recover_start,
    refine_rigid6,
    rigid6_frames,
)
from fls3d.data import Dataset
from fls3d.geometry import RIGID6_NAMES, MountPose, Rigid6
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mounts import random_mount, true_model, varied_height_boxes

MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


@pytest.fixture(scope="module")
def pitched() -> tuple[Dataset, Rigid6]:
    # The issue-13 benchmark's case 10 (benchmarks/accuracy_rigid6.py): FLS 13.4 deg nose down against the 3D
    # sonar, boxes of varied heights, realistic world; its 4-parameter calibration fails (47 px).
    rng = np.random.default_rng([10, 13])
    mount = random_mount(rng)
    assert mount.pitch < math.radians(-13.0)
    boxes = varied_height_boxes(rng)
    config = SimConfig(frames=3, seed=10, geometry_mode="physical", world="realistic")
    config = dataclasses.replace(
        config,
        rig=dataclasses.replace(config.rig, mount=mount),
        scene=dataclasses.replace(config.scene, extra_boxes=boxes),
    )
    data = simulate(config)
    assert data.truth is not None
    return data, true_model(data.truth)


def test_the_aperture_search_finds_an_fls_pitched_down_against_the_3d_sonar(pitched: tuple[Dataset, Rigid6]) -> None:
    data, truth = pitched
    pitches = [math.radians(d) for d in range(-15, 16, 3)]
    search = aperture_search(data.frames(), data.fan, CalibrationSettings(), count=3, pitches=pitches)
    assert search.found
    assert search.score > search.level_score + search.margin
    # Pitch and height trade off along a ridge (a lower FLS pitched less sees the same ranges); the search must
    # at least see the nose down by most of the truth's 13 deg.
    assert search.pitch <= truth.pose.pitch + math.radians(6.0)
    pitch_spread, z_spread = search.spread()
    assert pitch_spread >= math.radians(3.0) - 1e-9
    assert z_spread >= 0.05 - 1e-9
    assert search.to_dict()["found"] is True


def test_gated_clouds_keep_only_what_the_pose_images(pitched: tuple[Dataset, Rigid6]) -> None:
    data, truth = pitched
    gated = gate_dataset(data, truth.pose, aperture_factor=1.0)
    assert np.array_equal(gated.cloud_stamps_ns, data.cloud_stamps_ns)
    aperture = data.fan.vfov / 2
    kept_total = 0
    for original, cut in zip(data.clouds, gated.clouds, strict=True):
        elevation = truth.project(np.asarray(cut.points, dtype=np.float64), data.fan).elevation
        assert elevation is not None
        assert np.all(np.abs(elevation) <= aperture + 1e-9)
        assert cut.labels is not None
        assert original.labels is not None
        assert cut.labels.shape[0] == cut.points.shape[0]
        kept_total += len(cut)
        assert len(cut) < len(original)  # a 13 deg pitch looks past part of every cloud
    assert kept_total > 0
    assert gated.provenance["gated_by_aperture"]["pitch"] == pytest.approx(truth.pose.pitch)


def test_the_gated_grid_recovers_the_in_plane_basin_and_checks_it_frame_by_frame(
    pitched: tuple[Dataset, Rigid6],
) -> None:
    data, truth = pitched
    frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=3)
    held = MountPose(x=truth.pose.x, z=truth.pose.z, roll=truth.pose.roll, pitch=truth.pose.pitch)
    recovery = recover_start(
        frames,
        held,
        MI,
        scales=(0.9, 1.05),
        offsets=(-0.5, -0.2),
        yaws=tuple(math.radians(d) for d in (-10, 3)),
    )
    assert recovery.n_candidates == 8
    # Truth y -0.19 m, yaw 2.4 deg, s_r 1.03; the 4-parameter result's basin lies near s_r 0.85 (measured).
    assert recovery.start.pose.y == pytest.approx(-0.2)
    assert recovery.start.pose.yaw == pytest.approx(math.radians(3.0))
    assert recovery.start.s_r == pytest.approx(1.05)
    assert recovery.start.pose.pitch == truth.pose.pitch  # the held part is the given pose's
    assert recovery.rival is not None
    assert recovery.rival_loss >= recovery.loss
    # Measured: the winner is best on two of the three frames: more than half, under the 80 % a pass needs.
    assert (recovery.frame_wins, recovery.n_frames, recovery.status) == (2, 3, "warn")
    assert recovery.to_dict()["n_candidates"] == 8


def test_intervals_widen_by_what_the_free_parameters_absorb_of_the_held_ones(
    pitched: tuple[Dataset, Rigid6],
) -> None:
    data, truth = pitched
    frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=2)
    settings = Rigid6Settings(max_evals=10)
    exact = refine_rigid6(frames, truth, MI, settings=settings, held_uncertainty=(0.0,) * 8)
    widened = refine_rigid6(frames, truth, MI, settings=settings, held_uncertainty=HELD_AT_ZERO_UNCERTAINTY)
    seen = exact.observability.observable
    assert seen.any()
    assert (~seen).any()
    assert exact.interval is not None
    assert widened.interval is not None
    np.testing.assert_allclose(exact.interval[seen], exact.observability.sigma[seen])
    assert np.all(np.isnan(exact.interval[~seen]))
    assert np.all(widened.interval[seen] >= exact.interval[seen] - 1e-15)
    assert np.any(widened.interval[seen] > 1.5 * exact.interval[seen])
    assert set(widened.to_dict()["rigid6"]["interval"]) == {n for n, s in zip(RIGID6_NAMES, seen, strict=True) if s}
    held_names = [n for n, s in zip(RIGID6_NAMES, seen, strict=True) if not s]
    assert widened.to_dict()["rigid6"]["held_uncertainty"] == {
        n: HELD_AT_ZERO_UNCERTAINTY[RIGID6_NAMES.index(n)] for n in held_names
    }  # the file says what the intervals assumed of the held values
    with pytest.raises(Exception, match="held_uncertainty"):
        refine_rigid6(frames, truth, MI, settings=settings, held_uncertainty=(0.1,) * 3)


def test_a_recovered_start_on_the_edge_of_its_grid_fails_whatever_its_wins(pitched: tuple[Dataset, Rigid6]) -> None:
    data, truth = pitched
    frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=3)
    held = MountPose(x=truth.pose.x, z=truth.pose.z, roll=truth.pose.roll, pitch=truth.pose.pitch)
    kwargs = {"offsets": (-0.5, -0.2), "yaws": tuple(math.radians(d) for d in (-10, 3))}
    # The true range scale (1.03) inside the grid: the best is inside, the check is the frame wins alone.
    inside = recover_start(frames, held, MI, scales=(0.95, 1.05, 1.15), **kwargs)  # type: ignore[arg-type]
    assert inside.start.s_r == pytest.approx(1.05)
    assert inside.on_edge == ()
    assert (inside.frame_wins, inside.n_frames, inside.status) == (3, 3, "pass")  # measured: best on every frame
    # The truth (1.03) below the grid's first value: the best sits on that end, and that fails the recovery.
    beyond = recover_start(frames, held, MI, scales=(1.05, 1.1, 1.15), **kwargs)  # type: ignore[arg-type]
    assert beyond.start.s_r == pytest.approx(1.05)
    assert beyond.on_edge == ("s_r",)
    assert beyond.status == "fail"
    assert beyond.to_dict()["on_edge"] == ["s_r"]
