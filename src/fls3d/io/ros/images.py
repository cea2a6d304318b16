"""FLS images from ROS messages: Image and CompressedImage fans, and ProjectedSonarImage rendered to a fan."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fls3d.geometry import FanGeometry, GeometryError
from fls3d.io.errors import DatasetError
from fls3d.io.ros.intensity import IntensityScaling, scale_intensity

__all__ = [
    "MAX_RENDER_HEIGHT",
    "SONAR_LAYOUTS",
    "ProjectedFan",
    "SonarLayout",
    "beam_azimuths",
    "beam_frame",
    "decode_compressed_image",
    "decode_image",
    "render_fan",
    "sonar_beam_count",
    "sonar_intensities",
]

_IMAGE_ENCODINGS: Final[Mapping[str, tuple[int, int, int | None]]] = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "mono16": (1, 2, None),
    "16uc1": (1, 2, None),
    "bgr8": (3, 1, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, 1, cv2.COLOR_RGB2GRAY),
    "8uc3": (3, 1, cv2.COLOR_BGR2GRAY),
    "bgra8": (4, 1, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, 1, cv2.COLOR_RGBA2GRAY),
    "8uc4": (4, 1, cv2.COLOR_BGRA2GRAY),
}

_SONAR_DTYPES: Final[Mapping[int, str]] = {
    0: "u1",
    1: "i1",
    2: "u2",
    3: "i2",
    4: "u4",
    5: "i4",
    6: "u8",
    7: "i8",
    8: "f4",
    9: "f8",
}

MAX_RENDER_HEIGHT: Final = 4096

SonarLayout = Literal["range-major", "beam-major"]
SONAR_LAYOUTS: Final = ("range-major", "beam-major")


# --- images --------------------------------------------------------------------------------------------------


def _grey_from_array(
    array: NDArray[Any], conversion: int | None, *, where: str, scaling: IntensityScaling = "linear"
) -> NDArray[np.uint8]:
    if array.dtype == np.uint16:
        array = (array >> 8).astype(np.uint8) if scaling == "linear" else scale_intensity(array, mode=scaling)
    elif array.dtype != np.uint8:
        raise DatasetError(f"{where}: unsupported pixel depth {array.dtype} (need 8 or 16 bit)")
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 3:
        if conversion is None:
            conversion = cv2.COLOR_BGR2GRAY if array.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        array = cv2.cvtColor(np.ascontiguousarray(array), conversion)
    return np.ascontiguousarray(array, dtype=np.uint8)


def decode_image(
    *,
    data: Any,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: int | bool,
    where: str = "image",
    scaling: IntensityScaling = "linear",
) -> NDArray[np.uint8]:
    """A ``sensor_msgs/Image`` as an ``(height, width)`` uint8 grey image.

    Encodings: ``mono8``/``8UC1`` (as is), ``mono16``/``16UC1`` (high byte with ``scaling="linear"``, else
    :func:`fls3d.io.ros.intensity.scale_intensity`), ``bgr8``/``rgb8``/``8UC3`` and
    ``bgra8``/``rgba8``/``8UC4`` (OpenCV's luma, exact for grey pictures with equal channels). ``step`` is the row
    stride in bytes (rows may be padded).

    Raises:
        DatasetError: an unsupported encoding, or a data size that does not match (``where`` names the message).
    """
    key = encoding.strip().lower()
    if key not in _IMAGE_ENCODINGS:
        raise DatasetError(
            f"{where}: unsupported image encoding {encoding!r} (supported: mono8, mono16, 8UC1, 16UC1, bgr8, rgb8, "
            "bgra8, rgba8, 8UC3, 8UC4)"
        )
    channels, depth, conversion = _IMAGE_ENCODINGS[key]
    row_bytes = width * channels * depth
    if height < 1 or width < 1 or step < row_bytes:
        raise DatasetError(f"{where}: image {width} x {height} with step {step} < {row_bytes} bytes per row")
    raw = np.frombuffer(memoryview(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    raw = raw.reshape(-1).view(np.uint8)
    if raw.size < step * (height - 1) + row_bytes:
        raise DatasetError(f"{where}: image data holds {raw.size} bytes, {width} x {height} {encoding} needs more")
    rows = np.lib.stride_tricks.as_strided(raw, shape=(height, row_bytes), strides=(step, 1))
    if depth == 2:
        dtype = np.dtype(">u2" if is_bigendian else "<u2")
        pixels: NDArray[Any] = np.ascontiguousarray(rows).view(dtype).astype(np.uint16)
    else:
        pixels = rows
    return _grey_from_array(pixels.reshape(height, width, channels), conversion, where=where, scaling=scaling)


def decode_compressed_image(*, data: Any, fmt: str, where: str = "image") -> NDArray[np.uint8]:
    """A ``sensor_msgs/CompressedImage`` (PNG, JPEG, ... anything OpenCV decodes) as a uint8 grey image.

    Colour images are converted with OpenCV's luma (decoded images are BGR); 16-bit ones keep their high byte.

    Raises:
        DatasetError: ``compressedDepth`` images or data OpenCV cannot decode.
    """
    if "compresseddepth" in fmt.replace(" ", "").lower():
        raise DatasetError(f"{where}: compressedDepth images ({fmt!r}) are depth maps, not sonar fans")
    buffer = np.frombuffer(memoryview(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    decoded = cv2.imdecode(buffer.reshape(-1).view(np.uint8), cv2.IMREAD_UNCHANGED) if buffer.size else None
    if decoded is None:
        raise DatasetError(f"{where}: cannot decode the compressed image (format {fmt!r}, {buffer.size} bytes)")
    return _grey_from_array(decoded, None, where=where)


# --- projected sonar images ----------------------------------------------------------------------------------


def _beam_axes(vectors: NDArray[np.float64], *, where: str) -> tuple[int, float, int, float]:
    """``(forward axis, its sign, lateral axis, sign of starboard along it)`` of a set of beam directions."""
    if vectors.ndim != 2 or vectors.shape[1] != 3 or vectors.shape[0] < 2:
        raise DatasetError(f"{where}: need at least 2 beam direction vectors of 3 components, got {vectors.shape}")
    if not np.all(np.isfinite(vectors)):
        raise DatasetError(f"{where}: non-finite beam directions")
    forward = int(np.argmax(np.abs(vectors.mean(axis=0))))
    sign = float(np.sign(vectors[:, forward].mean()))
    if sign == 0 or np.any(np.sign(vectors[:, forward]) != sign):
        raise DatasetError(f"{where}: the beams do not all point to the same side of the sonar")
    others = [axis for axis in range(3) if axis != forward]
    lateral = max(others, key=lambda axis: float(np.ptp(vectors[:, axis])))
    # Right-handed ROS frames: +y is port for a forward x (REP-103) and for a forward z with lateral y (the APL
    # driver: z forward, x down, y port); +x is starboard for a forward z with lateral x (camera optical frame).
    starboard = 1.0 if (forward == 2 and lateral == 0) else -1.0
    return forward, sign, lateral, starboard


def beam_azimuths(directions: NDArray[np.float64], *, where: str = "beam_directions") -> NDArray[np.float64]:
    """Azimuth of each beam in radians, starboard positive, from its direction vector.

    The forward axis is the axis the beams point along on average, the lateral axis the one of the two others
    along which they spread. The sign follows right-handed ROS frames: for a forward ``x`` (REP-103 FLU) or
    forward ``z`` with lateral ``y`` (the APL Oculus driver and sonar_image_proc: z forward, x down, y port),
    ``+y`` is port, so ``azimuth = atan2(-y, forward)``; for forward ``z`` with lateral ``x`` (camera optical
    frame), ``+x`` is starboard, so ``azimuth = atan2(x, z)``.

    Args:
        directions: ``(B, 3)`` beam direction vectors (need not be unit length).

    Raises:
        DatasetError: no beams, non-finite vectors, or beams that do not share a forward axis.
    """
    vectors = np.asarray(directions, dtype=np.float64)
    forward, sign, lateral, starboard = _beam_axes(vectors, where=where)
    azimuths: NDArray[np.float64] = np.arctan2(starboard * vectors[:, lateral], sign * vectors[:, forward])
    return azimuths


def beam_frame(directions: NDArray[np.float64], *, where: str = "beam_directions") -> NDArray[np.float64]:
    """The FRD axes of the FLS frame, read from its beam directions: ``R`` with ``p_frd = R @ p_native``.

    Forward is the axis the beams point along, starboard the lateral axis with the sign of
    :func:`beam_azimuths`, down their cross product (right-handed). For the APL driver's frame (z forward, x down,
    y port) the rows are ``(0, 0, 1), (0, -1, 0), (1, 0, 0)``; for REP-103 FLU beams ``diag(1, -1, -1)``.

    Raises:
        DatasetError: as :func:`beam_azimuths`.
    """
    vectors = np.asarray(directions, dtype=np.float64)
    forward_axis, sign, lateral, starboard_sign = _beam_axes(vectors, where=where)
    forward = np.zeros(3)
    forward[forward_axis] = sign
    starboard = np.zeros(3)
    starboard[lateral] = starboard_sign
    down = np.cross(forward, starboard)
    rotation: NDArray[np.float64] = np.stack([forward, starboard, down])
    return rotation


@dataclass(frozen=True)
class ProjectedFan:
    """The fan a ProjectedSonarImage renders into, and the pixel -> sample lookup that draws it.

    Attributes:
        fan: the fan geometry (symmetric about the forward axis, covering every beam and range bin).
        pixels: flat indices of the fan pixels that lie over a beam and a range bin.
        samples: for each of ``pixels``, the flat index ``range_bin * n_beams + beam`` of its nearest sample.
    """

    fan: FanGeometry
    pixels: NDArray[np.intp]
    samples: NDArray[np.intp]

    @classmethod
    def build(
        cls,
        azimuths: NDArray[np.float64],
        ranges: NDArray[np.float64],
        *,
        fan: FanGeometry | None = None,
        height: int | None = None,
        where: str = "sonar image",
    ) -> ProjectedFan:
        """The lookup for beams at ``azimuths`` (radians, starboard positive) and bins at ``ranges`` (metres).

        Args:
            azimuths: ``(B,)`` beam azimuths, in the order of the data's beam index (any order).
            ranges: ``(R,)`` strictly increasing, non-negative range bin centres.
            fan: render into this fan (a later message with other settings reuses the first one's fan); by
                default a fan just covering the beams (half a beam spacing beyond the outer beams) and bins.
            height: image height of the default fan in pixels; default one pixel per range bin.

        Raises:
            DatasetError: too few beams or bins, unsorted or negative ranges, an aperture of 360 deg or more.
        """
        az = np.asarray(azimuths, dtype=np.float64).reshape(-1)
        rg = np.asarray(ranges, dtype=np.float64).reshape(-1)
        if az.size < 2 or rg.size < 2:
            raise DatasetError(f"{where}: need at least 2 beams and 2 range bins, got {az.size} and {rg.size}")
        if not (np.all(np.isfinite(rg)) and np.all(np.diff(rg) > 0) and rg[0] >= 0):
            raise DatasetError(f"{where}: ranges must be finite, non-negative and strictly increasing")
        order = np.argsort(az, kind="stable")
        sorted_az = az[order]
        beam_step = float(np.median(np.diff(sorted_az)))
        bin_step = float(np.median(np.diff(rg)))
        if beam_step <= 0:
            raise DatasetError(f"{where}: beam azimuths must differ")
        half_aperture = float(np.max(np.abs(sorted_az))) + beam_step / 2
        near, far = max(0.0, float(rg[0]) - bin_step / 2), float(rg[-1]) + bin_step / 2
        if fan is None:
            if height is None:
                height = round(far / bin_step)
            height = int(min(max(height, 2), MAX_RENDER_HEIGHT))
            try:
                fan = FanGeometry(
                    height=height,
                    range_max=far,
                    hfov=2 * half_aperture,
                    n_beams=int(az.size),
                    range_min=min(near, far / 2),
                )
            except GeometryError as error:
                raise DatasetError(f"{where}: {error}") from None
        v, u = np.mgrid[0 : fan.height, 0 : fan.w]
        r, a = fan.pixel_to_polar(u.ravel() + 0.5, v.ravel() + 0.5)
        covered = (r >= near) & (r < far) & (np.abs(a) <= half_aperture) & fan.fan_mask.ravel()
        pixels = np.flatnonzero(covered).astype(np.intp)
        beam_position = np.clip(np.searchsorted(sorted_az, a[pixels]), 1, az.size - 1)
        closer_left = np.abs(a[pixels] - sorted_az[beam_position - 1]) <= np.abs(sorted_az[beam_position] - a[pixels])
        beam = order[np.where(closer_left, beam_position - 1, beam_position)]
        bin_position = np.clip(np.searchsorted(rg, r[pixels]), 1, rg.size - 1)
        closer_low = np.abs(r[pixels] - rg[bin_position - 1]) <= np.abs(rg[bin_position] - r[pixels])
        range_bin = np.where(closer_low, bin_position - 1, bin_position)
        samples = (range_bin * az.size + beam).astype(np.intp)
        return cls(fan=fan, pixels=pixels, samples=samples)


def render_fan(
    intensities: NDArray[Any], lookup: ProjectedFan, *, scaling: IntensityScaling = "auto"
) -> NDArray[np.uint8]:
    """Draw ``(R, B)`` sonar intensities (range index first) into ``lookup.fan`` by nearest sample.

    Intensities are brought to 0..255 by :func:`fls3d.io.ros.intensity.scale_intensity` with ``scaling`` (uint8
    as is by default). Pixels outside the beams or bins are 0.

    Returns:
        ``lookup.fan.shape`` uint8 fan image (apex bottom centre, starboard right).
    """
    image = np.zeros(lookup.fan.height * lookup.fan.w, dtype=np.uint8)
    flat = scale_intensity(np.asarray(intensities).reshape(-1), mode=scaling)
    image[lookup.pixels] = flat[lookup.samples]
    return image.reshape(lookup.fan.shape)


def sonar_beam_count(image: Any) -> int | None:
    """The beam count a ``SonarImageData`` states: ``beam_count`` (marine_acoustic_msgs, acoustic_msgs >= 1.1.0),
    ``num_beams`` (acoustic_msgs 1.0.0) or ``None`` (before 1.0.0 the message had no count)."""
    for name in ("beam_count", "num_beams"):
        value = getattr(image, name, None)
        if value is not None:
            return int(value)
    return None


def sonar_intensities(
    message: Any, n_ranges: int, n_beams: int, *, where: str, layout: SonarLayout = "range-major"
) -> NDArray[Any]:
    """The ``(n_ranges, n_beams)`` samples of a ProjectedSonarImage in native byte order.

    ``layout`` says how ``image.data`` is ordered: ``range-major`` (``data[range][beam]``, beams vary fastest: what
    every reference implementation writes) or ``beam-major``. A stated beam count of 0 (the APL Oculus driver
    never sets it) or no count field at all means "the number of beam directions".

    Raises:
        DatasetError: an unknown dtype code, a nonzero beam count that disagrees with the beam directions, or a
            data size that does not match.
    """
    if layout not in SONAR_LAYOUTS:
        raise DatasetError(f"{where}: unknown sonar data layout {layout!r} (known: {', '.join(SONAR_LAYOUTS)})")
    image = message.image
    code = int(image.dtype)
    if code not in _SONAR_DTYPES:
        raise DatasetError(f"{where}: unknown SonarImageData dtype {code} (known: 0..9)")
    count = sonar_beam_count(image)
    if count not in (None, 0) and count != n_beams:
        raise DatasetError(f"{where}: beam_count {count} but {n_beams} beam directions")
    dtype = np.dtype(_SONAR_DTYPES[code]).newbyteorder(">" if image.is_bigendian else "<")
    raw = np.asarray(image.data, dtype=np.uint8).reshape(-1)
    expected = n_ranges * n_beams * dtype.itemsize
    if raw.size != expected:
        raise DatasetError(
            f"{where}: image data holds {raw.size} bytes, {n_ranges} ranges x {n_beams} beams of {dtype.name} "
            f"need {expected}"
        )
    flat = raw.view(dtype)
    values: NDArray[Any] = (
        flat.reshape(n_ranges, n_beams) if layout == "range-major" else flat.reshape(n_beams, n_ranges).T
    )
    return values.astype(dtype.newbyteorder("="))
