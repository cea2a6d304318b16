"""ROS bags to datasets: every bag format and message type, static transforms, and clear errors."""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _bagfixtures import (
    CLOUD_FRAME,
    CLOUD_TOPIC,
    FLS_FRAME,
    FLS_TOPIC,
    BagContent,
    BagKind,
    CloudLayout,
    FlsKind,
    bag_path,
    cloud_bytes,
    cloud_message,
    write_bag,
)

from fls3d.cli.app import main
from fls3d.geometry import Calibration, FanGeometry, frd_to_flu, make_pose
from fls3d.io import DatasetError
from fls3d.io.export import rigid_pose_frd
from fls3d.io.native import read_native
from fls3d.io.rosbag import (
    DEFAULT_IMAGE_RANGE_MAX,
    ProjectedFan,
    beam_azimuths,
    decode_image,
    decode_pointcloud2,
    drop_unpaired,
    is_bag,
    list_bag_topics,
    read_bag,
    render_fan,
)

BagFactory = Callable[..., BagContent]


@pytest.fixture(scope="session")
def bag(tmp_path_factory: pytest.TempPathFactory) -> BagFactory:
    """Writes each distinct fixture bag once per session and hands back its content."""
    directory = tmp_path_factory.mktemp("bags")
    cache: dict[str, BagContent] = {}

    def get(kind: BagKind = "mcap", **options: object) -> BagContent:
        key = repr((kind, sorted(options.items(), key=lambda item: item[0])))
        if key not in cache:
            name = f"bag{len(cache)}"
            cache[key] = write_bag(bag_path(directory, name, kind), kind=kind, **options)  # type: ignore[arg-type]
        return cache[key]

    return get


KINDS: list[BagKind] = ["ros1", "sqlite3", "mcap"]
FLS_KINDS: list[FlsKind] = ["image", "compressed", "projected"]


def assert_clouds_equal(content: BagContent, clouds: list) -> None:  # type: ignore[type-arg]
    assert [c.stamp_ns for c in clouds] == content.cloud_stamps
    for cloud, expected, intensity, dropped in zip(
        clouds, content.clouds_frd, content.intensity, content.dropped, strict=True
    ):
        assert cloud.points.dtype == np.float32
        np.testing.assert_array_equal(cloud.points, expected)
        assert cloud.dropped_nonfinite == dropped
        if intensity is None:
            assert cloud.intensity is None
        else:
            np.testing.assert_array_equal(cloud.intensity, intensity)


@pytest.mark.parametrize("fls", FLS_KINDS)
@pytest.mark.parametrize("kind", KINDS)
def test_every_bag_format_and_fls_type_is_recovered_exactly(bag: BagFactory, kind: BagKind, fls: FlsKind) -> None:
    content = bag(kind, fls=fls)
    data = read_bag(content.path, range_max=4.0)
    assert data.kind == "bag"
    assert [p.stamp_ns for p in data.pings] == content.fls_stamps
    if fls == "projected":
        assert content.azimuths is not None
        assert content.ranges is not None
        lookup = ProjectedFan.build(content.azimuths, content.ranges)
        assert data.fan == lookup.fan
        for ping, values in zip(data.pings, content.intensities, strict=True):
            np.testing.assert_array_equal(ping.image, render_fan(values, lookup))
        assert data.provenance["warnings"] == [
            "range_max is ignored for ProjectedSonarImage topics: their range bins fix the fan"
        ]
    else:
        assert data.fan.shape == content.images[0].shape
        assert data.fan.range_max == 4.0
        for ping, image in zip(data.pings, content.images, strict=True):
            np.testing.assert_array_equal(ping.image, image)
        assert data.provenance["warnings"] == []
    assert_clouds_equal(content, list(data.clouds))
    assert data.provenance["fls_topic"]["name"] == FLS_TOPIC
    assert data.provenance["cloud_topic"] == {
        "name": CLOUD_TOPIC,
        "type": "sensor_msgs/PointCloud2",
        "frame_id": CLOUD_FRAME,
        "convention": "FLU->FRD",
    }


@pytest.mark.parametrize("layout", ["xyzi32", "xyz64_be_padded", "organised_nan"])
def test_pointcloud_layouts_are_recovered_exactly(bag: BagFactory, layout: CloudLayout) -> None:
    content = bag("mcap", layout=layout)
    data = read_bag(content.path)
    assert_clouds_equal(content, list(data.clouds))
    if layout == "organised_nan":
        assert data.provenance["nonfinite_points_dropped"] == sum(content.dropped) > 0


def test_projected_fan_draws_the_nearest_sample() -> None:
    rng = np.random.default_rng(2)
    azimuths = np.sort(rng.uniform(-0.9, 0.9, size=12))  # not evenly spaced
    ranges = np.linspace(0.5, 3.0, 15)
    lookup = ProjectedFan.build(azimuths[::-1].copy(), ranges, height=60)  # beams stored starboard to port
    values = rng.integers(0, 256, size=(15, 12), dtype=np.uint8)
    image = render_fan(values, lookup)
    fan = lookup.fan
    rows, cols = np.divmod(lookup.pixels, fan.w)
    r, a = fan.pixel_to_polar(cols + 0.5, rows + 0.5)
    nearest_beam = np.argmin(np.abs(a[:, None] - azimuths[::-1][None, :]), axis=1)
    nearest_bin = np.argmin(np.abs(r[:, None] - ranges[None, :]), axis=1)
    np.testing.assert_array_equal(image.reshape(-1)[lookup.pixels], values[nearest_bin, nearest_beam])
    outside = np.ones(fan.height * fan.w, dtype=bool)
    outside[lookup.pixels] = False
    assert not image.reshape(-1)[outside].any()
    # The fan just covers the beams and bins.
    step = np.median(np.diff(azimuths))
    assert fan.hfov == pytest.approx(2 * (np.abs(azimuths).max() + step / 2))
    assert fan.range_max == pytest.approx(3.0 + (ranges[1] - ranges[0]) / 2)


def test_projected_intensity_types_are_scaled_to_uint8() -> None:
    lookup = ProjectedFan.build(np.linspace(-0.5, 0.5, 4), np.linspace(1.0, 2.0, 4), height=20)
    full = render_fan(np.full((4, 4), 65535, dtype=np.uint16), lookup)
    assert set(np.unique(full[full > 0])) == {255}
    half = render_fan(np.full((4, 4), 0.5, dtype=np.float32), lookup)
    assert set(np.unique(half[half > 0])) == {128}
    negative = render_fan(np.full((4, 4), -3, dtype=np.int16), lookup)
    assert not negative.any()


@pytest.mark.parametrize(
    ("vectors", "name"),
    [
        (lambda a: np.stack([np.cos(a), -np.sin(a), 0 * a], axis=1), "REP-103 x forward, y left"),
        (lambda a: np.stack([0 * a, -np.sin(a), np.cos(a)], axis=1), "z forward, y left (sonar_image_proc)"),
        (lambda a: np.stack([np.sin(a), 0 * a, np.cos(a)], axis=1), "optical: z forward, x right"),
    ],
)
def test_beam_azimuths_are_starboard_positive_in_each_convention(vectors: Callable, name: str) -> None:  # type: ignore[type-arg]
    azimuths = np.linspace(-1.1, 1.1, 9)
    np.testing.assert_allclose(beam_azimuths(vectors(azimuths)), azimuths, atol=1e-12, err_msg=name)


def test_beam_azimuths_refuse_bad_directions() -> None:
    with pytest.raises(DatasetError, match="at least 2"):
        beam_azimuths(np.zeros((1, 3)))
    with pytest.raises(DatasetError, match="same side"):
        beam_azimuths(np.array([[1.0, 0.1, 0.0], [-1.0, 0.2, 0.0], [1.0, -0.1, 0.0]]))


def test_static_transform_chain_gives_the_initial_theta(bag: BagFactory) -> None:
    theta = Calibration(dy=-0.2645, psi=0.03)
    pose_flu = frd_to_flu(rigid_pose_frd(theta))  # 3D sonar in the FLS frame, ROS FLU
    base_to_fls = make_pose([0.8, 0.1, -0.3], roll=0.05, pitch=0.2, yaw=-0.4)
    transforms = [
        ("base_link", FLS_FRAME, base_to_fls),
        ("base_link", CLOUD_FRAME, base_to_fls @ pose_flu),
        ("base_link", "camera", make_pose([1.0, 0.0, 0.0])),
    ]
    content = bag("ros1", transforms=tuple(transforms))
    data = read_bag(content.path)
    guess = data.provenance["initial_theta"]
    assert guess["dy"] == pytest.approx(theta.dy, abs=1e-9)
    assert guess["psi"] == pytest.approx(theta.psi, abs=1e-9)
    assert (guess["radius_scale"], guess["az_scale"]) == (1.0, 1.0)
    tf = data.provenance["tf_static"]
    assert tf["chain"] == [FLS_FRAME, "base_link", CLOUD_FRAME]
    assert tf["dropped_by_model"] == pytest.approx(
        {"dx_m": 0.0, "dz_m": 0.0, "roll_rad": 0.0, "pitch_rad": 0.0}, abs=1e-9
    )


def test_a_direct_static_transform_with_lateral_offset_and_yaw(bag: BagFactory) -> None:
    # The 3D sonar 0.3 m to port of the FLS (FLU y = +0.3) and yawed 5 deg to port (FLU yaw +5 deg):
    # in FRD that is dy = -0.3 and psi = -5 deg.
    pose = make_pose([0.1, 0.3, 0.0], yaw=math.radians(5.0))
    content = bag("sqlite3", transforms=((FLS_FRAME, CLOUD_FRAME, pose),))
    guess = read_bag(content.path).provenance["initial_theta"]
    assert guess["dy"] == pytest.approx(-0.3, abs=1e-12)
    assert guess["psi"] == pytest.approx(math.radians(-5.0), abs=1e-12)


def test_frd_frames_are_not_converted(bag: BagFactory) -> None:
    content = bag("mcap", cloud_frame="sonar3d_frd")
    data = read_bag(content.path)
    # The fixture wrote FLU coordinates; read as FRD they come back with y and z negated.
    for cloud, expected in zip(data.clouds, content.clouds_frd, strict=True):
        np.testing.assert_array_equal(cloud.points, expected * np.array([1, -1, -1], dtype=np.float32))
    assert data.provenance["cloud_topic"]["convention"] == "FRD"
    forced = read_bag(content.path, cloud_convention="flu")
    assert_clouds_equal(content, list(forced.clouds))


def test_image_range_default_warns_and_mirror_flips(bag: BagFactory) -> None:
    content = bag("mcap", fls="compressed")
    data = read_bag(content.path, fls_mirror=True, fls_hfov=math.radians(100.0))
    assert data.fan.range_max == DEFAULT_IMAGE_RANGE_MAX
    assert math.degrees(data.fan.hfov) == pytest.approx(100.0)
    assert any("display range of 6 m" in w for w in data.provenance["warnings"])
    for ping, image in zip(data.pings, content.images, strict=True):
        np.testing.assert_array_equal(ping.image, image[:, ::-1])


def test_max_gap_drops_unpaired_messages(bag: BagFactory) -> None:
    content = bag("mcap")
    whole = read_bag(content.path)
    assert (len(whole.pings), len(whole.clouds)) == (5, 3)
    # Clouds at 20, 220, 420 ms; pings every 100 ms from 0: each cloud is 20 ms from a ping, pings 300 is 80 ms away.
    trimmed = read_bag(content.path, max_gap_s=0.05)
    assert [p.stamp_ns - content.fls_stamps[0] for p in trimmed.pings] == [0, 200_000_000, 400_000_000]
    assert len(trimmed.clouds) == 3
    assert any("dropped 2 FLS" in w for w in trimmed.provenance["warnings"])
    with pytest.raises(DatasetError, match="no cloud has an FLS ping within"):
        drop_unpaired(whole, max_gap_s=0.001)


def test_ambiguous_and_missing_topics_are_listed(bag: BagFactory) -> None:
    content = bag("mcap", extra_clouds=("/sonar3d/points_filtered",))
    with pytest.raises(DatasetError, match="2 candidate 3D-sonar topics") as error:
        read_bag(content.path)
    assert "/sonar3d/points_filtered" in str(error.value)
    assert "--cloud-topic" in str(error.value)
    chosen = read_bag(content.path, cloud_topic="/sonar3d/points_filtered")
    assert chosen.provenance["cloud_topic"]["name"] == "/sonar3d/points_filtered"
    with pytest.raises(DatasetError, match="no topic '/nope'"):
        read_bag(content.path, cloud_topic="/nope", fls_topic=FLS_TOPIC)
    with pytest.raises(DatasetError, match="holds sensor_msgs/PointCloud2; FLS needs"):
        read_bag(content.path, fls_topic=CLOUD_TOPIC, cloud_topic=CLOUD_TOPIC)
    names = [t.name for t in list_bag_topics(content.path)]
    assert names == [FLS_TOPIC, CLOUD_TOPIC, "/sonar3d/points_filtered"]


def test_truncated_bags_fail_with_the_file_name(bag: BagFactory, tmp_path: Path) -> None:
    for kind in ("ros1", "mcap", "sqlite3"):
        content = bag(kind)
        source = content.path if kind == "ros1" else next(content.path.glob("*.mcap" if kind == "mcap" else "*.db3"))
        cut = tmp_path / f"cut_{kind}{source.suffix}"
        data = source.read_bytes()
        cut.write_bytes(data[: len(data) // 2])
        with pytest.raises(DatasetError, match=rf"cut_{kind}"):
            read_bag(cut)


def test_missing_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="file not found"):
        read_bag(tmp_path / "missing.bag")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert not is_bag(text)
    with pytest.raises(DatasetError, match="not a bag"):
        read_bag(text)
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(DatasetError, match=r"fake\.bag: cannot open the bag"):
        read_bag(fake)


def test_settings_are_checked() -> None:
    for options, message in (
        ({"range_max": -1.0}, "range_max"),
        ({"fls_hfov": 7.0}, "fls_hfov"),
        ({"fan_height": 1}, "fan_height"),
        ({"max_gap_s": -0.1}, "max_gap_s"),
        ({"cloud_convention": "ned"}, "cloud_convention"),
    ):
        with pytest.raises(DatasetError, match=message):
            read_bag("anything.bag", **options)  # type: ignore[arg-type]


def _fields(*specs: tuple[str, int, int]) -> list[SimpleNamespace]:
    return [SimpleNamespace(name=n, offset=o, datatype=d, count=1) for n, o, d in specs]


def test_pointcloud_without_xyz_or_with_integer_xyz_is_refused() -> None:
    with pytest.raises(DatasetError, match="no z field"):
        decode_pointcloud2(
            data=b"\x00" * 16, fields=_fields(("x", 0, 7), ("y", 4, 7)), point_step=8, row_step=16, width=2,
            height=1, is_bigendian=False, where="cloud 3",
        )  # fmt: skip
    with pytest.raises(DatasetError, match="field x is INT16"):
        decode_pointcloud2(
            data=b"\x00" * 12, fields=_fields(("x", 0, 3), ("y", 4, 7), ("z", 8, 7)), point_step=12, row_step=12,
            width=1, height=1, is_bigendian=False,
        )  # fmt: skip
    with pytest.raises(DatasetError, match="overruns point_step"):
        decode_pointcloud2(
            data=b"\x00" * 12, fields=_fields(("x", 0, 7), ("y", 4, 7), ("z", 8, 8)), point_step=12, row_step=12,
            width=1, height=1, is_bigendian=False,
        )  # fmt: skip
    with pytest.raises(DatasetError, match="data holds 11 bytes"):
        decode_pointcloud2(
            data=b"\x00" * 11, fields=_fields(("x", 0, 7), ("y", 4, 7), ("z", 8, 7)), point_step=12, row_step=12,
            width=1, height=1, is_bigendian=False,
        )  # fmt: skip


def test_pointcloud_decoding_matches_the_layout_in_memory() -> None:
    rng = np.random.default_rng(4)
    points = rng.normal(size=(7, 3)).astype(np.float32)
    intensity = rng.integers(0, 60000, size=7).astype(np.float32)
    for layout in ("xyzi32", "xyz64_be_padded", "organised_nan"):
        data, fields, point_step, row_step, width, height, big = cloud_bytes(points, intensity, layout)  # type: ignore[arg-type]
        decoded = decode_pointcloud2(
            data=data,
            fields=[SimpleNamespace(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
            point_step=point_step,
            row_step=row_step,
            width=width,
            height=height,
            is_bigendian=big,
        )
        np.testing.assert_array_equal(decoded.points, points)
        assert decoded.dropped_nonfinite == width * height - 7


def test_image_encodings_and_row_padding() -> None:
    rng = np.random.default_rng(6)
    grey = rng.integers(0, 256, size=(5, 6), dtype=np.uint8)
    padded = np.zeros((5, 8), dtype=np.uint8)
    padded[:, :6] = grey
    args = {"height": 5, "width": 6, "is_bigendian": False}
    np.testing.assert_array_equal(decode_image(data=padded.reshape(-1), encoding="mono8", step=8, **args), grey)
    colour = np.repeat(grey[:, :, None], 3, axis=2)
    np.testing.assert_array_equal(decode_image(data=colour.reshape(-1), encoding="bgr8", step=18, **args), grey)
    wide = (grey.astype(">u2") << 8) | 0x7F
    np.testing.assert_array_equal(
        decode_image(data=wide.astype(">u2").tobytes(), encoding="mono16", step=12, **{**args, "is_bigendian": True}),
        grey,
    )
    with pytest.raises(DatasetError, match="unsupported image encoding 'yuv422'"):
        decode_image(data=b"", encoding="yuv422", step=12, **args)
    with pytest.raises(DatasetError, match="holds 29 bytes"):
        decode_image(data=grey.reshape(-1)[:29], encoding="mono8", step=6, **args)


def test_changing_image_sizes_are_refused(tmp_path: Path) -> None:
    first = write_bag(tmp_path / "a", kind="mcap", fan=FanGeometry(height=30), n_pings=2)
    assert len(read_bag(first.path).pings) == 2
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from fls3d.io.rosbag import make_typestore

    store = make_typestore()
    mixed = tmp_path / "mixed"
    with AnyReader([first.path]) as reader, Writer(mixed, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for connection, stamp, raw in reader.messages():
            if connection.topic not in connections:
                connections[connection.topic] = writer.add_connection(
                    connection.topic, connection.msgtype, typestore=store
                )
            writer.write(connections[connection.topic], stamp, raw)
        image = store.types["sensor_msgs/msg/Image"]
        header = store.types["std_msgs/msg/Header"]
        stamp_type = store.types["builtin_interfaces/msg/Time"]
        odd = image(
            header=header(stamp=stamp_type(sec=1_700_000_001, nanosec=0), frame_id=FLS_FRAME),
            height=4, width=4, encoding="mono8", is_bigendian=0, step=4, data=np.zeros(16, dtype=np.uint8),
        )  # fmt: skip
        writer.write(connections[FLS_TOPIC], 1_700_000_001_000_000_000, store.serialize_cdr(odd, image.__msgtype__))
    with pytest.raises(DatasetError, match="image is 4 x 4 px, the first was"):
        read_bag(mixed)


def test_cli_extract_writes_a_native_dataset(
    bag: BagFactory, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The ProjectedSonarImage frame is the APL driver's (z forward, x down, y port: its beams say so), the cloud
    # frame FLU; the wanted FRD pose is dy -0.25 m, psi 0.02 rad.
    fls_axes = np.eye(4)
    fls_axes[:3, :3] = [[0, 0, 1], [0, -1, 0], [1, 0, 0]]
    pose = fls_axes.T @ make_pose([0.0, -0.25, 0.0], yaw=0.02) @ np.diag([1.0, -1.0, -1.0, 1.0])
    content = bag("mcap", fls="projected", transforms=((FLS_FRAME, CLOUD_FRAME, pose),))
    out = tmp_path / "extracted"
    assert main(["extract", str(content.path), "--out", str(out), "--max-gap", "0.5"]) == 0
    printed = capsys.readouterr().out
    assert "5 FLS images, 3 clouds" in printed
    assert "initial guess from /tf_static" in printed
    back = read_native(out)
    direct = read_bag(content.path)
    assert back.fan == direct.fan
    for a, b in zip(back.pings, direct.pings, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
    assert_clouds_equal(content, list(back.clouds))
    assert back.provenance["initial_theta"]["dy"] == pytest.approx(-0.25)
    assert back.provenance["initial_theta"]["psi"] == pytest.approx(0.02)
    assert back.provenance["tf_static"]["chain"] == [FLS_FRAME, CLOUD_FRAME]
    shutil.rmtree(out)
    assert main(["extract", str(content.path), "--out", str(out), "--cloud-topic", "/none"]) == 2
    assert "no topic '/none'" in capsys.readouterr().err
    assert not out.exists()


def test_a_bag_without_message_definitions_uses_the_built_in_ones(tmp_path: Path) -> None:
    # ROS 2 Humble's sqlite3 bags carry no message definitions; ProjectedSonarImage then comes from fls3d's text.
    import sqlite3

    content = write_bag(tmp_path / "humble", kind="sqlite3", fls="projected", n_pings=2, n_clouds=1)
    database = sqlite3.connect(next(content.path.glob("*.db3")))
    database.execute("DELETE FROM message_definitions")
    database.commit()
    database.close()
    data = read_bag(content.path)
    assert len(data.pings) == 2
    assert_clouds_equal(content, list(data.clouds))


def test_a_foreign_definition_of_the_sonar_message_is_named(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    name = "marine_acoustic_msgs/msg/ProjectedSonarImage"
    store.register(get_types_from_msg("std_msgs/Header header\nfloat32[] intensities\n", name))
    header = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=1_700_000_000, nanosec=0), frame_id=FLS_FRAME
    )
    path = tmp_path / "foreign"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(FLS_TOPIC, name, typestore=store)
        message = store.types[name](header=header, intensities=np.zeros(3, dtype=np.float32))
        writer.write(connection, 1, store.serialize_cdr(message, name))
        cloud_connection = writer.add_connection(CLOUD_TOPIC, "sensor_msgs/msg/PointCloud2", typestore=store)
        payload = cloud_bytes(np.zeros((2, 3), dtype=np.float32), np.zeros(2, dtype=np.float32), "xyzi32")
        cloud = cloud_message(store, header, payload)
        writer.write(cloud_connection, 2, store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
    expected = r"/fls message 0: the message lacks a field .*beam_directions.*ProjectedSonarImage differs"
    with pytest.raises(DatasetError, match=expected):
        read_bag(path)
