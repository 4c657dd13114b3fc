"""One training loop for every surrogate: Adam, seeded, validated each epoch, early stopping,
and a disk cache keyed by data and configuration so the same model is never trained twice."""

from __future__ import annotations

import contextlib
import copy
import math
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from placement import runtime
from placement.body.sensor_profiles import check_sensor_spec, sensor_models
from placement.compute import check_threads, resolve_device, resolve_threads, torch_threads
from placement.core.cache import resolve_cache_dir
from placement.core.errors import InputError
from placement.core.io import atomic_write, content_hash
from placement.data.windows import Windows

from .evaluation import model_device
from .model import PoseSurrogate, build_surrogate, load_checkpoint

__all__ = [
    "TRAINING_VERSION",
    "TrainConfig",
    "evaluate_loss",
    "fit",
    "torch_threads",
    "train_cached",
    "train_surrogate",
]

#: Bump when training semantics change, so stale cached models are not reused.
TRAINING_VERSION = 3  # 3: the Transformer's CPU dropout masks come from PCG64


#: learning-rate schedules (:class:`TrainConfig`'s ``schedule``)
SCHEDULES = ("constant", "cosine")
#: the cosine schedule's warm-up share of the steps, start and floor as fractions of lr
WARMUP, START, FLOOR = 0.05, 0.1, 0.02


def learning_rate(config: TrainConfig, step: int, total: int) -> float:
    """The learning rate at ``step`` (0-based) of ``total`` under ``config.schedule``."""
    if config.schedule == "constant" or total <= 1:
        return config.lr
    warm = max(1, round(WARMUP * total))
    if step < warm:
        return config.lr * (START + (1 - START) * step / warm)
    done = min(1.0, (step - warm) / max(1, total - warm))
    return config.lr * (FLOOR + (1 - FLOOR) * 0.5 * (1 + math.cos(math.pi * done)))


@dataclass(frozen=True)
class TrainConfig:
    """Training budget and options.

    Parameters
    ----------
    epochs : int
        Maximum passes over the training windows.
    batch_size : int
    lr : float
        Adam learning rate (the peak rate under a schedule).
    schedule : {"constant", "cosine"}
        The learning rate over the run: ``"constant"``, or ``"cosine"``: a linear warm-up
        over the first 5 % of the steps of ``epochs`` epochs from a tenth of ``lr``, then a
        half-cosine down to a fiftieth of it.  It is a function of the step alone, so a
        resumed training continues on the same curve.
    patience : int
        Stop after this many epochs without validation improvement; the best epoch's weights
        are kept.
    any_subset : bool
        Mask a random subset of sites in every example (IMUPoser's lesson), so the model is
        in distribution for any candidate.  Each example keeps each site with a probability
        drawn uniformly from [0.1, 1], and at least one site.
    seed : int
    threads : int, "auto", "free" or None
        torch intra-op threads while this training runs: ``"auto"`` (default) uses
        ``$IMUOPT_THREADS`` or every usable core, ``"free"`` the cores free right now
        (:func:`placement.compute.resolve_threads`), ``None`` leaves torch's setting; the
        caller's setting is restored afterwards.  The count joins the cache key on the CPU.
    device : str
        ``"auto"`` (CUDA, then MPS, else CPU) or a torch device name.  The windows are copied
        to it once and stay there across epochs.  Its type joins the cache key when it is not
        the CPU: a GPU's kernels (CUDA's non-deterministic backward passes among them) give
        other weights than the CPU's, so a CPU run never takes a GPU-trained model for its
        own (and CPU keys stay what they were).  A cached model loads on any device.
    precision : {"fp32", "bf16", "fp16"}
        Autocast precision of the forward pass (``fp16`` with gradient scaling, GPU only).
        Part of the cache key.
    sensors : sensor spec, optional
        Train on real sensors' readings: every batch gets a fresh draw of this error model
        (:mod:`placement.body.sensor_profiles`; a profile name, ``"site=profile,..."`` or a
        dict), seeded by ``seed``, epoch and batch, so a resumed training draws the same.
        ``None`` (default): ideal signals.  Part of the cache key when set.
    """

    epochs: int = 12
    batch_size: int = 32
    lr: float = 2e-3
    schedule: str = "constant"
    patience: int = 3
    any_subset: bool = False
    seed: int = 0
    threads: int | str | None = "auto"
    device: str = "auto"
    precision: str = "fp32"
    sensors: Any = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"training {name} must be a positive integer; got {value!r}")
        if not (isinstance(self.lr, (int, float)) and self.lr > 0):
            raise InputError(f"training lr must be a positive number; got {self.lr!r}")
        if self.schedule not in SCHEDULES:
            raise InputError(
                f"training schedule must be one of {', '.join(SCHEDULES)}; got {self.schedule!r}"
            )
        # a device this machine lacks, or one that cannot run the precision, is refused here
        runtime.Runtime.resolve(self.device, self.precision)
        check_threads(self.threads)
        if self.sensors is not None:
            check_sensor_spec(self.sensors)  # refused here, not mid-training

    def key_fields(self) -> dict[str, Any]:
        """The fields that change what is trained (for cache keys): the device's type only
        when it is not the CPU, and ``precision`` and ``sensors`` only when they are not the
        default (so keys made before they existed still match).  On the CPU ``threads`` is
        the count the training will use (``"auto"`` and ``"free"`` resolved): a Transformer
        trained on 1 thread differs from one trained on 2 in the last bits, so a surrogate
        trained at one count is never served to a run at another."""
        d = asdict(self)
        kind = resolve_device(d.pop("device")).type
        if kind != "cpu":
            d["device_type"] = kind
            d["threads"] = None  # a GPU's result does not depend on the host's threads
        else:
            d["threads"] = resolve_threads(self.threads) or torch.get_num_threads()
        if d["precision"] == "fp32":
            del d["precision"]
        if d["sensors"] is None:
            del d["sensors"]
        if d["schedule"] == "constant":
            del d["schedule"]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, **defaults: Any) -> TrainConfig:
        """From a mapping of field values, naming unknown fields."""
        d = {**defaults, **dict(d or {})}
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise InputError(
                f"unknown training options {unknown}; known: {', '.join(cls.__dataclass_fields__)}"
            )
        return cls(**d)


def _random_site_mask(
    n: int, s: int, gen: torch.Generator, always: Sequence[int] = ()
) -> torch.Tensor:
    """Random site masks (n, s) for any-subset training: each row keeps a random share of
    the sites (at least one), and the sites ``always`` (indices) in every row."""
    keep_p = torch.rand(n, 1, generator=gen) * 0.9 + 0.1
    mask = torch.rand(n, s, generator=gen) < keep_p
    empty = ~mask.any(1)
    if empty.any():
        mask[empty, torch.randint(0, s, (int(empty.sum()),), generator=gen)] = True
    if len(always):
        mask[:, list(always)] = True
    return mask


def _epoch_masks(
    n: int, s: int, batch_size: int, gen: torch.Generator, always: Sequence[int]
) -> torch.Tensor:
    """An epoch's any-subset masks (n, s), drawn batch by batch (the draws a per-batch loop
    makes, in its order)."""
    return torch.cat(
        [_random_site_mask(min(batch_size, n - i), s, gen, always) for i in range(0, n, batch_size)]
    )


@torch.no_grad()
def evaluate_loss(
    model: PoseSurrogate,
    windows: Windows,
    batch_size: int = 256,
    *,
    precision: str = "fp32",
    data: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> float:
    """Mean per-example loss on ``windows`` with every site present, on the model's device
    (``data``: the windows' features and targets already there)."""
    model.eval()
    dev = model_device(model)
    if windows.lazy and data is None:  # streamed from the frames
        parts = ((x.flatten(-2).to(dev), y.to(dev)) for x, y in windows.batches(batch_size))
    else:
        x, y = data if data is not None else (windows.flat.to(dev), windows.y.to(dev))
        parts = (
            (x[i : i + batch_size], y[i : i + batch_size]) for i in range(0, len(x), batch_size)
        )
    rt = runtime.Runtime.resolve(dev, precision)
    total = torch.zeros((), dtype=rt.metric_dtype, device=dev)
    with rt.autocast():
        for xb, yb in parts:
            total += model.loss_per_example(xb, yb).sum()
    return float(total) / len(windows)


def fit(
    model: PoseSurrogate,
    train: Windows,
    val: Windows,
    config: TrainConfig = TrainConfig(),
    *,
    progress: bool | None = None,
    checkpoint: str | Path | None = None,
    callbacks: Sequence[Callable[[int, dict[str, float]], None]] = (),
) -> dict[str, Any]:
    """Train ``model`` in place.

    Parameters
    ----------
    model : PoseSurrogate
    train, val : Windows
        Training and validation windows over the model's pool.
    config : TrainConfig
    progress : bool, optional
        Show a tqdm bar (default: the setting in force, :mod:`placement.runtime`).
    checkpoint : path, optional
        Saved after every epoch (model, optimiser, random states, history) and resumed from
        when it exists, so an interrupted training continues where it stopped and ends with
        the same weights as an uninterrupted one.  Removed when training finishes.
    callbacks : sequence of callables
        Called as ``callback(epoch, {"train_loss": ..., "val_loss": ...})`` after each epoch's
        checkpoint.

    Returns
    -------
    dict
        ``history`` (per-epoch train and validation loss), ``best_epoch``, ``seconds``.
    """
    if len(train) == 0 or len(val) == 0:
        raise InputError("training and validation windows must not be empty")
    # training draws dropout and shuffles from torch's global generator: fork it, so the
    # caller's random state is the same afterwards, and the result depends on the seed alone
    rt = runtime.Runtime.resolve(config.device, config.precision)
    dev = rt.device
    rng_devices = [dev.index or 0] if dev.type == "cuda" else []
    with (
        torch.random.fork_rng(devices=rng_devices),
        torch_threads(config.threads),
        runtime.settings(progress=progress),
    ):
        return _fit(model.to(dev), train, val, config, checkpoint, callbacks, rt)


def _fit(model, train, val, config, checkpoint, callbacks, rt: runtime.Runtime) -> dict[str, Any]:
    dev = rt.device
    torch.manual_seed(config.seed)
    # data order and site masks come from a CPU generator, so they are the same on any device
    gen = torch.Generator().manual_seed(config.seed)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, foreach=True)
    scaler = torch.amp.GradScaler(dev.type, enabled=config.precision == "fp16")
    state = {
        "epoch": -1,
        "best": float("inf"),
        "best_state": None,
        "best_epoch": -1,
        "stale": 0,
        "history": [],
        "seconds": 0.0,
    }
    checkpoint = Path(checkpoint) if checkpoint is not None else None
    saved = _read_checkpoint(checkpoint) if checkpoint is not None else None
    if saved is not None:
        state.update(_restore_checkpoint(saved, model, opt, gen, scaler, dev))
        if runtime.bars():
            tqdm.write(
                f"resuming {model.arch} training after epoch {state['epoch'] + 1} of "
                f"{config.epochs} from {checkpoint}"
            )
    start = time.perf_counter() - state["seconds"]
    fetch = _batch_reader(train, dev)
    models = sensor_models(config.sensors, train.pool.names) if config.sensors else None
    val_data = None if val.lazy else (val.flat.to(dev), val.y.to(dev))
    epochs = range(state["epoch"] + 1, config.epochs)
    bar = tqdm(epochs, desc=f"train {model.arch}", disable=not runtime.bars(), leave=False)
    for epoch in bar:
        if state["stale"] >= config.patience:
            break
        train_loss = _train_epoch(model, train, config, epoch, gen, opt, scaler, fetch, models, rt)
        val_loss = evaluate_loss(model, val, precision=config.precision, data=val_data)
        losses = {"train_loss": train_loss, "val_loss": val_loss}
        state["history"].append({"epoch": epoch, **losses})
        bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}")
        if val_loss < state["best"] - 1e-6:
            state.update(
                best=val_loss,
                best_state=copy.deepcopy(model.state_dict()),
                best_epoch=epoch,
                stale=0,
            )
        else:
            state["stale"] += 1
        state["epoch"], state["seconds"] = epoch, time.perf_counter() - start
        if checkpoint is not None:
            _save_checkpoint(checkpoint, model, opt, gen, state, dev, scaler)
        for callback in callbacks:
            callback(epoch, losses)
    if state["best_state"] is not None:
        model.load_state_dict(state["best_state"])
    model.eval()
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)
    return {
        "history": state["history"],
        "best_epoch": state["best_epoch"],
        "best_val_loss": state["best"],
        "seconds": time.perf_counter() - start,
        "device": str(dev),
        "threads": torch.get_num_threads(),
    }


def _train_epoch(model, train: Windows, config: TrainConfig, epoch: int, gen, opt, scaler,
                 fetch, models, rt: runtime.Runtime) -> float:  # fmt: skip
    """One pass over the training windows in a seeded order; the mean training loss.
    ``fetch`` reads a batch (:func:`_batch_reader`, made once: it holds the windows on the
    device), ``models`` are the sensor error models to train on (or ``None``)."""
    dev = rt.device
    n, s = len(train), len(train.pool)
    # sites every placement holds (root-relative features: the pelvis) stay in every mask
    always = sorted(train.pool.index(name) for name in train.required_sites)
    model.train()
    order = torch.randperm(n, generator=gen)
    # the epoch's order and masks go to the device once, not batch by batch (each copy
    # would stall a GPU); the masks are drawn batch by batch as before, so the generator
    # gives the same ones
    masks = _epoch_masks(n, s, config.batch_size, gen, always) if config.any_subset else None
    if not train.lazy:  # frame-backed windows gather on the host
        order = order.to(dev)
    if masks is not None:
        masks = masks.to(dev)
    running = torch.zeros((), dtype=rt.metric_dtype, device=dev)
    per_epoch = -(-n // config.batch_size)
    for i in range(0, n, config.batch_size):
        if config.schedule != "constant":  # a constant rate stays as Adam was built with it
            step = epoch * per_epoch + i // config.batch_size
            for group in opt.param_groups:
                group["lr"] = learning_rate(config, step, config.epochs * per_epoch)
        idx = order[i : i + config.batch_size]
        x, y = fetch(idx)
        if models is not None:  # augmentation: a fresh, seeded draw of real sensors
            draw = np.random.default_rng([config.seed, epoch, i])
            x = train.corrupt(x.cpu(), models, draw).to(dev)
        if masks is not None:
            mask = masks[i : i + config.batch_size].to(dtype=x.dtype)
            x = x * mask[:, None, :, None]
        with rt.autocast():
            loss = model.loss_per_example(x.flatten(-2), y).mean()
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.unscale_(opt)
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        scaler.step(opt)
        scaler.update()
        running += loss.detach() * len(idx)
    return float(running) / n


def _batch_reader(
    windows: Windows, dev: torch.device
) -> Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """``index -> (x, y)`` on ``dev``.  Stacked windows go to the device once (no host copies
    per batch); frame-backed ones are gathered per batch from their (memory-mapped) frames,
    so training a set larger than memory streams it."""
    if windows.lazy:
        if dev.type == "cuda":  # page-locked, so the copy runs beside the GPU's work
            return lambda idx: tuple(
                t.pin_memory().to(dev, non_blocking=True) for t in windows.batch(idx.numpy())
            )
        return lambda idx: tuple(t.to(dev) for t in windows.batch(idx.numpy()))
    x_all, y_all = windows.x.to(dev), windows.y.to(dev)

    def read(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        on_dev = idx.to(dev)
        return x_all[on_dev], y_all[on_dev]

    return read


def _read_checkpoint(path: Path) -> dict | None:
    """A training checkpoint, or ``None`` when there is none or it is unreadable (then it is
    removed with a warning and training starts over)."""
    if not path.exists():
        return None
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # truncated zip, foreign file: any reader error means "rebuild"
        warnings.warn(
            f"training checkpoint {path} is corrupt ({type(exc).__name__}); starting over",
            stacklevel=4,
        )
        path.unlink(missing_ok=True)
        return None


def _restore_checkpoint(saved: dict, model, opt, gen, scaler, dev: torch.device) -> dict:
    """Put a checkpoint's model, optimiser, generators and fp16 loss scale back; returns the
    loop's own state (epoch, best, history, ...)."""
    saved = dict(saved)
    model.load_state_dict(saved.pop("model"))
    opt.load_state_dict(saved.pop("opt"))
    torch.set_rng_state(saved.pop("torch_rng"))
    gen.set_state(saved.pop("gen_rng"))
    cuda_rng = saved.pop("cuda_rng", None)
    if cuda_rng is not None and dev.type == "cuda":
        torch.cuda.set_rng_state(cuda_rng, dev)
    scaler_state = saved.pop("scaler", None)
    if scaler_state is not None and scaler.is_enabled():
        # fp16's loss scale: without it a resumed run steps differently from an unbroken one
        scaler.load_state_dict(scaler_state)
    return saved


def _save_checkpoint(
    path: Path, model, opt, gen, state: dict, dev: torch.device, scaler=None
) -> None:
    payload = {
        "model": model.state_dict(),
        "opt": opt.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "gen_rng": gen.get_state(),
        **state,
    }
    if scaler is not None and scaler.is_enabled():
        payload["scaler"] = scaler.state_dict()
    if dev.type == "cuda":  # dropout on a GPU draws from its own generator
        payload["cuda_rng"] = torch.cuda.get_rng_state(dev)
    atomic_write(path, lambda tmp: torch.save(payload, tmp))


def cache_key(model: PoseSurrogate, train: Windows, val: Windows, config: TrainConfig) -> str:
    payload = {
        "model": model.config,
        "train": config.key_fields(),
        "data": [train.fingerprint(), val.fingerprint()],
        "version": TRAINING_VERSION,
        "torch": torch.__version__.split("+")[0],
    }
    return content_hash(payload, 20)


def train_cached(
    model: PoseSurrogate,
    train: Windows,
    val: Windows,
    config: TrainConfig = TrainConfig(),
) -> tuple[PoseSurrogate, dict[str, Any]]:
    """Load the model from the cache in force (:mod:`placement.runtime`; ``""``: none) if
    this exact training was done before, else fit it and store it there.

    A cached model that cannot be read (truncated, corrupt) is removed with a warning and
    trained again.  Returns the trained model and its training info (``cached`` tells which
    happened).
    """
    root = resolve_cache_dir(runtime.current().cache_dir)
    if root is None:
        info = fit(model, train, val, config)
        return model, {**info, "cached": False, "key": None}
    key = cache_key(model, train, val, config)
    path = root / "surrogates" / f"{model.arch}-{key}.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    # one training per entry: a run, thread or machine sharing the folder that finds the lock
    # held waits and then loads what the holder stored; the lock is the operating system's
    # (flock), so a holder that dies releases it and the next one takes over
    with entry_lock(path):
        loaded = load_checkpoint(path) if path.exists() else None
        if loaded is not None:
            model, extra = loaded
            model.to(resolve_device(config.device))  # the checkpoint loads on the CPU
            return model, {**extra.get("info", {}), "cached": True, "key": key, "path": str(path)}
        # an interrupted training resumes from its per-epoch checkpoint
        info = fit(
            model,
            train,
            val,
            config,
            checkpoint=path.with_name(path.stem + ".partial.pt"),
        )
        atomic_write(path, lambda tmp: model.save(tmp, info=_plain(info)))
    return model, {**info, "cached": False, "key": key, "path": str(path)}


@contextlib.contextmanager
def entry_lock(path: Path):
    """Hold the lock of the cache entry ``path`` (``path.lock``, :mod:`filelock`), saying so
    when another holder makes this one wait."""
    from filelock import FileLock, Timeout

    lock = FileLock(f"{path}.lock")
    try:
        lock.acquire(timeout=0)
    except Timeout:
        if runtime.bars():
            print(f"waiting for another run that is training {path.name} (lock {lock.lock_file})",
                  file=sys.stderr)  # fmt: skip
        lock.acquire()
    try:
        yield
    finally:
        lock.release()


def train_surrogate(
    arch: str,
    train_windows: Windows,
    val_windows: Windows,
    *,
    size: str = "small",
    any_subset: bool = False,
    surrogate_params: Mapping[str, Any] | None = None,
    train: Mapping[str, Any] | None = None,
    seed: int = 0,
    cache_dir: str | Path | None = None,
    progress: bool | None = None,
) -> tuple[PoseSurrogate, dict[str, Any]]:
    """Build a registered surrogate over ``train``'s pool and train it (or load it cached).

    The one recipe the API, the scorers and the benchmark harness share.  ``train`` holds
    :class:`TrainConfig` fields, the device among them (``"auto"`` unless given); ``seed``
    seeds initialisation and, unless ``train`` sets its own, training; ``cache_dir`` is where
    the trained model is kept (``""``: nowhere) and ``progress`` shows the training's bar
    (each by default the setting in force, :mod:`placement.runtime`).
    """
    model = build_surrogate(
        arch,
        len(train_windows.pool),
        seed=seed,
        size=size,
        any_subset=any_subset,
        **dict(surrogate_params or {}),
    )
    config = TrainConfig.from_dict(train, seed=seed, any_subset=any_subset)
    with runtime.settings(progress=progress, cache_dir=cache_dir):
        return train_cached(model, train_windows, val_windows, config)


def _plain(obj):
    """Make training info safe for ``weights_only`` loading (builtins only)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    return float(obj)
