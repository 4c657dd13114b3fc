"""One training loop for every surrogate: Adam, seeded, validated each epoch, early stopping,
and a disk cache keyed by data and configuration so the same model is never trained twice."""

from __future__ import annotations

import copy
import hashlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from placement.cache import default_cache_dir
from placement.datasets import Windows

from .model import PoseSurrogate

#: Bump when training semantics change, so stale cached models are not reused.
TRAINING_VERSION = 2


@dataclass(frozen=True)
class TrainConfig:
    """Training budget and options.

    Parameters
    ----------
    epochs : int
        Maximum passes over the training windows.
    batch_size : int
    lr : float
        Adam learning rate.
    patience : int
        Stop after this many epochs without validation improvement; the best epoch's weights
        are kept.
    any_subset : bool
        Mask a random subset of sites in every example (IMUPoser's lesson), so the model is
        in distribution for any candidate.  Each example keeps each site with a probability
        drawn uniformly from [0.1, 1], and at least one site.
    seed : int
    threads : int or None
        torch intra-op threads (None leaves torch's default).
    """

    epochs: int = 12
    batch_size: int = 32
    lr: float = 1e-3
    patience: int = 3
    any_subset: bool = False
    seed: int = 0
    threads: int | None = None


def _random_site_mask(n: int, s: int, gen: torch.Generator) -> torch.Tensor:
    keep_p = torch.rand(n, 1, generator=gen) * 0.9 + 0.1
    mask = torch.rand(n, s, generator=gen) < keep_p
    empty = ~mask.any(1)
    if empty.any():
        mask[empty, torch.randint(0, s, (int(empty.sum()),), generator=gen)] = True
    return mask


@torch.no_grad()
def evaluate_loss(model: PoseSurrogate, windows: Windows, batch_size: int = 256) -> float:
    """Mean per-example loss on ``windows`` with every site present."""
    model.eval()
    x, y = windows.flat, windows.y
    total = 0.0
    for i in range(0, len(x), batch_size):
        total += float(model.loss_per_example(x[i : i + batch_size], y[i : i + batch_size]).sum())
    return total / len(x)


def fit(
    model: PoseSurrogate,
    train: Windows,
    val: Windows,
    config: TrainConfig = TrainConfig(),
    *,
    progress: bool = True,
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
    progress : bool
        Show a tqdm bar.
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
        raise ValueError("training and validation windows must not be empty")
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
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
    if checkpoint is not None and checkpoint.exists():
        saved = torch.load(checkpoint, weights_only=True)
        model.load_state_dict(saved.pop("model"))
        opt.load_state_dict(saved.pop("opt"))
        torch.set_rng_state(saved.pop("torch_rng"))
        gen.set_state(saved.pop("gen_rng"))
        state.update(saved)
    start = time.perf_counter() - state["seconds"]
    n, s = train.x.shape[0], train.x.shape[2]
    epochs = range(state["epoch"] + 1, config.epochs)
    bar = tqdm(epochs, desc=f"train {model.arch}", disable=not progress, leave=False)
    for epoch in bar:
        if state["stale"] >= config.patience:
            break
        model.train()
        order = torch.randperm(n, generator=gen)
        running = 0.0
        for i in range(0, n, config.batch_size):
            idx = order[i : i + config.batch_size]
            x = train.x[idx]
            if config.any_subset:
                x = x * _random_site_mask(len(idx), s, gen).to(x.dtype)[:, None, :, None]
            loss = model.loss_per_example(x.flatten(-2), train.y[idx]).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            running += loss.item() * len(idx)
        val_loss = evaluate_loss(model, val)
        losses = {"train_loss": running / n, "val_loss": val_loss}
        state["history"].append({"epoch": epoch, **losses})
        bar.set_postfix(train=f"{running / n:.4f}", val=f"{val_loss:.4f}")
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
            _save_checkpoint(checkpoint, model, opt, gen, state)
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
    }


def _save_checkpoint(path: Path, model, opt, gen, state: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    torch.save(
        {
            "model": model.state_dict(),
            "opt": opt.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "gen_rng": gen.get_state(),
            **state,
        },
        tmp,
    )
    tmp.replace(path)  # a kill mid-write leaves the previous checkpoint intact


def cache_key(model: PoseSurrogate, train: Windows, val: Windows, config: TrainConfig) -> str:
    payload = {
        "model": model.config,
        "train": asdict(config) | {"threads": None},
        "data": [train.fingerprint(), val.fingerprint()],
        "version": TRAINING_VERSION,
        "torch": torch.__version__.split("+")[0],
    }
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]


def train_cached(
    model: PoseSurrogate,
    train: Windows,
    val: Windows,
    config: TrainConfig = TrainConfig(),
    *,
    cache_dir: str | Path | None = None,
    progress: bool = True,
) -> tuple[PoseSurrogate, dict[str, Any]]:
    """Load the model from the cache if this exact training was done before, else fit it
    and store it.  ``cache_dir=False``-like empty string disables caching.

    Returns the trained model and its training info (``cached`` tells which happened).
    """
    if cache_dir == "":
        info = fit(model, train, val, config, progress=progress)
        return model, {**info, "cached": False, "key": None}
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = cache_key(model, train, val, config)
    path = root / "surrogates" / f"{model.arch}-{key}.pt"
    if path.exists():
        loaded, extra = PoseSurrogate.load(path)
        return loaded, {**extra.get("info", {}), "cached": True, "key": key, "path": str(path)}
    # an interrupted training resumes from its per-epoch checkpoint
    info = fit(
        model,
        train,
        val,
        config,
        progress=progress,
        checkpoint=path.with_name(path.stem + ".partial.pt"),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    model.save(tmp, info=_plain(info))
    tmp.replace(path)
    return model, {**info, "cached": False, "key": key, "path": str(path)}


def _plain(obj):
    """Make training info safe for ``weights_only`` loading (builtins only)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    return float(obj)
