"""One training loop for every surrogate: Adam, seeded, validated each epoch, early stopping,
and a disk cache keyed by data and configuration so the same model is never trained twice."""

from __future__ import annotations

import copy
import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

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
    sites_mask: torch.Tensor | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train ``model`` in place.

    Parameters
    ----------
    model : PoseSurrogate
    train, val : Windows
        Training and validation windows over the model's pool.
    config : TrainConfig
    sites_mask : Tensor of bool, shape (S,), optional
        Train on these sites only (the others always zero): a retrained candidate.
    progress : bool
        Show a tqdm bar.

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
    x_all = train.x
    if sites_mask is not None:
        x_all = x_all * sites_mask.to(x_all.dtype)[:, None]
        val = Windows(
            val.x * sites_mask.to(val.x.dtype)[:, None],
            val.y,
            val.subjects,
            val.activities,
            val.sources,
            val.pool,
            val.fps,
        )
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    best, best_state, best_epoch, stale = float("inf"), None, -1, 0
    history = []
    start = time.perf_counter()
    n, s = x_all.shape[0], x_all.shape[2]
    bar = tqdm(range(config.epochs), desc=f"train {model.arch}", disable=not progress, leave=False)
    for epoch in bar:
        model.train()
        order = torch.randperm(n, generator=gen)
        running = 0.0
        for i in range(0, n, config.batch_size):
            idx = order[i : i + config.batch_size]
            x = x_all[idx]
            if config.any_subset:
                x = x * _random_site_mask(len(idx), s, gen).to(x.dtype)[:, None, :, None]
            loss = model.loss_per_example(x.flatten(-2), train.y[idx]).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            running += loss.item() * len(idx)
        val_loss = evaluate_loss(model, val)
        history.append({"epoch": epoch, "train_loss": running / n, "val_loss": val_loss})
        bar.set_postfix(train=f"{running / n:.4f}", val=f"{val_loss:.4f}")
        if val_loss < best - 1e-6:
            best, best_state, best_epoch, stale = (
                val_loss,
                copy.deepcopy(model.state_dict()),
                epoch,
                0,
            )
        else:
            stale += 1
            if stale >= config.patience:
                break
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    return {
        "history": history,
        "best_epoch": best_epoch,
        "best_val_loss": best,
        "seconds": time.perf_counter() - start,
    }


def default_cache_dir() -> Path:
    """``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``."""
    return Path(os.environ.get("IMUOPT_CACHE", Path.home() / ".cache" / "imuoptimize"))


def cache_key(
    model: PoseSurrogate,
    train: Windows,
    val: Windows,
    config: TrainConfig,
    sites_mask: torch.Tensor | None = None,
) -> str:
    payload = {
        "model": model.config,
        "train": asdict(config) | {"threads": None},
        "data": [train.fingerprint(), val.fingerprint()],
        "mask": None if sites_mask is None else sites_mask.int().tolist(),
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
    sites_mask: torch.Tensor | None = None,
    progress: bool = True,
) -> tuple[PoseSurrogate, dict[str, Any]]:
    """Load the model from the cache if this exact training was done before, else fit it
    and store it.  ``cache_dir=False``-like empty string disables caching.

    Returns the trained model and its training info (``cached`` tells which happened).
    """
    if cache_dir == "":
        info = fit(model, train, val, config, sites_mask=sites_mask, progress=progress)
        return model, {**info, "cached": False, "key": None}
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = cache_key(model, train, val, config, sites_mask)
    path = root / "surrogates" / f"{model.arch}-{key}.pt"
    if path.exists():
        loaded, extra = PoseSurrogate.load(path)
        return loaded, {**extra.get("info", {}), "cached": True, "key": key, "path": str(path)}
    info = fit(model, train, val, config, sites_mask=sites_mask, progress=progress)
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
