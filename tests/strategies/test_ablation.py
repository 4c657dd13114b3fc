import pytest
import torch

from placement.api import select_sensors
from placement.core.constraints import Constraints
from strategies.ablation import AblationStrategy
from strategies.fixed import FixedStrategy


def test_ablation_finds_the_sites_that_carry_the_signal(signal_workbench):
    sel = AblationStrategy().select(signal_workbench.scorer, 2, seed=0)
    assert set(sel.sites) == {"left_wrist", "right_knee"}
    imp = sel.importances
    others = [v for k, v in imp.items() if k not in sel.sites]
    assert min(imp["left_wrist"], imp["right_knee"]) > 5 * max(others)
    assert sel.ranking[:2] == sorted(sel.sites, key=imp.get, reverse=True)
    assert len(sel.ranking) == len(sel.pool)


def test_ablation_importance_equals_loss_increase(signal_workbench):
    """Captum's attribution, turned into importance, is exactly the loss increase on removal."""
    wb = signal_workbench
    sel = AblationStrategy(perturbations_per_eval=3).select(wb.scorer, 2)
    x, y = wb.val.flat, wb.val.y
    model = wb.surrogate
    with torch.no_grad():
        base = model.loss_per_example(x, y).mean()
        i = wb.val.pool.index("left_wrist")
        xa = x.clone()
        xa[..., 12 * i : 12 * i + 12] = 0
        removed = model.loss_per_example(xa, y).mean()
    assert sel.importances["left_wrist"] == pytest.approx(float(removed - base), rel=1e-4)
    assert sel.cost["forward_passes"] == 1 + 3  # one batch: the base pass + ceil(8 sites / 3)
    assert sel.cost["evaluations"] + sel.cost["cache_hits"] >= 1


def test_ablation_same_for_any_perturbation_batch(signal_workbench):
    a = AblationStrategy(perturbations_per_eval=1).select(signal_workbench.scorer, 3)
    b = AblationStrategy(perturbations_per_eval=5).select(signal_workbench.scorer, 3)
    assert a.ranking == b.ranking
    for k in a.importances:
        assert a.importances[k] == pytest.approx(b.importances[k], rel=1e-4, abs=1e-9)


def test_ablation_honours_constraints_and_subpool(signal_workbench):
    scorer = signal_workbench.scorer
    c = Constraints(required={"head"}, forbidden={"right_knee"})
    sel = AblationStrategy().select(scorer, 2, constraints=c)
    assert set(sel.sites) == {"head", "left_wrist"}
    sub = AblationStrategy().select(scorer, 2, pool=["pelvis", "head", "right_knee"])
    assert "right_knee" in sub.sites and set(sub.sites) <= {"pelvis", "head", "right_knee"}
    assert set(sub.importances) == {"pelvis", "head", "right_knee"}


def test_fixed_strategy_scores_a_preset(transformer_workbench):
    sel = FixedStrategy("dip6").select(transformer_workbench.scorer, 6)
    assert sel.sites == ("pelvis", "left_knee", "right_knee", "head", "left_elbow", "right_elbow")
    assert sel.importances is None and sel.cost["evaluations"] <= 1
    with pytest.raises(ValueError, match="k=5"):
        FixedStrategy("dip6").select(transformer_workbench.scorer, 5)


def test_select_sensors_reports_and_records(tiny_dataset, cache_dir):
    sel = select_sensors(
        3,
        "ablation",
        data={"source": tiny_dataset, "window": 32},
        surrogate={"architecture": "birnn", "network": {"hidden": 16}, "train": {"epochs": 1}},
        compute={"cache_dir": cache_dir, "progress": False},
        seed=1,
    )
    assert len(set(sel.sites)) == 3 and set(sel.sites) <= set(sel.pool)
    assert set(sel.references) == {"dip6", "all24"}
    assert sel.config["run"]["surrogate"]["architecture"] == "birnn" and sel.seed == 1
    assert sel.config["resolved"]["data"]["split_subjects"]["val"]
    assert sel.config["surrogate_training"]["epochs"] == 1
    frame = sel.to_frame()
    assert frame["selected"].sum() == 3 and list(frame.index[:3]) == sel.ranking[:3]


def test_select_sensors_validates_k(tiny_dataset):
    with pytest.raises(ValueError, match="1 <= k <= 24"):
        select_sensors(25, data=tiny_dataset)
    with pytest.raises(ValueError, match="problem.k: must be a positive integer"):
        select_sensors(0, data=tiny_dataset)
    with pytest.raises(ValueError, match="strategy.name: unknown strategy .* registered"):
        select_sensors(3, "simulated_annealing", data=tiny_dataset)
