"""The shipped GPU check runs its CPU-safe parts here (so it cannot rot) and refuses cleanly
where the device it is asked for is missing."""

from __future__ import annotations

import json

import torch

from benchmarks.gpu_check import main


def test_the_gpu_check_runs_on_the_cpu_and_skips_what_needs_a_gpu(tmp_path, capsys):
    out = tmp_path / "rows.json"
    assert main(["--device", "cpu", "--tiny", "--out", str(out)]) == 0, capsys.readouterr().out
    rows = {(r["check"], r["setting"]): r["result"] for r in json.loads(out.read_text())["rows"]}
    assert not [r for r in rows.values() if r.startswith("FAILED")]
    for arch in ("transformer", "birnn"):
        assert rows["train (any-subset, watch errors)", f"{arch} fp32"].startswith("ok")
        assert rows["train", f"{arch} fp16"] == "skipped: precision 'fp16' needs a GPU"
        # a resumed training ends where an uninterrupted one does, on the CPU bit for bit
        assert rows["train, interrupted and resumed", f"{arch} fp32"].endswith("difference| 0")
    assert rows["train from a window store", "transformer fp32"].endswith("windows| 0")
    assert rows["masked scoring", "batch 64"] == "ok, max |score - CPU score| 0°"
    assert rows["strategy", "ablation"].endswith("(the CPU's)")
    assert rows["retrain scorer", "2 workers"].startswith("ok")
    assert rows["fine-tune scorer", "1 epoch"].startswith("ok")
    assert rows["host syncs per training step", "transformer fp32"] == "skipped: needs a CUDA GPU"


def test_the_gpu_check_refuses_a_missing_device(capsys):
    missing = f"cuda:{torch.cuda.device_count() + 7}"
    assert main(["--device", missing]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gpu_check: error: device") and "not available" in err
