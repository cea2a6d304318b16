"""The ROS message types fls3d reads, their definitions where rosbags lacks them, and the type stores."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys.store import Typestore

__all__ = [
    "ACOUSTIC_MSGS",
    "CLOUD_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "IMAGE_TYPE",
    "LEGACY_PROJECTED_SONAR_TYPE",
    "MARINE_ACOUSTIC_MSGS",
    "PROJECTED_SONAR_TYPE",
    "PROJECTED_SONAR_TYPES",
    "TF_TYPE",
    "complete_typestore",
    "default_typestore",
    "make_typestore",
]

IMAGE_TYPE: Final = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE: Final = "sensor_msgs/msg/CompressedImage"
PROJECTED_SONAR_TYPE: Final = "marine_acoustic_msgs/msg/ProjectedSonarImage"
LEGACY_PROJECTED_SONAR_TYPE: Final = "acoustic_msgs/msg/ProjectedSonarImage"
"""The package's name before 2023 (hydrographic_msgs); the APL Oculus driver for ROS 1 publishes this one."""
PROJECTED_SONAR_TYPES: Final = (PROJECTED_SONAR_TYPE, LEGACY_PROJECTED_SONAR_TYPE)
CLOUD_TYPE: Final = "sensor_msgs/msg/PointCloud2"
TF_TYPE: Final = "tf2_msgs/msg/TFMessage"


_PING_INFO: Final = """\
# Information common to a single sonar ping.
float32 frequency
float32 sound_speed
float32[] tx_beamwidths
float32[] rx_beamwidths
"""

_SONAR_IMAGE_DATA: Final = """\
# Sonar intensities; every reference implementation stores them range-major (beams vary fastest).
bool is_bigendian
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
uint32 dtype
uint32 beam_count
uint8[] data
"""


def _projected(package: str) -> str:
    return f"""\
# Single scan from an imaging sonar: beams with fixed directions (z forward, x up in the package's comment),
# all sampled at the same range bins.
std_msgs/Header header
{package}/PingInfo ping_info
geometry_msgs/Vector3[] beam_directions
float32[] ranges
{package}/SonarImageData image
"""


def _package(package: str) -> dict[str, str]:
    return {
        f"{package}/msg/PingInfo": _PING_INFO,
        f"{package}/msg/SonarImageData": _SONAR_IMAGE_DATA,
        f"{package}/msg/ProjectedSonarImage": _projected(package),
    }


MARINE_ACOUSTIC_MSGS: Final[Mapping[str, str]] = _package("marine_acoustic_msgs")
"""``.msg`` definitions of ``marine_acoustic_msgs/ProjectedSonarImage`` and its dependencies (field names and order
of marine_acoustic_msgs 2.1.0, docs.ros.org); not in rosbags' stores; used to decode bags that carry no embedded
definitions, and to write bags."""

ACOUSTIC_MSGS: Final[Mapping[str, str]] = _package("acoustic_msgs")
"""The same messages under the package's former name ``acoustic_msgs`` (1.1.0 field names: ``beam_count``). A
bag's own embedded definitions take precedence, so the 1.0.0 ``num_beams`` and the pre-1.0.0 count-less
``SonarImageData`` decode as recorded."""

# encoding -> (channels, bytes per channel, colour order for the grey conversion)
_TF_MESSAGE: Final = "geometry_msgs/TransformStamped[] transforms\n"

# --- typestore -----------------------------------------------------------------------------------------------


def make_typestore(*, ros1: bool = False, definitions: Mapping[str, str] | None = None) -> Typestore:
    """A rosbags typestore (ROS 1 Noetic or ROS 2 Humble) with :data:`MARINE_ACOUSTIC_MSGS`, :data:`ACOUSTIC_MSGS`
    and the extra definitions of the FLS decoder table (and, for ROS 1,
    ``tf2_msgs/TFMessage``) registered, plus ``definitions`` (type name -> ``.msg`` text); a fresh one on each
    call, so a caller may register more types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in (dict(MARINE_ACOUSTIC_MSGS) | dict(ACOUSTIC_MSGS) | dict(definitions or {})).items():
        types.update(get_types_from_msg(text, name))
    if TF_TYPE not in store.fielddefs:  # rosbags' ROS 1 store has no tf2_msgs
        types.update(get_types_from_msg(_TF_MESSAGE, TF_TYPE))
    store.register(types)
    return store


def default_typestore(ros1: bool, definitions: Mapping[str, str] | None = None) -> Typestore:
    """The shared, read-only store of :func:`make_typestore` (cached per flavour and set of extra definitions)."""
    return _cached_store(ros1, tuple(sorted((definitions or {}).items())))


@functools.lru_cache(maxsize=8)
def _cached_store(ros1: bool, definitions: tuple[tuple[str, str], ...]) -> Typestore:
    # Building a store costs ~0.1 s, more than reading a small bag.
    return make_typestore(ros1=ros1, definitions=dict(definitions))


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


def complete_typestore(
    reader: AnyReader, msgtypes: Sequence[str], definitions: Mapping[str, str] | None = None
) -> None:
    # Types a bag does not define (ROS 2 bags without embedded definitions, or with only some of them) come
    # from the default store, so a bag with a ProjectedSonarImage topic but no definition for it still decodes.
    default = default_typestore(not reader.is2, definitions)
    missing: dict[str, Any] = {}
    for msgtype in msgtypes:
        if msgtype not in reader.typestore.fielddefs:
            closure = _type_closure(default, msgtype)
            missing.update({k: v for k, v in closure.items() if k not in reader.typestore.fielddefs})
    if missing:
        reader.typestore.register(missing)
