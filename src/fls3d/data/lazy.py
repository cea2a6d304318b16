"""Streams read on access, so that a long recording is never held in memory whole.

:class:`LazyStream` is a ``Sequence`` of pings or clouds whose stamps are known up front and whose items are
loaded by index when used (the last few are kept). :class:`FrameSequence` is the pairing of a dataset, a
``Sequence[Frame]`` that builds each :class:`~fls3d.data.Frame` when it is accessed. A reader that returns lazy
streams (``fls3d.io.read_native``) and a consumer that walks the frames one at a time (evaluate, denoise, report)
then use memory bounded by a few frames, whatever the recording's length.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Generic, TypeVar, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fls3d.data.errors import DatasetError

if TYPE_CHECKING:
    from fls3d.data.types import Dataset, Frame

__all__ = ["FrameSequence", "LazyStream", "stream_stamps_ns"]

T = TypeVar("T")


class LazyStream(Sequence[T], Generic[T]):
    """A stream of items with known stamps, each loaded by ``load(index)`` on access.

    Args:
        stamps_ns: ``(n,)`` int64 stamps of the items, nanoseconds (the stream's length).
        load: returns item ``index`` (e.g. reads its file); called again when the item left the cache.
        cache: how many recently used items are kept.
    """

    def __init__(self, stamps_ns: ArrayLike, load: Callable[[int], T], *, cache: int = 4) -> None:
        self._stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        self._load = load
        self._cache: OrderedDict[int, T] = OrderedDict()
        self._cache_size = max(0, int(cache))
        # the calibration reads frames from two threads (the per-frame stage's jobs and the setup checks beside
        # them): the cache's check, load and insert are one step
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, object]:
        # a lock does not pickle: a copy in another process gets its own
        return {name: value for name, value in self.__dict__.items() if name != "_lock"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        """``(n,)`` stamps in nanoseconds, without loading any item."""
        return self._stamps

    def __len__(self) -> int:
        return int(self._stamps.size)

    @overload
    def __getitem__(self, index: int) -> T: ...

    @overload
    def __getitem__(self, index: slice) -> list[T]: ...

    def __getitem__(self, index: int | slice) -> T | list[T]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        position = int(index)
        if position < 0:
            position += len(self)
        if not 0 <= position < len(self):
            raise IndexError(f"stream index {index} out of range for {len(self)} items")
        with self._lock:
            if position in self._cache:
                self._cache.move_to_end(position)
                return self._cache[position]
            item = self._load(position)
            if self._cache_size:
                self._cache[position] = item
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
            return item

    def __iter__(self) -> Iterator[T]:
        for position in range(len(self)):
            yield self[position]


def stream_stamps_ns(stream: Sequence[object]) -> NDArray[np.int64]:
    """``(n,)`` int64 stamps of a stream of pings or clouds; a :class:`LazyStream` answers without loading."""
    if isinstance(stream, LazyStream):
        return stream.stamps_ns
    return np.array([item.stamp_ns for item in stream], dtype=np.int64)  # type: ignore[attr-defined]


class FrameSequence(Sequence["Frame"]):
    """The frames of a dataset's pairing, each built (and its ping and cloud loaded) when accessed.

    Args:
        dataset: the dataset whose streams the frames come from.
        cloud_index, fls_index, gaps_ns: ``(n,)`` the pairing (see :func:`~fls3d.data.pair_by_timestamp`).
    """

    def __init__(
        self,
        dataset: Dataset,
        cloud_index: NDArray[np.intp],
        fls_index: NDArray[np.intp],
        gaps_ns: NDArray[np.int64],
    ) -> None:
        if not (cloud_index.shape == fls_index.shape == gaps_ns.shape):
            raise DatasetError("a frame sequence needs equally long cloud, ping and gap arrays")
        self._dataset = dataset
        self.cloud_index = cloud_index
        self.fls_index = fls_index
        self.gaps_ns = gaps_ns

    def __len__(self) -> int:
        return int(self.cloud_index.size)

    @overload
    def __getitem__(self, index: int) -> Frame: ...

    @overload
    def __getitem__(self, index: slice) -> FrameSequence: ...

    def __getitem__(self, index: int | slice) -> Frame | FrameSequence:
        from fls3d.data.types import Frame

        if isinstance(index, slice):
            return FrameSequence(self._dataset, self.cloud_index[index], self.fls_index[index], self.gaps_ns[index])
        position = int(index)
        if position < 0:
            position += len(self)
        if not 0 <= position < len(self):
            raise IndexError(f"frame index {index} out of range for {len(self)} frames")
        cloud, ping = int(self.cloud_index[position]), int(self.fls_index[position])
        return Frame(
            index=cloud,
            fls_index=ping,
            ping=self._dataset.pings[ping],
            cloud=self._dataset.clouds[cloud],
            gap_ns=int(self.gaps_ns[position]),
        )

    def __iter__(self) -> Iterator[Frame]:
        for position in range(len(self)):
            yield self[position]

    def __eq__(self, other: object) -> bool:
        """Equal to another sequence of the same frames (``dataset.frames() == []`` for no pair)."""
        if not isinstance(other, Sequence) or isinstance(other, str):
            return NotImplemented
        return len(self) == len(other) and list(self) == list(other)

    __hash__ = None  # type: ignore[assignment]  # mutable-like equality, as a list's

    def __repr__(self) -> str:
        return f"FrameSequence({len(self)} frames)"

    def where(self, keep: Sequence[bool] | NDArray[np.bool_]) -> FrameSequence:
        """The frames where ``keep`` is True (same order)."""
        mask = np.asarray(keep, dtype=bool)
        return FrameSequence(self._dataset, self.cloud_index[mask], self.fls_index[mask], self.gaps_ns[mask])

    def frames_of_clouds(self, clouds: Sequence[int]) -> FrameSequence:
        """The frames of the given cloud indices (in pairing order)."""
        return self.where(np.isin(self.cloud_index, np.asarray(list(clouds), dtype=np.intp)))
