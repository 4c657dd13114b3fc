"""Which training recipe reaches the default surrogate's loss in the least time.

    python -m experiments.train_schedule [--recipes base,cos6,...] [--seeds 0]

The main job's data (the built-in dataset with its default parameters, split by subject) and
surrogate (the small Transformer, or the recipe's ``arch``) are trained with each recipe in
this process, one after the other on the same windows and seeds; each row is the best
validation loss, the loss of the same weights on the test subjects, the epochs run and the
seconds of training.  The recipes differ in batch size, learning rate, schedule, epochs and
network width (``RECIPES``).
"""

from __future__ import annotations

import argparse

import numpy as np

from placement.run.api import load_data, split_data
from placement.run.config import DataConfig
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, evaluate_loss, fit

RECIPES = {
    "base": {"epochs": 12, "batch_size": 32, "lr": 1e-3},
    "cos12": {"epochs": 12, "batch_size": 32, "lr": 1e-3, "schedule": "cosine"},
    "cos6": {"epochs": 6, "batch_size": 32, "lr": 2e-3, "schedule": "cosine"},
    "cos6-b64": {"epochs": 6, "batch_size": 64, "lr": 3e-3, "schedule": "cosine"},
    "cos4-b64": {"epochs": 4, "batch_size": 64, "lr": 3e-3, "schedule": "cosine"},
    "cos6-b128": {"epochs": 6, "batch_size": 128, "lr": 4e-3, "schedule": "cosine"},
    "lr2": {"epochs": 12, "batch_size": 32, "lr": 2e-3},
    "lr3-8": {"epochs": 8, "batch_size": 32, "lr": 3e-3},
    "lr3-cos8": {"epochs": 8, "batch_size": 32, "lr": 3e-3, "schedule": "cosine"},
    "d64": {"epochs": 12, "batch_size": 32, "lr": 1e-3, "network": {"d_model": 64, "ff": 256}},
    "d64-l2": {
        "epochs": 12,
        "batch_size": 32,
        "lr": 2e-3,
        "network": {"d_model": 64, "layers": 2, "ff": 256},
    },
    "d96-lr2": {"epochs": 12, "batch_size": 32, "lr": 2e-3, "network": {"d_model": 96, "ff": 384}},
    "birnn-lr1": {"arch": "birnn", "epochs": 12, "batch_size": 32, "lr": 1e-3},
    "birnn-lr2": {"arch": "birnn", "epochs": 12, "batch_size": 32, "lr": 2e-3},
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--recipes", default=",".join(RECIPES))
    parser.add_argument("--seeds", default="0")
    args = parser.parse_args(argv)
    data = DataConfig()
    train, val, test, _ = split_data(load_data(data, seed=0), data, seed=0)
    print(f"{len(train)} training, {len(val)} validation, {len(test)} test windows\n")
    print("| recipe | seed | val loss | test loss | epochs (best) | seconds |")
    print("|---|---|---|---|---|---|")
    rows: dict[str, list[tuple[float, float, float]]] = {}
    for name in args.recipes.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            recipe = dict(RECIPES[name])
            network, arch = recipe.pop("network", {}), recipe.pop("arch", "transformer")
            model = build_surrogate(arch, len(train.pool), seed=seed, size="small", **network)
            config = TrainConfig.from_dict(recipe, seed=seed, device="cpu")
            info = fit(model, train, val, config, progress=False)
            test_loss = evaluate_loss(model, test)
            rows.setdefault(name, []).append((info["best_val_loss"], test_loss, info["seconds"]))
            print(f"| {name} | {seed} | {info['best_val_loss']:.5f} | {test_loss:.5f} | "
                  f"{len(info['history'])} ({info['best_epoch'] + 1}) | {info['seconds']:.1f} |",
                  flush=True)  # fmt: skip
    if len(rows) > 1:
        print("\nmean over seeds: " + ", ".join(
            f"{k} val {np.mean([r[0] for r in v]):.5f} test {np.mean([r[1] for r in v]):.5f} "
            f"{np.mean([r[2] for r in v]):.0f} s" for k, v in rows.items()))  # fmt: skip


if __name__ == "__main__":
    main()
