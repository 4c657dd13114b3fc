"""What a run settles once at its entry point and every layer below reads, instead of
parameters threaded through each call: where tensors are computed, at which precision and
with how many CPU threads, whether progress bars are shown, where trained models and made
datasets are cached, where batches of independent jobs run, and the seeds of its random
streams.

A :class:`Runtime` is resolved from what a user writes (``device="auto"``,
``precision="bf16"``) once, by :meth:`Runtime.resolve`, which is where this machine is
checked (a GPU it lacks, fp16 on a CPU).  Code that computes holds one and asks it:
:meth:`~Runtime.place` a module there, open its :meth:`~Runtime.autocast`, the
:attr:`~Runtime.metric_dtype` for kinematics, the :meth:`~Runtime.host` signature a timing is
valid for.

The runtime in force is held in a context, as scikit-learn's ``config_context``:
``placement.api.run`` and ``prepare`` put the run's ``compute`` section, resolved, in force
with the run's seed streams (:class:`Seeds`) and the command's thread count
(:func:`command`).  The public entry points that take ``progress=`` (a strategy's
``select``, ``train_surrogate``, ``fit``, ``verify``, ``selection_stability``,
``nested_path``, ``train_bundle``) or ``cache_dir=`` (``train_surrogate``, ``load_dataset``
and the built-in and AMASS loaders) set it for their own call.  Anything else follows the
settings around it: a scorer made on its own, a loader, a nested path::

    from placement import runtime

    with runtime.settings(progress=True, cache_dir="/scratch/imuopt",
                          executor="dask://10.0.0.5:8786"):
        dataset = bvh_dataset("captures/")
        scorer = RetrainScorer(train, val)  # caches there, trains on the Dask cluster

The setting is a :class:`contextvars.ContextVar`, so it holds per thread and per task; work
sent to other processes (executors) runs with the defaults, without bars, unless the job puts
a runtime of its own in force (the stability and sensitivity jobs do).  A scorer keeps what
it reads of the runtime in force when it is made (the masked scorer its whole
:attr:`~placement.scorers.MaskedScorer.runtime`, the retrain scorer its cache and executor),
so where its tensors go does not change when the context does.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import torch

from placement import compute
from placement.core.errors import InputError

__all__ = ["Runtime", "Seeds", "bars", "command", "current", "settings", "using"]


@dataclass(frozen=True)
class Seeds:
    """The random streams of one run, each derived from the run's seed in one named place.

    Every stream is recorded with a selection (``config.resolved.seeds``), so the seed a
    result depends on can be read rather than reconstructed.

    Parameters
    ----------
    seed : int
        The run's seed (``problem.seed``; ``prepare(seed=...)``).
    search_seed : int, optional
        The search's own seed where it differs from the data's and surrogate's: a run on a
        workbench prepared with another seed searches with its ``problem.seed`` on the
        workbench's surrogate.
    """

    seed: int = 0
    search_seed: int | None = None

    @property
    def data(self) -> int:
        """Data synthesis and the train/validation/test split."""
        return self.seed

    @property
    def training(self) -> int:
        """The whole-pool surrogate's initialisation and batch order, and each of a scorer's
        own trainings (a retrained or fine-tuned candidate)."""
        return self.seed

    @property
    def search(self) -> int:
        """The strategy's own randomness."""
        return self.seed if self.search_seed is None else self.search_seed

    @property
    def draws(self) -> int:
        """The sensor error model's draws on the validation windows."""
        return self.seed

    @property
    def test_draws(self) -> int:
        """The error model's draws on the test windows (a stream apart from validation's)."""
        return self.seed + 1

    @property
    def verification(self) -> tuple[int, int]:
        """The training seeds each verified placement is retrained with."""
        return (self.seed, self.seed + 1)

    def resample(self, b: int) -> Seeds:
        """The streams of the ``b``-th bootstrap resample: a run of its own (its subjects'
        draw, its surrogate and its search)."""
        return Seeds(self.seed + b)

    def surrogate(self, i: int) -> Seeds:
        """The streams of the ``i``-th extra surrogate of a sensitivity analysis (0: the
        run's own); only its training differs, the search keeps the run's seed."""
        return Seeds(self.seed + i)

    def to_dict(self) -> dict[str, Any]:
        """Each stream's seed, by name."""
        return {"seed": self.seed, "data": self.data, "training": self.training,
                "search": self.search, "draws": self.draws, "test_draws": self.test_draws,
                "verification": list(self.verification)}  # fmt: skip


@dataclass(frozen=True)
class Runtime:
    """The settings in force: a resolved device and precision, whether bars show, the
    cache and the executor.

    Build one with :meth:`resolve` (which checks the device and precision against this
    machine); the bare constructor trusts its arguments.

    Parameters
    ----------
    progress : bool
        Show progress bars (tqdm) for long loops: data synthesis, training epochs, searches,
        verification rungs, resamples.
    device : torch.device
        Where tensors are computed.
    precision : str
        ``"fp32"``, or ``"bf16"`` / ``"fp16"`` autocast (:data:`placement.compute.PRECISIONS`).
    cache_dir : str or None
        Where trained models, made datasets and pass sizes are cached: ``None`` the default
        (``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``), ``""`` nowhere
        (:func:`placement.core.cache.resolve_cache_dir`).
    executor : str
        Where batches of independent jobs run (:mod:`placement.executors`): ``"local"``,
        ``"dask://HOST:PORT"``, ``"submitit:FOLDER"`` or a registered plug-in's spec.
    threads : int or None
        torch's intra-op CPU threads, as the command resolved them once
        (:func:`placement.compute.command_threads`); ``None``: not set by a command, torch's
        own count.
    seeds : Seeds
        The run's random streams.
    """

    progress: bool = False
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    precision: str = "fp32"
    cache_dir: str | Path | None = None
    executor: str = "local"
    threads: int | None = None
    seeds: Seeds = field(default_factory=Seeds)

    @classmethod
    def resolve(
        cls,
        device: str | torch.device | None = "auto",
        precision: str = "fp32",
    ) -> Runtime:
        """The runtime for a ``device`` option (``"auto"``: CUDA, then MPS, else the CPU) and
        a ``precision``, with the bar setting in force.

        Raises
        ------
        InputError
            For a device this machine lacks, an unknown precision, fp16 on the CPU, or bf16
            on a GPU without it.
        """
        dev = compute.resolve_device(device)
        compute.check_precision(precision)
        if precision == "fp16" and dev.type == "cpu":
            raise InputError("precision 'fp16' needs a GPU; on the CPU use 'bf16' or 'fp32'")
        if precision == "bf16" and dev.type == "cuda" and not torch.cuda.is_bf16_supported():
            raise InputError(  # before Ampere: it would fail mid-run
                f"precision 'bf16' is not supported by {torch.cuda.get_device_name(dev)}; use "
                f"'fp16' or 'fp32' on this GPU"
            )
        return replace(current(), device=dev, precision=precision)

    @property
    def accelerator(self) -> bool:
        """Whether the device is a GPU (CUDA or MPS) rather than the CPU."""
        return self.device.type != "cpu"

    @property
    def metric_dtype(self) -> torch.dtype:
        """float64 for metrics and kinematics, except on MPS, which has no float64."""
        return torch.float32 if self.device.type == "mps" else torch.float64

    def autocast(self) -> contextlib.AbstractContextManager:
        """The autocast context for the precision on the device (a no-op for ``"fp32"``).

        bf16 works on CUDA and on CPUs with bf16 instructions (AVX-512 BF16, AMX); fp16
        needs a GPU (refused by :meth:`resolve`).
        """
        if self.precision == "fp32":
            return contextlib.nullcontext()
        dtype = torch.bfloat16 if self.precision == "bf16" else torch.float16
        return torch.autocast(self.device.type, dtype=dtype)

    def place(self, module: Any) -> Any:
        """``module`` on the device: the module itself when every parameter and buffer is
        there already, else a moved copy.  The caller's module is never moved, since another
        scorer (or the caller) may be using it on its own device."""
        if not isinstance(module, torch.nn.Module):
            return module
        dev = self.device

        def there(t: torch.Tensor) -> bool:
            return t.device.type == dev.type and dev.index in (None, t.device.index)

        if all(there(t) for t in [*module.parameters(), *module.buffers()]):
            return module
        return copy.deepcopy(module).to(dev)

    def host(self) -> dict[str, Any]:
        """What this process computes on: the CPU's model name, usable cores, torch's
        version and threads (the command's count, else torch's own), the device (and the
        GPU's name).  Speed measurements are valid for one such signature; two hosts of the
        same kind share it."""
        out = {**compute.cpu_signature(), "device": str(self.device)}
        if self.threads is not None:
            out["threads"] = self.threads
        if self.device.type == "cuda":
            out["gpu"] = torch.cuda.get_device_name(self.device)
        return out


_DEFAULT = Runtime()
_CURRENT: ContextVar[Runtime | None] = ContextVar("imuoptimize_runtime", default=None)


def current() -> Runtime:
    """The settings in force here."""
    return _CURRENT.get() or _DEFAULT


@contextlib.contextmanager
def settings(**changes) -> Iterator[Runtime]:
    """Change settings for the block; a value of ``None`` keeps the one in force.

    Raises
    ------
    TypeError
        For a name that is not a :class:`Runtime` field.
    """
    known = {f.name for f in fields(Runtime)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise TypeError(f"unknown runtime settings {unknown}; known: {', '.join(sorted(known))}")
    token = _CURRENT.set(replace(current(), **{k: v for k, v in changes.items() if v is not None}))
    try:
        yield current()
    finally:
        _CURRENT.reset(token)


@contextlib.contextmanager
def using(resolved: Runtime) -> Iterator[Runtime]:
    """Put a resolved runtime in force for the block (an entry point's
    :meth:`ComputeConfig.resolve <placement.run.config.ComputeConfig.resolve>`)."""
    token = _CURRENT.set(resolved)
    try:
        yield resolved
    finally:
        _CURRENT.reset(token)


@contextlib.contextmanager
def command(threads: int | str | None = "auto") -> Iterator[Runtime]:
    """One command's thread count in force for the block: resolved once
    (:func:`placement.compute.command_threads`: ``threads``, else ``$IMUOPT_THREADS``, else
    every usable core), set for torch and held as :attr:`Runtime.threads`."""
    with compute.command_threads(threads) as n, settings(threads=n) as rt:
        yield rt


def bars(progress: bool | None = None) -> bool:
    """Whether to show progress bars: ``progress`` where an entry point was given one, else
    the setting in force."""
    return current().progress if progress is None else bool(progress)
