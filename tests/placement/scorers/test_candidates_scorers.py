import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from placement.core.candidates import Candidate
from placement.core.constraints import Constraints, Group
from placement.core.sites import SMPL_SITES
from placement.scorers import MaskedScorer


def test_candidate_is_immutable_and_hashable():
    a = Candidate.from_sites(SMPL_SITES, ["head", "pelvis"])
    b = Candidate.from_sites(SMPL_SITES, [15, 0])
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a.sites == ("pelvis", "head")
    with pytest.raises(AttributeError):
        a.members = frozenset()  # type: ignore[misc]
    assert a.add("left_knee").sites == ("pelvis", "left_knee", "head")
    assert a.remove("head").sites == ("pelvis",)
    assert Candidate.from_sites(SMPL_SITES, "dip6").sites[0] == "pelvis"


@given(st.lists(st.booleans(), min_size=24, max_size=24))
def test_mask_round_trip(bits):
    c = Candidate.from_mask(SMPL_SITES, np.array(bits))
    np.testing.assert_array_equal(c.mask, bits)
    assert len(c) == sum(bits)


def test_candidate_errors():
    with pytest.raises(KeyError, match="Did you mean"):
        Candidate.from_sites(SMPL_SITES, ["hed"])
    with pytest.raises(ValueError, match="shape"):
        Candidate.from_mask(SMPL_SITES, np.ones(5, bool))


def test_constraints_violations_and_completion():
    legs = Group("legs", frozenset({"left_knee", "right_knee", "left_ankle", "right_ankle"}), 2, 2)
    c = Constraints(
        required={"pelvis"},
        forbidden={"head"},
        groups=[legs],
        site_cost={"pelvis": 3.0},
        max_cost=6.0,
    )
    good = Candidate.from_sites(SMPL_SITES, ["pelvis", "left_knee", "right_ankle", "spine3"])
    assert c.satisfied(good) and c.cost(good.members) == 6.0
    bad = Candidate.from_sites(
        SMPL_SITES, ["head", "left_knee", "spine3", "neck", "spine1", "spine2", "left_collar"]
    )
    msgs = " ".join(c.violations(bad))
    for part in ("missing required", "forbidden", "group 'legs'", "exceeds"):
        assert part in msgs
    ranking = ["head", "left_wrist", "right_wrist", "left_knee", "spine3", "right_knee"]
    done = c.complete(Candidate(SMPL_SITES, frozenset({"pelvis"})), 4, ranking)
    assert done is not None and c.satisfied(done)
    assert done.members == {"pelvis", "left_wrist", "left_knee", "right_knee"}
    with pytest.raises(ValueError, match="both required and forbidden"):
        Constraints(required={"head"}, forbidden={"head"})
    with pytest.raises(ValueError, match="no placement"):
        c.check_feasible(SMPL_SITES, 2)  # pelvis plus exactly two leg sites need k >= 3
    c.check_feasible(SMPL_SITES, 3)
    with pytest.raises(ValueError, match="no placement"):
        c.check_feasible(SMPL_SITES, 5)  # cost 3 + 4 > 6
    with pytest.raises(ValueError, match="do not fit"):
        Constraints(required={"head", "pelvis"}).check_feasible(SMPL_SITES, 1)
    with pytest.raises(KeyError, match="unknown site"):
        Constraints(required={"hed"}).check_feasible(SMPL_SITES, 3)


def test_masked_scorer_caches_and_counts(transformer_workbench):
    scorer = MaskedScorer(transformer_workbench.surrogate, transformer_workbench.val)
    dip = Candidate.from_sites(scorer.pool, "dip6")
    full = Candidate.from_sites(scorer.pool, "all24")
    first = scorer.score([dip, full, dip])
    assert scorer.cost.evaluations == 2 and scorer.cost.seconds > 0
    assert first[0] == first[2]
    again = scorer.score([full])
    assert again[0] == first[1]
    assert scorer.cost.evaluations == 2 and scorer.cost.cache_hits == 1
    assert scorer.surrogate_kind == "full-pool"
    with pytest.raises(ValueError, match="empty"):
        scorer.score([Candidate(scorer.pool, frozenset())])


def test_masked_scorer_zeroes_absent_sites(transformer_workbench):
    scorer = transformer_workbench.scorer
    cand = Candidate.from_sites(scorer.pool, ["pelvis", "head"])
    x = scorer.masked_inputs(cand).unflatten(-1, (24, 12))
    assert (x[:, :, 1:15] == 0).all() and (x[:, :, 16:] == 0).all()
    assert (x[:, :, 0].abs().sum() > 0) and (x[:, :, 15].abs().sum() > 0)


def test_scorer_metrics_rank_full_above_single(transformer_workbench):
    scorer = transformer_workbench.scorer
    full = scorer.score_one(Candidate.from_sites(scorer.pool, "all24"))
    one = scorer.score_one(Candidate.from_sites(scorer.pool, ["head"]))
    assert full["loc_rot_err"] < one["loc_rot_err"]
