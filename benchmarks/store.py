"""A results store: one JSON file per finished run, written atomically.

A run killed at any point leaves either no file or a complete one (write to a temporary file,
then rename), so resuming skips exactly the finished runs and loses nothing finished.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from placement.core.io import atomic_write_text, content_hash, json_default, read_json


def run_id(kind: str, payload: Mapping[str, Any]) -> str:
    """A stable id from what defines a run."""
    return f"{kind}-{content_hash(payload)}"


class ResultStore:
    """Records under ``root/records/*.json``."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.dir = self.root / "records"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._read: dict[str, dict[str, Any]] = {}  # records never change once written

    def path(self, rid: str) -> Path:
        return self.dir / f"{rid}.json"

    def has(self, rid: str) -> bool:
        """Whether the run finished; an unreadable record (damaged on disk) is removed with a
        warning, so the run is redone rather than breaking every report."""
        path = self.path(rid)
        return path.exists() and self._load(path) is not None

    def get(self, rid: str) -> dict[str, Any]:
        return json.loads(self.path(rid).read_text())

    def put(self, rid: str, record: Mapping[str, Any]) -> None:
        atomic_write_text(
            self.path(rid), json.dumps({"id": rid, **record}, indent=1, default=json_default)
        )

    def _load(self, path: Path) -> dict[str, Any] | None:
        if path.name not in self._read:
            rec = read_json(path)
            if not isinstance(rec, dict):
                warnings.warn(f"benchmark record {path} is corrupt; removed it", stacklevel=3)
                path.unlink(missing_ok=True)
                return None
            self._read[path.name] = rec
        return self._read[path.name]

    def records(self, kind: str | None = None) -> Iterator[dict[str, Any]]:
        """Finished records, parsed once per store object (reports ask many times)."""
        for p in sorted(self.dir.glob("*.json")):
            rec = self._load(p)
            if rec is not None and (kind is None or rec.get("kind") == kind):
                yield rec
