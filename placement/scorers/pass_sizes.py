"""How many candidates the masked scorer stacks per metrics pass, chosen on the host it runs on.

Stacking candidates along the batch saves per-pass overhead and makes bigger tensors; which
wins depends on the CPU or GPU, the torch build, the network and the metrics asked for.  One
fixed rule did not hold: 64 candidates per pass was tuned on an Intel host with AMX and
measured 0.80x one by one on a 2-core AMD EPYC; there, with the small network of
``benchmarks.perf --quick``, 8 candidates per pass took 186 ms per candidate against 215 ms one
by one with every metric, and 105 against 103 ms with the objective alone
(docs/performance.md).  So the scorer measures instead, the way
``torch.backends.cudnn.benchmark`` picks a convolution kernel: its first passes try each size
in turn *on the real work* (no extra candidate is scored), the fastest per candidate (paired
with one by one round by round, and only where it gains :data:`MARGIN` or more) is kept for
the rest of the process and written to the cache for the next run, keyed by the host's
signature (:meth:`~placement.runtime.Runtime.host`) and the workload.

Scores do not depend on the choice: every window's prediction and metrics are computed on
their own, so a pass of one candidate and a pass of eight give the same numbers (bit for bit on
the CPU; tests/placement/scorers/test_pass_sizes.py).  Only the speed does.
"""

from __future__ import annotations

import datetime
import json
import statistics
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch

from placement.core.cache import resolve_cache_dir
from placement.core.errors import InputError
from placement.core.io import atomic_write_text, content_hash, json_default, read_json
from placement.runtime import Runtime

#: Candidates per pass the tuner tries (those whose windows fit the bound below).
SIZES = (1, 2, 4, 8, 16, 32)
#: Largest pass, in candidates x windows: about 0.3 MB of float64 kinematics per 64-frame window
#: (peak memory measured on the CPU), so about 1.2 GB on the CPU.
CPU_MAX_WINDOWS = 4096
#: The same bound on an accelerator (the fixed pass of earlier versions).
ACCELERATOR_MAX_WINDOWS = 8192
#: Timed passes per size before choosing (after one untimed warm-up pass): rounds in which
#: every size runs once, next to the others.
ROUNDS = 5
#: A stacked size is kept only where its time per candidate, as a share of one by one's in the
#: same round (median over the rounds), is below ``1 - MARGIN``: a tie taken for a gain measured
#: 0.980x [0.960, 0.999] one by one (``benchmarks.perf --quick``, docs/performance.md).
MARGIN = 0.05
#: The file in the cache folder that keeps the choices.
FILE = "pass_sizes.json"

_TUNERS: dict[str, PassSizeTuner] = {}


def candidate_sizes(windows: int, runtime: Runtime) -> list[int]:
    """The sizes worth trying for passes of ``windows`` windows per candidate (1 always)."""
    bound = ACCELERATOR_MAX_WINDOWS if runtime.accelerator else CPU_MAX_WINDOWS
    return [s for s in SIZES if s == 1 or s * windows <= bound]


class PassSizeTuner:
    """Times real passes of each size in turn and keeps the fastest per candidate.

    Parameters
    ----------
    workload : mapping
        What the timing is valid for (host signature, network, windows, metrics); its hash
        is the key in the cache file.
    sizes : sequence of int
        Candidates per pass to try; one size means nothing to tune.
    path : Path, optional
        The cache file; ``None`` keeps the choice in this process only.
    rounds : int
        Timed passes per size; sizes are taken in turn (each round in a rotated order), so
        the host's drift falls on all alike.

    Attributes
    ----------
    chosen_ : int or None
        Candidates per pass once chosen (read from the cache, or measured here).
    seconds_ : dict
        size -> the timed passes' seconds per candidate.
    """

    def __init__(
        self,
        workload: Mapping[str, Any],
        sizes: Sequence[int],
        path: Path | None = None,
        rounds: int = ROUNDS,
    ) -> None:
        self.workload = dict(workload)
        self.key = content_hash(self.workload)
        self.sizes = list(sizes)
        self.path = path
        self.seconds_: dict[int, list[float]] = {s: [] for s in self.sizes}
        self._lock = threading.Lock()  # scorers of one process may score from several threads
        self.chosen_: int | None = self.sizes[0] if len(self.sizes) == 1 else self._stored()
        # (size, timed): an untimed warm-up (first allocations), then the rounds
        self._plan = deque([(self.sizes[0], False)])
        for r in range(rounds):
            order = self.sizes[r % len(self.sizes) :] + self.sizes[: r % len(self.sizes)]
            self._plan.extend((s, True) for s in order)

    def _stored(self) -> int | None:
        table = read_json(self.path) if self.path is not None and self.path.exists() else None
        entry = table.get(self.key) if isinstance(table, dict) else None
        chosen = entry.get("candidates_per_pass") if isinstance(entry, dict) else None
        return chosen if chosen in self.sizes else None

    def next_size(self) -> int:
        """Candidates to put in the next pass."""
        with self._lock:
            return self.chosen_ if self.chosen_ is not None else self._plan[0][0]

    def record(self, size: int, candidates: int, seconds: float) -> None:
        """Note a pass of ``candidates`` candidates (asked ``size``) that took ``seconds``.

        Only a full pass of the planned size counts.  After the last one, each size's time
        per candidate is taken as a share of one by one's in the same round (so that a slow
        spell of the host falls on both), and the size with the lowest median share is
        chosen (the smaller on a tie) where that share is below ``1 - MARGIN``, else one by
        one; the choice is saved.
        """
        with self._lock:
            planned = self._plan[0][0] if self.chosen_ is None else None
            if size != planned or candidates != size:  # chosen already, or a short last pass
                return
            _, timed = self._plan.popleft()
            if timed:
                self.seconds_[size].append(seconds / candidates)
            if self._plan:
                return
            first = self.seconds_[self.sizes[0]]
            shares = {s: statistics.median(a / b for a, b in zip(v, first))
                      for s, v in self.seconds_.items()}  # fmt: skip
            fastest = min(self.sizes, key=lambda s: (shares[s], s))
            self.chosen_ = fastest if shares[fastest] < 1 - MARGIN else self.sizes[0]
        self._save(shares)

    def _save(self, shares: Mapping[int, float]) -> None:
        if self.path is None:
            return
        try:
            table = read_json(self.path) if self.path.exists() else {}
            table = table if isinstance(table, dict) else {}
            table[self.key] = {
                "candidates_per_pass": self.chosen_,
                "seconds_per_candidate": {
                    str(s): statistics.median(v) for s, v in self.seconds_.items()
                },
                "share_of_one_by_one": {str(s): m for s, m in shares.items()},
                "workload": self.workload,
                "measured": datetime.datetime.now(datetime.timezone.utc).isoformat(),
            }
            # read, add, replace whole: a concurrent writer's entry may be lost, and is
            # measured again by the next run that needs it
            text = json.dumps(table, indent=1, sort_keys=True, default=json_default)
            atomic_write_text(self.path, text)
        except OSError:  # a read-only cache: the choice still holds in this process
            pass


@lru_cache(maxsize=8)
def _host(runtime: Runtime) -> tuple[tuple[str, Any], ...]:
    sig = runtime.host()
    sig.pop("threads")  # read per pass: a command's thread count can change under load
    return tuple(sig.items())


def tuner(workload: Mapping[str, Any], windows: int, runtime: Runtime) -> PassSizeTuner:
    """The process's tuner for this host and ``workload`` (made on first use), kept in the
    runtime's cache folder."""
    try:
        cache_dir = resolve_cache_dir(runtime.cache_dir)
    except InputError:  # a bad cache path is the model cache's error to raise
        cache_dir = None
    full = {**dict(_host(replace(runtime, progress=False))), "threads": torch.get_num_threads()}
    full.update(workload)
    path = cache_dir / FILE if cache_dir is not None else None
    key = f"{content_hash(full)}:{path}"
    if key not in _TUNERS:
        _TUNERS[key] = PassSizeTuner(full, candidate_sizes(windows, runtime), path)
    return _TUNERS[key]
