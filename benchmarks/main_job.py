"""The main job (README command (1), ``imuopt select --k 6``) phase by phase, cold and warm,
against the defaults it replaced, each in a fresh process measured in this one run.

    python -m benchmarks.perf --sections main-job [--quick]

Three runs of the command, each its own process:

- **cold**: today's defaults on an empty cache (the built-in data generated, the surrogate
  trained);
- **warm**: the same command again on that cache (the data and the surrogate read back);
- **replaced, cold**: the defaults this release replaced (:data:`REPLACED`: the 0.66 M
  parameter small Transformer trained at lr 1e-3, the exact forward search, validation
  windows every 32 frames) on an empty cache of its own.

Each phase comes from the run's own record (``cost`` and ``surrogate_training`` of the
selection JSON): loading or generating the data, training, the search, the near-best analysis,
the references and the rest of the run, and outside the run the process's start, imports and
the figures and files it writes (the wall time less the run).  ``--quick`` runs the same on
a small dataset (five subjects, one trial).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: what the defaults were before this release, as ``--set`` assignments
REPLACED = (
    "surrogate.network={d_model = 128, layers = 3, heads = 4, ff = 512}",
    "surrogate.train.lr=0.001",
    "strategy.params.screen=null",
    "data.val_stride=32",
)
QUICK = ("data.params.n_subjects=5", "data.params.trials=1")
PHASES = ("data", "training", "search", "near-best", "references and the rest", "process")


def run_select(cache: Path, out: Path, sets: tuple[str, ...]) -> dict[str, float]:
    """``imuopt select --k 6`` in a fresh process; each phase's seconds and the wall time."""
    argv = ["select", "--k", "6", "--quiet", "--cache-dir", str(cache), "--out", str(out)]
    for assignment in sets:
        argv += ["--set", assignment]
    code = "from placement.cli import main; raise SystemExit(main())"
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *argv], check=True, capture_output=True,
                          text=True)  # fmt: skip
    wall = time.perf_counter() - start
    (record,) = (json.loads(p.read_text()) for p in out.glob("selection-*k6-seed0.json"))
    cost, training = record["cost"], record["config"]["surrogate_training"]
    train_s = 0.0 if training.get("cached") else float(training.get("seconds") or 0.0)
    phases = {
        "data": cost["data_seconds"],
        "training": train_s,
        "search": cost["seconds"],
        "near-best": cost.get("near_best_seconds", 0.0),
    }
    phases["references and the rest"] = cost["total_seconds"] - sum(phases.values())
    phases["process"] = wall - cost["total_seconds"]
    result = {**phases, "wall": wall, "sites": ", ".join(record["sites"])}
    print(f"  {' '.join(sets) or 'defaults'}: " + json.dumps(result), flush=True)
    return {**result, "output": done.stdout}


def main_job(table, quick: bool) -> dict[str, Any]:
    """Rows of the ``main-job`` section: every phase cold and warm against the replaced
    defaults cold."""
    extra = QUICK if quick else ()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cold = run_select(root / "cache", root / "cold", extra)
        warm = run_select(root / "cache", root / "warm", extra)
        old = run_select(root / "old-cache", root / "old", extra + REPLACED)
    for phase in (*PHASES, "wall"):
        name = "whole command (wall)" if phase == "wall" else phase
        table.add("main job", f"cold: {name}", cold[phase], "s", "replaced defaults, cold",
                  old[phase], higher=False)  # fmt: skip
        table.add("main job", f"warm: {name}", warm[phase], "s", "today's defaults, cold",
                  cold[phase], higher=False)  # fmt: skip
    print(f"\nchosen: cold {cold['sites']}; warm {warm['sites']}; replaced {old['sites']}")
    print("\nwhat the cold run printed:\n" + cold["output"])
    return {"cold": cold, "warm": warm, "replaced": old}
