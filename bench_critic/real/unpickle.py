"""A restricted unpickler for recorded data: numeric numpy arrays and plain containers, nothing else.

``pickle.load`` runs whatever callable a file names, so a pickle from elsewhere is code, not data. The
authors' recordings need only numpy's array reconstruction (``_reconstruct``, ``ndarray``, ``dtype``,
``scalar``) and Python's own containers and numbers; every other global is refused *before* anything is
called, with an error naming the file and the refused ``module.name``. What the admitted callables may
build is checked too: only ``ndarray`` itself (no subclass), numeric dtypes, arrays within the size limit.

Python 2 pickles (the authors' files) are read with ``encoding="latin1"``, which numpy needs to restore
the arrays' byte strings. ``_codecs.encode(text, "latin1")`` is admitted because Python 3 writes ``bytes``
that way in protocols 0-2 (the test files imitate Python 2 files so); no other encoding passes.
"""

from __future__ import annotations

import _compat_pickle
import builtins
import io
import pickle
from pathlib import Path

import numpy as np

try:  # numpy >= 2 keeps the array internals in numpy._core; numpy 1.x in numpy.core
    from numpy._core.multiarray import _reconstruct, scalar
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.multiarray import _reconstruct, scalar

MAX_BYTES = 64 * 2**20
"""Largest file read by default (the authors' cyl35 files are at most 2.6 MB)."""

# Python 2 names (``__builtin__``) and Python 3 names (``builtins``) of the plain types admitted.
_PLAIN_TYPES = ("list", "tuple", "dict", "set", "frozenset", "int", "float", "complex", "bool", "str", "bytes")
_PY2_TYPES = {"unicode": builtins.str, "long": builtins.int}
_NUMERIC_KINDS = "biufc"  # bool, signed and unsigned integers, floats, complex


class RefusedPickle(pickle.UnpicklingError, ValueError):
    """A pickle that names a global, or builds an object, outside what recorded data may contain."""


class UnreadablePickle(ValueError):
    """A file that is not a readable pickle (truncated, too large, not a pickle)."""


def _ndarray_only(path: str, limit_bytes: int):
    def reconstruct(subtype, shape, dtype):
        if subtype is not np.ndarray:
            raise RefusedPickle(f"{path}: refused an array of type {subtype!r} (only numpy.ndarray)")
        _check_shape(path, shape, limit_bytes)
        return _reconstruct(subtype, shape, dtype)

    return reconstruct


def _check_shape(path: str, shape, limit_bytes: int) -> None:
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    if not all(isinstance(d, int) and d >= 0 for d in dims):
        raise RefusedPickle(f"{path}: refused an array shape {shape!r}")
    if 8 * int(np.prod(dims, dtype=object)) > limit_bytes:  # 8 bytes: the widest numeric element read
        raise RefusedPickle(f"{path}: refused an array of shape {dims}: larger than the {limit_bytes}-byte limit")


def _numeric_dtype(path: str):
    def make(obj, align=False, copy=False):
        dt = np.dtype(obj, align=bool(align), copy=bool(copy))
        if dt.kind not in _NUMERIC_KINDS or dt.fields is not None or dt.subdtype is not None:
            raise RefusedPickle(f"{path}: refused the dtype {dt!r} (numeric dtypes only)")
        return dt

    return make


def _numeric_scalar(path: str):
    def make(dtype, data=None):
        if not isinstance(dtype, np.dtype) or dtype.kind not in _NUMERIC_KINDS:
            raise RefusedPickle(f"{path}: refused a numpy scalar of dtype {dtype!r} (numeric dtypes only)")
        return scalar(dtype, data) if data is not None else scalar(dtype)

    return make


def _latin1_bytes(path: str):
    def encode(text, encoding="utf-8"):
        if not isinstance(text, str) or encoding not in ("latin1", "latin-1"):
            raise RefusedPickle(f"{path}: refused _codecs.encode with encoding {encoding!r} (latin1 only)")
        return text.encode("latin1")

    return encode


def _python3_name(module: str, name: str) -> str:
    """What a Python 2 global (``__builtin__.eval``) is called in Python 3 (``builtins.eval``), for messages."""
    module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
    return f"{_compat_pickle.IMPORT_MAPPING.get(module, module)}.{name}"


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only the globals recorded data need (see the module docstring).

    Args:
        file: the open binary file.
        path: the file's name, for error messages.
        limit_bytes: the largest array (bytes, at 8 per element) a ``_reconstruct`` call may allocate.
    """

    def __init__(self, file, path: str, limit_bytes: int = MAX_BYTES):
        super().__init__(file, encoding="latin1")
        self.path = path
        reconstruct = _ndarray_only(path, limit_bytes)
        dtype, scalar_ = _numeric_dtype(path), _numeric_scalar(path)
        self._allowed = {
            ("numpy.core.multiarray", "_reconstruct"): reconstruct,
            ("numpy._core.multiarray", "_reconstruct"): reconstruct,
            ("numpy.core.multiarray", "scalar"): scalar_,
            ("numpy._core.multiarray", "scalar"): scalar_,
            ("numpy", "ndarray"): np.ndarray,
            ("numpy", "dtype"): dtype,
            ("_codecs", "encode"): _latin1_bytes(path),
        }
        for module in ("builtins", "__builtin__"):
            for name in _PLAIN_TYPES:
                self._allowed[(module, name)] = getattr(builtins, name)
        for name, value in _PY2_TYPES.items():
            self._allowed[("__builtin__", name)] = value

    def find_class(self, module: str, name: str):
        try:
            return self._allowed[(module, name)]
        except KeyError:
            py3 = _python3_name(module, name)
            also = f" ({py3})" if py3 != f"{module}.{name}" else ""
            raise RefusedPickle(f"{self.path}: refused the global {module}.{name}{also} (a recorded-data pickle may "
                                f"name only numpy array reconstruction and plain builtin types)") from None

    def persistent_load(self, pid):
        raise RefusedPickle(f"{self.path}: refused a persistent id {pid!r}")


def load_restricted(path: str | Path, max_bytes: int = MAX_BYTES):
    """Unpickle ``path`` with ``RestrictedUnpickler``; files over ``max_bytes`` are not read.

    Raises:
        RefusedPickle: the file names a global (or builds an object) that recorded data may not contain.
        UnreadablePickle: the file is missing, too large or not a complete pickle.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as err:
        raise UnreadablePickle(f"{path}: cannot read ({err.strerror or err})") from None
    if size > max_bytes:
        raise UnreadablePickle(f"{path}: {size} bytes, over the {max_bytes}-byte limit for a recording")
    data = path.read_bytes()
    try:
        return RestrictedUnpickler(io.BytesIO(data), str(path), limit_bytes=max_bytes).load()
    except RefusedPickle:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError,
            MemoryError, OverflowError, UnicodeError) as err:
        raise UnreadablePickle(f"{path}: not a readable pickle ({type(err).__name__}: {err})") from None
