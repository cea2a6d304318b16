"""Fusion: FLS intensity at 3D points, elevation of FLS pixels, and ``fls3d fuse`` end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import plyfile
import pytest

from fls3d.cli.app import main
from fls3d.data import PointLabel
from fls3d.fusion import ElevationSettings, FusionError, elevation_map, sample_fls, sample_image
from fls3d.geometry import FanGeometry, MountPose, Rigid6
from fls3d.io.calibration_file import read_calibration
from fls3d.io.detect import read_dataset
from fls3d.sim.mounts import true_model

FAN = FanGeometry(height=300, range_max=6.0)
MODEL = Rigid6(pose=MountPose(x=0.05, y=-0.2, z=0.15, roll=0.03, pitch=-0.12, yaw=0.06), s_r=1.02, s_alpha=0.98)


def test_bilinear_sampling_is_exact_on_a_ramp() -> None:
    rows, cols = np.mgrid[0:20, 0:30]
    image = (3.0 * cols + 2.0 * rows).astype(np.float32)
    u = np.array([5.5, 10.25, 17.9])
    v = np.array([2.5, 7.75, 12.1])
    expected = 3.0 * (u - 0.5) + 2.0 * (v - 0.5)
    np.testing.assert_allclose(sample_image(image, u, v), expected, rtol=1e-6)


def test_points_get_the_echo_where_they_project_and_nan_outside_the_aperture() -> None:
    image = np.zeros(FAN.shape, dtype=np.uint8)
    inside_point = MODEL.unproject(150.0, 120.0, 0.05, FAN)
    above = MODEL.unproject(150.0, 120.0, -0.4, FAN)  # 23 deg above the FLS plane: outside even 1.5 x 10 deg
    image[118:123, 148:153] = 200
    samples = sample_fls(image, np.stack([inside_point, above]), MODEL, FAN)
    assert samples.inside.tolist() == [True, False]
    assert samples.intensity[0] == pytest.approx(200.0)
    assert math.isnan(samples.intensity[1])
    with pytest.raises(FusionError, match="shape"):
        sample_fls(image[:10], np.stack([inside_point]), MODEL, FAN)


def test_elevation_map_recovers_the_elevation_of_a_surface_and_its_height() -> None:
    # A flat patch of points 0.3 m below the FLS plane seen from the model, densely sampled.
    rng = np.random.default_rng(4)
    u = rng.uniform(130, 170, 3000)
    v = rng.uniform(100, 140, 3000)
    true_elevation = 0.08
    points = MODEL.unproject(u, v, true_elevation, FAN)
    targets = np.zeros(FAN.shape, dtype=bool)
    targets[110:130, 140:160] = True
    image = np.where(targets, 220, 10).astype(np.uint8)
    fused = elevation_map(image, points, MODEL, FAN, targets=targets)
    known = fused.estimated
    assert known[targets].all()
    assert not known[~targets].any()
    np.testing.assert_allclose(fused.elevation[targets], true_elevation, atol=1e-5)
    assert (fused.confidence[targets] > 0.5).all()
    rows, cols = np.nonzero(targets)
    expected = MODEL.unproject(cols + 0.5, rows + 0.5, true_elevation, FAN)
    np.testing.assert_allclose(fused.points[rows, cols], expected, atol=1e-4)
    np.testing.assert_allclose(fused.height[rows, cols], expected[:, 2], atol=1e-4)
    # No points near a target: no elevation and zero confidence, never an invented one.
    far = np.zeros(FAN.shape, dtype=bool)
    far[200:210, 20:30] = True
    empty = elevation_map(image, points, MODEL, FAN, targets=far)
    assert not empty.estimated.any()
    assert (empty.confidence == 0).all()
    with pytest.raises(FusionError, match="radius_px"):
        ElevationSettings(radius_px=0)


@pytest.fixture(scope="module")
def physical(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuse") / "physical"
    args = ["simulate", str(out), "--frames", "2", "--seed", "5", "--geometry", "physical", "--world", "clean"]
    assert main([*args, "--mount", "0.05,-0.25,0.12,2,-4,3"]) == 0
    return out


def test_truth_records_the_full_pose_and_reads_back_as_rigid6(physical: Path) -> None:
    calibration = read_calibration(physical / "truth" / "calibration.toml")
    assert calibration.model == "rigid6"
    assert calibration.pose is not None
    expected = MountPose(0.05, -0.25, 0.12, math.radians(2), math.radians(-4), math.radians(3))
    np.testing.assert_allclose(calibration.pose.as_array(), expected.as_array(), atol=1e-12)
    data = read_dataset(physical)
    assert data.truth is not None
    np.testing.assert_allclose(true_model(data.truth).pose.as_array(), expected.as_array(), atol=1e-12)


def test_fuse_writes_coloured_clouds_elevation_maps_and_pictures(physical: Path, tmp_path: Path) -> None:
    out = tmp_path / "fused"
    calibration = physical / "truth" / "calibration.toml"
    assert main(["fuse", str(physical), "--calibration", str(calibration), "--out", str(out), "--pictures", "1"]) == 0
    clouds = sorted((out / "clouds").glob("*.ply"))
    assert len(clouds) == 2
    vertex = plyfile.PlyData.read(str(clouds[0]))["vertex"]
    intensity = np.asarray(vertex["fls_intensity"])
    labels = np.asarray(vertex["label"])
    assert np.isfinite(intensity).all()
    # The echo at object points is far brighter than at the floor.
    assert intensity[labels == PointLabel.OBJECT].mean() > 2 * intensity[labels == PointLabel.SEAFLOOR].mean()
    maps = np.load(out / "elevation" / "000000.npz")
    assert set(maps.files) == {"elevation", "height", "confidence", "spread"}
    assert np.isfinite(maps["elevation"]).sum() > 100
    assert (out / "pictures" / "000000.png").stat().st_size > 10_000
    run = json.loads((out / "run.json").read_text())
    assert run["model"] == "rigid6"
    first = (out / "frames" / "000000.json").stat().st_mtime_ns
    assert main(["fuse", str(physical), "--calibration", str(calibration), "--out", str(out)]) == 0
    assert (out / "frames" / "000000.json").stat().st_mtime_ns == first  # resumed, not redone


def test_fuse_names_a_missing_calibration(physical: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.json"
    assert main(["fuse", str(physical), "--calibration", str(missing), "--out", str(tmp_path / "o")]) != 0
    assert "nope.json" in capsys.readouterr().err


def test_a_pixel_takes_the_elevation_of_the_points_at_its_own_slant_range() -> None:
    # Two surfaces in the same beams, 3 px apart in range, at elevations 0.02 and 0.12 rad: the polar
    # neighbourhood keeps them apart where a round 6 px one mixes them.
    rng = np.random.default_rng(7)
    u = rng.uniform(140, 160, 200)
    near = rng.random(200) < 0.5
    v = np.where(near, 130.5, 127.5) + rng.uniform(-0.2, 0.2, 200)
    elevation = np.where(near, 0.02, 0.12)
    points = MODEL.unproject(u, v, elevation, FAN)
    targets = np.zeros(FAN.shape, dtype=bool)
    targets[127:131, 145:155] = True
    image = np.where(targets, 220, 10).astype(np.uint8)
    polar = elevation_map(image, points, MODEL, FAN, targets=targets, settings=ElevationSettings(neighbours=64))
    np.testing.assert_allclose(polar.elevation[130, 145:155], 0.02, atol=2e-3)
    np.testing.assert_allclose(polar.elevation[127, 145:155], 0.12, atol=2e-3)
    round_neighbourhood = ElevationSettings(radius_px=6.0, sigma_px=2.5, range_sigma_px=None, neighbours=64)
    mixed = elevation_map(image, points, MODEL, FAN, targets=targets, settings=round_neighbourhood)
    assert np.nanmax(mixed.spread[130, 145:155]) > 0.03
