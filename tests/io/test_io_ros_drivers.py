"""What real drivers write: cloud conventions by driver, ProjectedSonarImage versions and layouts, intensity
scaling, FLS frame axes from the beams, unusable intensity fields, (0, 0, 0) points, the FLS decoder table."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fls3d.data import Cloud, Dataset, FlsPing
from fls3d.geometry import FanGeometry
from fls3d.io import DatasetError
from fls3d.io.ros import decoders
from fls3d.io.ros.decoders import DecodedFls, FlsDecoder, FlsDecodeState
from fls3d.io.ros.images import beam_azimuths, beam_frame, sonar_beam_count, sonar_intensities
from fls3d.io.ros.intensity import scale_intensity
from fls3d.io.ros.pointcloud import decode_pointcloud2
from fls3d.io.ros.writer import write_driver_bag
from fls3d.io.rosbag import cloud_convention_for, flip_cloud_convention, read_bag


@pytest.mark.parametrize(
    ("frame", "topic", "expected"),
    [
        ("sonar_frame", "/points", "FRD"),
        ("/sonar_link", "/points", "FRD"),
        ("base", "/sonar_point_cloud", "FRD"),
        ("sonar3d_frd", "/points", "FRD"),
        ("sonar3d_link", "/points", "FLU"),
        ("velodyne", "/velodyne_points", "FLU"),
    ],
)
def test_cloud_convention_follows_the_known_drivers(frame: str, topic: str, expected: str) -> None:
    convention, reason = cloud_convention_for(frame, topic)
    assert convention == expected
    assert reason
    assert cloud_convention_for(frame, topic, requested="flu")[0] == "FLU"
    assert cloud_convention_for(frame, topic, requested="frd")[0] == "FRD"


def _sonar_message(values: np.ndarray, count: object, *, layout: str = "range-major") -> SimpleNamespace:
    data = values if layout == "range-major" else values.T
    image = SimpleNamespace(dtype=2 if values.dtype == np.uint16 else 0, is_bigendian=False)
    if count is not None:
        image.beam_count = count
    return SimpleNamespace(image=SimpleNamespace(**vars(image), data=np.ascontiguousarray(data).view(np.uint8).ravel()))


def test_every_version_of_the_beam_count_and_both_layouts() -> None:
    values = np.arange(24, dtype=np.uint16).reshape(4, 6)  # 4 ranges x 6 beams
    for count in (None, 0, 6):
        message = _sonar_message(values, count)
        np.testing.assert_array_equal(sonar_intensities(message, 4, 6, where="m"), values)
    legacy = SimpleNamespace(image=SimpleNamespace(num_beams=6))
    assert sonar_beam_count(legacy.image) == 6
    beam_major = _sonar_message(values, 0, layout="beam-major")
    np.testing.assert_array_equal(sonar_intensities(beam_major, 4, 6, where="m", layout="beam-major"), values)
    with pytest.raises(DatasetError, match="beam_count 5 but 6 beam directions"):
        sonar_intensities(_sonar_message(values, 5), 4, 6, where="m")


def test_default_scaling_gives_a_usable_fan_on_oculus_like_16_bit_data() -> None:
    rng = np.random.default_rng(3)
    # Real Oculus 16-bit pings fill the low part of the range: noise of a few hundred counts, targets ~3000.
    ping = rng.gamma(2.0, 150.0, size=(600, 512)).astype(np.uint16)
    ping[200:230, 100:160] = rng.integers(2500, 4000, size=(30, 60), dtype=np.uint16)
    by_type_max = scale_intensity(ping, mode="linear")
    default = scale_intensity(ping)
    assert np.mean(by_type_max < 8) > 0.9  # the old reading: about all black
    assert np.mean(default < 8) < 0.2
    assert default[200:230, 100:160].mean() > 3 * default[300:, 300:].mean()
    assert scale_intensity(np.array([0, 100, 255], dtype=np.uint8)).tolist() == [0, 100, 255]
    decibels = np.linspace(-80.0, 0.0, 1000).astype(np.float32)
    scaled = scale_intensity(decibels)
    assert scaled[0] == 0
    assert scaled[-1] == 255
    assert np.all(np.diff(scaled.astype(int)) >= 0)
    assert scale_intensity(np.array([0.0, 0.5, 1.0]), mode="auto").tolist() == [0, 128, 255]
    logged = scale_intensity(ping, mode="log")
    assert np.mean(logged < 8) < 0.05


def test_apl_beams_give_the_frame_axes() -> None:
    azimuths = np.linspace(-1.0, 1.0, 9)
    apl = np.stack([np.zeros_like(azimuths), -np.sin(azimuths), np.cos(azimuths)], axis=1)  # z fwd, y port
    np.testing.assert_allclose(beam_azimuths(apl), azimuths, atol=1e-12)
    axes = beam_frame(apl)
    np.testing.assert_array_equal(axes, [[0, 0, 1], [0, -1, 0], [1, 0, 0]])  # x down, y port
    assert np.linalg.det(axes) == pytest.approx(1.0)
    flu = np.stack([np.cos(azimuths), -np.sin(azimuths), np.zeros_like(azimuths)], axis=1)
    np.testing.assert_array_equal(beam_frame(flu), np.diag([1.0, -1.0, -1.0]))
    # a starboard beam (positive azimuth) maps to positive FRD y
    np.testing.assert_allclose((axes @ apl[-1])[1], np.sin(azimuths[-1]))


def _field(name: str, offset: int, datatype: int, count: int = 1) -> SimpleNamespace:
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def test_unusable_intensity_is_skipped_and_zero_points_dropped() -> None:
    points = np.array([[1, 2, 3, 9], [0, 0, 0, 9], [4, 5, 6, 9], [0, 0, 0, 9]], dtype="<f4")
    fields = [_field("x", 0, 7), _field("y", 4, 7), _field("z", 8, 7), _field("intensity", 12, 42)]
    decoded = decode_pointcloud2(
        data=points.tobytes(), fields=fields, point_step=16, row_step=64, width=4, height=1, is_bigendian=False
    )
    np.testing.assert_array_equal(decoded.points, [[1, 2, 3], [4, 5, 6]])
    assert decoded.intensity is None
    assert decoded.dropped_zero == 2
    assert "unknown datatype 42" in decoded.intensity_skipped
    fields[3] = _field("intensity", 12, 7)
    kept = decode_pointcloud2(
        data=points.tobytes(), fields=fields, point_step=16, row_step=64, width=4, height=1, is_bigendian=False
    )
    np.testing.assert_array_equal(kept.intensity, [9, 9])


def _tiny_dataset() -> Dataset:
    fan = FanGeometry(height=40, n_beams=32, hfov=np.radians(90.0))
    rng = np.random.default_rng(0)
    pings = []
    for k in range(3):
        image = rng.integers(0, 256, size=fan.shape, dtype=np.uint8)
        image[~fan.fan_mask] = 0
        pings.append(FlsPing(stamp_ns=1_000_000_000 + k * 100_000_000, image=image))
    clouds = [
        Cloud(
            stamp_ns=1_000_000_000 + k * 200_000_000,
            points=np.vstack([rng.normal(size=(20, 3)), np.zeros((3, 3))]).astype(np.float32),
        )
        for k in range(2)
    ]
    return Dataset(fan=fan, pings=pings, clouds=clouds)


def test_driver_bag_reads_back_with_counts_and_convention(tmp_path: Path) -> None:
    data = _tiny_dataset()
    path = write_driver_bag(data, tmp_path / "bag", flavour="mcap", fls_style="projected")
    back = read_bag(path)
    assert back.provenance["cloud_convention"]["frame"] == "FRD"
    assert back.provenance["zero_points_dropped"] == 6
    assert back.provenance["fls_layout"] == "range-major"
    for got, want in zip(back.clouds, data.clouds, strict=True):
        np.testing.assert_array_equal(got.points, want.points[:20])
    assert back.fan.shape == data.fan.shape
    flipped = flip_cloud_convention(back)
    assert flipped.provenance["cloud_convention"]["frame"] == "FLU"
    np.testing.assert_array_equal(flipped.clouds[0].points[:, 1], -back.clouds[0].points[:, 1])
    with pytest.raises(DatasetError, match="already exists"):
        write_driver_bag(data, path)


def _decode_toy(message: object, state: FlsDecodeState, where: str) -> DecodedFls:
    del state, where
    pixels = np.asarray(message.pixels, dtype=np.uint8)  # type: ignore[attr-defined]
    return DecodedFls(pixels.reshape(int(message.rows), int(message.cols)))  # type: ignore[attr-defined]


TOY_TYPE = "toy_msgs/msg/Fan"
TOY_DEFINITION = "std_msgs/Header header\nuint32 rows\nuint32 cols\nuint8[] pixels\n"


def test_a_toy_fls_message_type_is_one_function_and_one_table_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The one line:
    monkeypatch.setitem(
        decoders.FLS_DECODERS, TOY_TYPE, FlsDecoder(_decode_toy, definitions={TOY_TYPE: TOY_DEFINITION})
    )
    from rosbags.rosbag2 import StoragePlugin, Writer

    from fls3d.io.ros.messages import make_typestore

    data = _tiny_dataset()
    store = make_typestore(definitions={TOY_TYPE: TOY_DEFINITION})
    types = store.types
    path = tmp_path / "toy"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        fls = writer.add_connection("/toy", TOY_TYPE, typestore=store)
        cloud_bag = tmp_path / "clouds"
        write_driver_bag(Dataset(fan=data.fan, pings=[], clouds=data.clouds), cloud_bag)
        for ping in data.pings:
            stamp = types["builtin_interfaces/msg/Time"](sec=ping.stamp_ns // 10**9, nanosec=ping.stamp_ns % 10**9)
            header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="toy")
            message = types[TOY_TYPE](header=header, rows=data.fan.height, cols=data.fan.w, pixels=ping.image.ravel())
            writer.write(fls, ping.stamp_ns, store.serialize_cdr(message, TOY_TYPE))
        clouds = writer.add_connection("/sonar_point_cloud", "sensor_msgs/msg/PointCloud2", typestore=store)
        from rosbags.highlevel import AnyReader

        with AnyReader([cloud_bag]) as reader:
            for _connection, stamp_ns, raw in reader.messages():
                writer.write(clouds, stamp_ns, raw)
    back = read_bag(path, range_max=data.fan.range_max)
    assert back.provenance["fls_topic"]["type"] == "toy_msgs/Fan"
    for got, want in zip(back.pings, data.pings, strict=True):
        np.testing.assert_array_equal(got.image, want.image)


def test_simulate_writes_a_sample_bag_that_calibrate_reads_directly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from fls3d.cli.app import main

    out = tmp_path / "sample"
    assert main(["simulate", str(out), "--frames", "3", "--format", "bag", "--seed", "4"]) == 0
    bag = out / "recording"
    back = read_bag(bag)
    assert back.provenance["fls_topic"]["type"] == "marine_acoustic_msgs/ProjectedSonarImage"
    assert back.provenance["cloud_topic"]["frame_id"] == "sonar_frame"
    assert len(back.clouds) == 3
    # Three realistic frames are too few for a verdict to pass: calibrate reads the bag and writes its result, and
    # its exit code follows the verdict (1 on fail).
    code = main(["calibrate", str(bag), "--out", str(tmp_path / "cal"), "--overlays", "0"])
    assert (tmp_path / "cal" / "calibration.toml").is_file()
    status = json.loads((tmp_path / "cal" / "calibration.json").read_text())["verdict"]["status"]
    assert code == (1 if status == "fail" else 0)
    capsys.readouterr()
    assert main(["extract", str(bag), "--out", str(tmp_path / "ds")]) == 0
    assert "cloud frame: FRD" in capsys.readouterr().out
    assert main(["info", str(bag)]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert "FRD: frame id 'sonar_frame'" in shown
    assert main(["info", str(bag), "--cloud-frame", "flu"]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert "FLU: --cloud-frame flu given" in shown


OLD_IMAGE_DATA = {
    "1.0.0": "bool is_bigendian\nuint32 dtype\nuint32 num_beams\nuint8[] data\n",
    "0.0.1": "bool is_bigendian\nuint32 dtype\nuint8[] data\n",
}


@pytest.mark.parametrize("version", sorted(OLD_IMAGE_DATA))
def test_a_ros1_bag_of_an_older_acoustic_msgs_decodes_as_recorded(tmp_path: Path, version: str) -> None:
    # The bag embeds its own (older) SonarImageData definition: num_beams in 1.0.0, no count before.
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from fls3d.io.ros.messages import ACOUSTIC_MSGS

    store = get_typestore(Stores.ROS1_NOETIC)
    definitions = dict(ACOUSTIC_MSGS) | {"acoustic_msgs/msg/SonarImageData": OLD_IMAGE_DATA[version]}
    types: dict[str, object] = {}
    for name, text in definitions.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)  # type: ignore[arg-type]
    t = store.types
    azimuths = np.linspace(-0.5, 0.5, 8)
    ranges = np.linspace(0.5, 5.0, 12).astype(np.float32)
    samples = np.arange(12 * 8, dtype=np.uint8).reshape(12, 8)
    path = tmp_path / f"old_{version}.bag"
    with Writer(path) as writer:
        fls = writer.add_connection("/oculus/sonar_image", "acoustic_msgs/msg/ProjectedSonarImage", typestore=store)
        cloud = writer.add_connection("/sonar_point_cloud", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k in range(2):
            stamp_ns = 1_000_000_000 + k * 100_000_000
            header = t["std_msgs/msg/Header"](
                seq=k, stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=k * 100_000_000), frame_id="oculus"
            )
            count = {"num_beams": 0} if version == "1.0.0" else {}
            image = t["acoustic_msgs/msg/SonarImageData"](is_bigendian=False, dtype=0, data=samples.ravel(), **count)
            vector = t["geometry_msgs/msg/Vector3"]
            message = t["acoustic_msgs/msg/ProjectedSonarImage"](
                header=header,
                ping_info=t["acoustic_msgs/msg/PingInfo"](
                    frequency=1.2e6,
                    sound_speed=1500.0,
                    tx_beamwidths=np.zeros(8, np.float32),
                    rx_beamwidths=np.zeros(8, np.float32),
                ),
                beam_directions=[vector(x=0.0, y=float(-np.sin(a)), z=float(np.cos(a))) for a in azimuths],
                ranges=ranges,
                image=image,
            )
            writer.write(fls, stamp_ns, store.serialize_ros1(message, "acoustic_msgs/msg/ProjectedSonarImage"))
            points = np.array([[2.0, 0.1, 0.3, 5.0]], dtype="<f4")
            field = t["sensor_msgs/msg/PointField"]
            cloud_message = t["sensor_msgs/msg/PointCloud2"](
                header=t["std_msgs/msg/Header"](seq=k, stamp=header.stamp, frame_id="sonar_link"),
                height=1,
                width=1,
                fields=[field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")],
                is_bigendian=False,
                point_step=16,
                row_step=16,
                data=points.view(np.uint8).ravel(),
                is_dense=True,
            )
            writer.write(cloud, stamp_ns, store.serialize_ros1(cloud_message, "sensor_msgs/msg/PointCloud2"))
    back = read_bag(path)
    assert len(back.pings) == 2
    assert back.provenance["fls_topic"]["type"] == "acoustic_msgs/ProjectedSonarImage"
    np.testing.assert_array_equal(back.clouds[0].points, points[:, :3])  # sonar_link: FRD, unchanged
    # the beam at the largest azimuth (starboard) is drawn right of the centre
    image = back.pings[0].image
    assert image[:, image.shape[1] // 2 + 1 :].max() > 0


@pytest.mark.parametrize("sample_type", ["uint16", "float32-db"])
def test_16_bit_and_db_pings_give_the_same_bright_mask_by_default(tmp_path: Path, sample_type: str) -> None:
    from fls3d.features import MaskSettings, bright_mask

    fan = FanGeometry(height=150, n_beams=128)
    rng = np.random.default_rng(5)
    pings = []
    for k in range(2):
        image = np.clip(rng.gamma(2.0, 12.0, size=fan.shape), 0, 255).astype(np.uint8)  # speckled seafloor
        image[40:55, 60 + 10 * k : 90 + 10 * k] = rng.integers(200, 231, size=(15, 30), dtype=np.uint8)  # a block
        image[~fan.fan_mask] = 0
        pings.append(FlsPing(stamp_ns=1_000_000_000 + k * 100_000_000, image=image))
    cloud = Cloud(stamp_ns=1_000_000_000, points=np.ones((4, 3), dtype=np.float32))
    data = Dataset(fan=fan, pings=pings, clouds=[cloud])
    base = read_bag(write_driver_bag(data, tmp_path / "u8"))
    path = write_driver_bag(data, tmp_path / sample_type, sample_type=sample_type)  # type: ignore[arg-type]
    wide = read_bag(path)
    by_type_max = read_bag(path, intensity_scaling="linear")
    inside = wide.fan.fan_mask
    settings = MaskSettings(percentile=97.0)  # a mask that holds the whole block
    for got, want, old in zip(wide.pings, base.pings, by_type_max.pings, strict=True):
        mine, theirs = bright_mask(got.image, wide.fan, settings), bright_mask(want.image, base.fan, settings)
        assert (mine & theirs).sum() / (mine | theirs).sum() > 0.9
        assert np.mean(got.image[inside] < 8) <= np.mean(want.image[inside] < 8) + 0.05  # as dark as 8-bit, no darker
        assert np.mean(old.image[inside] < 8) > 0.9  # what the type-max / [0, 1] reading gave


def test_a_republished_header_stamp_is_dropped_with_a_warning(tmp_path: Path) -> None:
    # a driver that republishes (or re-stamps) a ping: one stream holds one message per stamp, so the extracted
    # dataset stays readable (the native reader refuses repeated stamps)
    data = _tiny_dataset()
    repeated = FlsPing(stamp_ns=data.pings[1].stamp_ns, image=data.pings[2].image)
    twice = Dataset(fan=data.fan, pings=[data.pings[0], data.pings[1], repeated, data.pings[2]], clouds=data.clouds)
    back = read_bag(write_driver_bag(twice, tmp_path / "bag"))
    assert [ping.stamp_ns for ping in back.pings] == [ping.stamp_ns for ping in data.pings]
    np.testing.assert_array_equal(back.pings[1].image, read_bag(write_driver_bag(data, tmp_path / "b2")).pings[1].image)
    assert any("1 messages repeated an earlier header stamp" in line for line in back.provenance["warnings"])
