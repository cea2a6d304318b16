"""PLY clouds: exact float32 round trips, optional fields, foreign files, and errors naming the file."""

from __future__ import annotations

import numpy as np
import plyfile
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fls3d.data import Cloud
from fls3d.io import DatasetError, read_ply, write_ply
from fls3d.io.ply import encode_ply

finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@settings(max_examples=25, deadline=None)
@given(points=hnp.arrays(np.float32, st.tuples(st.integers(0, 40), st.just(3)), elements=finite32))
def test_points_round_trip_bit_for_bit(tmp_path_factory, points):
    path = tmp_path_factory.mktemp("ply") / "cloud.ply"
    write_ply(path, Cloud(stamp_ns=5, points=points))
    cloud = read_ply(path, stamp_ns=5)
    assert cloud.points.dtype == np.float32
    assert cloud.points.tobytes() == points.tobytes()
    assert cloud.stamp_ns == 5
    assert cloud.intensity is None
    assert cloud.labels is None


def test_intensity_and_labels_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    source = Cloud(
        stamp_ns=0,
        points=rng.normal(size=(30, 3)).astype(np.float32),
        intensity=rng.random(30, dtype=np.float32),
        labels=rng.integers(0, 6, 30).astype(np.uint8),
    )
    write_ply(tmp_path / "c.ply", source)
    cloud = read_ply(tmp_path / "c.ply")
    np.testing.assert_array_equal(cloud.intensity, source.intensity)
    np.testing.assert_array_equal(cloud.labels, source.labels)
    assert cloud.labels.dtype == np.uint8
    assert cloud.source == str(tmp_path / "c.ply")
    header = plyfile.PlyData.read(str(tmp_path / "c.ply")).header
    assert "binary_little_endian" in header
    assert "property float intensity" in header
    assert "property uchar label" in header


def test_foreign_double_ascii_file_is_read(tmp_path):
    vertex = np.array(
        [(1.0, 2.0, 3.0, 7, 0.5), (np.nan, 0.0, 0.0, 1, 1.0), (4.0, 5.0, 6.0, 2, np.inf)],
        dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("label", "i4"), ("intensity", "f8")],
    )
    face = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    plyfile.PlyData(
        [plyfile.PlyElement.describe(vertex, "vertex"), plyfile.PlyElement.describe(face, "face")], text=True
    ).write(str(tmp_path / "ascii.ply"))
    cloud = read_ply(tmp_path / "ascii.ply")
    np.testing.assert_array_equal(cloud.points, [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(cloud.labels, [7])
    assert cloud.dropped_nonfinite == 2


def write_vertex(path, fields, rows):
    vertex = np.array(rows, dtype=fields)
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(str(path))


@pytest.mark.parametrize(
    ("fields", "rows", "message"),
    [
        ([("x", "f4"), ("y", "f4")], [(1, 2)], "vertex element lacks the 'z' property"),
        ([("x", "i4"), ("y", "f4"), ("z", "f4")], [(1, 2, 3)], "vertex 'x' must be float or double, got int32"),
        ([("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "f4")], [(1, 2, 3, 1.5)], "'label' must be an integer"),
        ([("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "i4")], [(1, 2, 3, 300)], r"labels must lie in \[0, 255\]"),
    ],
)
def test_bad_vertex_properties(tmp_path, fields, rows, message):
    write_vertex(tmp_path / "bad.ply", fields, rows)
    with pytest.raises(DatasetError, match=rf"bad\.ply: .*{message}"):
        read_ply(tmp_path / "bad.ply")


def test_no_vertex_element(tmp_path):
    edge = np.array([(0, 1)], dtype=[("vertex1", "i4"), ("vertex2", "i4")])
    plyfile.PlyData([plyfile.PlyElement.describe(edge, "edge")]).write(str(tmp_path / "e.ply"))
    with pytest.raises(DatasetError, match=r"e\.ply: PLY has no 'vertex' element \(elements: edge\)"):
        read_ply(tmp_path / "e.ply")


def test_missing_garbage_and_truncated_files(tmp_path):
    with pytest.raises(DatasetError, match=r"none\.ply: PLY file not found"):
        read_ply(tmp_path / "none.ply")
    (tmp_path / "junk.ply").write_bytes(b"\x00\x01 definitely not ply")
    with pytest.raises(DatasetError, match=r"junk\.ply: not a readable PLY file"):
        read_ply(tmp_path / "junk.ply")
    data = encode_ply(Cloud(stamp_ns=0, points=np.ones((100, 3), dtype=np.float32)))
    (tmp_path / "short.ply").write_bytes(data[:-50])
    with pytest.raises(DatasetError, match=r"short\.ply: not a readable PLY file"):
        read_ply(tmp_path / "short.ply")


@pytest.mark.parametrize(
    ("cloud", "message"),
    [
        (Cloud(0, np.zeros((4, 2), np.float32)), r"must have shape \(N, 3\), got \(4, 2\)"),
        (Cloud(0, np.zeros((4, 3), np.int32)), "must be floating point metres"),
        (Cloud(0, np.array([[0, 0, np.nan]], np.float32)), "1 non-finite points"),
        (Cloud(0, np.zeros((4, 3), np.float32), intensity=np.zeros(3, np.float32)), r"intensity must be .*\(4,\)"),
        (Cloud(0, np.zeros((2, 3), np.float32), labels=np.array([1, 256])), r"labels must lie in \[0, 255\]"),
    ],
)
def test_writer_refuses_bad_clouds(tmp_path, cloud, message):
    with pytest.raises(DatasetError, match=rf"out\.ply: .*{message}"):
        write_ply(tmp_path / "out.ply", cloud)
    assert list(tmp_path.iterdir()) == []
