# Exercised by tests/test_lila_import.py
"""A restricted unpickler for pickles of plain numpy arrays (the public LILA release).

A pickle can name any importable callable and make the loader call it, so loading a stranger's
pickle with `pickle.load` runs their code. This unpickler resolves only the few numpy globals
needed to rebuild arrays (`_reconstruct`, `ndarray`, `dtype`, `scalar`, `_frombuffer`, and
`_codecs.encode` for protocol-2 bytes); every other global is
refused before anything is called, with a `UserInputError` naming the file and the global.
Containers (lists, tuples, dicts), strings and numbers need no globals and load as usual.

Sizes are bounded before anything is allocated: the file must be at most `MAX_PICKLE_BYTES` (it is
read whole and unpickled from memory, so a length field claiming gigabytes reads only what the file
holds), and an array is rebuilt only if its declared size is at most `MAX_ARRAY_BYTES` and its
dtype holds no Python objects (`_BoundedArray`). What the pickle's containers hold is the caller's
to check.
"""

from __future__ import annotations

import codecs
import io
import math
import pickle
from pathlib import Path
from typing import Any, Final, cast

import numpy as np
from numpy._core import multiarray, numeric

from lilac_robot.errors import UserInputError

MAX_PICKLE_BYTES: Final[int] = 64 * 2**20  # the LILA release's pickles are about 1 MB
MAX_ARRAY_BYTES: Final[int] = 64 * 2**20


def _require_small(shape: Any, dtype: Any) -> None:
    """UnpicklingError unless `shape` is a tuple of sizes and `dtype` a plain dtype, within `MAX_ARRAY_BYTES`."""
    dtype = np.dtype(dtype)
    if dtype.hasobject or not isinstance(shape, tuple) or not all(isinstance(n, int) and n >= 0 for n in shape):
        raise pickle.UnpicklingError("an array with an unsupported shape, or a dtype that holds Python objects")
    if math.prod(shape) * dtype.itemsize > MAX_ARRAY_BYTES:
        raise pickle.UnpicklingError(f"an array of shape {shape} and dtype {dtype}, larger than {MAX_ARRAY_BYTES} bytes")


def _bounded_reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    """`multiarray._reconstruct` (which allocates `shape` at once) after the size check."""
    _require_small(shape, dtype)
    return cast(np.ndarray, multiarray._reconstruct(subtype, shape, dtype))


class _BoundedArray(np.ndarray):
    """What a pickled `numpy.ndarray` is rebuilt as: its state is checked before numpy allocates it.
    The state is (version, shape, dtype, is_fortran, data), or the same without version."""

    def __setstate__(self, state: Any) -> None:
        if not isinstance(state, tuple) or len(state) not in (4, 5):
            raise pickle.UnpicklingError("an array state of an unknown form")
        shape, dtype = state[-4], state[-3]
        if not isinstance(dtype, np.dtype):
            raise pickle.UnpicklingError("an array state without a dtype")
        _require_small(shape, dtype)
        super().__setstate__(state)


# (module, name) as written in the pickle -> the object it may resolve to. Pickles made with
# numpy < 2 name `numpy.core.multiarray`, numpy >= 2 `numpy._core.multiarray`; both map to the same.
# Protocol 2 spells bytes as _codecs.encode(text, "latin1"); protocol 5 rebuilds arrays with
# numeric._frombuffer(bytes, dtype, shape, order). All of these only construct values.
ALLOWED_GLOBALS: Final[dict[tuple[str, str], Any]] = (
    {(f"{package}.multiarray", "_reconstruct"): _bounded_reconstruct for package in ("numpy.core", "numpy._core")}
    | {(f"{package}.multiarray", "scalar"): multiarray.scalar for package in ("numpy.core", "numpy._core")}
    | {(f"{package}.numeric", "_frombuffer"): getattr(numeric, "_frombuffer") for package in ("numpy.core", "numpy._core")}
    | {("numpy", "ndarray"): _BoundedArray, ("numpy", "dtype"): np.dtype, ("_codecs", "encode"): codecs.encode}
)


class RestrictedUnpickler(pickle.Unpickler):
    """`pickle.Unpickler` that resolves only `ALLOWED_GLOBALS` and refuses everything else."""

    def __init__(self, file: Any, *, source: str) -> None:
        super().__init__(file)
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        allowed = ALLOWED_GLOBALS.get((module, name))
        if allowed is None:
            raise UserInputError(
                f"{self.source} asks to load {module}.{name}, which is not a numpy array type; refusing to unpickle "
                "it (only plain numpy arrays are allowed), so nothing from the file was run"
            )
        return allowed


def load_restricted_pickle(path: Path) -> Any:
    """Unpickle `path` with `RestrictedUnpickler` (sizes bounded, module docstring); `UserInputError`
    for refused globals, an oversized or a broken file."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_PICKLE_BYTES:
            raise UserInputError(
                f"{path} is {size / 2**20:.0f} MB, more than the {MAX_PICKLE_BYTES // 2**20} MB a LILA pickle may be; it is not part of the LILA release"
            )
        payload = path.read_bytes()
        return RestrictedUnpickler(io.BytesIO(payload), source=str(path)).load()
    except UserInputError:
        raise
    except FileNotFoundError:
        raise UserInputError(f"{path} does not exist; check the LILA folder") from None
    except (
        pickle.UnpicklingError,
        EOFError,
        ValueError,
        TypeError,
        AttributeError,
        IndexError,
        KeyError,
        OverflowError,
        MemoryError,
        RecursionError,
    ) as error:
        raise UserInputError(f"{path} is not a readable pickle ({type(error).__name__}: {error}); re-download the file") from None
