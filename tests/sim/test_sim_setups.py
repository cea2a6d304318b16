"""Other sensor setups: ``fls3d.sim.with_setup`` and ``fls3d simulate --range-max --hfov --beams --height
--scene-scale`` give the fan asked for, move the scene out to meet it, keep the defaults bit for bit, and refuse a
setup whose fan cannot see the scene with a message in the user's units."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import pytest

from fls3d.cli.app import main
from fls3d.geometry import FanGeometry
from fls3d.io.native import read_native
from fls3d.sim import SceneConfig, SetupError, SimConfig, default_scene, scene_coverage, with_setup


def test_no_option_keeps_the_config_itself() -> None:
    base = SimConfig()
    config, coverage = with_setup(base)
    assert config is base
    assert coverage.inside > 0
    assert coverage.both > 0
    assert "distance_scale" not in config.to_dict()["scene"]  # the provenance of a default dataset is unchanged


def test_options_give_the_fan_asked_for() -> None:
    config, _ = with_setup(SimConfig(), range_max=20.0, hfov_deg=70.0, beams=256, height=400)
    fan = config.fan
    assert (fan.height, fan.range_max, fan.n_beams) == (400, 20.0, 256)
    assert fan.hfov == pytest.approx(math.radians(70.0))
    assert fan.w == FanGeometry.minimal_width(400, math.radians(70.0))  # the width follows the new fan
    assert fan.vfov == SimConfig().fan.vfov


def test_scene_scale_moves_the_bodies_out_and_the_vehicle_up() -> None:
    near = default_scene(SceneConfig(), altitude=0.6, seed=0, realistic=True)
    config, _ = with_setup(SimConfig(), range_max=30.0, scene_scale=3.0)
    assert config.rig.altitude == pytest.approx(1.8)
    far = default_scene(config.scene, altitude=0.6, seed=0, realistic=True)
    assert len(far.boxes) == len(near.boxes)
    assert len(far.spheres) == len(near.spheres)
    for a, b in zip(near.boxes + near.cylinders + near.spheres, far.boxes + far.cylinders + far.spheres, strict=True):
        assert b.center[0] == pytest.approx(3 * a.center[0])
        assert b.center[1] == pytest.approx(3 * a.center[1])
        assert b.center[2] == a.center[2]
    assert [b.size for b in far.boxes] == [b.size for b in near.boxes]  # the objects keep their size
    unscaled = default_scene(SceneConfig(distance_scale=1.0), altitude=0.6, seed=0, realistic=True)
    assert unscaled.boxes == near.boxes


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"range_max": 1.0}, "use --scene-scale 0.19 or a --range-max above 4.2 m"),
        ({"range_max": 0.5}, "sees none of the scene: .*; use a --range-max above 4.2 m"),  # 0.095 < the 0.1 limit
        ({"hfov_deg": 5.0}, "they lie beside the fan: use an --hfov above 23 deg"),  # in range, missed in bearing
        ({"range_max": -3.0}, "--range-max must lie in 0.5-200 metres"),
        ({"hfov_deg": 200.0}, "--hfov must lie in 5-180 degrees"),
        ({"beams": 3}, "--beams must lie in 8-2048"),
        ({"height": 2.5}, "--height must be a whole number of pixels"),
        ({"scene_scale": 0.0}, "--scene-scale must lie in 0.1-20"),
        ({"range_max": 40.0, "scene_scale": 9.0}, "the 3D sonar reaches none of the objects"),
    ],
)
def test_a_setup_that_cannot_work_is_refused(options: dict[str, float], message: str) -> None:
    with pytest.raises(SetupError, match=message.replace("+", r"\+")):
        with_setup(SimConfig(), **options)  # type: ignore[arg-type]


def test_coverage_names_the_objects_outside_a_narrow_fan() -> None:
    _, coverage = with_setup(SimConfig(), hfov_deg=30.0)
    assert coverage.outside  # the blocks at +-30 deg lie outside +-15 deg
    assert coverage.inside + len(coverage.outside) == scene_coverage(SimConfig()).inside
    assert "outside it:" in coverage.describe()


def test_cli_fan_options_write_that_fan(tmp_path: Path) -> None:
    out = tmp_path / "far"
    argv = ["simulate", str(out), "-n", "1", "--range-max", "20", "--hfov", "70", "--beams", "256", "--height", "400"]
    assert main(argv) == 0
    data = read_native(out)
    assert (data.fan.height, data.fan.range_max, data.fan.n_beams) == (400, 20.0, 256)
    image = cv2.imread(str(next((out / "fls").glob("*.png"))), cv2.IMREAD_UNCHANGED)
    assert image.shape == data.fan.shape


def test_cli_default_fan_given_explicitly_writes_the_same_bytes(tmp_path: Path) -> None:
    plain, explicit = tmp_path / "plain", tmp_path / "explicit"
    assert main(["simulate", str(plain), "-n", "1", "--seed", "4"]) == 0
    defaults = ["--range-max", "6", "--hfov", "130", "--beams", "512", "--height", "600", "--scene-scale", "1"]
    assert main(["simulate", str(explicit), "-n", "1", "--seed", "4", *defaults]) == 0
    files = sorted(p.relative_to(plain) for p in plain.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(explicit) for p in explicit.rglob("*") if p.is_file())
    for name in files:
        assert (plain / name).read_bytes() == (explicit / name).read_bytes(), name


def test_cli_refuses_a_fan_that_misses_the_scene(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", str(tmp_path / "x"), "-n", "1", "--range-max", "1"])
    err = capsys.readouterr().err
    assert code != 0
    assert "sees none of the scene" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_world_anchored_speckle_covers_a_long_range_fan() -> None:
    # The persistent speckle and texture are drawn on a +-8 m world grid. A 20 m fan used to clip to the grid's
    # edge cells beyond it (stripes the detector found as targets); now the grid repeats there, and inside the
    # 6 m default fan every cell is the one the clipping gave.
    import numpy as np

    from fls3d.sim.rig import FlsDisplay
    from fls3d.sim.sea_fls import _world_cells

    pose = np.eye(4)
    cell = SimConfig().sea_fls.speckle_cell_m
    far = _world_cells(pose, FanGeometry(range_max=20.0), FlsDisplay(), cell)
    beyond = far[far.shape[0] // 2 :]  # 10-20 m
    assert np.unique(beyond).size > 0.9 * beyond.size  # distinct cells, not a few clipped edge rows
    near = _world_cells(pose, FanGeometry(), FlsDisplay(), cell)
    n = int(np.sqrt(np.max(near))) + 1
    horizontal = (np.arange(600) + 0.5) * 6.0 / 600
    angle = FanGeometry().beam_azimuths()
    x, y = np.outer(horizontal, np.cos(angle)), np.outer(horizontal, np.sin(angle))
    size = int(np.ceil(16.0 / cell))
    clipped = np.clip(((x + 8) / cell).astype(np.intp), 0, size - 1) * size + np.clip(
        ((y + 8) / cell).astype(np.intp), 0, size - 1
    )
    assert n <= size
    assert np.array_equal(near, clipped)


def test_cli_refuses_an_aperture_the_paper_snapshot_cannot_store(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the snapshot stores no aperture: read back it would be the paper's 130 deg, silently
    code = main(["simulate", str(tmp_path / "x"), "-n", "1", "--format", "paper", "--hfov", "70"])
    err = capsys.readouterr().err
    assert code != 0
    assert "stores no aperture or beam count" in err
    assert not (tmp_path / "x").exists()
