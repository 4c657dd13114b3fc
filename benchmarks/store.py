"""A results store: one JSON file per finished run, written atomically.

A run killed at any point leaves either no file or a complete one (write to a temporary file,
then rename), so resuming skips exactly the finished runs and loses nothing finished.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any


def run_id(kind: str, payload: Mapping[str, Any]) -> str:
    """A stable id from what defines a run."""
    digest = hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()
    return f"{kind}-{digest[:16]}"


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
        return self.path(rid).exists()

    def get(self, rid: str) -> dict[str, Any]:
        return json.loads(self.path(rid).read_text())

    def put(self, rid: str, record: Mapping[str, Any]) -> None:
        tmp = self.dir / f".{rid}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps({"id": rid, **record}, indent=1, default=_plain))
        tmp.replace(self.path(rid))

    def records(self, kind: str | None = None) -> Iterator[dict[str, Any]]:
        """Finished records, parsed once per store object (reports ask many times)."""
        for p in sorted(self.dir.glob("*.json")):
            if p.name not in self._read:
                self._read[p.name] = json.loads(p.read_text())
            rec = self._read[p.name]
            if kind is None or rec.get("kind") == kind:
                yield rec


def _plain(obj):
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    return str(obj)
