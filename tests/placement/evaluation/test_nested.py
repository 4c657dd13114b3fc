"""Nested placements: the upgrade path and its measured loss against unconstrained search."""

from __future__ import annotations

import json

import pytest

from placement.api import select_sensors
from placement.cli import main
from placement.core import registry
from placement.core.constraints import Constraints
from placement.core.scoring import Scorer
from placement.core.sites import SMPL_SITES
from placement.evaluation.nested import format_path, nested_path
from placement.metrics import METRICS
from tests.placement.test_cli import TINY


class TableScorer(Scorer):
    """Errors from a table of placements (anything else: 100 minus 10 per site)."""

    name = "table"

    def __init__(self, table):
        super().__init__(SMPL_SITES.subset(["pelvis", "head", "left_wrist", "right_wrist"]))
        self.table = {frozenset(k): v for k, v in table.items()}

    def _evaluate(self, candidates):
        out = []
        for c in candidates:
            err = self.table.get(c.members, 100.0 - 10 * len(c))
            out.append({m: err for m in METRICS})
        return out


def test_the_path_pays_for_nesting_where_the_best_pair_drops_the_best_single():
    # the best single sensor is the head; the best pair is the two wrists
    scorer = TableScorer(
        {
            ("head",): 10.0,
            ("left_wrist", "right_wrist"): 5.0,
            ("head", "left_wrist"): 8.0,
            ("head", "right_wrist"): 8.5,
        }
    )
    exhaustive = registry.load("strategy", "exhaustive")()
    steps = nested_path(scorer, 2, exhaustive)
    assert [s["sites"] for s in steps] == [["head"], ["head", "left_wrist"]]
    assert [s["added"] for s in steps] == ["head", "left_wrist"]
    assert steps[0]["loss"]["mean"] == 0.0
    assert steps[1]["best_sites"] == ["left_wrist", "right_wrist"]
    assert steps[1]["loss"]["mean"] == pytest.approx(3.0)  # 8 - 5: the price of nesting
    assert "+3.000" in format_path(steps, scorer.objective)


def test_required_sites_start_the_path():
    scorer = TableScorer({})
    steps = nested_path(
        scorer,
        3,
        registry.load("strategy", "exhaustive")(),
        constraints=Constraints(required=("pelvis", "head")),
    )
    assert [s["k"] for s in steps] == [2, 3]
    assert set(steps[0]["sites"]) == {"pelvis", "head"}


def test_a_nested_optimum_costs_nothing_and_carries_statistics(nested_workbench):
    sel = select_sensors(
        3, "exhaustive", workbench=nested_workbench, nested=True, problem={"references": ()}
    )
    steps = sel.nested
    assert [s["sites"] for s in steps][-1] == sorted(
        ["left_wrist", "right_knee", "head"], key=nested_workbench.scorer.pool.index
    )
    assert [s["added"] for s in steps] == ["left_wrist", "right_knee", "head"]
    for s in steps:
        assert s["sites"] == s["best_sites"] and s["loss"]["mean"] == 0.0
    assert sel.cost["nested_evaluations"] > 0


def test_nested_from_the_command_line(tmp_path, capsys):
    rc = main(
        ["select", "--k", "2", "--strategy", "forward", "--nested", "--out", str(tmp_path),
         "--cache-dir", "", *TINY]
    )  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "upgrade path" in out
    saved = json.loads((tmp_path / "selection-forward-transformer-k2-seed0.json").read_text())
    assert [s["k"] for s in saved["nested"]] == [1, 2]
    png = (tmp_path / "selection-forward-transformer-k2-seed0-nested.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_loss_has_a_paired_interval_on_a_real_scorer(transformer_workbench):
    scorer = transformer_workbench.scorer
    weak = registry.load("strategy", "random")(n_candidates=2)
    steps = nested_path(scorer, 2, weak, seed=1)
    last = steps[-1]
    assert last["sites"] != last["best_sites"]
    loss = last["loss"]
    objective = scorer.objective
    assert loss["mean"] == pytest.approx(last["score"][objective] - last["best_score"][objective])
    assert 0 <= loss["p_value"] <= 1
    if loss["low"] is None:  # too few validation sequences for a bounded interval
        assert loss["high"] is None and loss["p_value"] > 0.05
    else:
        assert loss["low"] <= loss["mean"] <= loss["high"]
