"""A non-editable install ships everything the commands need (the benchmark configs, the
shipped coordination model)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.helpers import run_module

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def test_the_built_wheel_ships_the_benchmark_configs(tmp_path):
    # setuptools copies into build/lib without removing what a moved file left there
    shutil.rmtree(ROOT / "build", ignore_errors=True)
    run_module("build", "--wheel", "--no-isolation", "--outdir", str(tmp_path), tail=3000)
    (wheel,) = tmp_path.glob("imuoptimize-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        entry_points = next(n for n in names if n.endswith("entry_points.txt"))
        groups = z.read(entry_points).decode()
    assert {"benchmarks/configs/quick.toml", "benchmarks/configs/full.toml"} <= names
    # one sim-to-real config (the benchmark the docs describe); the studies stay in experiments/
    assert [n for n in names if "sim_to_real" in n and n.endswith(".toml")] == [
        "benchmarks/configs/sim_to_real.toml"
    ]
    assert not any(n.startswith("experiments/") for n in names)
    assert "placement/data/clip_coordination.npz" in names  # the free_clips activity's model
    for group in ("strategies", "surrogates", "scorers", "datasets", "bodies"):
        assert f"[imuoptimize.{group}]" in groups
    # unpacked on its own (no source tree on the path), the shipped config loads by name
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import benchmarks.config as c; print(c.__file__); print(c.load_config('quick').name)",
        ],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert probe.returncode == 0, probe.stderr[-2000:]
    where, name = probe.stdout.split()
    assert where.startswith(str(site)) and name == "quick"
