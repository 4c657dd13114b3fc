"""Devices, threads and precision: every entry point takes ``device``, a device that is not
there is refused with the devices that are, checkpoints load on any device."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from placement import compute, runtime
from placement.api import prepare, select_sensors
from placement.cli import main
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.metric_names import METRICS
from placement.run.config import ComputeConfig, RunConfig
from placement.runtime import Runtime, Seeds
from placement.scorers import MaskedScorer
from placement.scorers.finetune import FinetuneScorer
from placement.scorers.kinds import build_scorer
from placement.scorers.retrain import RetrainScorer
from placement.testing import oracle_scorer, signal_dataset
from surrogates.model import PoseSurrogate, build_surrogate
from surrogates.training import TrainConfig, cache_key, fit
from tests.conftest import TINY_NET, TINY_TRAIN
from tests.helpers import uncached

MISSING = f"cuda:{torch.cuda.device_count() + 7}"  # no machine has this one
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


def test_auto_and_cpu_resolve():
    assert compute.resolve_device("cpu") == torch.device("cpu")
    assert compute.resolve_device("auto").type in ("cpu", "cuda", "mps")
    assert compute.resolve_device(None) == compute.resolve_device("auto")
    assert "cpu" in compute.available_devices()


@pytest.mark.parametrize(
    "bad", [MISSING, "tpu-ish", "mps" if not compute._mps_available() else MISSING]
)
def test_a_device_that_is_not_there_is_named_with_those_that_are(bad):
    with pytest.raises(InputError, match="device") as err:
        compute.resolve_device(bad)
    assert "cpu" in str(err.value) or "use 'auto'" in str(err.value)


def test_threads_setting(monkeypatch):
    monkeypatch.setenv(compute.THREADS_ENV, "1")
    assert compute.resolve_threads("auto") == 1
    assert compute.resolve_threads(3) == 3
    assert compute.resolve_threads(None) is None
    monkeypatch.setenv(compute.THREADS_ENV, "many")
    with pytest.raises(InputError, match=compute.THREADS_ENV):
        compute.resolve_threads("auto")
    monkeypatch.delenv(compute.THREADS_ENV)
    n = compute.resolve_threads("auto")
    assert 1 <= n <= compute.usable_cores()
    for bad in (0, -2, "x", 1.5, True):
        with pytest.raises(InputError, match="positive integer"):
            compute.resolve_threads(bad)


def test_free_cores_lie_within_the_usable_cores():
    compute._FREE_CACHE.clear()
    assert 0.0 <= compute.free_cores(sample_s=0.05) <= compute.usable_cores()


def test_precision_checks():
    with pytest.raises(InputError, match="unknown precision"):
        compute.check_precision("fp8")
    with pytest.raises(InputError, match="needs a GPU"):
        Runtime.resolve("cpu", "fp16")
    with pytest.raises(InputError, match="unknown precision"):
        TrainConfig(precision="half")


def test_train_config_refuses_a_missing_device_and_keys_hold_the_cpu_threads():
    with pytest.raises(InputError, match="not available"):
        TrainConfig(device=MISSING)
    w = signal_dataset(n=12, t=12).windows(12, 12)
    m = build_surrogate("transformer", len(w.pool), **TINY_NET["transformer"])

    def keys(threads):
        return {cache_key(m, w, w, TrainConfig(device=d, threads=threads)) for d in ("cpu", "auto")}

    # on this CPU-only machine "auto" is the CPU; torch's own setting (None) is its count
    assert keys(1) != keys(2) and len(keys(1)) == 1
    with compute.torch_threads(2):
        assert keys(None) == keys(2) == keys("auto")  # $IMUOPT_THREADS=2 in the tests
    # a CPU training's last bits depend on the thread count (docs/reproducibility.md)
    assert cache_key(m, w, w, TrainConfig(precision="bf16")) not in keys(2)


def test_every_scorer_and_the_api_take_device_cpu(tiny_dataset, cache_dir):
    data = {"source": tiny_dataset, "window": 32, "stride": 16}
    net = {"network": TINY_NET["transformer"], "train": TINY_TRAIN}
    compute = {"cache_dir": str(cache_dir), "progress": False, "device": "cpu"}
    wb = prepare(data, net, compute=compute)
    assert wb.config["device"] == "cpu" and wb.scorer.device == torch.device("cpu")
    assert wb.scorer.describe()["device"] == "cpu"
    sel = select_sensors(
        3, "ablation", data=data, surrogate=net, compute=compute, problem={"references": ()}
    )
    assert sel.config["resolved"]["device"] == "cpu" and len(sel.sites) == 3
    retrain = wb.build_scorer("retrain", epochs=1)
    assert retrain.train_config.device == "cpu"
    anys = prepare(data, {**net, "any_subset": True}, compute=compute)
    fine = anys.build_scorer("finetune", epochs=1)
    assert fine.train_config.device == "cpu"
    assert MaskedScorer(wb.surrogate, wb.val, device="cpu").device.type == "cpu"


def test_a_missing_device_is_refused_before_any_work(tiny_dataset, tmp_path, capsys):
    with pytest.raises(InputError, match="not available"):
        select_sensors(3, data=tiny_dataset, compute={"device": MISSING, "cache_dir": tmp_path})
    with pytest.raises(InputError, match="not available"):
        oracle = oracle_scorer()
        MaskedScorer(oracle.model, oracle.windows, device=MISSING)
    with pytest.raises(InputError, match="needs a GPU"):
        prepare(tiny_dataset, compute={"device": "cpu", "precision": "fp16", "cache_dir": tmp_path})
    params = '{"n_subjects": 3, "trials": 1, "duration": 2.0}'
    code = main(["select", "--k", "3", "--device", MISSING, "--set", "data.params=" + params,
                 "--out", str(tmp_path), "--quiet"])  # fmt: skip
    assert code == 2
    assert "not available" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.json"))  # refused before anything was written


def test_a_run_file_for_another_machine_builds_here_and_is_refused_where_it_runs():
    from placement.config import ComputeConfig, RunConfig
    from placement.core.errors import ConfigError

    run = RunConfig.from_dict({"compute": {"device": MISSING, "precision": "fp16"}})
    assert run.compute.device == MISSING  # written here for a GPU machine
    with pytest.raises(ConfigError, match="compute.device: .*not available"):
        run.compute.resolve()
    with pytest.raises(ConfigError, match="compute.precision: .*needs a GPU"):
        ComputeConfig(device="cpu", precision="fp16").resolve()
    with pytest.raises(ConfigError, match="compute.device: .*not a device"):
        ComputeConfig(device="toaster")  # a misspelling is refused when built
    on_the_cluster = RunConfig.from_dict({"data": {"source": "bvh:/cluster/captures"}})
    with pytest.raises(ConfigError, match="data.source: '/cluster/captures' does not exist"):
        on_the_cluster.resolve()
    resolved = ComputeConfig(device="cpu", precision="bf16", progress=False).resolve()
    assert resolved == Runtime(progress=False, device=torch.device("cpu"), precision="bf16")


def test_a_checkpoint_loads_on_the_device_asked_for(tmp_path):
    w = signal_dataset(n=12, t=12).windows(12, 12)
    m = build_surrogate("transformer", len(w.pool), **TINY_NET["transformer"])
    fit(m, w, w, TrainConfig(epochs=1, device="cpu"), progress=False)
    m.save(tmp_path / "m.pt")
    loaded, _ = PoseSurrogate.load(tmp_path / "m.pt", device="cpu")
    assert next(loaded.parameters()).device.type == "cpu"
    torch.testing.assert_close(loaded.predict(w.flat), m.predict(w.flat))
    with pytest.raises(InputError, match="not available"):
        PoseSurrogate.load(tmp_path / "m.pt", device=MISSING)


def test_bf16_training_runs_on_the_cpu_and_stays_close():
    w = signal_dataset(n=16, t=12).windows(12, 12)
    losses = {}
    for p in ("fp32", "bf16"):
        m = build_surrogate("transformer", len(w.pool), seed=0, **TINY_NET["transformer"])
        info = fit(m, w, w, TrainConfig(epochs=2, precision=p, device="cpu"), progress=False)
        losses[p] = info["best_val_loss"]
        assert info["device"] == "cpu"
        assert next(m.parameters()).dtype == torch.float32  # autocast, not a cast of the weights
    assert losses["bf16"] == pytest.approx(losses["fp32"], rel=0.2)


def test_bf16_scoring_runs_a_bf16_copy_and_stays_close(transformer_workbench):
    from placement.core.candidates import Candidate

    wb = transformer_workbench
    fp32 = MaskedScorer(wb.surrogate, wb.val, device="cpu")
    bf16 = MaskedScorer(wb.surrogate, wb.val, device="cpu", precision="bf16")
    assert next(bf16.inference_model.parameters()).dtype == torch.bfloat16
    assert next(wb.surrogate.parameters()).dtype == torch.float32  # the model is untouched
    assert not bf16.inference_model.training
    assert fp32.inference_model is wb.surrogate
    pool = wb.val.pool
    cands = [_all(wb.val), Candidate.from_sites(pool, pool.names[:6])]
    for a, b in zip(fp32.score(cands), bf16.score(cands)):
        for metric in ("loc_rot_err", "sip_err", "pos_err"):
            # bf16 keeps 8 bits of mantissa: well under a tenth of a degree on the means
            assert b[metric] == pytest.approx(a[metric], rel=0.02, abs=0.1), metric
    # a subset scorer shares the copy
    assert bf16.subset(4).inference_model is bf16.inference_model


@needs_cuda
def test_trained_on_the_gpu_loads_on_the_cpu(tmp_path):
    w = signal_dataset(n=12, t=12).windows(12, 12)
    m = build_surrogate("transformer", len(w.pool), **TINY_NET["transformer"])
    fit(m, w, w, TrainConfig(epochs=1, device="cuda"), progress=False)
    assert next(m.parameters()).device.type == "cuda"
    m.save(tmp_path / "m.pt")
    cpu, _ = PoseSurrogate.load(tmp_path / "m.pt", device="cpu")
    torch.testing.assert_close(
        cpu.predict(w.flat), m.predict(w.flat.cuda()).cpu(), atol=1e-4, rtol=1e-4
    )
    gpu_scores = MaskedScorer(m, w, device="cuda").score_one(_all(w))
    cpu_scores = MaskedScorer(cpu, w, device="cpu").score_one(_all(w))
    assert gpu_scores["loc_rot_err"] == pytest.approx(cpu_scores["loc_rot_err"], abs=1e-3)


def _all(w):
    from placement.core.candidates import Candidate

    return Candidate.from_sites(w.pool, w.pool.names)


def test_cli_threads_option_is_checked(tmp_path, capsys):
    code = main(["select", "--threads", "zero", "--out", str(tmp_path), "--quiet"])
    assert code == 2
    assert "positive integer" in capsys.readouterr().err


def test_retrain_candidates_are_dealt_to_the_gpus_in_turn(monkeypatch):
    # the assignment only (no GPU runs here): with three GPUs, auto and bare "cuda" configs go
    # to cuda:0, cuda:1, cuda:2, cuda:0 ...; a config naming its own device keeps it
    from placement.scorers import retrain

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 3)
    specs = [("c", TrainConfig(device="auto"), None)] * 3 + [
        ("c", TrainConfig(device="cuda"), None)
    ]
    specs.append(("c", TrainConfig(device="cpu"), None))
    out = retrain._spread_over_gpus(specs)
    assert [cfg.device for _, cfg, _ in out] == ["cuda:0", "cuda:1", "cuda:2", "cuda:0", "cpu"]
    assert all(cfg.epochs == TrainConfig().epochs for _, cfg, _ in out)  # nothing else changed
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert retrain._spread_over_gpus(specs) == specs  # one GPU: nothing to spread


def test_benchmark_device_is_not_part_of_the_results_digest(tmp_path, capsys):
    from benchmarks.config import load_config

    cfg = load_config("quick")
    assert cfg.with_compute(device="cpu").digest() == cfg.digest()  # resumes on another device
    code = main(["benchmark", "quick", "--device", MISSING, "--out", str(tmp_path / "r")])
    assert code == 2
    assert "not available" in capsys.readouterr().err


def test_a_scorer_never_moves_the_model_it_was_given(transformer_workbench):
    model = transformer_workbench.surrogate
    # on the model's own device the scorer uses it as it is (no copy on the CPU path)
    assert MaskedScorer(model, transformer_workbench.val, device="cpu").model is model
    # elsewhere it gets a moved copy: the caller's model stays where it was, for the other
    # scorers that use it (the meta device stands in for a GPU the CPU cannot show)
    moved = Runtime(device=torch.device("meta")).place(model)
    assert moved is not model and next(moved.parameters()).device.type == "meta"
    assert {p.device.type for p in model.parameters()} == {"cpu"}


@pytest.mark.slow
def test_each_retrain_worker_trains_on_its_share_of_the_threads(monkeypatch):
    w = signal_dataset(n=12, t=12).windows(12, 12)
    monkeypatch.setenv("IMUOPT_THREADS", str(compute.usable_cores()))  # as the CLI sets it
    scorer = uncached(lambda: RetrainScorer(
        w, w, "transformer", surrogate_params=TINY_NET["transformer"],
        train_config=TrainConfig(epochs=1, batch_size=8), n_jobs=2,
    ))  # fmt: skip
    pool = scorer.pool
    scorer.score([Candidate(pool, frozenset(pool.names[i : i + 2])) for i in (0, 2)])
    share = max(1, compute.usable_cores() // 2)
    assert scorer.threads_used == [share, share]  # not every core in each worker


def test_the_fp16_loss_scale_round_trips_through_a_checkpoint(tmp_path):
    from surrogates.training import _read_checkpoint, _restore_checkpoint, _save_checkpoint

    cpu = torch.device("cpu")
    model = build_surrogate("transformer", 3, **TINY_NET["transformer"])
    opt = torch.optim.Adam(model.parameters())
    gen = torch.Generator().manual_seed(0)
    scaler = torch.amp.GradScaler("cpu", enabled=True)  # what fp16 training keeps on a GPU
    scaler.scale(torch.ones(()))  # its scale starts lazily
    scaler.update(new_scale=512.0)  # as after some overflowing steps
    path = tmp_path / "ckpt.pt"
    _save_checkpoint(path, model, opt, gen, {"epoch": 3}, cpu, scaler)
    fresh = torch.amp.GradScaler("cpu", enabled=True)
    rest = _restore_checkpoint(_read_checkpoint(path), model, opt, gen, fresh, cpu)
    assert rest["epoch"] == 3 and "scaler" not in rest
    assert fresh.get_scale() == 512.0 and fresh.state_dict() == scaler.state_dict()


def test_seeded_builds_and_searches_leave_every_generator_alone(monkeypatch):
    from strategies.shapley import ShapleyStrategy

    reseeded = []
    monkeypatch.setattr(torch.cuda, "manual_seed_all", lambda seed: reseeded.append(seed))
    before = torch.random.get_rng_state()
    a = build_surrogate("transformer", 3, seed=5, **TINY_NET["transformer"])
    b = build_surrogate("transformer", 3, seed=5, **TINY_NET["transformer"])
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    first = ShapleyStrategy(n_samples=2).select(oracle_scorer(), 2, seed=3)
    again = ShapleyStrategy(n_samples=2).select(oracle_scorer(), 2, seed=3)
    assert first.importances == again.importances
    assert torch.equal(torch.random.get_rng_state(), before)  # the CPU generator restored
    assert reseeded == []  # and no CUDA generator reseeded (fork_rng would not restore them)


def test_precision_reaches_every_scorer_or_is_refused(transformer_workbench):
    wb = transformer_workbench
    with pytest.raises(InputError, match="'fp16' needs a GPU"):  # fp16 on the CPU, refused
        MaskedScorer(wb.surrogate, wb.val, precision="fp16")
    sections = wb.scorer_sections()
    bf16 = dataclasses.replace(wb.runtime, precision="bf16")
    with runtime.using(bf16):
        made = RetrainScorer.from_sections(wb.train, wb.val, **sections, epochs=1)
        assert made.train_config.precision == "bf16"
        supernet = dataclasses.replace(sections["surrogate"], any_subset=True, train={"epochs": 1})
        fine = FinetuneScorer.from_sections(
            wb.train, wb.val, **{**sections, "surrogate": supernet}, epochs=1
        )
        assert fine.train_config.precision == "bf16"
    assert wb.build_scorer("retrain", epochs=1).train_config.precision == "fp32"


def test_a_scorer_is_built_from_the_sections_in_the_runtime_in_force(transformer_workbench):
    """No setup object: the device, cache, executor and seed come from the runtime."""
    wb = transformer_workbench
    sections = wb.scorer_sections()
    assert set(sections) == {"data", "surrogate", "scorer"}
    assert wb.runtime.seeds == Seeds(0) and wb.runtime.cache_dir == wb.sections["compute"].cache_dir
    with runtime.using(dataclasses.replace(wb.runtime, seeds=Seeds(5), executor="local")):
        retrain = build_scorer("retrain", wb.train, wb.val, **sections, epochs=2)
    assert retrain.train_config.seed == 5 and retrain.train_config.epochs == 2
    assert wb.build_scorer("retrain").train_config.seed == 0  # the workbench's own runtime
    with pytest.raises(InputError, match="holds no data/surrogate/scorer section"):
        dataclasses.replace(wb, sections={}).scorer_sections()


def test_the_earlier_from_setup_contract_still_builds_with_a_warning(transformer_workbench):
    """A plug-in written to ``from_setup(setup)`` and code that makes a ScorerSetup still
    work, each warning once with the new spelling."""
    import pickle

    from placement.scorers import Scorer, ScorerSetup

    wb = transformer_workbench
    with pytest.warns(DeprecationWarning, match="ScorerSetup is deprecated"):
        setup = wb.setup
    assert setup.surrogate is wb.sections["surrogate"] and setup.seed == 0
    with pytest.warns(DeprecationWarning, match="ScorerSetup.arch is ScorerSetup.surrogate"):
        assert setup.arch == setup.surrogate.architecture
    with pytest.raises(AttributeError, match="no attribute 'archh'"):
        setup.archh  # noqa: B018
    again = pickle.loads(pickle.dumps(setup))  # as executors send it
    assert again.surrogate == setup.surrogate and again.device == setup.device == "cpu"
    with pytest.warns(DeprecationWarning, match=r"from_sections\(train, val"):
        old = RetrainScorer.from_setup(setup, epochs=1)
    assert old.train_config == wb.build_scorer("retrain", epochs=1).train_config

    class OldScorer(Scorer):  # the earlier contract only
        name = "old"

        def __init__(self, setup: ScorerSetup, scale: float = 1.0):
            super().__init__(setup.train.pool)
            self.setup, self.scale = setup, scale

        @classmethod
        def from_setup(cls, setup, scale: float = 1.0):
            return cls(setup, scale)

        def _evaluate(self, candidates):
            return [{m: self.scale * len(c) for m in METRICS} for c in candidates]

    with runtime.using(dataclasses.replace(wb.runtime, seeds=Seeds(4))):
        with pytest.warns(DeprecationWarning, match="OldScorer is built with from_setup"):
            made = build_scorer(OldScorer, wb.train, wb.val, **wb.scorer_sections(), scale=2.0)
    assert made.scale == 2.0 and made.setup.seed == 4
    assert made.setup.compute.cache_dir == wb.runtime.cache_dir


def test_the_device_type_joins_training_cache_keys_only_off_the_cpu(monkeypatch):
    """A GPU-trained model is not the CPU's (other kernels, other last bits): the device type
    is in the cache key off the CPU, and the host's thread count only on the CPU."""
    from surrogates.training import TrainConfig

    cpu = TrainConfig(device="cpu").key_fields()
    assert "device_type" not in cpu and TrainConfig().key_fields() == cpu  # auto here: the CPU
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    gpu = TrainConfig(device="cuda").key_fields()
    assert gpu.pop("device_type") == "cuda" and gpu == {**cpu, "threads": None}
    assert cpu["threads"] == 2  # $IMUOPT_THREADS=2 in the tests
    assert TrainConfig(device="auto").key_fields()["device_type"] == "cuda"


def test_windows_move_to_a_device_once_and_mask_there(tiny_dataset):
    """The fine-tune scorer uploads its training windows once and masks them on the device
    (the meta device stands in for a GPU: a host mask there would be a device mismatch)."""
    w = tiny_dataset.windows(32, 32)
    assert w.to("cpu") is w
    meta = w.to("meta")
    assert meta.x.device.type == "meta" and meta.fingerprint() == w.fingerprint()
    masked = meta.masked(w.pool.names[:3])
    assert masked.x.device.type == "meta" and masked.x.shape == w.x.shape


def test_each_gpu_gets_one_worker_lane_of_its_own_trainings():
    """Trainings dealt to several GPUs run one worker per GPU, each on its own lane (a shared
    pool could put two on one GPU while another idles); one device: the plain pool."""
    from placement.scorers.retrain import gpu_lanes

    devices = ["cuda:0", "cuda:1", "cuda:2", "cuda:0", "cuda:1"]
    assert gpu_lanes(devices) == {"cuda:0": [0, 3], "cuda:1": [1, 4], "cuda:2": [2]}
    assert gpu_lanes(["cpu", "cpu"]) is None and gpu_lanes(["cuda:0", "cuda:0"]) is None
    assert gpu_lanes(["cuda:0", "cpu"]) is None  # a CPU training among them: the plain pool


def test_a_command_holds_its_thread_count_in_the_runtime(monkeypatch):
    """The count is resolved once per command and read from the runtime, not the load."""
    monkeypatch.delenv(compute.THREADS_ENV, raising=False)
    before = torch.get_num_threads()
    assert runtime.current().threads is None
    with runtime.command(1) as rt:
        assert rt.threads == runtime.current().threads == torch.get_num_threads() == 1
        inside = ComputeConfig(device="cpu", cache_dir="").resolve()  # a run resolved inside
        assert inside.threads == 1 and inside.host()["threads"] == 1
        monkeypatch.setattr(compute, "free_cores", lambda sample_s=0.2: 0.2)
        with runtime.command(1) as inner:  # the same setting inside: the same count
            assert inner.threads == 1
    assert runtime.current().threads is None and torch.get_num_threads() == before


def test_seed_streams_are_named_derivations_of_the_runs_seed():
    s = Seeds(7)
    assert (s.data, s.training, s.search, s.draws, s.test_draws) == (7, 7, 7, 7, 8)
    assert s.verification == (7, 8)
    assert s.resample(2) == Seeds(9) and s.surrogate(1).training == 8
    assert Seeds(7, search_seed=3).search == 3 and Seeds(7, search_seed=3).training == 7
    assert s.to_dict() == {"seed": 7, "data": 7, "training": 7, "search": 7, "draws": 7,
                           "test_draws": 8, "verification": [7, 8]}  # fmt: skip
    cpu = ComputeConfig(device="cpu", cache_dir="")
    assert cpu.resolve(seed=7).seeds == s
    with runtime.settings(seeds=Seeds(4)):
        assert cpu.resolve().seeds == Seeds(4)  # no seed given: the streams in force
    assert RunConfig(problem={"seed": 7}, compute=cpu).resolve().seeds == s


def test_a_selection_records_its_seed_streams_and_the_commands_threads(transformer_workbench):
    sel = select_sensors(3, "forward", workbench=transformer_workbench)
    resolved = sel.config["resolved"]
    assert resolved["seeds"] == Seeds(0).to_dict()
    assert resolved["host"]["threads"] == compute.resolve_threads("auto")
    # a workbench prepared with seed 0, searched with seed 2: the record says which is which
    again = select_sensors(3, "forward", workbench=transformer_workbench, seed=2)
    assert again.config["resolved"]["seeds"]["training"] == 0
    assert again.config["resolved"]["seeds"]["search"] == 2
