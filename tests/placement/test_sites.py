import pytest

from placement.core.sites import JOINT_NAMES, PARENTS, PRESETS, SMPL_SITES, joint_index, preset


def test_24_joints_in_smpl_order():
    assert len(JOINT_NAMES) == 24 and len(PARENTS) == 24
    assert JOINT_NAMES[9] == "spine3" and JOINT_NAMES[15] == "head"
    assert PARENTS[15] == 12 and PARENTS[20] == 18
    assert all(PARENTS[j] < j for j in range(1, 24))


def test_lookup_by_name_and_index():
    assert joint_index("left_wrist") == 20
    assert joint_index(7) == 7
    assert SMPL_SITES.resolve(["head", 0]) == ("head", "pelvis")


def test_unknown_name_suggests_close_match():
    with pytest.raises(KeyError, match="left_wrist"):
        joint_index("left_wirst")
    with pytest.raises(KeyError, match="out of range"):
        joint_index(24)


def test_presets_are_valid_distinct_sites():
    for name, sites in PRESETS.items():
        assert len(set(sites)) == len(sites), name
        assert SMPL_SITES.resolve(name) == tuple(sites)
    assert len(preset("dip6")) == 6 and "pelvis" in preset("dip6")
    paper = "pelvis spine3 spine2 left_foot right_hip left_knee"  # the paper's Transformer six
    assert set(preset("paper_transformer6")) == set(paper.split())
    with pytest.raises(KeyError, match="presets"):
        preset("dip7")


def test_duplicates_refused():
    with pytest.raises(ValueError, match="duplicate"):
        SMPL_SITES.resolve(["head", "head"])


def test_subset_keeps_pool_order():
    sub = SMPL_SITES.subset(["head", "pelvis"])
    assert sub.names == ("pelvis", "head") and sub.joints == (0, 15)


def test_a_printed_site_list_names_the_whole_pool_and_cuts_long_lists():
    from placement.core.sites import JOINT_NAMES, site_list

    assert site_list(JOINT_NAMES, JOINT_NAMES) == "(all 24 sites of the pool)"
    assert site_list(JOINT_NAMES[:3], JOINT_NAMES) == "pelvis, left_hip, right_hip"
    cut = site_list(JOINT_NAMES[:20], JOINT_NAMES)
    assert cut.endswith(", ... (8 more)") and cut.count(",") == 12
