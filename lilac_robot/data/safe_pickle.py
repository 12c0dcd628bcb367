"""A restricted unpickler for pickles of plain numpy arrays (the public LILA release).

A pickle can name any importable callable and make the loader call it, so loading a stranger's
pickle with `pickle.load` runs their code. This unpickler resolves only the few numpy globals
needed to rebuild arrays (`_reconstruct`, `ndarray`, `dtype`, `scalar`, `_frombuffer`, and
`_codecs.encode` for protocol-2 bytes); every other global is
refused before anything is called, with a `UserInputError` naming the file and the global.
Containers (lists, tuples, dicts), strings and numbers need no globals and load as usual.
"""

from __future__ import annotations

import codecs
import pickle
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy._core import multiarray, numeric

from lilac_robot.errors import UserInputError

# (module, name) as written in the pickle -> the object it may resolve to. Pickles made with
# numpy < 2 name `numpy.core.multiarray`, numpy >= 2 `numpy._core.multiarray`; both map to the same.
# Protocol 2 spells bytes as _codecs.encode(text, "latin1"); protocol 5 rebuilds arrays with
# numeric._frombuffer(bytes, dtype, shape, order). All of these only construct values.
ALLOWED_GLOBALS: Final[dict[tuple[str, str], Any]] = (
    {(f"{package}.multiarray", name): getattr(multiarray, name) for package in ("numpy.core", "numpy._core") for name in ("_reconstruct", "scalar")}
    | {(f"{package}.numeric", "_frombuffer"): numeric._frombuffer for package in ("numpy.core", "numpy._core")}
    | {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype, ("_codecs", "encode"): codecs.encode}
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
    """Unpickle `path` with `RestrictedUnpickler`; `UserInputError` for refused globals or a broken file."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            return RestrictedUnpickler(handle, source=str(path)).load()
    except UserInputError:
        raise
    except FileNotFoundError:
        raise UserInputError(f"{path} does not exist; check the LILA folder") from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError) as error:
        raise UserInputError(f"{path} is not a readable pickle ({type(error).__name__}: {error}); re-download the file") from None
