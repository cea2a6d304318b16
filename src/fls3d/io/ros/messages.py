"""The ROS message types fls3d reads, their definitions where rosbags lacks them, and the type stores."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys.store import Typestore

__all__ = [
    "CLOUD_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "FLS_TYPES",
    "IMAGE_TYPE",
    "MARINE_ACOUSTIC_MSGS",
    "PROJECTED_SONAR_TYPE",
    "TF_TYPE",
    "complete_typestore",
    "default_typestore",
    "make_typestore",
]

IMAGE_TYPE: Final = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE: Final = "sensor_msgs/msg/CompressedImage"
PROJECTED_SONAR_TYPE: Final = "marine_acoustic_msgs/msg/ProjectedSonarImage"
CLOUD_TYPE: Final = "sensor_msgs/msg/PointCloud2"
TF_TYPE: Final = "tf2_msgs/msg/TFMessage"
FLS_TYPES: Final = (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE, PROJECTED_SONAR_TYPE)


MARINE_ACOUSTIC_MSGS: Final[Mapping[str, str]] = {
    "marine_acoustic_msgs/msg/PingInfo": """\
# Information common to a single sonar ping.
float32 frequency        # centre frequency, Hz
float32 sound_speed      # speed of sound used, m/s
float32[] tx_beamwidths  # transmit beam widths, radians
float32[] rx_beamwidths  # receive beam widths, radians
""",
    "marine_acoustic_msgs/msg/SonarImageData": """\
# Sonar intensities, stored range-major: data[range_index][beam_index], beams vary fastest.
uint32 DTYPE_UINT8=0
uint32 DTYPE_INT8=1
uint32 DTYPE_UINT16=2
uint32 DTYPE_INT16=3
uint32 DTYPE_UINT32=4
uint32 DTYPE_INT32=5
uint32 DTYPE_UINT64=6
uint32 DTYPE_INT64=7
uint32 DTYPE_FLOAT32=8
uint32 DTYPE_FLOAT64=9
bool is_bigendian
uint32 dtype
uint32 beam_count
uint8[] data
""",
    "marine_acoustic_msgs/msg/ProjectedSonarImage": """\
# Imaging sonar data: beams with fixed directions, sampled at the same range bins.
std_msgs/Header header
marine_acoustic_msgs/PingInfo ping_info
# Unit vector of each beam centre in the sonar frame.
geometry_msgs/Vector3[] beam_directions
# Range of each sample bin, metres, increasing.
float32[] ranges
marine_acoustic_msgs/SonarImageData image
""",
}
"""``.msg`` definitions of ``marine_acoustic_msgs/ProjectedSonarImage`` and its dependencies (not in rosbags'
stores); used to decode bags that carry no embedded definitions, and to write test bags."""

# encoding -> (channels, bytes per channel, colour order for the grey conversion)
_TF_MESSAGE: Final = "geometry_msgs/TransformStamped[] transforms\n"

# --- typestore -----------------------------------------------------------------------------------------------


def make_typestore(*, ros1: bool = False) -> Typestore:
    """A rosbags typestore (ROS 1 Noetic or ROS 2 Humble) with :data:`MARINE_ACOUSTIC_MSGS` (and, for ROS 1,
    ``tf2_msgs/TFMessage``) registered; a fresh one on each call, so a caller may register more types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in MARINE_ACOUSTIC_MSGS.items():
        types.update(get_types_from_msg(text, name))
    if TF_TYPE not in store.fielddefs:  # rosbags' ROS 1 store has no tf2_msgs
        types.update(get_types_from_msg(_TF_MESSAGE, TF_TYPE))
    store.register(types)
    return store


@functools.lru_cache(maxsize=2)
def default_typestore(ros1: bool) -> Typestore:
    # Shared and only read from: building a store costs ~0.1 s, more than reading a small bag.
    return make_typestore(ros1=ros1)


def _type_closure(store: Typestore, msgtype: str) -> dict[str, Any]:
    """``msgtype`` and every type its fields use, as rosbags field definitions from ``store``."""
    found: dict[str, Any] = {}
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in found or name not in store.fielddefs:
            continue
        found[name] = store.fielddefs[name]
        stack: list[Any] = [found[name]]
        while stack:
            item = stack.pop()
            if isinstance(item, str):
                if item in store.fielddefs and item not in found:
                    pending.append(item)
            elif isinstance(item, tuple | list):
                stack.extend(item)
    return found


def complete_typestore(reader: AnyReader, msgtypes: Sequence[str]) -> None:
    # Types a bag does not define (ROS 2 bags without embedded definitions, or with only some of them) come
    # from the default store, so a bag with a ProjectedSonarImage topic but no definition for it still decodes.
    default = default_typestore(not reader.is2)
    missing: dict[str, Any] = {}
    for msgtype in msgtypes:
        if msgtype not in reader.typestore.fielddefs:
            closure = _type_closure(default, msgtype)
            missing.update({k: v for k, v in closure.items() if k not in reader.typestore.fielddefs})
    if missing:
        reader.typestore.register(missing)
