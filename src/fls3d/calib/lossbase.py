"""What a loss is: :class:`LossSpec` (a name, a function and its units) and :class:`LossInputs`, what it sees.

A loss is a function of one theta on one frame. It receives a :class:`LossInputs`: the frame's
:class:`~fls3d.calib.context.FrameContext` (theta-independent data built once per frame) and what depends on
theta, computed once per theta and shared by all losses: the projected points inside the fan, their raster on
the frame's crop, and, on first access only, the blurred raster and the cloud contours. A loss that never reads
``inputs.cloud`` therefore costs no Canny, closing or contour tracing, whichever other losses exist.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from fls3d.calib.context import FrameContext
    from fls3d.features import CloudContours

__all__ = ["LossInputs", "LossSpec"]


class LossInputs:
    """The theta-dependent inputs of the losses on one frame, shared by every loss of one evaluation.

    Attributes:
        context: the frame's context.
        u, v: ``(n,)`` pixel coordinates of the selected points that land inside the fan (full image).
        raster: ``context.crop.shape`` uint8 raster of those points on the crop.
    """

    def __init__(
        self, context: FrameContext, u: NDArray[np.float64], v: NDArray[np.float64], raster: NDArray[np.uint8]
    ) -> None:
        self.context = context
        self.u = u
        self.v = v
        self.raster = raster

    @cached_property
    def cloud(self) -> CloudContours:
        """The projected cloud's contours on the crop (blur -> Canny -> close -> contours), on first access."""
        return self.context.extractor.from_raster(self.raster, self.context.crop)

    @cached_property
    def blurred(self) -> NDArray[np.uint8]:
        """The blurred raster (the cloud density), from :attr:`cloud` when it was already computed."""
        if "cloud" in self.__dict__:
            return self.cloud.blurred
        return self.context.extractor.blur(self.raster)

    def blurred_sampled(self, stride: int) -> NDArray[np.uint8]:
        """``blurred[::stride, ::stride]`` (the mutual information's grid), without blurring the whole crop when
        nothing else asked for the blurred raster (:meth:`fls3d.features.CloudContourExtractor.blur_sampled`)."""
        if "blurred" in self.__dict__ or "cloud" in self.__dict__:
            return self.blurred[::stride, ::stride]
        return self.context.extractor.blur_sampled(self.raster, stride)


@dataclass(frozen=True)
class LossSpec:
    """A loss of the registry (:mod:`fls3d.calib.registry`).

    Attributes:
        name: the key of the loss in weights, tables and reports (``[a-z0-9_]+``).
        compute: ``inputs -> value``; lower is better; finite (a theta that puts no cloud on the crop gets
            the loss's worst value, not NaN).
        unit: the unit of the value, for tables (``"m"``, ``"nats"``, ``""``).
        description: one line for reports.
    """

    name: str
    compute: Callable[[LossInputs], float]
    unit: str
    description: str
