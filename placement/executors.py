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
``dask worker --nworkers N --nthreads 1``).  An argument that several jobs share (the same
windows or scorer) goes to a Dask cluster once, and each job works on its own copy of it.
Results come back in the jobs' order.  The callers write each result into their cache or
result store as it arrives (atomically), so a run stopped part way keeps what finished.  The
engines are optional: ``pip install 'imuoptimize[cluster]'``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from functools import lru_cache
from typing import Any

from placement.core.errors import InputError
from placement.core.optional import require

__all__ = ["check_executor", "is_local", "run_jobs", "shares_arguments"]

HELP = "local (worker processes here), dask://HOST:PORT (a Dask scheduler) or submitit:FOLDER"


def check_executor(spec: Any) -> str:
    """``spec`` if it names an executor, else an :class:`InputError` that lists the forms."""
    if not isinstance(spec, str):
        raise InputError(f"executor must be a string ({HELP}); got {spec!r}")
    if spec == "local":
        return spec
    if spec.startswith("dask://"):
        host, _, port = spec[len("dask://") :].rpartition(":")
        if not host or not port.isdigit():
            raise InputError(f"executor {spec!r}: give the scheduler as dask://HOST:PORT")
        return spec
    if spec.startswith("submitit:") and len(spec) > len("submitit:"):
        return spec
    raise InputError(f"unknown executor {spec!r}; use {HELP}")


def is_local(spec: str) -> bool:
    return spec == "local"


def shares_arguments(spec: str) -> bool:
    """Whether ``spec`` sends the arguments its jobs share once (Dask), not with each job."""
    return spec.startswith("dask://")


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    *,
    executor: str = "local",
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
    executor : str
        :func:`check_executor`'s forms.
    n_jobs : int
        Worker processes of the local executor (1: run here, one after another).
    share : bool
        On Dask, send each argument object that several jobs share (the same windows, scorer
        or settings; numbers and strings aside) to the cluster once instead of with every
        job (``False``: with each job; ``benchmarks.perf`` compares the two).  The local
        executor's worker processes get each job's arguments with it; submitit writes each
        job's arguments to FOLDER (:func:`shares_arguments`).
    """
    check_executor(executor)
    if not jobs:
        return iter(())
    if executor.startswith("dask://"):
        return _dask(fn, jobs, executor[len("dask://") :], share)
    if executor.startswith("submitit:"):
        return _submitit(fn, jobs, executor[len("submitit:") :])
    if n_jobs > 1 and len(jobs) > 1:
        from joblib import Parallel, delayed

        return iter(
            Parallel(n_jobs=n_jobs, backend="loky", return_as="generator")(
                delayed(fn)(*job) for job in jobs
            )
        )
    return (fn(*job) for job in jobs)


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
    client = dask_client(address)
    if share:
        fn, jobs = _scatter_shared(client, fn, jobs)
    # pure=False: two equal jobs (say, the same seed twice) are still two runs
    futures = [client.submit(fn, *job, pure=False) for job in jobs]
    for future in futures:
        yield future.result()


def _scatter_shared(client, fn, jobs: Sequence[tuple]) -> tuple[Callable[..., Any], list]:
    """``fn`` and the jobs, or, where two or more jobs share an argument object (the same
    windows, scorer or settings), :func:`_with_copies` and jobs with that argument replaced
    by one future of it: the data goes to the cluster once and each worker fetches it once,
    however many jobs it runs (Dask resolves futures given as arguments)."""
    values = {id(v): v for job in jobs for v in job if not isinstance(v, _SCALARS)}
    counts = Counter(i for job in jobs for i in {id(v) for v in job if id(v) in values})
    shared = [i for i, n in counts.items() if n > 1]
    if not shared:
        return fn, list(jobs)
    # hash=False: equal-looking objects are not taken to be the same data
    futures = dict(zip(shared, client.scatter([values[i] for i in shared], hash=False)))
    out = []
    for job in jobs:
        at = tuple(j for j, v in enumerate(job) if id(v) in futures)
        out.append((fn, at, *(futures.get(id(v), v) for v in job)))
    return _with_copies, out


def _with_copies(fn: Callable[..., Any], at: tuple[int, ...], *args: Any) -> Any:
    """``fn(*args)`` with the arguments at ``at`` copied first: a worker holds one object per
    scattered future for all its jobs (and threads), and a job must not see another's changes
    (a scorer's cache and counters), as it would not with its own pickled arguments."""
    import copy

    args = tuple(copy.deepcopy(a) if i in at else a for i, a in enumerate(args))
    return fn(*args)


#: arguments small enough to travel with every job (their ids are no sign of sharing)
_SCALARS = (str, bytes, int, float, bool, type(None))


def _submitit(fn, jobs, folder) -> Iterator[Any]:
    submitit = require("submitit", "cluster", "the submitit executor")
    ex = submitit.AutoExecutor(folder=folder)
    ex.update_parameters(timeout_min=24 * 60)
    columns = [list(c) for c in zip(*jobs)]
    for job in ex.map_array(fn, *columns):
        yield job.result()
