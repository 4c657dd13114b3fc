import numpy as np
import pytest

from placement.body.imu import mirror_imu, synthesize
from placement.body.mirror import mirror_name, mirror_permutation
from placement.body.pools import surface_pool
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES
from placement.data.generator import generate_motion


def test_names_swap_sides():
    assert mirror_name("left_wrist") == "right_wrist"
    assert mirror_name("pelvis:distal_mid:right") == "pelvis:distal_mid:left"
    assert mirror_name("right_thigh:mid:medial") == "left_thigh:mid:medial"
    assert mirror_name("head") == "head"
    with pytest.raises(InputError, match="left_wrist"):
        mirror_permutation(["pelvis", "left_wrist"])


@pytest.mark.parametrize("pool", [SMPL_SITES, surface_pool(40)], ids=["joints", "surface"])
def test_mirrored_motion_mirrors_left_and_right_imus(pool):
    body = Skeleton()  # left/right symmetric
    m = generate_motion("waving", body, np.random.default_rng(4), duration=3.0)
    direct = synthesize(m.mirrored(), body, pool)
    mounts = body.mount_rotations(pool).numpy()
    from_signals = mirror_imu(synthesize(m, body, pool), mounts)
    np.testing.assert_allclose(direct.orientation, from_signals.orientation, atol=1e-5)
    np.testing.assert_allclose(direct.acceleration, from_signals.acceleration, atol=1e-3)
    # and it really is the other side: the waving wrist's signal moved to the other wrist
    original = synthesize(m, body, pool)
    i, j = pool.names.index(_wrist(pool, "left")), pool.names.index(_wrist(pool, "right"))
    np.testing.assert_allclose(
        direct.acceleration[:, j, 0], -original.acceleration[:, i, 0], atol=1e-3
    )
    assert not np.allclose(direct.acceleration[:, i], original.acceleration[:, i], atol=0.5)


def _wrist(pool, side):
    return next(
        n
        for n in pool.names
        if n.startswith(f"{side}_") and ("wrist" in n or "forearm:distal" in n)
    )


def test_mirroring_twice_is_the_identity():
    m = generate_motion("kicks", Skeleton(), np.random.default_rng(1), duration=2.0)
    twice = m.mirrored().mirrored()
    np.testing.assert_allclose(twice.rotations, m.rotations, atol=1e-6)
    np.testing.assert_allclose(twice.translation, m.translation)
    assert m.mirrored().meta["mirrored"] and not twice.meta["mirrored"]


def test_synthetic_dataset_mirror_keeps_each_mirror_image_with_its_subject():
    from placement.data.synthetic import synthetic_dataset

    plain = synthetic_dataset(3, 1, 2.0, ["walk", "crawl"], seed=1)
    both = synthetic_dataset(3, 1, 2.0, ["walk", "crawl"], seed=1, mirror=True)
    assert len(both) == 2 * len(plain) and both.subjects == plain.subjects
    train, val, test = both.split(0.34, 0.34, seed=0)
    for a, b in ((train, val), (train, test), (val, test)):
        assert not set(a.subjects) & set(b.subjects)
    with pytest.raises(KeyError, match="extended"):
        synthetic_dataset(2, 1, 2.0, "fancy")
    assert synthetic_dataset(2, 1, 2.0, "extended").activities == sorted(
        ["crawl", "free", "get_up", "jump", "lie", "roll", "spin", "transitions"]
    )
