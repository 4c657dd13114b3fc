"""A development protocol for the generator and the clip augmentation that never touches the
held-out clips: leave-one-clip-out over the other DeepMimic clips.

    python -m experiments.sim_to_real_dev [--variants base:perturb=0 v:perturb=4,amplitude=35]
        [--entry extended_clips_n4_root] [--seeds 0] [--out sim_to_real_dev.json]

The held-out clips (:data:`placement.data.deepmimic.HELD_OUT_CLIPS`) judge the generator
once; choosing between generator or augmentation settings by their score there would tune on
them.  This protocol makes the choice on the ten others instead.  For each of those at least
one window long (``run`` is shorter, so it only ever trains) one fold trains the entry's
surrogate for all 24 sites on the entry's synthetic data plus the *other* clips, augmented as
the variant says, and tests on the left-out clip (windows every 8 frames).  The entry, its
data, windows, surrogate size and retraining come from the ``sim_to_real_root`` config.
Every variant uses the same folds, synthetic windows and seeds, so variants are compared
paired, per window, with the bootstrap and sign-flip test clustered by clip: nine clusters,
so p can reach 2/2**9 = 0.004 (five held-out clips stop at 0.0625).

A variant is ``name:key=value,...`` with keys of
:func:`placement.data.deepmimic.augment_clips` (``speeds`` as ``0.8/1.25``); unset keys take
the entry's ``train_extra.params``.  The first variant is the baseline of the paired rows.
``perturb=4,amplitude=0`` adds four exact copies of every clip: as many clip windows as four
variations, the control that separates their variety from their volume.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.sim_to_real import gap_ratio
from benchmarks.stats import fmt_paired
from experiments.common import errors_json, load_entry
from placement.body.skeleton import Skeleton
from placement.data import deepmimic
from placement.data.datasets import from_motions
from placement.data.windows import Windows
from placement.evaluation.stats import paired_difference
from placement.metrics import per_window_errors
from surrogates.evaluation import predict_batched
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, fit

METRICS = ("loc_rot_err", "sip_err")
AUGMENT_KEYS = ("speeds", "mirror", "blends", "perturb", "amplitude")
TEST_STRIDE = 8


def parse_variant(text: str) -> tuple[str, dict]:
    """``"p4:perturb=4,amplitude=8"`` -> ``("p4", {"perturb": 4, "amplitude": 8.0})``."""
    name, _, rest = text.partition(":")
    params: dict = {}
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep or key not in AUGMENT_KEYS:
            raise SystemExit(
                f"variant {text!r}: {item!r} is not key=value with a key of "
                f"{', '.join(AUGMENT_KEYS)}"
            )
        if key == "speeds":
            params[key] = [float(v) for v in value.split("/") if v]
        elif key == "mirror":
            params[key] = value.lower() in ("1", "true", "yes")
        elif key in ("blends", "perturb"):
            params[key] = int(value)
        else:
            params[key] = float(value)
    return name or text, params


DEV_CLIPS = deepmimic.TRAINING_CLIPS + deepmimic.VALIDATION_CLIPS


def folds(window: int, motions: dict | None = None) -> list[tuple[str, list[str]]]:
    """``(left-out clip, training clips)`` for every non-held-out clip with at least one
    window; the held-out clips are in none.  ``motions``: the clips by name, if loaded."""
    motions = motions or {m.activity: m for m in deepmimic.deepmimic_motions(DEV_CLIPS)}
    long_enough = sorted(c for c in DEV_CLIPS if motions[c].n_frames >= window)
    return [(clip, [c for c in DEV_CLIPS if c != clip]) for clip in long_enough]


def run(entry: str, variants: list[tuple[str, dict]], seeds: list[int], log=print) -> dict:
    """Per-window errors ``{variant: {group: {metric: (seeds, windows)}}}`` and sequences;
    group ``"real"`` concatenates the folds' left-out clips, ``"synthetic"`` averages the
    folds' errors on the entry's synthetic test windows."""
    cfg, ds, data, (train_w, val_w, test_w) = load_entry(
        "sim_to_real_root", entry, extra="deepmimic"
    )
    extra_params = {k: v for k, v in ds.train_extra.params.items() if k in AUGMENT_KEYS}
    smoothing = ds.train_extra.params.get("smoothing", 1)
    real_smoothing = ds.real_test.params.get("smoothing", 1)
    clips = {m.activity: m for m in deepmimic.deepmimic_motions(DEV_CLIPS)}
    fold_clips = folds(cfg.window, clips)
    # the left-out clips' windows, the same for every variant
    held_windows = {
        clip: from_motions([clips[clip]], Skeleton(), data.pool, smoothing=real_smoothing).windows(
            cfg.window, TEST_STRIDE, normalization=ds.data.normalization
        )
        for clip, _ in fold_clips
    }
    params = cfg.surrogate_params.get("transformer", {})
    errors: dict = {}
    real_seqs: list[str] = []
    for v_name, v_params in variants:
        augment = {**extra_params, **v_params}
        real = {m: [[] for _ in seeds] for m in METRICS}
        synth = {m: [[] for _ in seeds] for m in METRICS}
        seqs: list[str] = []
        for clip, others in fold_clips:
            start = time.perf_counter()
            motions = deepmimic.augment_clips([clips[c] for c in others], **augment)
            extra = from_motions(motions, Skeleton(), data.pool, smoothing=smoothing)
            extra_w = extra.windows(cfg.window, cfg.stride, normalization=ds.data.normalization)
            held_w = held_windows[clip]
            fold_train = Windows.concat([train_w, extra_w])
            seqs += [clip] * len(held_w)
            for i, seed in enumerate(seeds):
                model = build_surrogate(
                    "transformer", len(fold_train.pool), seed=seed, size=cfg.size, **params
                )
                fit(model, fold_train, val_w, TrainConfig(**cfg.retrain, seed=seed), progress=False)
                for w, out in ((held_w, real), (test_w, synth)):
                    per = per_window_errors(
                        predict_batched(model, w.flat), w.y, fps=w.fps, metrics=METRICS
                    )
                    for m in METRICS:
                        out[m][i].append(per[m].cpu().numpy())
            log(
                f"{v_name}: {clip} ({len(extra_w)} extra training windows, {len(held_w)} test): "
                f"{time.perf_counter() - start:.0f} s"
            )
        errors[v_name] = {
            "real": {m: np.stack([np.concatenate(r) for r in real[m]]) for m in METRICS},
            "synthetic": {m: np.stack([np.mean(s, 0) for s in synth[m]]) for m in METRICS},
        }
        real_seqs = seqs
    return {
        "errors": errors,
        "sequences": {"real": np.array(real_seqs), "synthetic": test_w.sequences},
        "clips": [clip for clip, _ in fold_clips],
    }


def table(result: dict, variants: list[tuple[str, dict]]) -> list[str]:
    errors, seqs = result["errors"], result["sequences"]
    base = variants[0][0]
    lines = [
        "| variant | metric | synthetic | dev clips (left out) | dev gap ratio [95 % CI] | "
        f"dev clips minus `{base}` (paired, by clip) |",
        "|---|---|---|---|---|---|",
    ]
    for metric in METRICS:
        for name, _ in variants:
            e = errors[name]
            synth, real = e["synthetic"][metric].mean(0), e["real"][metric].mean(0)
            g, lo, hi = gap_ratio((real, seqs["real"]), (synth, seqs["synthetic"]))
            diff = (
                fmt_paired(
                    paired_difference(e["real"][metric], errors[base]["real"][metric], seqs["real"])
                )
                if name != base
                else "–"
            )
            lines.append(
                f"| {name} | {metric} | {synth.mean():.2f} | {real.mean():.2f} | "
                f"{g:.2f} [{lo:.2f}, {hi:.2f}] | {diff} |"
            )
    lines += ["", "Per clip, `loc_rot_err` (mean over windows and seeds):", ""]
    lines += ["| clip | " + " | ".join(n for n, _ in variants) + " |"]
    lines += ["|---" * (len(variants) + 1) + "|"]
    for clip in result["clips"]:
        pick = seqs["real"] == clip
        cells = [f"{errors[n]['real']['loc_rot_err'][:, pick].mean():.2f}" for n, _ in variants]
        lines.append(f"| {clip} | " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--entry", default="extended_clips_n4_root")
    ap.add_argument(
        "--variants",
        nargs="+",
        default=[
            "base:perturb=0",
            "copies4:perturb=4,amplitude=0",
            "varied4:perturb=4,amplitude=35",
        ],
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", default="sim_to_real_dev.json")
    args = ap.parse_args(argv)
    variants = [parse_variant(v) for v in args.variants]
    if len({n for n, _ in variants}) != len(variants):
        raise SystemExit("variant names must differ")
    result = run(args.entry, variants, args.seeds)
    print("\n".join(table(result, variants)))
    with open(args.out, "w") as f:
        json.dump(
            {
                "config": {**vars(args), "variants": dict(variants)},
                "errors": errors_json(result["errors"]),
                "sequences": {g: np.asarray(s).tolist() for g, s in result["sequences"].items()},
            },
            f,
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
