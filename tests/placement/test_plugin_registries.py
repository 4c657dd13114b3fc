"""Executors and exporters are plug-ins like strategies: the built-in ones keep their shipped
contracts, and a third party's, registered through entry points of an installed distribution,
appear in the CLI's help and run."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from placement.cli import main
from placement.core import registry
from placement.deploy.checks import check_bundle, exporter_checks
from placement.testing import parametrize_with_checks

TOY = '''
from placement.deploy.export import TorchScriptExporter
from placement.executors import Executor

RAN = []


class ToyExporter(TorchScriptExporter):
    """TorchScript under another name and suffix."""

    name, suffix = "toy", ".toy"


class ToyExecutor(Executor):
    """Runs the jobs here, last first, and gives them back in order."""

    name, usage, remote = "toy", "toy[:LABEL]", True

    def run(self, fn, jobs, *, n_jobs=1, share=True):
        results = {}
        for i in reversed(range(len(jobs))):
            RAN.append(jobs[i])
            results[i] = fn(*jobs[i])
        return iter([results[i] for i in range(len(jobs))])
'''


def install(folder, module: str, source: str, entry_points: str, monkeypatch) -> None:
    """A distribution holding ``module`` on ``sys.path``, with ``entry_points`` (the
    entry_points.txt text), as ``pip install`` would leave it."""
    (folder / f"{module}.py").write_text(source)
    info = folder / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    monkeypatch.syspath_prepend(str(folder))
    registry.available.cache_clear()


@pytest.fixture
def toy_distribution(tmp_path, monkeypatch):
    """A distribution whose entry points register a toy exporter and a toy executor."""
    install(tmp_path, "toy_plugins", TOY, """\
        [imuoptimize.exporters]
        toy = toy_plugins:ToyExporter

        [imuoptimize.executors]
        toy = toy_plugins:ToyExecutor
        """, monkeypatch)  # fmt: skip
    yield tmp_path
    registry.available.cache_clear()


@parametrize_with_checks("executor")
def test_the_local_executor_keeps_its_contract(name, check):
    check(name, None)


@pytest.mark.parametrize("check", exporter_checks(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", ["onnx", "torchscript"])
@pytest.mark.slow
def test_the_built_in_exporters_keep_their_contract(name, check):
    pytest.importorskip("onnxruntime", reason="needs the deploy extra")
    check(name, None)


def test_a_registered_exporter_and_executor_appear_in_the_cli_and_run(
    toy_distribution, tmp_path, capsys
):
    import toy_plugins

    from placement.executors import run_jobs
    from placement.testing import check_executor_plugin

    with pytest.raises(SystemExit):
        main(["export", "--help"])
    assert "{onnx,torchscript,toy}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["select", "--help"])
    assert "toy[:LABEL]" in capsys.readouterr().out
    for check in exporter_checks():
        check("toy", None)
    check_executor_plugin("toy:label")
    # the CLI exports through it; a run file takes the executor, and jobs go through it
    bundle = check_bundle(tmp_path / "bundle")
    assert main(["export", str(bundle.folder), "--format", "toy"]) == 0
    assert (tmp_path / "bundle" / "model.toy").is_file()
    assert "wrote" in capsys.readouterr().out
    assert main(["config", "--executor", "toy:label"]) == 0
    assert 'executor = "toy:label"' in capsys.readouterr().out
    toy_plugins.RAN.clear()
    assert list(run_jobs(pow, [(2, 3), (3, 2)], executor="toy")) == [8, 9]
    assert toy_plugins.RAN == [(3, 2), (2, 3)]


def test_the_plugin_howto_registers_and_passes_its_checks(tmp_path, monkeypatch):
    """docs/howto/other-plugins.md: its two classes, installed under its entry points, pass
    the checks it shows."""
    from pathlib import Path

    from tests.project.test_howto import blocks

    page = Path(__file__).resolve().parents[2] / "docs" / "howto" / "other-plugins.md"
    python = blocks(page, "python")
    toml = blocks(page, "toml")[0].replace('"my_package.scale:', '"howto_plugins:')
    toml = toml.replace('"my_package.formats:', '"howto_plugins:')
    toml = toml.replace('[project.entry-points."', "[").replace('"]', "]").replace('"', "")
    try:
        install(tmp_path, "howto_plugins", "\n\n".join(python[:2]), toml, monkeypatch)
        exec(python[2], {})
    finally:
        registry.available.cache_clear()


@parametrize_with_checks("objective")
def test_the_built_in_objectives_keep_their_contract(name, check):
    check(name, None)


def test_the_howtos_objective_registered_by_entry_point_is_searched_on(tmp_path, monkeypatch):
    """docs/howto/other-plugins.md's robust objective, installed under its entry point, passes
    the checks, and the masked scorer searches on it: its score is the tail's mean."""
    from pathlib import Path

    from placement.core.candidates import Candidate
    from placement.scorers import MaskedScorer
    from placement.testing import check_objective_plugin, oracle_scorer
    from tests.project.test_howto import blocks

    page = Path(__file__).resolve().parents[2] / "docs" / "howto" / "other-plugins.md"
    source = blocks(page, "python")[3]
    toml = blocks(page, "toml")[1].replace('"my_package.objectives:', '"howto_objective:')
    toml = toml.replace('[project.entry-points."', "[").replace('"]', "]").replace('"', "")
    try:
        install(tmp_path, "howto_objective", source, toml, monkeypatch)
        check_objective_plugin("p90")
        oracle = oracle_scorer()
        scorer = MaskedScorer(oracle.model, oracle.windows, objective="p90:loc_rot_err")
        sel = registry.load("strategy", "forward")().select(scorer, 2, seed=0)
        errors = scorer.per_window([Candidate.from_sites(scorer.pool, sel.sites)])[0]
        tail = errors["loc_rot_err"][
            errors["loc_rot_err"] >= np.quantile(errors["loc_rot_err"], 0.9)
        ]
        assert sel.score["p90:loc_rot_err"] == pytest.approx(tail.mean(dtype=np.float64))
        assert main(["config", "--objective", "p90:loc_rot_err"]) == 0  # a run file takes it
    finally:
        registry.available.cache_clear()
