"""A restricted unpickler for model and dataset files that come from outside.

Plain ``pickle.load`` runs whatever a crafted file asks for.  :func:`safe_load` instead resolves
only the globals that numpy arrays, scipy sparse matrices and chumpy arrays need, and rebuilds
chumpy (which does not import on Python 3.11) and sparse matrices as plain numpy arrays.  Every
other global is refused with :class:`pickle.UnpicklingError`.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from placement.core.errors import CorruptFileError, UnsafePickleError

_NUMPY = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("_codecs", "encode"),  # protocol 2 stores bytes through it
}
_BUILTINS = {"object": object, "set": set, "frozenset": frozenset}  # inert constructors
_SPARSE_MODULES = (
    "scipy.sparse.csc",
    "scipy.sparse._csc",
    "scipy.sparse.csr",
    "scipy.sparse._csr",
    "scipy.sparse.compressed",
)


class _Placeholder:
    """Stands in for a chumpy array or a scipy sparse matrix while unpickling."""

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __reduce__(self):  # never re-pickle a placeholder
        raise TypeError("placeholder objects cannot be pickled")


class _Chumpy(_Placeholder):
    pass


class _Sparse(_Placeholder):
    format = "csc"


class _SparseCSR(_Sparse):
    format = "csr"


def _reconstructor(cls, base, state):
    """``copyreg._reconstructor`` limited to the placeholders above."""
    if not (isinstance(cls, type) and issubclass(cls, _Placeholder)) or base is not object:
        raise UnsafePickleError("refusing to reconstruct an object of a foreign class")
    return object.__new__(cls)


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves numpy, chumpy and scipy-sparse globals only; refuses every other one."""

    def find_class(self, module: str, name: str):
        if (module, name) in _NUMPY:
            return super().find_class(module, name)
        if module in ("copy_reg", "copyreg") and name == "_reconstructor":
            return _reconstructor
        if module in ("__builtin__", "builtins") and name in _BUILTINS:
            return _BUILTINS[name]
        if module.split(".")[0] == "chumpy":
            return _Chumpy
        if module in _SPARSE_MODULES and name == "csc_matrix":
            return _Sparse
        if module in _SPARSE_MODULES and name == "csr_matrix":
            return _SparseCSR
        raise UnsafePickleError(
            f"refusing to load global {module}.{name}: only numpy arrays, scipy sparse "
            f"matrices and chumpy arrays are allowed in model and data files"
        )


def _to_plain(obj: Any) -> Any:
    if isinstance(obj, _Chumpy):
        state = obj.state if isinstance(obj.state, dict) else {}
        if "x" not in state:
            raise pickle.UnpicklingError("a chumpy object without an 'x' array cannot be read")
        return np.asarray(_to_plain(state["x"]))
    if isinstance(obj, _Sparse):
        from scipy import sparse

        s = obj.state
        cls = sparse.csc_matrix if obj.format == "csc" else sparse.csr_matrix
        shape = s.get("_shape", s.get("shape"))
        return cls((s["data"], s["indices"], s["indptr"]), shape=shape).toarray()
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_plain(v) for v in obj)
    return obj


def safe_loads(data: bytes) -> Any:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`; chumpy and sparse become numpy."""
    obj = RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    return _to_plain(obj)


def safe_load(path: str | Path) -> Any:
    """:func:`safe_loads` of a file.

    Raises
    ------
    UnsafePickleError
        When the file names a global outside the allowed set (nothing of it runs).
    CorruptFileError
        When the file is not a readable pickle (truncated, another format).
    """
    path = Path(path)
    try:
        return safe_loads(path.read_bytes())
    except UnsafePickleError as exc:
        raise UnsafePickleError(f"{path}: {exc}") from None
    except Exception as exc:  # a garbage pickle can fail in any opcode handler
        raise CorruptFileError(
            f"{path}: not a readable pickle ({type(exc).__name__}: {exc}); check that the file "
            f"is complete (re-download it) and is the format this loader reads"
        ) from None
