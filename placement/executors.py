"""Where batches of independent jobs run: worker processes here, a Dask cluster, or Slurm.

An *executor* is named by a string (``compute.executor`` in a run file, ``--executor`` on the
command line, ``executor`` in a benchmark grid):

- ``"local"`` (the default): joblib's loky worker processes on this machine, ``n_jobs`` of
  them, or the calling process for one;
- ``"dask://HOST:PORT"``: the workers of a running :mod:`dask.distributed` scheduler
  (``dask scheduler`` and ``dask worker``, a ``LocalCluster``, or ``dask-jobqueue`` on
  Slurm or PBS).  A job whose worker dies is run again on another one, by Dask;
- ``"submitit:FOLDER"``: one Slurm job per job through :mod:`submitit` where ``srun``
  exists, else submitit's local processes; FOLDER (shared by the machines) holds the jobs'
  inputs, logs and results.

Every job is a module-level function and its arguments, so it runs the same anywhere; each
trains with one torch thread off this machine (run a Dask worker per core:
``dask worker --nworkers N --nthreads 1``).  Large data is not shipped with each job:

- frame-backed windows from a window store (``data.window_store``) travel as their files'
  names and each job reads them from disk (the store must be on a folder every worker sees);
- windows in memory that several jobs share, alone or as a shared masked scorer's windows,
  are written once as such a store (local worker processes: a temporary folder; submitit:
  ``FOLDER/windows``) and read by the jobs from it; a masked scorer travels without what it
  derived from them (the truth's kinematics), which the job rebuilds;
- on Dask, every other argument that several jobs share (a scorer, settings) goes to the
  cluster once; each job works on its own copy.

Results come back in the jobs' order.  The callers write each result into their cache or
result store as it arrives (atomically), so a run stopped part way keeps what finished.  The
engines are optional: ``pip install 'imuoptimize[cluster]'``.
"""

from __future__ import annotations

import copy
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from placement.core.errors import InputError
from placement.core.optional import require

__all__ = [
    "STORE_ABOVE",
    "Executor",
    "check_executor",
    "executor_for",
    "executor_forms",
    "is_local",
    "run_jobs",
]


class Executor:
    """Runs batches of independent jobs: the contract of an executor plug-in.

    An executor is registered under its ``name`` in the ``imuoptimize.executors`` entry-point
    group and named by a string, ``NAME`` or ``NAME:TARGET`` (``dask://HOST:PORT``,
    ``submitit:FOLDER``): the class is built with the ``TARGET`` text, and refuses a bad one
    then, before any work (:class:`~placement.core.errors.InputError`).
    :func:`placement.testing.check_executor_plugin` checks the contract.

    Attributes
    ----------
    name : str
        The registered name, the spec's text before the first ``:``.
    remote : bool
        Whether jobs leave this machine: they then train with one torch thread each
        (:func:`job_threads`) and a masked scorer's windows travel with them.
    usage : str
        The spec's form, for help and errors (``"dask://HOST:PORT"``).
    """

    name: str = ""
    remote: bool = True
    usage: str = ""

    def __init__(self, target: str = ""):
        self.target = target

    def run(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], *, n_jobs: int = 1, share: bool = True
    ) -> Iterator[Any]:
        """``fn(*job)`` for each job, yielded in the jobs' order (see :func:`run_jobs`)."""
        raise NotImplementedError


class LocalExecutor(Executor):
    """joblib's loky worker processes on this machine, ``n_jobs`` of them, or the calling
    process for one job at a time."""

    name, remote, usage = "local", False, "local"

    def __init__(self, target: str = ""):
        if target:
            raise InputError(f"executor 'local:{target}': the local executor takes no target")
        super().__init__(target)

    def run(self, fn, jobs, *, n_jobs=1, share=True):
        if n_jobs > 1 and len(jobs) > 1:
            from joblib import Parallel, delayed

            jobs = _store_shared(jobs, _scratch()) if share else jobs
            return iter(
                Parallel(n_jobs=n_jobs, backend="loky", return_as="generator")(
                    delayed(fn)(*job) for job in jobs
                )
            )
        return (fn(*job) for job in jobs)


class DaskExecutor(Executor):
    """The workers of a running :mod:`dask.distributed` scheduler at ``HOST:PORT``."""

    name, usage = "dask", "dask://HOST:PORT"

    def __init__(self, target: str = ""):
        address = target[2:] if target.startswith("//") else target
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise InputError(f"executor 'dask:{target}': give the scheduler as dask://HOST:PORT")
        if not 0 < int(port) < 65536:
            raise InputError(
                f"executor 'dask:{target}': port {port} is out of range (1 to 65535); give "
                f"the scheduler's port, 8786 by default"
            )
        super().__init__(address)

    def run(self, fn, jobs, *, n_jobs=1, share=True):
        return _dask(fn, jobs, self.target, share)


class SubmititExecutor(Executor):
    """One Slurm job per job through :mod:`submitit` (its local processes where ``srun`` is
    missing); ``FOLDER``, shared by the machines, holds the jobs' files."""

    name, usage = "submitit", "submitit:FOLDER"

    def __init__(self, target: str = ""):
        if not target:
            raise InputError("executor 'submitit:': name the jobs' folder, submitit:FOLDER")
        folder = Path(target).expanduser()
        above = next((p for p in (folder, *folder.parents) if p.exists()), None)
        if above is not None and not above.is_dir():
            raise InputError(
                f"executor 'submitit:{target}': {str(above)!r} is a file; submitit needs a "
                f"folder for its jobs' files (one the cluster's nodes share)"
            )
        super().__init__(target)

    def run(self, fn, jobs, *, n_jobs=1, share=True):
        jobs = _store_shared(jobs, Path(self.target) / "windows") if share else jobs
        return _submitit(fn, jobs, self.target)


def executor_forms() -> str:
    """The registered executors' spec forms, ``local`` first (for help and errors)."""
    from placement.core import registry

    forms = {}
    for name in registry.names("executor"):
        try:
            forms[name] = registry.load("executor", name).usage or name
        except Exception:  # a broken plug-in is named, not allowed to hide the others
            forms[name] = name
    return ", ".join(forms[n] for n in sorted(forms, key=lambda n: (n != "local", n)))


def executor_for(spec: Any) -> Executor:
    """The executor a spec names, its target checked; an :class:`InputError` lists the
    registered forms for an unknown name."""
    from placement.core import registry

    if not isinstance(spec, str):
        raise InputError(f"executor must be a string ({executor_forms()}); got {spec!r}")
    name, _, target = spec.partition(":")
    if name not in registry.names("executor"):
        raise InputError(f"unknown executor {spec!r}; use {executor_forms()}")
    return registry.load("executor", name)(target)


def check_executor(spec: Any) -> str:
    """``spec`` if it names an executor, else an :class:`InputError` that lists the forms."""
    executor_for(spec)
    return spec


def is_local(spec: str) -> bool:
    """Whether the executor ``spec`` names runs its jobs on this machine."""
    return not executor_for(spec).remote


def job_threads(executor: str, n_jobs: int = 1) -> int | None:
    """The torch threads each training job of a batch uses: one on a cluster (a worker per
    core), the usable cores split between ``n_jobs`` local workers, else ``None`` (the
    command's count).  It depends on these settings alone, never on how many jobs one batch
    holds, so a job's result is the same however it was batched."""
    from placement.compute import usable_cores

    if not is_local(executor):
        return 1
    return max(1, usable_cores() // n_jobs) if n_jobs > 1 else None


#: In-memory windows of at least this many bytes that two or more jobs share are written to a
#: store once for the local workers and submitit (smaller ones travel with each job).
STORE_ABOVE = 16 * 2**20


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    *,
    executor: str | None = None,
    n_jobs: int = 1,
    share: bool = True,
) -> Iterator[Any]:
    """``fn(*job)`` for each job, yielded in the jobs' order as they finish.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    jobs : sequence of tuple
        Its arguments, one tuple per job.
    executor : str, optional
        A registered executor's spec (:func:`executor_for`); by default the one in force
        (:mod:`placement.runtime`: a run's ``compute.executor``, else ``"local"``).
    n_jobs : int
        Worker processes of the local executor (1: run here, one after another).
    share : bool
        Send what several jobs share once, not with each job (``False``: with each;
        ``benchmarks.perf`` compares the two).  On Dask, each shared argument object (numbers
        and strings aside) goes to the cluster once.  For local worker processes and
        submitit, shared in-memory windows of :data:`STORE_ABOVE` bytes or more (alone or
        held by a shared argument, a scorer's) are written once to a store the jobs read
        (see the module's text).
    """
    if executor is None:
        from placement import runtime  # torch: not at import (the CLI's help lists executors)

        executor = runtime.current().executor
    runner = executor_for(executor)
    if not jobs:
        return iter(())
    return runner.run(fn, jobs, n_jobs=n_jobs, share=share)


@lru_cache(maxsize=4)
def dask_client(address: str):
    """A client of the scheduler at ``address`` (one per address and process)."""
    import socket

    distributed = require("distributed", "cluster", "the Dask executor")
    host, _, port = address.rpartition(":")
    try:  # a refused or unroutable address fails here at once, not after the client's wait
        socket.create_connection((host, int(port)), timeout=10).close()
        return distributed.Client(f"tcp://{address}", timeout=30, set_as_default=False)
    except OSError as exc:
        raise InputError(
            f"no Dask scheduler answers at {address} ({exc}): start one (`dask scheduler`, "
            f"then `dask worker {address}`) or give its address"
        ) from None


def _dask(fn, jobs, address, share: bool = True) -> Iterator[Any]:
    from concurrent.futures import CancelledError

    client = dask_client(address)

    def submit(some: Sequence[tuple]) -> list:
        f, ready = _scatter_shared(client, fn, some) if share else (fn, list(some))
        # pure=False: two equal jobs (say, the same seed twice) are still two runs
        return [client.submit(f, *job, pure=False) for job in ready]

    futures = submit(jobs)
    for i in range(len(jobs)):
        for attempt in range(_RESUBMITS + 1):
            try:
                yield futures[i].result()
                break
            except CancelledError:
                # Dask reruns a job whose worker died, but not one whose shared argument
                # died with the worker that held it: send those again, with the jobs that
                # have not finished
                if attempt == _RESUBMITS:
                    raise
                again = [j for j in range(i, len(jobs)) if futures[j].status != "finished"]
                warnings.warn(
                    f"a Dask worker died holding data that {len(again)} unfinished jobs "
                    f"share; sending the data and those jobs again",
                    RuntimeWarning,
                    stacklevel=2,
                )
                for j, future in zip(again, submit([jobs[j] for j in again])):
                    futures[j] = future


#: times the jobs whose shared arguments were lost (their workers died) are sent again
_RESUBMITS = 3


def _scatter_shared(client, fn, jobs: Sequence[tuple]) -> tuple[Callable[..., Any], list]:
    """``fn`` and the jobs, or, where two or more jobs share an argument object (the same
    windows, scorer or settings), :func:`_with_copies` and jobs with that argument replaced
    by one future of it: the data goes to the cluster once and each worker fetches it once,
    however many jobs it runs (Dask resolves futures given as arguments)."""
    shared = _shared(jobs, lambda v: not isinstance(v, _SCALARS))
    if not shared:
        return fn, list(jobs)
    # hash=False: equal-looking objects are not taken to be the same data
    futures = dict(zip(shared, client.scatter(list(shared.values()), hash=False)))
    out = []
    for job in jobs:
        at = tuple(j for j, v in enumerate(job) if id(v) in futures)
        out.append((fn, at, *(futures.get(id(v), v) for v in job)))
    return _with_copies, out


def _with_copies(fn: Callable[..., Any], at: tuple[int, ...], *args: Any) -> Any:
    """``fn(*args)`` with the arguments at ``at`` copied first: a worker holds one object per
    scattered future for all its jobs (and threads), and a job must not see another's changes
    (a scorer's cache and counters), as it would not with its own pickled arguments."""
    args = tuple(copy.deepcopy(a) if i in at else a for i, a in enumerate(args))
    return fn(*args)


#: arguments small enough to travel with every job (their ids are no sign of sharing)
_SCALARS = (str, bytes, int, float, bool, type(None))


def _store_shared(jobs: Sequence[tuple], folder: Path) -> list[tuple]:
    """The jobs with each in-memory :class:`~placement.data.windows.Windows` argument that two
    or more of them share and that holds :data:`STORE_ABOVE` bytes or more replaced by its
    copy stored under ``folder`` (:meth:`~placement.data.windows.Windows.stored`), which
    pickles as its files' names; a shared argument that holds such windows as attributes (a
    scorer's ``windows``) is replaced by a shallow copy holding the stored ones."""
    from placement.data.windows import Windows

    def big(v: Any) -> bool:
        return isinstance(v, Windows) and v.nbytes >= STORE_ABOVE

    def held(v: Any) -> dict[str, Windows]:
        return {name: a for name, a in getattr(v, "__dict__", {}).items() if big(a)}

    stored = {}
    for i, v in _shared(jobs, lambda v: big(v) or bool(held(v))).items():
        if big(v):
            stored[i] = v.stored(folder)
            continue
        stored[i] = copy.copy(v)
        for name, w in held(v).items():
            setattr(stored[i], name, w.stored(folder))
    return [tuple(stored.get(id(v), v) for v in job) for job in jobs]


def _shared(jobs: Sequence[tuple], wanted: Callable[[Any], bool]) -> dict[int, Any]:
    """The ``wanted`` argument objects that two or more jobs take, by ``id``."""
    values = {id(v): v for job in jobs for v in job if wanted(v)}
    counts = Counter(i for job in jobs for i in {id(v) for v in job if id(v) in values})
    return {i: values[i] for i, n in counts.items() if n > 1}


@lru_cache(maxsize=1)
def _scratch() -> Path:
    """This process's folder for the local workers' stored windows, removed at its exit."""
    import atexit
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="imuopt-windows-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def _submitit(fn, jobs, folder) -> Iterator[Any]:
    submitit = require("submitit", "cluster", "the submitit executor")
    ex = submitit.AutoExecutor(folder=folder)
    ex.update_parameters(timeout_min=24 * 60)
    columns = [list(c) for c in zip(*jobs)]
    for job in ex.map_array(fn, *columns):
        yield job.result()
