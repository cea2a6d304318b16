"""Loading ``.npy`` files without running code from them.

Plain arrays go through ``np.load(allow_pickle=False)``. Object arrays (the paper's ``points.npy``: one float
array per cloud) are pickles, and unpickling an untrusted pickle can run anything. Here the ``.npy`` header is
parsed with :mod:`numpy.lib.format` and the pickle that follows it is read by an unpickler whose
``find_class`` admits only the globals ``np.save`` emits for an object array of numeric arrays (checked against
numpy 2.4, and the names numpy 1.x wrote)::

    numpy._core.multiarray._reconstruct   (numpy >= 2; numpy.core.multiarray._reconstruct before)
    numpy.ndarray
    numpy.dtype

Any other global (``os.system``, ``builtins.eval``, ``numpy._core.multiarray.scalar``, ...) is refused before it
is looked up, so nothing named by the file is imported or called.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from fls3d.io.errors import DatasetError

__all__ = ["ALLOWED_GLOBALS", "RestrictedUnpickler", "load_npy", "load_point_clouds"]

ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy._core.multiarray", "_reconstruct"): np._core.multiarray._reconstruct,  # type: ignore[attr-defined]
    ("numpy.core.multiarray", "_reconstruct"): np._core.multiarray._reconstruct,  # type: ignore[attr-defined]
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
"""``(module, name)`` -> object: the only globals the restricted unpickler resolves (resolved here, not imported)."""


class RefusedGlobalError(pickle.UnpicklingError):
    """A pickle asked for a global outside :data:`ALLOWED_GLOBALS`."""

    def __init__(self, module: str, name: str) -> None:
        super().__init__(f"{module}.{name}")
        self.qualified_name = f"{module}.{name}"


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that rebuilds numpy arrays and nothing else (see :data:`ALLOWED_GLOBALS`)."""

    def find_class(self, module: str, name: str) -> Any:
        """Resolve ``module.name`` from :data:`ALLOWED_GLOBALS`, or raise :class:`RefusedGlobalError`."""
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except KeyError as error:
            raise RefusedGlobalError(module, name) from error

    def persistent_load(self, pid: Any) -> Any:
        """Persistent ids are never legitimate in a ``.npy`` file."""
        raise pickle.UnpicklingError("persistent ids are not allowed")


def _read_header(handle: BinaryIO, source: Path) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    try:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            return np.lib.format.read_array_header_1_0(handle)
        if version == (2, 0):
            return np.lib.format.read_array_header_2_0(handle)
    except (ValueError, OSError, EOFError, SyntaxError) as error:
        raise DatasetError(f"{source}: not a valid .npy file ({error})") from error
    raise DatasetError(f"{source}: unsupported .npy format version {version[0]}.{version[1]} (expected 1.0 or 2.0)")


def _unpickle_object_array(handle: BinaryIO, source: Path, shape: tuple[int, ...]) -> NDArray[Any]:
    try:
        loaded = RestrictedUnpickler(handle, encoding="latin1").load()
    except RefusedGlobalError as error:
        raise DatasetError(
            f"{source}: refused to unpickle the global {error.qualified_name} "
            "(only numpy arrays of numbers may be stored in an object array)"
        ) from error
    except (
        pickle.UnpicklingError,
        EOFError,
        ValueError,
        TypeError,
        AttributeError,
        IndexError,
        KeyError,
        RecursionError,
    ) as error:
        raise DatasetError(f"{source}: corrupt pickled object array ({type(error).__name__}: {error})") from None
    if not isinstance(loaded, np.ndarray) or loaded.dtype != np.dtype(object) or loaded.shape != shape:
        found = f"{type(loaded).__name__} {getattr(loaded, 'shape', '')}".strip()
        raise DatasetError(
            f"{source}: the pickle does not hold the object array of shape {shape} its header announces (found {found})"
        )
    return loaded


def load_npy(path: Path | str, *, allow_object: bool = False) -> NDArray[Any]:
    """Load a ``.npy`` file; object arrays only with ``allow_object=True`` and through the restricted unpickler.

    Args:
        path: the ``.npy`` file.
        allow_object: accept an object-dtype array (a pickle); its elements may be numeric numpy arrays (any
            nesting of object arrays of them), nothing else.

    Returns:
        The array as stored (shape and dtype from the file).

    Raises:
        DatasetError: missing file, not a ``.npy`` file, truncated data, an object array when not allowed, or a
            pickle that names anything but a numpy array; the message names the file and the refused global.
    """
    source = Path(path)
    if not source.is_file():
        raise DatasetError(f"{source}: file not found")
    try:
        with open(source, "rb") as handle:
            shape, _fortran_order, dtype = _read_header(handle, source)
            if dtype.hasobject:
                if not allow_object:
                    raise DatasetError(f"{source}: holds a pickled object array, which is not accepted here")
                if dtype != np.dtype(object):
                    raise DatasetError(f"{source}: structured dtypes with object fields are not accepted ({dtype})")
                return _unpickle_object_array(handle, source, tuple(shape))
    except OSError as error:
        raise DatasetError(f"{source}: cannot read ({error.strerror or error})") from error
    try:
        array: NDArray[Any] = np.load(source, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise DatasetError(f"{source}: cannot load the array ({error})") from error
    return array


def _is_real(dtype: np.dtype[Any]) -> bool:
    return bool(np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer))


def load_point_clouds(path: Path | str) -> list[NDArray[np.float64]]:
    """Load a list of point clouds stored as an object array of ``(N_i, 3)`` arrays or a plain ``(M, N, 3)`` array.

    Args:
        path: the ``.npy`` file (the paper's ``points.npy``), coordinates in metres; elements must hold real
            numbers (integer or floating dtypes); an empty element of any shape is an empty cloud.

    Returns:
        ``M`` float64 arrays of shape ``(N_i, 3)`` (copies, possibly with non-finite values: the caller decides).

    Raises:
        DatasetError: anything other than those two layouts, a non-numeric element, or an element of the wrong
            shape; the message names the file and the element index.
    """
    source = Path(path)
    array = load_npy(source, allow_object=True)
    if array.dtype != np.dtype(object):
        if array.ndim != 3 or array.shape[2] != 3 or not _is_real(array.dtype):
            raise DatasetError(
                f"{source}: expected an object array of (N_i, 3) clouds or a numeric (M, N, 3) array, "
                f"got {array.dtype} array of shape {array.shape}"
            )
        return [np.array(cloud, dtype=np.float64) for cloud in array]
    if array.ndim != 1:
        raise DatasetError(f"{source}: expected a 1-D object array of clouds, got shape {array.shape}")
    clouds = []
    for index, element in enumerate(array):
        if not isinstance(element, np.ndarray):
            raise DatasetError(f"{source}: cloud {index} is a {type(element).__name__}, expected an (N, 3) array")
        if not _is_real(element.dtype):
            raise DatasetError(f"{source}: cloud {index} has dtype {element.dtype}, expected real numbers")
        if element.ndim != 2 or element.shape[1] != 3:
            if element.size == 0:
                element = element.reshape(0, 3)
            else:
                raise DatasetError(f"{source}: cloud {index} has shape {element.shape}, expected (N, 3)")
        clouds.append(np.array(element, dtype=np.float64))
    return clouds
