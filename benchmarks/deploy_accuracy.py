"""Deployment models: their learning curves, and what live use costs in accuracy.

    python -m benchmarks.deploy_accuracy [--quick] [--variants ...] [--bundles DIR]
                                         [--out results/deploy_accuracy.json]

Trains the deployment model (:func:`placement.deploy.train_bundle`) of the main job's six
sites on the built-in data, each *variant* once, and saves it under ``--bundles`` (a variant
already there is loaded, not retrained: a stopped run resumes, and variants can be trained by
separate processes at once):

- ``bidirectional``: the default Transformer, up to ``--epochs`` with ``--patience``;
- ``causal``: the same, causal (``imuopt train --causal``);
- ``bidirectional-40``: the default Transformer at 40 epochs, patience 5 (the default
  before these curves were measured).

Then, on the held-out subjects' whole recordings, every frame that each way can pose is
posed each way, and the frames are scored in blocks of 32 consecutive frames:

- ``offline``: :func:`placement.deploy.predict.predict_frames` (each frame from the window it
  is most central in), the bidirectional model;
- ``stream L=32``, ``L=8``, ``L=0``: the bidirectional model as :class:`PoseStream` poses a
  frame ``L`` frames after it, from the 64-frame window ending there;
- ``stream hop 4``: hop 4 at latency 29 (each frame 29 to 32 frames late);
- ``causal``: the causal model posing each frame at once (L = 0), its window ending there;
- ``offline, 40 epochs``: the old default's model.

Each comparison is paired on the same blocks (the sign-flip test over sequences and its
inverted interval, :func:`placement.evaluation.stats.paired_difference`).  Results go to
``--out`` as JSON with the learning curves (validation loss per epoch).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from placement.core.io import atomic_write_text, json_default

SITES = ("left_hip", "right_hip", "left_shoulder", "right_shoulder", "left_wrist", "left_hand")
#: frames per scored block; the longest latency compared
BLOCK, MAX_LATENCY = 32, 32
QUICK_RUN = {
    "data": {"params": {"n_subjects": 5, "trials": 1, "duration": 6.0,
                        "activities": ["walk", "jog", "waving"]}},
    "surrogate": {"network": {"d_model": 32, "layers": 1, "heads": 2, "ff": 64}},
}  # fmt: skip


def variant_settings(name: str, epochs: int, patience: int) -> dict[str, Any]:
    if name == "bidirectional-40":
        return {"train": {"epochs": 40, "patience": 5}, "causal": False}
    if name in ("bidirectional", "causal"):
        return {"train": {"epochs": epochs, "patience": patience}, "causal": name == "causal"}
    raise SystemExit(f"unknown variant {name!r}")


def bundles(args) -> dict[str, Any]:
    """Each variant's bundle, trained and saved where missing, with its training time."""
    from placement.deploy import load_bundle, train_bundle

    run = QUICK_RUN if args.quick else None
    out: dict[str, Any] = {}
    for name in args.variants:
        folder = Path(args.bundles) / name
        if (folder / "bundle.json").is_file():
            out[name] = load_bundle(folder)
            continue
        start = time.perf_counter()
        settings = variant_settings(name, args.epochs, args.patience)
        bundle = train_bundle(SITES, run, progress=not args.quiet, **settings)
        bundle.train["seconds"] = time.perf_counter() - start
        out[name] = load_bundle(bundle.save(folder))
    return out


def test_recordings(bundle) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(sequence, features (T, S*12), true rotations (T, 24, 3, 3))`` of each held-out
    recording, split as the bundle's training split them."""
    from placement.deploy.predict import features
    from placement.run.api import load_data
    from placement.run.config import RunConfig

    config = RunConfig.from_dict(bundle.run)
    seed = config.problem.seed
    data = load_data(config.data, seed, config.problem.synthesised_pool)
    if data.preferred_split:
        test = data.split_by_subjects(data.preferred_split)[2]
    else:
        test = data.split(*config.data.split, seed=seed)[2]
    idx = [data.pool.index(s) for s in bundle.sites]
    out = []
    for r in test.recordings:
        x = features(bundle, r.imu.orientation[:, idx], r.imu.acceleration[:, idx])
        out.append((f"{r.subject}/{r.activity}", x, np.asarray(r.pose, dtype=np.float32)))
    return out


def streamed(bundle, x: np.ndarray, frames: np.ndarray, latency: np.ndarray) -> np.ndarray:
    """Rotations of ``frames``, each from the window ending ``latency`` frames after it."""
    w = bundle.window
    ends = frames + latency
    windows = np.stack([x[e - w + 1 : e + 1] for e in ends]).astype(np.float32)
    pred = np.concatenate([bundle.predict(windows[i : i + 256]).numpy()
                           for i in range(0, len(windows), 256)])  # fmt: skip
    return pred[np.arange(len(frames)), w - 1 - latency]


def posed(models: dict[str, Any], x: np.ndarray, frames: np.ndarray) -> dict[str, np.ndarray]:
    from placement.deploy.predict import predict_frames

    bi = models["bidirectional"]
    lat = np.full(len(frames), 0)
    out = {"offline": predict_frames(bi, x)[frames]}
    for latency in (32, 8, 0):
        out[f"stream L={latency}"] = streamed(bi, x, frames, lat + latency)
    out["stream hop 4"] = streamed(bi, x, frames, 29 + (3 - frames % 4))
    if "causal" in models:
        out["causal"] = streamed(models["causal"], x, frames, lat)
    if "bidirectional-40" in models:
        out["offline, 40 epochs"] = predict_frames(models["bidirectional-40"], x)[frames]
    return out


def block_errors(models: dict[str, Any]) -> tuple[dict[str, np.ndarray], list[str]]:
    """Per way, each scored block's loc_rot_err (deg), and each block's sequence."""
    from placement.metrics import per_window_errors

    bi = models["bidirectional"]
    errors: dict[str, list[np.ndarray]] = {}
    sequences: list[str] = []
    for seq, x, truth in test_recordings(bi):
        first, last = bi.window - 1, len(x) - 1 - MAX_LATENCY  # every way can pose these
        n = (last - first + 1) // BLOCK * BLOCK
        if n <= 0:
            continue
        frames = np.arange(first, first + n)
        y = torch.as_tensor(truth[frames].reshape(-1, BLOCK, 24, 3, 3))
        for way, rot in posed(models, x, frames).items():
            p = torch.as_tensor(np.asarray(rot, np.float32).reshape(-1, BLOCK, 24, 3, 3))
            err = per_window_errors(p, y, fps=bi.fps, metrics=["loc_rot_err"])["loc_rot_err"]
            errors.setdefault(way, []).append(err.numpy())
        sequences += [seq] * (n // BLOCK)
    return {k: np.concatenate(v) for k, v in errors.items()}, sequences


def compare(errors: dict[str, np.ndarray], sequences: list[str]) -> list[dict[str, Any]]:
    from placement.evaluation.stats import mean_interval, paired_difference

    rows = []
    for way, e in errors.items():
        mean, low, high = mean_interval(e[None], sequences)
        row: dict[str, Any] = {"way": way, "mean": mean, "low": low, "high": high}
        if way != "offline":
            d = paired_difference(e, errors["offline"], sequences=sequences)
            row["vs_offline"] = {"mean": d.mean, "low": d.low, "high": d.high,
                                 "p": d.p_value}  # fmt: skip
        rows.append(row)
        print(_row(row))
    pairs = [("causal", "stream L=0"), ("stream hop 4", "stream L=32")]
    extra = []
    for a, b in pairs:
        if a in errors and b in errors:
            d = paired_difference(errors[a], errors[b], sequences=sequences)
            extra.append({"a": a, "b": b, "mean": d.mean, "low": d.low, "high": d.high,
                          "p": d.p_value})  # fmt: skip
            print(f"{a} - {b}: {d.mean:+.3f}° [{d.low:+.3f}, {d.high:+.3f}] p={d.p_value:.3g}")
    return rows + extra


def _row(row: dict[str, Any]) -> str:
    text = f"{row['way']:>20}: {row['mean']:.3f}° [{row['low']:.3f}, {row['high']:.3f}]"
    if "vs_offline" in row:
        d = row["vs_offline"]
        text += f"  vs offline {d['mean']:+.3f}° [{d['low']:+.3f}, {d['high']:+.3f}] p={d['p']:.3g}"
    return text


def curves(models: dict[str, Any]) -> dict[str, Any]:
    """Per variant: validation loss per epoch, the best epoch, and the loss at every 20th
    epoch relative to the best."""
    out = {}
    for name, b in models.items():
        val = [h["val_loss"] for h in b.history]
        best = int(np.argmin(val))
        at = {e: val[e - 1] / val[best] - 1 for e in range(20, len(val) + 1, 20)}
        out[name] = {"val_loss": val, "best_epoch": best + 1, "epochs_run": len(val),
                     "above_best": at, "seconds": b.train.get("seconds")}  # fmt: skip
        print(f"{name}: best epoch {best + 1} of {len(val)}; validation loss above the best: "
              + ", ".join(f"epoch {e} +{r:.1%}" for e, r in at.items()))  # fmt: skip
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny data and network (a check)")
    p.add_argument("--variants", nargs="+",
                   default=["bidirectional", "causal", "bidirectional-40"])  # fmt: skip
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--patience", type=int, default=15)
    p.add_argument("--bundles", default="results/deploy_accuracy")
    p.add_argument("--train-only", action="store_true", help="train the variants and stop")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--out", default="results/deploy_accuracy.json")
    args = p.parse_args(argv)
    models = bundles(args)
    if args.train_only:
        return 0
    if "bidirectional" not in models:
        raise SystemExit("the comparisons need the bidirectional variant")
    record = {"sites": SITES, "quick": args.quick, "curves": curves(models)}
    errors, sequences = block_errors(models)
    record["blocks"], record["sequences"] = len(sequences), len(set(sequences))
    print(f"{len(sequences)} blocks of {BLOCK} frames, {len(set(sequences))} sequences")
    record["comparisons"] = compare(errors, sequences)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(record, indent=1, default=json_default))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
