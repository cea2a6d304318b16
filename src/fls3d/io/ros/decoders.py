"""The FLS message decoders: one table, message type -> decoder.

Adding an FLS message type is one module with a decode function plus one line in :data:`FLS_DECODERS`::

    FLS_DECODERS["my_msgs/msg/Fan"] = FlsDecoder(decode_my_fan, carries_fan=False, definitions={...})

A decoder turns one deserialised message into a uint8 fan image. It says whether the message carries its fan
geometry (``carries_fan``: ProjectedSonarImage's beams and range bins; otherwise the fan comes from the user's
``range_max`` / ``fls_hfov`` and the image size) and whether it may run on a thread pool (``threaded``: pure
functions of the message that release the GIL, such as PNG decoding; they must not touch the shared state).
``definitions`` holds the ``.msg`` text of types rosbags does not know, used when a bag carries no definitions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import FanGeometry
from fls3d.io.ros.images import (
    ProjectedFan,
    SonarLayout,
    beam_azimuths,
    beam_frame,
    decode_compressed_image,
    decode_image,
    render_fan,
    sonar_intensities,
)
from fls3d.io.ros.intensity import IntensityScaling
from fls3d.io.ros.messages import (
    ACOUSTIC_MSGS,
    COMPRESSED_IMAGE_TYPE,
    IMAGE_TYPE,
    LEGACY_PROJECTED_SONAR_TYPE,
    MARINE_ACOUSTIC_MSGS,
    PROJECTED_SONAR_TYPE,
)

__all__ = [
    "FLS_DECODERS",
    "DecodedFls",
    "FlsDecodeState",
    "FlsDecoder",
    "decode_compressed_message",
    "decode_image_message",
    "decode_projected_message",
    "decoder_definitions",
    "fls_types",
]


@dataclass
class FlsDecodeState:
    """What decoding one FLS stream shares between its messages: the options and the geometry seen so far.

    Attributes:
        fan_height: pixel height of fans drawn from beams and bins (``None``: one pixel per bin).
        layout: order of ProjectedSonarImage samples (``range-major`` or ``beam-major``).
        scaling: intensity scaling (:mod:`fls3d.io.ros.intensity`).
        fan: the first carried fan; later pings are drawn into it.
        lookups: pixel -> sample lookups per beam/bin geometry.
        geometry_changes: how many times the beams or bins changed after the first ping.
        frame_axes: FRD-from-native rotation of the FLS frame, read from the beam directions (``None`` for
            messages without beams).
    """

    fan_height: int | None = None
    layout: SonarLayout = "range-major"
    scaling: IntensityScaling = "auto"
    fan: FanGeometry | None = None
    lookups: dict[bytes, ProjectedFan] = field(default_factory=dict)
    geometry_changes: int = 0
    frame_axes: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class DecodedFls:
    """One decoded FLS message: the ``(H, W)`` uint8 fan image and, for messages that carry it, its fan."""

    image: NDArray[np.uint8]
    fan: FanGeometry | None = None


@dataclass(frozen=True)
class FlsDecoder:
    """One row of the decoder table (module docstring)."""

    decode: Callable[[Any, FlsDecodeState, str], DecodedFls]
    carries_fan: bool = False
    threaded: bool = False
    definitions: Mapping[str, str] = field(default_factory=dict)


def decode_image_message(message: Any, state: FlsDecodeState, where: str) -> DecodedFls:
    """``sensor_msgs/Image``: a drawn fan (8-bit as is, 16-bit by ``state.scaling``; colour to grey)."""
    image = decode_image(
        data=message.data,
        height=int(message.height),
        width=int(message.width),
        encoding=str(message.encoding),
        step=int(message.step),
        is_bigendian=bool(message.is_bigendian),
        where=where,
        scaling="linear" if state.scaling == "linear" else "percentile" if state.scaling == "auto" else state.scaling,
    )
    return DecodedFls(image)


def decode_compressed_message(message: Any, state: FlsDecodeState, where: str) -> DecodedFls:
    """``sensor_msgs/CompressedImage``: a drawn fan, PNG / JPEG / anything OpenCV decodes (thread-safe)."""
    del state  # threaded: must not touch the shared state
    return DecodedFls(decode_compressed_image(data=message.data, fmt=str(message.format), where=where))


def decode_projected_message(message: Any, state: FlsDecodeState, where: str) -> DecodedFls:
    """``(marine_)acoustic_msgs/ProjectedSonarImage``: beams x range bins drawn into a fan.

    The lookup (fan pixel -> nearest sample) is built once per beam/bin geometry; a ping with another geometry
    is drawn into the first ping's fan (counted in ``state.geometry_changes``). The FLS frame's axes are read
    from the first ping's beam directions (``state.frame_axes``).
    """
    directions = np.array([[d.x, d.y, d.z] for d in message.beam_directions], dtype=np.float64).reshape(-1, 3)
    ranges = np.asarray(message.ranges, dtype=np.float64).reshape(-1)
    key = directions.tobytes() + b"|" + ranges.tobytes()
    lookup = state.lookups.get(key)
    if lookup is None:
        azimuths = beam_azimuths(directions, where=f"{where} beam_directions")
        if state.lookups:
            state.geometry_changes += 1
        else:
            state.frame_axes = beam_frame(directions, where=f"{where} beam_directions")
        lookup = ProjectedFan.build(azimuths, ranges, fan=state.fan, height=state.fan_height, where=where)
        state.lookups[key] = lookup
        state.fan = state.fan or lookup.fan
    samples = sonar_intensities(message, ranges.size, directions.shape[0], where=where, layout=state.layout)
    return DecodedFls(render_fan(samples, lookup, scaling=state.scaling), lookup.fan)


FLS_DECODERS: dict[str, FlsDecoder] = {
    IMAGE_TYPE: FlsDecoder(decode_image_message),
    COMPRESSED_IMAGE_TYPE: FlsDecoder(decode_compressed_message, threaded=True),
    PROJECTED_SONAR_TYPE: FlsDecoder(decode_projected_message, carries_fan=True, definitions=MARINE_ACOUSTIC_MSGS),
    LEGACY_PROJECTED_SONAR_TYPE: FlsDecoder(decode_projected_message, carries_fan=True, definitions=ACOUSTIC_MSGS),
}
"""Message type (``pkg/msg/Name``) -> decoder. The one place FLS message types are known."""

_NO_DEFINITIONS: Final[Mapping[str, str]] = {}


def fls_types() -> tuple[str, ...]:
    """The FLS message types the table decodes, in table order."""
    return tuple(FLS_DECODERS)


def decoder_definitions() -> dict[str, str]:
    """Every ``.msg`` definition the table's rows bring (type name -> text)."""
    merged: dict[str, str] = dict(_NO_DEFINITIONS)
    for decoder in FLS_DECODERS.values():
        merged.update(decoder.definitions)
    return merged
