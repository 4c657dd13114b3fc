"""Small file helpers every layer shares: atomic writes, stable content hashes, JSON defaults."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


def json_default(obj: Any) -> Any:
    """``default=`` for :func:`json.dumps`: arrays and tensors as lists, sets sorted, tuples as
    lists, anything else by ``str``."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, tuple):
        return list(obj)
    return str(obj)


def content_hash(payload: Any, length: int = 16) -> str:
    """A stable hex digest of a JSON-able payload (key order does not matter)."""
    text = json.dumps(payload, sort_keys=True, default=json_default)
    return hashlib.sha1(text.encode()).hexdigest()[:length]


def atomic_write(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``.

    A kill at any moment leaves either the previous file or the complete new one, never a
    partial file, so readers and resumed runs only ever see whole results.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_write_arrays(folder: str | Path, arrays: Mapping[str, Any]) -> Path:
    """Write ``folder`` as one ``NAME.npy`` per array, atomically: built beside it, then
    renamed into place.  Where another process wrote ``folder`` first, theirs is kept (its
    files never change once there, so readers holding them stay valid)."""
    import numpy as np

    folder = Path(folder)
    tmp = folder.with_name(f"{folder.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    tmp.mkdir(parents=True)
    try:
        for name, a in arrays.items():
            np.save(tmp / f"{name}.npy", np.asarray(a), allow_pickle=False)
        try:
            os.replace(tmp, folder)
        except OSError:  # another process wrote the same folder first: keep theirs
            if not folder.is_dir():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return folder


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def read_json(path: str | Path) -> Any | None:
    """Parse a JSON file; ``None`` when it is truncated or not JSON (a corrupt cache entry)."""
    try:
        return json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
