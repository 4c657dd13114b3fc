"""Scale-out on real engines: one training per cache entry across processes, a stale lock
taken over, the Dask executor against a LocalCluster over TCP on loopback, and Optuna on a
real PostgreSQL server."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from placement import runtime
from tests.helpers import uncached

pytestmark = [pytest.mark.slow, pytest.mark.integration]

ROOT = Path(__file__).resolve().parents[2]
TINY_RUN = """
[data]
params = { n_subjects = 4, trials = 1, duration = 2.0, activities = ["walk", "waving"] }
window = 32
stride = 32

[surrogate]
network = { d_model = 16, layers = 1, heads = 2, ff = 32 }
train = { epochs = 2, batch_size = 16 }

[problem]
k = 2
references = []

[strategy]
name = "ablation"

[compute]
threads = 1
progress = false
"""


def _imuopt(*argv: str, **kw) -> subprocess.Popen:
    code = "import sys; from placement.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen([sys.executable, "-c", code, *argv], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)  # fmt: skip


def test_two_runs_on_one_empty_cache_train_the_surrogate_once(tmp_path):
    """Started together: one trains, the other waits on the entry's lock and loads what the
    first stored; both choose the same sites."""
    run = tmp_path / "run.toml"
    run.write_text(TINY_RUN)
    cache = str(tmp_path / "cache")
    procs = [
        _imuopt(
            "select",
            "--config",
            str(run),
            "--set",
            f"compute.cache_dir={cache!r}",
            "--out",
            str(tmp_path / f"out{i}"),
        )  # fmt: skip
        for i in range(2)
    ]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    how = sorted("loaded from cache" in o[0] for o in outs)
    assert how == [False, True], [o[0] for o in outs]
    chosen = [
        json.loads(next((tmp_path / f"out{i}").glob("selection-*.json")).read_text())["sites"]
        for i in range(2)
    ]
    assert chosen[0] == chosen[1]


def test_a_lock_whose_holder_was_killed_is_taken_over(tmp_path):
    """A holder SIGKILLed while it holds the entry's lock leaves no lock behind (the
    operating system's flock dies with it): the next training takes the entry."""
    from placement.api import prepare
    from surrogates.training import entry_lock

    entry = tmp_path / "surrogates" / "entry.pt"
    entry.parent.mkdir(parents=True)
    hold = (
        "import sys; from pathlib import Path; from surrogates.training import entry_lock\n"
        f"with entry_lock(Path({str(entry)!r})):\n"
        "    print('held', flush=True); sys.stdin.read()\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", hold], cwd=ROOT, text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)  # fmt: skip
    assert holder.stdout.readline().strip() == "held"
    from filelock import FileLock, Timeout

    with pytest.raises(Timeout):  # held: a second holder would wait
        FileLock(f"{entry}.lock").acquire(timeout=0)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    with entry_lock(entry):  # taken over at once, no wait
        pass
    # and a real training into that cache folder goes through
    wb = prepare({"params": {"n_subjects": 3, "trials": 1, "duration": 2.0,
                             "activities": ["walk"]}, "window": 32, "stride": 32},
                 {"network": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
                  "train": {"epochs": 1}},
                 compute={"cache_dir": str(tmp_path), "progress": False})  # fmt: skip
    assert wb.training["cached"] is False and Path(wb.training["path"]).is_file()


# -- Dask ------------------------------------------------------------------------------------

TINY_GRID = ROOT / "tests" / "configs" / "tiny.toml"
#: fields that time the run, not what it computed
TIMINGS = ("train_seconds", "latency_ms_per_frame", "seconds")


@pytest.fixture(scope="module")
def scheduler():
    """A real Dask cluster: a scheduler and two one-thread worker processes, TCP on
    loopback."""
    distributed = pytest.importorskip("distributed", reason="needs the cluster extra")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        protocol="tcp", dashboard_address=None,
    )  # fmt: skip
    yield cluster.scheduler_address.removeprefix("tcp://")
    cluster.close()


def _untimed(value):
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in TIMINGS}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


@contextlib.contextmanager
def _a_worker_dies(scheduler: str, flag: Path):
    """The first worker to finish a training epoch in a job SIGKILLs itself there, in the
    middle of the job (a lost machine, the job lost with it); ``flag`` records the death.  A
    plugin on every worker wraps the epoch in that worker's process only, so the job's code
    is unchanged; the cluster's nanny starts a new worker in place of the dead one."""
    from distributed import WorkerPlugin

    from placement.executors import dask_client

    class DieAfterAnEpoch(WorkerPlugin):
        def setup(self, worker):
            from surrogates import training

            self.real = real = training._train_epoch

            def epoch_then_die(*args, **kwargs):
                loss = real(*args, **kwargs)
                try:  # one worker, however many finish an epoch at once
                    os.close(os.open(flag, os.O_CREAT | os.O_EXCL))
                except FileExistsError:
                    return loss
                os.kill(os.getpid(), signal.SIGKILL)

            training._train_epoch = epoch_then_die

        def teardown(self, worker):
            from surrogates import training

            training._train_epoch = self.real

    client = dask_client(scheduler)
    client.register_plugin(DieAfterAnEpoch(), name="die-after-an-epoch")
    try:
        yield
    finally:
        client.unregister_worker_plugin("die-after-an-epoch")
    assert flag.exists()  # a worker did die


def _dask_run(name: str, scheduler: str, flag: Path):
    return _a_worker_dies(scheduler, flag) if name == "dask" else contextlib.nullcontext()


def test_a_benchmark_on_a_dask_cluster_records_what_the_local_executor_does(
    scheduler, tmp_path, monkeypatch
):
    """... and so does it when a worker dies in the middle of the grid."""
    from benchmarks.store import ResultStore
    from placement.cli import main

    monkeypatch.setenv("IMUOPT_THREADS", "1")  # the cluster's jobs train on one thread
    records = {}
    for name, extra in (("local", []), ("dask", ["--executor", f"dask://{scheduler}"])):
        out = tmp_path / name
        with _dask_run(name, scheduler, tmp_path / "died"):
            assert main(["benchmark", str(TINY_GRID), "--out", str(out), "--quiet", *extra]) == 0
        store = ResultStore(out)
        records[name] = {kind: sorted((_untimed(r) for r in store.records(kind)), key=repr)
                         for kind in ("search", "validate", "fidelity")}  # fmt: skip
    assert [len(records["local"][k]) for k in ("search", "validate", "fidelity")] == [12, 24, 1]
    assert records["dask"] == records["local"]


def _die_once(flag: str, x: int) -> int:
    """Kill the worker running it the first time (a lost machine), then answer."""
    if not os.path.exists(flag):
        Path(flag).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return 2 * x


def test_a_job_whose_dask_worker_died_is_run_again(scheduler, tmp_path):
    from placement.executors import run_jobs

    flag = str(tmp_path / "died")
    got = list(run_jobs(_die_once, [(flag, i) for i in range(4)],
                        executor=f"dask://{scheduler}"))  # fmt: skip
    assert got == [0, 2, 4, 6] and os.path.exists(flag)


def _die_once_with(payload: Payload, flag: str, x: int) -> int:
    return _die_once(flag, x) + len(payload.items)


def test_jobs_whose_shared_data_died_with_its_worker_are_sent_again(tmp_path):
    """On a one-worker cluster the worker holds the data the jobs share; a job kills it. Dask
    alone would cancel every job (the data is gone); the executor sends data and jobs again."""
    distributed = pytest.importorskip("distributed", reason="needs the cluster extra")
    from placement.executors import run_jobs

    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
        protocol="tcp", dashboard_address=None,
    )  # fmt: skip
    try:
        payload, flag = Payload(str(tmp_path / "log"), [0] * 10), str(tmp_path / "died")
        address = cluster.scheduler_address.removeprefix("tcp://")
        with pytest.warns(RuntimeWarning, match="holding data that 3 unfinished jobs share"):
            got = list(run_jobs(_die_once_with, [(payload, flag, i) for i in range(3)],
                                executor=f"dask://{address}"))  # fmt: skip
        assert got == [10, 12, 14] and os.path.exists(flag)
    finally:
        cluster.close()


def test_a_verification_on_a_dask_cluster_is_the_local_one(scheduler, tmp_path, monkeypatch):
    """... even when a worker dies in the middle of the verification."""
    from placement.cli import main

    monkeypatch.setenv("IMUOPT_THREADS", "1")
    run = tmp_path / "run.toml"
    run.write_text(TINY_RUN)
    found = {}
    for name, extra in (("local", []), ("dask", ["--executor", f"dask://{scheduler}"])):
        out = tmp_path / name
        argv = ["select", "--config", str(run), "--verify", "8",
                "--set", "verify.retrain_epochs=1", "--set", "verify.references=['dip6']",
                "--set", f"compute.cache_dir={str(tmp_path / ('cache-' + name))!r}",
                "--out", str(out), *extra]  # fmt: skip
        with _dask_run(name, scheduler, tmp_path / "died"):
            assert main(argv) == 0
        sel = json.loads(next(out.glob("selection-*.json")).read_text())
        found[name] = (sel["sites"], _untimed(sel["verification"]))
    assert found["dask"] == found["local"]


def test_stability_resamples_on_a_dask_cluster_are_the_local_ones(scheduler, monkeypatch):
    from placement.config import RunConfig
    from placement.evaluation.stability import selection_stability
    from placement.testing import signal_dataset
    from tests.conftest import SIGNAL_NET, SIGNAL_TRAIN

    monkeypatch.setenv("IMUOPT_THREADS", "1")
    train_w, val_w, _, _ = signal_dataset().split_windows(24, 24, seed=0)
    train = {**SIGNAL_TRAIN, "epochs": 4}  # the same answer either way is the point, not a good one
    found = {}
    for executor in ("local", f"dask://{scheduler}"):
        run = {"problem": {"k": 2}, "strategy": {"name": "forward"},
               "surrogate": {"network": SIGNAL_NET, "train": train},
               "compute": {"cache_dir": "", "executor": executor}}  # fmt: skip
        res = selection_stability(RunConfig.from_dict(run), train_w, val_w, resamples=2)
        found[executor.split(":")[0]] = (res.placements, res.frequencies)
    assert found["dask"] == found["local"]


class Payload:
    """Data that writes a line to ``log`` each time it is unpickled (not when copied)."""

    def __init__(self, log: str, items: list):
        self.log, self.items = log, items

    def __reduce__(self):
        return _unpickle_payload, (self.log, self.items)

    def __deepcopy__(self, memo):
        return Payload(self.log, list(self.items))


def _unpickle_payload(log: str, items: list) -> Payload:
    with open(log, "a") as f:
        f.write("unpickled\n")
    return Payload(log, items)


def _append_and_count(payload: Payload, x: int) -> int:
    payload.items.append(x)  # a job that changes its argument
    return len(payload.items)


def test_arguments_the_jobs_share_go_to_each_dask_worker_once(scheduler, tmp_path):
    """Six jobs, one payload: unpickled at most once per worker (two) when shared, at least
    once per job when not; either way each job sees its own copy."""
    from placement.executors import run_jobs

    counts = {}
    for share in (True, False):
        log = tmp_path / f"log-{share}"
        payload = Payload(str(log), [0] * 1000)
        got = list(run_jobs(_append_and_count, [(payload, i) for i in range(6)],
                            executor=f"dask://{scheduler}", share=share))  # fmt: skip
        assert got == [1001] * 6 and len(payload.items) == 1000
        counts[share] = log.read_text().count("unpickled")
    assert 1 <= counts[True] <= 2 and counts[False] >= 6  # Dask may unpickle a job twice


def test_a_nested_path_searched_on_a_dask_cluster_is_the_local_one(
    scheduler, nested_workbench, monkeypatch
):
    """Each size's search is a job (the scorer sent once); the path and its scores are those
    of the searches run here."""
    from placement.evaluation.nested import nested_path
    from strategies.greedy import ForwardStrategy

    monkeypatch.setenv("IMUOPT_THREADS", "1")
    found = {}
    for executor in ("local", f"dask://{scheduler}"):
        with runtime.settings(executor=executor):
            steps = nested_path(nested_workbench.scorer, 3, ForwardStrategy())
        found[executor.split(":")[0]] = [
            {k: v for k, v in s.items() if k != "search_evaluations"} for s in steps
        ]
    assert found["dask"] == found["local"]
    assert [s["k"] for s in found["local"]] == [1, 2, 3]


def test_the_strategy_quality_study_on_a_dask_cluster_is_the_local_one(scheduler, monkeypatch):
    """Each strategy run is a job on its own copy of the scorer: the same sites, scores and
    evaluation counts as the runs made here (two strategies of the study's seven)."""
    from benchmarks import strategy_quality
    from placement.testing import interacting_scorer

    monkeypatch.setattr(strategy_quality, "STRATEGIES", ("forward", "random"))
    found = {}
    for executor in ("local", f"dask://{scheduler}"):
        runs = strategy_quality.run_table(interacting_scorer(), 3, range(2), 60, "t", executor)
        found[executor.split(":")[0]] = {
            key: [{k: v for k, v in r.items() if k != "seconds"} for r in table["runs"]]
            for key, table in runs.items()
        }
    assert found["dask"] == found["local"]
    assert list(found["local"]) == ["forward", "forward + swap", "random", "random + swap"]


def test_an_unknown_or_unreachable_executor_is_refused_with_its_forms(capsys):
    from placement.cli import main

    assert main(["select", "--executor", "spark://x", "--k", "2"]) == 2
    assert "unknown executor 'spark://x'; use local" in capsys.readouterr().err
    from placement.core.errors import InputError
    from placement.executors import run_jobs

    with pytest.raises(InputError, match="no Dask scheduler answers at 127.0.0.1:9"):
        list(run_jobs(int, [("1",)], executor="dask://127.0.0.1:9"))


# -- Optuna on PostgreSQL ----------------------------------------------------------------------


def _pg_program(name: str) -> str | None:
    import glob
    import shutil

    found = shutil.which(name) or sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found if isinstance(found, str) else (found[-1] if found else None)


@pytest.fixture(scope="module")
def postgres():
    """A throw-away PostgreSQL cluster listening on loopback only, for this module."""
    import shutil
    import socket
    import tempfile

    initdb, pg_ctl = _pg_program("initdb"), _pg_program("pg_ctl")
    if initdb is None or pg_ctl is None:
        pytest.skip("PostgreSQL is not installed (Debian's postgresql; .ci/run installs it)")
    pytest.importorskip("psycopg", reason="needs the cluster extra (psycopg)")
    folder = Path(tempfile.mkdtemp(prefix="imuopt-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root: its own user runs it
        import pwd

        try:
            owner = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no postgres user to run PostgreSQL")
        os.chown(folder, owner.pw_uid, owner.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    data = folder / "data"
    options = f"-c listen_addresses=127.0.0.1 -p {port} -k {folder} -c fsync=off"
    steps = [
        [initdb, "-D", str(data), "-A", "trust", "-U", "imuopt", "-E", "UTF8"],
        [pg_ctl, "-D", str(data), "-o", options, "-l", str(folder / "log"), "-w", "start"],
    ]
    for step in steps:
        done = subprocess.run(as_user + step, capture_output=True, text=True)
        if done.returncode != 0:
            shutil.rmtree(folder, ignore_errors=True)
            pytest.skip(f"could not start PostgreSQL: {done.stderr.strip()[-300:]}")
    yield f"postgresql://imuopt@127.0.0.1:{port}/postgres"
    subprocess.run(as_user + [pg_ctl, "-D", str(data), "-m", "immediate", "stop"],
                   capture_output=True)  # fmt: skip
    shutil.rmtree(folder, ignore_errors=True)


OPTUNA_WORKER = """
import sys
from placement.testing import oracle_scorer
from strategies.optuna_search import OptunaStrategy

url, worker, victim = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "victim"
scorer = oracle_scorer()
if victim:  # stops inside its first trial's evaluation, and is killed there
    def stuck(candidates, **kw):
        print("in trial", flush=True)
        sys.stdin.read()
    scorer.score = stuck
strategy = OptunaStrategy(n_trials=%(target)d, storage=url, study_name="shared",
                          worker=worker, heartbeat=1, warm_start=())
print("chose", list(strategy.select(scorer, 3, seed=0).sites), flush=True)
"""


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
def test_optuna_workers_on_postgresql_survive_one_killed_mid_trial(postgres):
    """Three workers on one study: the first is SIGKILLed inside a trial; once its
    heartbeat is stale the others fail that trial and run it again; the study reaches its
    target of complete trials with no placement evaluated twice."""
    import optuna
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    target = 12
    script = OPTUNA_WORKER % {"target": target}

    def worker(i, role):
        return subprocess.Popen([sys.executable, "-c", script, postgres, str(i), role], cwd=ROOT,
                                text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)  # fmt: skip

    victim = worker(0, "victim")
    assert victim.stdout.readline().strip() == "in trial", victim.stderr.read()[-2000:]
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    # its silence made to last an hour in the storage's own table: the heartbeat is stale
    # now, with no wait on the clock
    import psycopg

    with psycopg.connect(postgres) as db:
        aged = db.execute("UPDATE trial_heartbeats SET heartbeat = heartbeat - interval '1 hour'")
        assert aged.rowcount == 1  # the dead trial's, the only one that ran
    others = [worker(i, "worker") for i in (1, 2)]
    outs = [p.communicate(timeout=300) for p in others]
    assert [p.returncode for p in others] == [0, 0], [o[1][-2000:] for o in outs]
    study = optuna.load_study(study_name="shared", storage=postgres)
    dead = study.trials[0]
    assert dead.state == optuna.trial.TrialState.FAIL
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    retried = [
        t
        for t in study.trials
        if RetryHeartbeatStaleTrialCallback.retried_trial_number(t) == dead.number
    ]
    # run again once with the dead trial's parameters: completed, or pruned as a repeat where
    # a survivor had meanwhile evaluated that placement itself
    (again,) = retried
    done = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    assert again.params == dead.params and again.state in done
    placements = [frozenset(t.user_attrs["sites"]) for t in complete]
    assert len(placements) == len(set(placements)) >= target  # none evaluated twice
    if again.state == optuna.trial.TrialState.PRUNED:
        assert frozenset(again.user_attrs["sites"]) in placements


def _square(x: int) -> int:
    return x * x


def _what_the_job_got(windows, i: int) -> tuple:
    return windows.lazy, windows.fingerprint(), float(windows.x.sum()) + i


@pytest.mark.parametrize("engine", ["local", "submitit"])
def test_windows_the_jobs_share_are_stored_once_and_read_from_disk(engine, tmp_path, monkeypatch):
    """Local worker processes and submitit's jobs get shared in-memory windows as one stored
    copy (the job carries the files' names, not the frames); ``share=False`` ships them."""
    from placement import executors
    from placement.testing import signal_dataset

    if engine == "submitit":
        pytest.importorskip("submitit", reason="needs the cluster extra")
    monkeypatch.setattr(executors, "STORE_ABOVE", 0)  # the test's windows are small
    w = signal_dataset(n=12, t=12).windows(12, 12)
    spec = "local" if engine == "local" else f"submitit:{tmp_path}"
    jobs = [(w, i) for i in range(2)]
    want = [(True, w.fingerprint(), float(w.x.sum()) + i) for i in range(2)]
    assert list(executors.run_jobs(_what_the_job_got, jobs, executor=spec, n_jobs=2)) == want
    folder = executors._scratch() if engine == "local" else tmp_path / "windows"
    assert (folder / w.fingerprint() / "x.npy").is_file()
    if engine == "local":  # (submitit's path to it is the same; its processes start slowly)
        shipped = list(executors.run_jobs(_what_the_job_got, jobs, n_jobs=2, share=False))
        assert shipped == [(False, *rest) for _, *rest in want]


def _score_in_job(scorer, sites: tuple[str, ...]) -> tuple:
    from placement.core.candidates import Candidate

    arrived = (scorer.windows.lazy, scorer._truth is None)
    return (*arrived, scorer.score_one(Candidate.from_sites(scorer.pool, sites)))


def test_a_shared_masked_scorer_travels_without_its_windows_and_what_it_derived(
    transformer_workbench, monkeypatch
):
    """A scorer that has scored (so holds the truth's kinematics) pickles no larger than a
    fresh one; local workers get it with its windows stored once, and score as here."""
    import pickle

    from placement import executors
    from placement.core.candidates import Candidate
    from placement.scorers import MaskedScorer

    wb = transformer_workbench
    scorer = uncached(lambda: MaskedScorer(wb.surrogate, wb.val, device="cpu"))
    fresh = len(pickle.dumps(scorer))
    sites = tuple(wb.scorer.pool.names[:5])
    here = scorer.score_one(Candidate.from_sites(scorer.pool, sites))
    assert scorer._truth is not None
    assert len(pickle.dumps(scorer)) < 1.05 * fresh  # without the truth it derived
    monkeypatch.setattr(executors, "STORE_ABOVE", 0)  # the test's windows are small
    scorer.clear_cache()
    jobs = [(scorer, sites)] * 2
    got = list(executors.run_jobs(_score_in_job, jobs, n_jobs=2))
    assert [g[:2] for g in got] == [(True, True)] * 2
    assert all(g[2] == pytest.approx(here, rel=1e-6) for g in got)
    assert (executors._scratch() / wb.val.fingerprint() / "x.npy").is_file()
    assert not scorer.windows.lazy and scorer._truth is not None  # the caller's is untouched


def test_submitit_runs_jobs_in_its_local_processes_where_there_is_no_slurm(tmp_path):
    pytest.importorskip("submitit", reason="needs the cluster extra")
    import shutil

    from placement.executors import run_jobs

    if shutil.which("srun"):
        pytest.skip("Slurm is here: the jobs would go to its queue")
    got = list(run_jobs(_square, [(i,) for i in range(3)], executor=f"submitit:{tmp_path}"))
    assert got == [0, 1, 4] and any(tmp_path.iterdir())  # its jobs' files are in FOLDER
