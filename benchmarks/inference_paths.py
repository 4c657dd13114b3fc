"""The masked scorer's forward pass on the main job's network, run four ways in one process:
what the scorer does (``torch.no_grad``, eager), under ``torch.inference_mode``, through ONNX
Runtime, and compiled with ``torch.compile``.

    python -m benchmarks.inference_paths [--windows 256] [--repeats 5] [--cache-dir DIR]

Each path predicts the 6D rotations of the same ``--windows`` validation windows (all sites
present) in batches of the scorer's 64; the best of ``--repeats`` timings is printed with its
ratio to the eager path and its largest difference from the eager output.  ONNX Runtime
needs the ``deploy`` extra; ``torch.compile`` is timed after one warm-up call, whose compile
time is printed on its own.
"""

from __future__ import annotations

import argparse
import io
import time

import numpy as np
import torch

from placement.run.api import prepare

BATCH = 64


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--windows", type=int, default=256)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--cache-dir", default=None)
    args = p.parse_args(argv)
    wb = prepare(compute={"progress": False, "cache_dir": args.cache_dir})
    net = wb.scorer.inference_model.net.eval()
    x = wb.scorer.windows.flat[: args.windows]
    chunks = [x[i : i + BATCH] for i in range(0, len(x), BATCH)]
    print(f"{len(x)} windows of {x.shape[1]} frames, {torch.get_num_threads()} threads, "
          f"batch {BATCH}, best of {args.repeats}")  # fmt: skip

    def eager():
        with torch.no_grad():
            return torch.cat([net(c) for c in chunks])

    def inference():
        with torch.inference_mode():
            return torch.cat([net(c) for c in chunks])

    paths = {"eager (no_grad)": eager, "inference_mode": inference}
    try:
        import onnxruntime as ort

        buf = io.BytesIO()
        torch.onnx.export(net, (chunks[0],), buf, input_names=["x"], output_names=["y"],
                          dynamic_axes={"x": {0: "batch", 1: "frames"}}, dynamo=False)  # fmt: skip
        options = ort.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        session = ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])
        arrays = [c.numpy() for c in chunks]
        paths["onnx runtime"] = lambda: torch.from_numpy(
            np.concatenate([session.run(None, {"x": a})[0] for a in arrays])
        )
    except ImportError:
        print("onnx runtime: not installed (pip install -e '.[deploy]')")
    try:
        compiled = torch.compile(net)
        start = time.perf_counter()
        with torch.no_grad():
            compiled(chunks[0])
        print(f"torch.compile: first call (compiling) {time.perf_counter() - start:.1f} s")

        def run_compiled():
            with torch.no_grad():
                return torch.cat([compiled(c) for c in chunks])

        paths["torch.compile"] = run_compiled
    except Exception as exc:  # noqa: BLE001 - a backend missing here is the finding
        print(f"torch.compile: unavailable ({type(exc).__name__}: {exc})")
    reference = eager()
    base = best_of(eager, args.repeats)
    print("| path | seconds | speed vs eager | max abs difference |")
    print("|---|---|---|---|")
    for name, fn in paths.items():
        try:
            seconds = base if fn is eager else best_of(fn, args.repeats)
            diff = float((fn() - reference).abs().max())
        except Exception as exc:  # noqa: BLE001
            print(f"| {name} | failed: {type(exc).__name__} | | |")
            continue
        print(f"| {name} | {seconds:.3f} | {base / seconds:.2f}x | {diff:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
