"""The fast paths give the numbers the plain ones give: stacked candidate scoring, blocked
metrics, one-pass and component-major kinematics, screening."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement import metrics
from placement.body.base import BodyModel
from placement.body.kinematics import forward_kinematics
from placement.body.skeleton import Skeleton
from placement.core.candidates import Candidate
from placement.core.errors import IncompatibleError, InputError
from placement.core.sites import PARENTS, SMPL_SITES
from placement.scorers import MaskedScorer
from placement.testing import SIGNAL, oracle_scorer
from strategies.greedy import BackwardStrategy, ForwardStrategy
from tests.helpers import AdditiveScorer


def _rotations(n: int, seed: int) -> torch.Tensor:
    r = Rotation.random(n * 24, random_state=seed).as_matrix()
    return torch.tensor(r).reshape(n, 24, 3, 3)


def _candidates(pool, n: int, size: int, seed: int = 0) -> list[Candidate]:
    rng = np.random.default_rng(seed)
    return [
        Candidate.from_sites(pool, rng.choice(pool.names, size, replace=False)) for _ in range(n)
    ]


def _tree(seed: int) -> tuple[int, ...]:
    """A random 24-joint tree in topological order (runs of joints of every kind: one parent
    shared, consecutive parents, scattered parents, chains)."""
    rng = np.random.default_rng(seed)
    return (-1,) + tuple(int(rng.integers(0, j)) for j in range(1, 24))


@pytest.mark.parametrize("parents", [PARENTS, _tree(0), _tree(1), (-1,) + tuple(range(23))])
def test_forward_kinematics_equals_the_plain_recursion(parents):
    rot, root = _rotations(7, 0), torch.randn(7, 3, dtype=torch.float64)
    offsets = torch.tensor(Skeleton().bone_offsets())
    glob, joints = forward_kinematics(rot, offsets, parents, root)
    g, p = [rot[:, 0]], [root]
    for j in range(1, 24):
        g.append(g[parents[j]] @ rot[:, j])
        p.append(p[parents[j]] + g[parents[j]] @ offsets[j])
    torch.testing.assert_close(glob, torch.stack(g, 1))
    torch.testing.assert_close(joints, torch.stack(p, 1))


def test_one_kinematic_pass_equals_the_separate_ones():
    sk = Skeleton(1.8, {"arm": 1.1, "girth": 0.9})
    rot, trans = _rotations(2 * 5, 1).reshape(2, 5, 24, 3, 3), torch.randn(2, 5, 3).double()
    glob, joints, mounts = sk.kinematics(rot, trans, SMPL_SITES)
    # the pass without mounting points, and the mounting points asked for alone
    alone = (*sk.forward_kinematics(rot, trans), sk.mount_points(rot, trans, SMPL_SITES))
    for a, b in zip((glob, joints, mounts), alone):
        torch.testing.assert_close(a, b)
    assert mounts.shape == (2, 5, 24, 3) and sk.kinematics(rot, trans, None)[2] is None
    local = rot.reshape(-1, 24, 3, 3).movedim(0, -1).contiguous()
    root = trans.reshape(-1, 3).T.contiguous()
    for a, b in zip(
        sk.forward_kinematics_cm(local, root), BodyModel.forward_kinematics_cm(sk, local, root)
    ):
        torch.testing.assert_close(a, b)


def test_blocked_and_stacked_metrics_equal_one_pass(monkeypatch):
    true = _rotations(6 * 8, 2).reshape(6, 8, 24, 3, 3).float()
    preds = torch.stack([_rotations(6 * 8, s).reshape(6, 8, 24, 3, 3).float() for s in (3, 4)])
    whole = [metrics.per_window_errors(p, true) for p in preds]
    monkeypatch.setattr(metrics, "_BLOCK_FRAMES", 16)  # 1 window per block
    stacked = metrics.per_window_errors(preds, None, truth=metrics.truth_kinematics(true))
    for i in range(2):
        for k, v in whole[i].items():
            assert stacked[k].shape == (2, 6)
            torch.testing.assert_close(stacked[k][i], v)


def test_mse_from_the_trace_equals_the_direct_squared_error():
    true = _rotations(3 * 5, 5).reshape(3, 5, 24, 3, 3).float()
    pred = _rotations(3 * 5, 6).reshape(3, 5, 24, 3, 3).float()
    direct = ((pred.double() - true.double()) ** 2).mean(dim=(1, 2, 3, 4)).float()
    torch.testing.assert_close(metrics.per_window_errors(pred, true)["mse"], direct)


def test_wrong_prediction_shape_is_named():
    true = _rotations(4, 7).reshape(1, 4, 24, 3, 3)
    with pytest.raises(ValueError, match="pred and true"):
        metrics.per_window_errors(_rotations(8, 8).reshape(2, 4, 24, 3, 3), true)


@pytest.mark.parametrize("per_pass", [1, 25, 10_000])
def test_stacked_candidates_score_as_one_by_one(transformer_workbench, per_pass):
    wb = transformer_workbench
    cands = _candidates(wb.scorer.pool, 5, 6)
    one = MaskedScorer(wb.surrogate, wb.val, device="cpu", windows_per_pass=1)
    many = MaskedScorer(wb.surrogate, wb.val, device="cpu", windows_per_pass=per_pass)
    for a, b in zip(one.score(cands), many.score(cands)):
        assert a.keys() == b.keys()
        for k in a:
            assert b[k] == pytest.approx(a[k], rel=1e-5, abs=1e-6), k
    # and as the plain recipe: predict one candidate, then the metrics
    c = cands[0]
    plain = metrics.pose_errors(one.predict(c), wb.val.y, fps=wb.val.fps)
    assert many.score_one(c)["loc_rot_err"] == pytest.approx(plain["loc_rot_err"], rel=1e-5)


def test_subset_scorer_is_seeded_and_checked():
    sc = oracle_scorer()
    a, b, c = sc.subset(5, seed=1), sc.subset(5, seed=1), sc.subset(5, seed=2)
    assert len(a.windows) == 5 and a.model is sc.model
    assert np.array_equal(a.windows.subjects, b.windows.subjects)
    assert not torch.equal(a.windows.x, c.windows.x)
    assert sc.subset(10_000) is sc
    with pytest.raises(InputError, match="at least 2"):
        sc.subset(1)


def test_screened_greedy_finds_what_exact_greedy_finds():
    for cls in (BackwardStrategy, ForwardStrategy):
        exact = cls().select(oracle_scorer(), 3, seed=0, progress=False)
        sc = oracle_scorer()
        screened = cls(screen=4, screen_keep=2).select(sc, 3, seed=0, progress=False)
        assert set(SIGNAL) <= set(screened.sites)
        assert set(SIGNAL) <= set(exact.sites)
        rep = screened.extra["screening"]
        assert rep["windows"] == 4 and rep["keep"] == 2 and rep["steps"] >= 1
        assert rep["median_se"] >= 0 and rep["subset_evaluations"] > 0
        # full evaluations: only the kept ones per screened step (plus the bases)
        assert sc.cost.evaluations < exact.cost["evaluations"]


def test_screening_the_whole_set_is_exact():
    exact = BackwardStrategy().select(oracle_scorer(), 3, seed=0, progress=False)
    whole = BackwardStrategy(screen=10_000).select(oracle_scorer(), 3, seed=0, progress=False)
    assert whole.sites == exact.sites and whole.ranking == exact.ranking


def test_screening_needs_a_subset_scorer_and_a_window_count():
    with pytest.raises(IncompatibleError, match="subset"):
        BackwardStrategy(screen=4).select(AdditiveScorer(), 3, seed=0, progress=False)
    for bad in (1, 2.5, True):
        with pytest.raises(InputError, match="screen"):
            BackwardStrategy(screen=bad).select(oracle_scorer(), 3, seed=0, progress=False)


# -- training-time layers (surrogates.layers) ---------------------------------------------------


def test_fast_dropout_drops_p_scales_and_follows_torchs_seed():
    from surrogates.layers import FastDropout

    drop = FastDropout(0.1).train()
    x = torch.ones(1 << 20)
    torch.manual_seed(3)
    a = drop(x)
    kept = a != 0
    # binomial standard deviation of the dropped share over 2^20 elements: 3e-4
    assert abs((~kept).float().mean().item() - 0.1) < 5 * 3e-4
    assert torch.allclose(a[kept], torch.tensor(1 / 0.9))
    torch.manual_seed(3)
    assert torch.equal(drop(x), a)  # the mask depends on torch's generator alone
    assert not torch.equal(drop(x), a)  # ... which it advances
    assert drop.eval()(x) is x
    y = torch.ones(1000, requires_grad=True)
    out = FastDropout(0.5).train()(y)
    out.sum().backward()
    assert torch.equal(y.grad, out.detach())  # d(x * mask)/dx = mask


def test_fast_self_attention_equals_torchs_attention():
    from surrogates.layers import FastSelfAttention

    torch.manual_seed(0)
    mha = torch.nn.MultiheadAttention(32, 4, dropout=0.0, batch_first=True).train()
    fast = FastSelfAttention.replacing(mha)
    assert fast.in_proj_weight.data_ptr() == mha.in_proj_weight.data_ptr()  # no copy
    x = torch.randn(5, 11, 32, requires_grad=True)
    ref = mha(x, x, x, need_weights=False)[0]
    (g_ref,) = torch.autograd.grad(ref.square().sum(), x)
    out = fast(x, x, x, need_weights=False)[0]
    (g_out,) = torch.autograd.grad(out.square().sum(), x)
    assert torch.allclose(out, ref, atol=1e-5)
    assert torch.allclose(g_out, g_ref, atol=1e-4)
    # a masked call is torch's own
    mask = torch.zeros(11, 11, dtype=torch.bool)
    mask[:, -1] = True
    assert torch.allclose(
        fast(x, x, x, attn_mask=mask, need_weights=False)[0],
        mha(x, x, x, attn_mask=mask, need_weights=False)[0],
    )


def test_transformer_with_fast_layers_is_torchs_network():
    from surrogates.networks import Transformer

    torch.manual_seed(0)
    net = Transformer(20, d_model=32, layers=2, heads=4, ff=64, dropout=0.0)
    layer = torch.nn.TransformerEncoderLayer(32, 4, 64, 0.0, batch_first=True, norm_first=True)
    ref = Transformer(20, d_model=32, layers=2, heads=4, ff=64, dropout=0.0)
    ref.encoder = torch.nn.TransformerEncoder(layer, 2, enable_nested_tensor=False)
    # same state-dict keys, so checkpoints load either way
    assert net.state_dict().keys() == ref.state_dict().keys()
    ref.load_state_dict(net.state_dict())
    x = torch.randn(3, 16, 20)
    for mode in (True, False):  # training (the fast layers) and eval (torch's fused path)
        net.train(mode)
        ref.train(mode)
        assert torch.allclose(net(x), ref(x), atol=1e-5)
    net.train()
    ref.train()
    net(x).square().sum().backward()
    ref(x).square().sum().backward()
    for (name, p), q in zip(net.named_parameters(), ref.parameters()):
        assert torch.allclose(p.grad, q.grad, atol=1e-4), name


def test_component_major_6d_conversion_equals_gram_schmidt():
    from placement.body.rotations import rotation_6d_to_matrix

    d6 = torch.randn(4, 5, 24, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    plain = torch.stack((b1, b2, torch.cross(b1, b2, dim=-1)), dim=-1)
    assert torch.allclose(rotation_6d_to_matrix(d6), plain, atol=1e-12)


@pytest.mark.parametrize(
    "subset",
    [
        ("loc_rot_err",),
        ("mse", "loc_rot_err"),
        ("sip_err",),
        ("global_rot_err", "jitter"),
        ("pos_err", "jitter"),
        ("ang_err", "mse"),
    ],
)
def test_a_subset_of_metrics_equals_the_full_computation(subset):
    true = _rotations(6 * 8, 1).reshape(6, 8, 24, 3, 3)
    pred = _rotations(2 * 6 * 8, 2).reshape(2, 6, 8, 24, 3, 3)
    full = metrics.per_window_errors(pred, true)
    part = metrics.per_window_errors(pred, true, metrics=subset)
    assert set(part) == set(subset)
    for name in subset:
        assert torch.allclose(part[name], full[name], rtol=1e-6, atol=1e-6), name
    with pytest.raises(ValueError, match="unknown metrics"):
        metrics.per_window_errors(pred, true, metrics=["loc_rot_error"])


def test_a_screened_searchs_last_step_leaves_the_near_best_analysis_its_runners_up(
    monkeypatch,
):
    """The last step's k-site candidates are scored on every window (at least FINAL_KEEP of
    them), so the near-best analysis compares a screened search's choice with as many
    runners-up as an exact search's; "auto" screens on a quarter of the windows where there
    are enough of them, and not at all where there are few."""
    from placement.evaluation.near_best import near_best
    from strategies.helpers import screening

    exact_scorer = oracle_scorer()
    exact = ForwardStrategy().select(exact_scorer, 3, seed=0)
    screened_scorer = oracle_scorer()
    screened = ForwardStrategy(screen=8, screen_keep=1).select(screened_scorer, 3, seed=0)
    assert sorted(screened.sites) == sorted(exact.sites)
    n_last = len(exact_scorer.pool) - 2  # the last step's candidates
    assert len(near_best(screened, screened_scorer)["compared"]) == min(
        screening.FINAL_KEEP, n_last) - 1  # fmt: skip
    # the first two steps screened; the last one's candidates, fewer than FINAL_KEEP, all full
    assert screened.extra["screening"]["steps"] == 2
    # "auto": 120 windows are too few to screen; with the bar lowered, a quarter of them
    few = ForwardStrategy(screen="auto").select(oracle_scorer(), 3, seed=0)
    assert "screening" not in few.extra and few.sites == exact.sites
    monkeypatch.setattr(screening, "AUTO_MIN_WINDOWS", 100)
    auto = ForwardStrategy(screen="auto").select(oracle_scorer(), 3, seed=0)
    assert auto.extra["screening"]["windows"] == 120 // screening.AUTO_SHARE
