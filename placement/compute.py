"""Where and how tensors are computed: device names, CPU threads, precision names.

This module turns what a user writes (``"auto"``, ``"cpu"``, ``"cuda:1"``, ``"mps"``) into a
:class:`torch.device` or a clear error, and chooses how many CPU threads torch uses (a fixed
count per machine unless asked to follow the load).  :class:`placement.runtime.Runtime`, just
above it, holds a resolved device and precision for the code that computes (placing modules,
autocast, the metrics' dtype).  It sits below the body layer so that synthesis, the surrogates
and the scorers all share it.
"""

from __future__ import annotations

import contextlib
import os
import platform
import time
from collections.abc import Iterator
from typing import Any

import torch

from placement.core.errors import InputError

__all__ = [
    "PRECISIONS",
    "THREADS_ENV",
    "THREAD_SETTINGS",
    "as_tensor",
    "available_devices",
    "check_device",
    "check_precision",
    "check_threads",
    "command_threads",
    "cpu_signature",
    "free_cores",
    "metric_dtype",
    "resolve_device",
    "resolve_threads",
    "torch_threads",
    "usable_cores",
]

#: Environment variable fixing the number of torch CPU threads (an integer >= 1, ``auto`` or
#: ``free``).
THREADS_ENV = "IMUOPT_THREADS"
#: Accepted ``precision`` values: full float32, or bf16 / fp16 autocast.
PRECISIONS = ("fp32", "bf16", "fp16")


def _mps_available() -> bool:
    mps = getattr(torch.backends, "mps", None)
    return bool(mps is not None and mps.is_available())


def available_devices() -> list[str]:
    """Devices torch can use here, e.g. ``["cpu", "cuda:0", "cuda:1"]``."""
    out = ["cpu"]
    if torch.cuda.is_available():
        out += [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    if _mps_available():
        out.append("mps")
    return out


def check_device(device: str | torch.device | None) -> torch.device | None:
    """The device a ``device`` option names, without asking whether this machine has it
    (``None`` for ``"auto"``), so that a run file for a GPU machine can be written here.

    Raises
    ------
    InputError
        When the option is not a device name, or names a kind torch cannot use here.
    """
    if device is None or (isinstance(device, str) and device.strip().lower() == "auto"):
        return None
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise InputError(
            f"{device!r} is not a device: use 'auto', 'cpu', 'cuda', 'cuda:N' or 'mps'"
        ) from exc
    if dev.type not in ("cpu", "cuda", "mps"):
        raise InputError(
            f"device type {dev.type!r} is not supported; use 'auto', 'cpu', 'cuda' or 'mps'"
        )
    return dev


def resolve_device(device: str | torch.device | None = "auto") -> torch.device:
    """The :class:`torch.device` for a ``device`` option, on this machine.

    Parameters
    ----------
    device : str, torch.device or None
        ``"auto"`` (or ``None``): CUDA when available, then Apple MPS, else the CPU.  Otherwise
        any torch device string (``"cpu"``, ``"cuda"``, ``"cuda:1"``, ``"mps"``).

    Raises
    ------
    InputError
        When the device is not a device name, or names one this machine does not have (the
        message lists those it has).
    """
    dev = check_device(device)
    if dev is None:
        if torch.cuda.is_available():
            return torch.device("cuda")
        if _mps_available():
            return torch.device("mps")
        return torch.device("cpu")
    have = available_devices()
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0 or (dev.index is not None and dev.index >= count):
            raise InputError(
                f"device {str(dev)!r} is not available here (devices: {', '.join(have)}); "
                f"use device='auto' or one of those, or install a CUDA build of torch "
                f"(https://pytorch.org/get-started/locally/)"
            )
    elif dev.type == "mps" and not _mps_available():
        raise InputError(
            f"device 'mps' is not available here (devices: {', '.join(have)}); "
            f"use device='auto' or 'cpu'"
        )
    return dev


@contextlib.contextmanager
def seeded_cpu_rng(seed: int) -> Iterator[None]:
    """Inside the block torch's global CPU generator starts from ``seed``; afterwards it is
    back where it was.  No device generator is touched (``torch.manual_seed`` would reseed
    every CUDA generator, which ``fork_rng(devices=[])`` does not restore)."""
    with torch.random.fork_rng(devices=[]):
        torch.random.default_generator.manual_seed(int(seed))
        yield


def metric_dtype(like: torch.Tensor) -> torch.dtype:
    """The dtype for metrics and kinematics computed beside the tensor ``like``: float64,
    except on MPS, which has no float64."""
    return torch.float32 if like.device.type == "mps" else torch.float64


def check_precision(precision: str) -> str:
    """Validate a ``precision`` option: one of :data:`PRECISIONS`.  Whether the device runs
    it is checked where the device is resolved
    (:meth:`placement.runtime.Runtime.resolve`)."""
    if precision not in PRECISIONS:
        raise InputError(f"unknown precision {precision!r}; use one of {', '.join(PRECISIONS)}")
    return precision


_FREE_CACHE: dict[str, float] = {}
_FREE_TTL_S = 30.0


def free_cores(sample_s: float = 0.2) -> float:
    """CPU cores not used by other work right now (0 .. usable cores).

    Measured as the idle fraction over ``sample_s`` seconds (psutil), so a competing process is
    seen at once; remembered for 30 s so that repeated trainings do not sample again.
    """
    now = time.monotonic()
    if now - _FREE_CACHE.get("at", -1e9) < _FREE_TTL_S:
        return _FREE_CACHE["free"]
    usable = usable_cores()
    try:
        import psutil

        me = psutil.Process()
        me.cpu_percent(None)
        busy = psutil.cpu_percent(interval=sample_s) / 100.0 * (os.cpu_count() or usable)
        # this process's own threads are not competition: count them as free
        own = me.cpu_percent(None) / 100.0
        free = min(float(usable), max(0.0, (os.cpu_count() or usable) - busy + own))
    except Exception:  # psutil missing or unsupported here: fall back to the load average
        try:
            free = max(0.0, usable - os.getloadavg()[0])
        except (AttributeError, OSError):
            free = float(usable)
    _FREE_CACHE.update(at=now, free=free)
    return free


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def cpu_signature() -> dict[str, Any]:
    """The CPU this process computes on: its model name, usable cores, torch's version and
    threads (:meth:`placement.runtime.Runtime.host` adds the device)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(
                (line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu
            )
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": usable_cores(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }


#: ``threads`` settings besides a count: ``auto`` (every usable core, the same on every run)
#: and ``free`` (the cores free right now: follows the machine's load).
THREAD_SETTINGS = ("auto", "free")


def resolve_threads(threads: int | str | None = "auto") -> int | None:
    """How many intra-op threads torch should use.

    Parameters
    ----------
    threads : int, "auto", "free" or None
        An integer is used as given.  ``None`` leaves torch's own setting (returns ``None``).
        ``"auto"``: ``$IMUOPT_THREADS`` when set, else every core this process may use
        (:func:`usable_cores`): a fixed count per machine, so the same command gives the same
        result whatever else the machine is running.  ``"free"``: the cores free right now (at
        least 1), which is faster on a busy machine (torch's OpenMP workers spin against other
        processes) but makes a trained surrogate depend on the load: training on the CPU is not
        bit-identical across thread counts (docs/reproducibility.md).

    Raises
    ------
    InputError
        For a value (or ``$IMUOPT_THREADS``) that is not a positive integer, ``auto`` or
        ``free``.
    """
    if threads is None:
        return None
    source = "threads"
    if threads == "auto":
        env = os.environ.get(THREADS_ENV, "").strip()
        if not env or env.lower() == "auto":
            return usable_cores()
        threads, source = env.lower(), f"${THREADS_ENV}"
    if threads == "free":
        return max(1, min(usable_cores(), int(free_cores() + 0.5)))
    return _count(threads, source)


def _count(threads: Any, source: str = "threads") -> int:
    try:
        n = int(threads)
    except (TypeError, ValueError):
        n = 0
    if n < 1 or isinstance(threads, bool) or (isinstance(threads, float) and threads != n):
        raise InputError(
            f"{source} must be a positive integer, 'auto' (every usable core) or 'free' (the "
            f"cores free now); got {threads!r}"
        )
    return n


def check_threads(threads: Any) -> None:
    """Refuse a ``threads`` value that is not ``None``, a positive integer, ``auto`` or
    ``free``, without reading the machine's load."""
    if threads is None or threads in THREAD_SETTINGS:
        return
    _count(threads)


@contextlib.contextmanager
def torch_threads(n: int | str | None) -> Iterator[None]:
    """Use ``n`` intra-op threads (see :func:`resolve_threads`) inside the block, then restore
    the caller's setting."""
    n = resolve_threads(n)
    if not n:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


#: (setting, count) of each enclosing :func:`command_threads`, innermost last
_COMMANDS: list[tuple[Any, int]] = []


@contextlib.contextmanager
def command_threads(threads: int | str | None = "auto") -> Iterator[int]:
    """One thread count for a whole command (training and scoring alike): ``threads`` or, for
    ``None``, ``"auto"`` (see :func:`resolve_threads`), resolved once, set for torch and in
    ``$IMUOPT_THREADS`` (so every training inside resolves ``"auto"`` to the same number);
    both are restored afterwards.  Inside an enclosing command of the same setting its count
    is kept: ``"free"`` reads the load once per command, not once per layer."""
    setting = threads or "auto"
    if _COMMANDS and _COMMANDS[-1][0] == setting:
        n = _COMMANDS[-1][1]
    else:
        n = resolve_threads(setting)
    before = os.environ.get(THREADS_ENV)
    os.environ[THREADS_ENV] = str(n)
    _COMMANDS.append((setting, n))
    try:
        with torch_threads(n):
            yield n
    finally:
        _COMMANDS.pop()
        if before is None:
            os.environ.pop(THREADS_ENV, None)
        else:
            os.environ[THREADS_ENV] = before


def as_tensor(array, dtype: torch.dtype | None = None) -> torch.Tensor:
    """``torch.as_tensor``, except that a read-only array (a memory-mapped cache entry) is
    copied: torch cannot share memory it may not write."""
    import numpy as np

    if isinstance(array, np.ndarray) and not array.flags.writeable:
        return torch.tensor(np.asarray(array), dtype=dtype)
    return torch.as_tensor(array, dtype=dtype)
