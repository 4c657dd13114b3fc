"""Does a result depend on torch's CPU thread count?  (docs/reproducibility.md)

    python -m experiments.thread_invariance

Trains the same tiny surrogate of each architecture on 1 and on 2 threads and compares the
weights bit for bit; scores two placements with the masked scorer under 1 and 2 threads;
then checks, op by op, which parts of a training step give other bits on another count.
"""

from __future__ import annotations

import torch

from placement.compute import command_threads
from placement.core.candidates import Candidate
from placement.data.synthetic import synthetic_dataset
from placement.run.api import prepare

DATA = {"n_subjects": 5, "trials": 1, "duration": 3.0,
        "activities": ["walk", "squat", "waving", "kicks"]}  # fmt: skip
NETS = {
    "transformer": {"d_model": 32, "layers": 1, "heads": 2, "ff": 64},
    "birnn": {"hidden": 32, "layers": 1},
}


def trainings(arch: str, dataset) -> None:
    weights = {}
    for threads in (1, 2):
        with command_threads(threads):
            wb = prepare(
                {"source": dataset, "window": 32, "stride": 16},
                {"architecture": arch, "network": NETS[arch],
                 "train": {"epochs": 2, "batch_size": 16}},
                compute={"cache_dir": "", "progress": False, "device": "cpu"},
            )  # fmt: skip
        weights[threads] = torch.cat([p.detach().flatten() for p in wb.surrogate.parameters()])
        pool = wb.scorer.pool
        cands = [Candidate.from_sites(pool, pool.names[:6]),
                 Candidate.from_sites(pool, pool.names[3:9])]  # fmt: skip
        scores = {}
        for n in (1, 2):
            torch.set_num_threads(n)
            wb.scorer.clear_cache()
            scores[n] = [s[wb.scorer.objective] for s in wb.scorer.score(cands)]
        print(f"{arch}, trained on {threads}: masked scores equal on 1 and 2 threads: "
              f"{scores[1] == scores[2]}")  # fmt: skip
    diff = (weights[1] - weights[2]).abs().max().item()
    print(f"{arch}: weights bit-equal across 1 and 2 training threads: "
          f"{torch.equal(weights[1], weights[2])} (largest difference {diff:.2g})")  # fmt: skip


def op(name: str, f, *shapes) -> None:
    xs = [torch.randn(*s, generator=torch.Generator().manual_seed(i), requires_grad=True)
          for i, s in enumerate(shapes)]  # fmt: skip
    out = {}
    for n in (1, 2):
        torch.set_num_threads(n)
        for x in xs:
            x.grad = None
        y = f(*xs)
        y.pow(2).sum().backward()
        out[n] = (y.detach().clone(), [x.grad.clone() for x in xs])
    same_y = torch.equal(out[1][0], out[2][0])
    same_g = all(torch.equal(a, b) for a, b in zip(out[1][1], out[2][1]))
    print(f"  {name:<34} forward equal {same_y!s:<5}  gradients equal {same_g}")


def ops() -> None:
    print("one op at a time, 1 against 2 threads:")
    op("linear (B, T, 128) -> 64", lambda x, w: torch.nn.functional.linear(x, w),
       (32, 64, 128), (64, 128))  # fmt: skip
    op("sum over the batch (4096, 64)", lambda x: x.sum(0), (4096, 64))
    op("softmax (32, 4, 64, 64)", lambda x: torch.softmax(x, -1), (32, 4, 64, 64))
    op("bmm (128, 64, 16) @ (128, 16, 64)", lambda a, b: a @ b, (128, 64, 16), (128, 16, 64))
    op("mean of 131,072 values", lambda x: x.mean(), (32, 64, 64))
    op(
        "layer_norm, fused weight and bias",
        lambda x, w, b: torch.nn.functional.layer_norm(x, (64,), w, b),
        (32, 64, 64),
        (64,),
        (64,),
    )
    op("layer_norm, then * weight + bias",
       lambda x, w, b: torch.nn.functional.layer_norm(x, (64,)) * w + b,
       (32, 64, 64), (64,), (64,))  # fmt: skip


def main() -> None:
    dataset = synthetic_dataset(**DATA, seed=0)
    for arch in NETS:
        trainings(arch, dataset)
    ops()


if __name__ == "__main__":
    main()
