"""Surrogate and scorer contracts (the shipped checks), and how the registry treats a plug-in
that does not keep its kind's naming rule."""

from __future__ import annotations

import sys
import textwrap

import pytest

from placement.core import registry
from placement.core.errors import IncompatibleError
from placement.scorers import MaskedScorer
from placement.scorers.retrain import RetrainScorer
from placement.testing import (
    OracleModel,
    check_scorer,
    oracle_scorer,
    parametrize_with_checks,
    signal_dataset,
)
from surrogates.training import TrainConfig
from tests.conftest import TINY_NET
from tests.helpers import uncached


@parametrize_with_checks("surrogate")
def test_surrogate_contract(name, check):
    check(name, TINY_NET.get(name))


#: Each registered scorer's quick options for the checks (one training epoch where it trains).
QUICK_SCORER = {"retrain": {"epochs": 1}, "finetune": {"epochs": 1}}


@parametrize_with_checks("scorer")
def test_scorer_contract_by_name(name, check):
    check(name, QUICK_SCORER.get(name))


def test_a_surrogate_class_keeps_the_contract_unregistered():
    from placement.testing import check_surrogate
    from surrogates.model import TransformerSurrogate

    check_surrogate(TransformerSurrogate, TINY_NET["transformer"])


def test_builtin_plugin_groups_are_registered():
    assert {"masked", "retrain"} <= set(registry.names("scorer"))
    assert {"synthetic", "amass", "dip", "totalcapture", "deepmimic"} <= set(
        registry.names("dataset")
    )
    assert {"skeleton", "smpl"} <= set(registry.names("body"))


def _signal_windows():
    data = signal_dataset(n=30, t=12)
    return data.windows(12, 12)


SCORERS = {
    "masked-oracle": oracle_scorer,
    "masked-trained": None,  # filled from the session fixture
    # robust objectives keep the contract (the objective is among the metrics, cached, ...)
    "retrain-drop-worst": lambda: uncached(
        lambda: RetrainScorer(
            _signal_windows(),
            _signal_windows(),
            "transformer",
            surrogate_params=TINY_NET["transformer"],
            train_config=TrainConfig(epochs=1, batch_size=16),
            objective="drop_worst:loc_rot_err",
        )
    ),
    "masked-oracle-cvar": lambda: MaskedScorer(
        oracle_scorer().model, _signal_windows(), objective="cvar:loc_rot_err"
    ),
    # a kinematic objective under a robust form: the subset path runs forward kinematics
    "masked-oracle-drop-sip": lambda: MaskedScorer(
        oracle_scorer().model, _signal_windows(), objective="drop_mean:sip_err"
    ),
}


@pytest.mark.parametrize("kind", sorted(SCORERS))
def test_scorer_contract(kind, signal_workbench):
    factory = SCORERS[kind] or (
        lambda: MaskedScorer(signal_workbench.surrogate, signal_workbench.val)
    )
    check_scorer(factory)


def test_oracle_scorer_knows_the_answer():
    scorer = oracle_scorer()
    pool = scorer.pool
    from placement.core.candidates import Candidate

    both = scorer.score_one(Candidate.from_sites(pool, ["left_wrist", "right_knee"]))
    one = scorer.score_one(Candidate.from_sites(pool, ["left_wrist", "head"]))
    assert both["loc_rot_err"] < 0.1 and one["loc_rot_err"] > 10  # float32 acos noise only
    assert isinstance(scorer.model, OracleModel)


@pytest.fixture
def fake_plugin(tmp_path, monkeypatch):
    """Install a real entry point (a dist-info on sys.path) for a surrogate whose ``arch``
    differs from its registered name."""
    pkg = tmp_path / "misnamed_plugin.py"
    pkg.write_text(
        textwrap.dedent("""
            from surrogates.model import TransformerSurrogate

            class Misnamed(TransformerSurrogate):
                arch = "something_else"
        """)
    )
    info = tmp_path / "misnamed_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: misnamed-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[imuoptimize.surrogates]\nmisnamed = misnamed_plugin:Misnamed\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.available.cache_clear()
    yield "misnamed"
    sys.modules.pop("misnamed_plugin", None)
    monkeypatch.undo()
    registry.available.cache_clear()


def test_a_plugin_whose_arch_differs_from_its_name_is_refused_clearly(fake_plugin):
    assert fake_plugin in registry.names("surrogate")
    with pytest.raises(IncompatibleError, match="set arch = 'misnamed'"):
        registry.load("surrogate", fake_plugin)
