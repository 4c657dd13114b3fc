"""Core nouns keep their promises and refuse bad input with a message that names it."""

from __future__ import annotations

import pytest

from placement.core.candidates import Candidate
from placement.core.constraints import Constraints, Group
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES, Site, SitePool
from strategies.base import Budget


def test_site_pool_is_a_sequence_of_sites_and_of_names():
    assert "pelvis" in SMPL_SITES and SMPL_SITES[0] in SMPL_SITES
    assert "nose" not in SMPL_SITES and Site("nose", 15) not in SMPL_SITES
    assert SMPL_SITES.index(SMPL_SITES[0]) == 0
    assert SMPL_SITES.index(SMPL_SITES[15]) == 15 == SMPL_SITES.index("head")
    with pytest.raises(KeyError, match="not in this pool"):
        SMPL_SITES.index(Site("nose", 15))


def test_pool_names_its_duplicates():
    with pytest.raises(InputError, match=r"repeated: \['head'\]"):
        SitePool([Site("head", 15), Site("pelvis", 0), Site("head", 15)])
    with pytest.raises(InputError, match=r"duplicate sites \['head'\]"):
        SMPL_SITES.resolve(["head", "pelvis", "head"])


def test_constraints_are_hashable_and_equal_ones_hash_alike():
    a = Constraints(required={"head"}, site_cost={"head": 2.0, "pelvis": 1.5}, max_cost=9)
    b = Constraints(required=["head"], site_cost={"pelvis": 1.5, "head": 2}, max_cost=9.0)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert hash(Constraints()) != hash(a)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"name": "legs", "sites": {"left_knee"}, "min": 2, "max": 1}, "min=2 > max=1"),
        ({"name": "", "sites": {"left_knee"}}, "needs a name"),
        ({"name": None, "sites": {"left_knee"}}, "needs a name"),
        ({"name": "legs", "sites": set()}, "has no sites"),
        ({"name": "legs", "sites": {"left_knee"}, "min": -1}, "min must be a non-negative"),
    ],
)
def test_group_refuses_impossible_counts(kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        Group(**kwargs)


@pytest.mark.parametrize(
    "raw, fragment",
    [
        ([1, 2], "must be a JSON object"),
        (5, "must be a JSON object"),
        ({"requierd": ["head"]}, r"unknown constraint keys \['requierd'\]"),
        ({"site_cost": {"head": "cheap"}}, "site_cost of 'head' must be a finite number"),
        ({"site_cost": [1, 2]}, "site_cost must map"),
        ({"max_cost": "a lot"}, "max_cost must be a finite number"),
        ({"max_cost": -1}, "max_cost must be >= 0"),
        ({"groups": [{"sites": ["head"], "min": 1}]}, "has no 'name'"),
        ({"groups": [{"name": "g", "sites": ["head"], "most": 1}]}, r"unknown group keys"),
        ({"groups": {"name": "g"}}, "must be a list"),
        ({"required": 3}, "required must be a site name or a list"),
    ],
)
def test_constraints_from_dict_refuses_bad_shapes(raw, fragment):
    with pytest.raises(InputError, match=fragment):
        Constraints.from_dict(raw)


def test_a_single_required_site_is_one_site_not_its_letters():
    c = Constraints.from_dict({"required": "head", "forbidden": "pelvis"})
    assert c.required == {"head"} and c.forbidden == {"pelvis"}


def test_candidate_remove_validates_like_add():
    c = Candidate.from_sites(SMPL_SITES, ["pelvis", "head"])
    with pytest.raises(KeyError, match="unknown site 'hed'"):
        c.remove("hed")
    with pytest.raises(KeyError, match="'neck' is not in"):
        c.remove("neck")
    assert c.remove("head").sites == ("pelvis",)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"evaluations": 0}, "positive integer"),
        ({"evaluations": -1}, "positive integer"),
        ({"evaluations": 2.5}, "positive integer"),
        ({"seconds": 0}, "positive number"),
    ],
)
def test_budget_refuses_zero_and_negative(kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        Budget(**kwargs)


def test_every_lazy_top_level_name_resolves():
    import placement

    for name in placement.__all__:
        assert getattr(placement, name) is not None, name


def test_the_core_and_the_package_import_without_torch():
    """The core holds no model code, and `import placement` stays cheap."""
    import subprocess
    import sys

    code = "import sys, placement, placement.core; assert 'torch' not in sys.modules, 'torch'"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
