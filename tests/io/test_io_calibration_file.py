"""Calibration files: the authors' TOML table byte for byte, extra tables after it, and our JSON."""

from __future__ import annotations

import json
import math
import tomllib

import pytest

from fls3d.geometry import Calibration
from fls3d.io import DatasetError, read_calibration, write_calibration_toml

PAPER_THETA = Calibration(dy=-0.2645, psi=-0.0004, s_r=1.0294, s_alpha=1.0304)


def test_toml_round_trip_with_extra_tables(tmp_path):
    path = tmp_path / "calibration.toml"
    extra = {"spread": {"dy_m": 0.01, "n_frames": 40}, "provenance": {"dataset": "snap", "frames": [1, 2, 3]}}
    write_calibration_toml(path, PAPER_THETA, extra_tables=extra)
    text = path.read_text()
    assert text.startswith(PAPER_THETA.to_toml())
    document = tomllib.loads(text)
    assert document["spread"] == extra["spread"]
    assert document["provenance"] == extra["provenance"]
    assert read_calibration(path) == PAPER_THETA


def test_authors_file_is_read(tmp_path):
    path = tmp_path / "authors.toml"
    path.write_text(
        "[other]\nx = 1\n\n[calibration_params]\ndy = -0.2645\npsi = -0.0004\n"
        "radius_scale = 1.0294\naz_scale = 1.0304\n"
    )
    assert read_calibration(path) == PAPER_THETA


def test_json_file_is_read(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text(
        json.dumps({"params": {"dy": 0.1, "psi": 0.02, "radius_scale": 1.01, "az_scale": 0.99}, "spread": {}})
    )
    assert read_calibration(path) == Calibration(0.1, 0.02, 1.01, 0.99)
    sniffed = tmp_path / "calibration.txt"
    sniffed.write_text(path.read_text())
    assert read_calibration(sniffed) == Calibration(0.1, 0.02, 1.01, 0.99)


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (
            "a.toml",
            "[calibration_params]\ndy = 0.0\npsi = 0.0\n",
            r"a\.toml: \[calibration_params\]: lacks radius_scale",
        ),
        ("b.toml", "[params]\ndy = 0.0\n", r"b\.toml: no \[calibration_params\] table"),
        ("c.toml", "[calibration_params]\ndy = nan\npsi = 0\nradius_scale = 1\naz_scale = 1\n", "dy must be a finite"),
        (
            "d.toml",
            "[calibration_params]\ndy = 0\npsi = 0\nradius_scale = -1\naz_scale = 1\n",
            "radius_scale must be positive",
        ),
        ("e.toml", "[calibration_params\n", r"e\.toml: not valid TOML"),
        ("f.json", '{"params": {"dy": 0, "psi": 0, "radius_scale": 1}}', r"f\.json: params: lacks az_scale"),
        ("g.json", '{"theta": [0, 0, 1, 1]}', r"g\.json: a JSON calibration needs a \"params\" object"),
        ("h.json", '{"params": {"dy": "0", "psi": 0, "radius_scale": 1, "az_scale": 1}}', "dy must be a finite"),
        ("i.json", "{", r"i\.json: not valid JSON"),
        (
            "l.json",
            '{"params": {"dy": 0, "psi": 0, "radius_scale": 1, "az_scale": 1}, "model": "spline9", "version": "9.0"}',
            r"l\.json: calibration model 'spline9' is not one this fls3d reads \(paper, rigid6\); .*fls3d 9\.0",
        ),
        # units users slip into a hand-written file: psi in degrees, dy in millimetres
        (
            "j.toml",
            "[calibration_params]\ndy = 0.1\npsi = 12.0\nradius_scale = 1\naz_scale = 1\n",
            r"j\.toml: \[calibration_params\]: psi must be in radians .* got 12\.0 \(in degrees that would be 0\.2094",
        ),
        (
            "k.json",
            '{"params": {"dy": -264.5, "psi": 0, "radius_scale": 1, "az_scale": 1}}',
            r"k\.json: params: dy must be in metres, got -264\.5 m.*millimetres that would be -0\.2645 m",
        ),
    ],
)
def test_bad_files_are_named(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(DatasetError, match=message):
        read_calibration(tmp_path / name)


def test_missing_file(tmp_path):
    with pytest.raises(DatasetError, match=r"nope\.toml: calibration file not found"):
        read_calibration(tmp_path / "nope.toml")


def test_a_calibrate_output_folder_points_at_its_file(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(DatasetError, match=r"run: a directory, not a calibration file \(\.json or \.toml\)$"):
        read_calibration(run)
    write_calibration_toml(run / "calibration.toml", PAPER_THETA)
    with pytest.raises(DatasetError, match=r"run: a directory, .*; did you mean .*run/calibration\.toml\?"):
        read_calibration(run)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"calibration_params": {"x": 1}}, "reserved for theta"),
        ({"spread": {"dy_m": None}}, r"\[spread\]: dy_m is None"),
        ({"spread": {"dy_m": math.inf}}, r"\[spread\]: dy_m is inf"),
        ({"spread": 3}, "extra table 'spread' must be a mapping"),
    ],
)
def test_bad_extra_tables_write_nothing(tmp_path, extra, message):
    with pytest.raises(DatasetError, match=message):
        write_calibration_toml(tmp_path / "c.toml", PAPER_THETA, extra_tables=extra)
    assert list(tmp_path.iterdir()) == []


def test_write_creates_the_parent_directory(tmp_path):
    path = tmp_path / "snapshot" / "truth" / "calibration.toml"
    write_calibration_toml(path, PAPER_THETA)
    assert path.read_text() == PAPER_THETA.to_toml()
