import pytest
import torch

from placement.core import registry
from placement.core.errors import IncompatibleError, InputError
from surrogates.model import BiRNNSurrogate, PoseSurrogate, TransformerSurrogate
from surrogates.training import TrainConfig, cache_key, evaluate_loss, fit, train_cached
from tests.conftest import TINY_NET


@pytest.mark.parametrize("cls", [TransformerSurrogate, BiRNNSurrogate])
def test_output_is_rotations_of_right_shape(cls):
    m = cls(24, **TINY_NET[cls.arch])
    out = m.predict(torch.randn(2, 10, 288))
    assert out.shape == (2, 10, 24, 3, 3)
    eye = torch.eye(3).expand_as(out)
    assert torch.allclose(out.transpose(-1, -2) @ out, eye, atol=1e-5)


@pytest.mark.parametrize("cls", [TransformerSurrogate, BiRNNSurrogate])
def test_a_causal_models_pose_never_depends_on_later_frames(cls):
    """Training mode too (dropout off), where the Transformer's attention takes torch's own
    masked path; the bidirectional form does depend on them, so the check can fail."""
    x = torch.randn(2, 24, 36)
    later = x.clone()
    later[:, 12:] = torch.randn(2, 12, 36)
    for causal, same in ((True, True), (False, False)):
        m = cls(3, causal=causal, **{**TINY_NET[cls.arch], "dropout": 0.0})
        assert m.config.get("causal", False) is causal
        for mode in (True, False):
            m.train(mode)
            with torch.no_grad():
                a, b = m(x), m(later)
            assert torch.equal(a[:, :12], b[:, :12]) is same
            assert not torch.equal(a[:, 12:], b[:, 12:])
    with pytest.raises(IncompatibleError, match="no causal form"):
        type("Plain", (TransformerSurrogate,), {"arch": "plain", "CAUSAL": False})(3, causal=True)


def test_registered_by_entry_points():
    assert {"birnn", "transformer"} <= set(registry.names("surrogate"))
    assert registry.load("surrogate", "birnn") is BiRNNSurrogate
    with pytest.raises(KeyError, match="registered: birnn"):
        registry.load("surrogate", "gru")


def test_paper_presets_have_published_sizes():
    birnn = BiRNNSurrogate(24, size="paper")
    trans = TransformerSurrogate(24, size="paper")
    # docs/reference.md §5: 42.7 M and 19.2 M with a 24*9 head; our 6D head is 24*6 wide
    assert 42.0e6 < birnn.n_parameters < 43.0e6
    assert 18.5e6 < trans.n_parameters < 19.5e6
    assert birnn.hparams["hidden"] == 1024 and trans.hparams["layers"] == 6


def test_bad_inputs_and_parameters():
    m = TransformerSurrogate(24, **TINY_NET["transformer"])
    with pytest.raises(ValueError, match="288"):
        m(torch.randn(2, 10, 100))
    with pytest.raises(TypeError, match="unknown transformer parameters"):
        TransformerSurrogate(24, hidden=3)
    with pytest.raises(ValueError, match="unknown size"):
        BiRNNSurrogate(24, size="huge")


def test_any_subset_model_sees_presence():
    m = TransformerSurrogate(3, any_subset=True, **TINY_NET["transformer"])
    assert m.net.embed.in_features == 3 * 12 + 3
    x = torch.randn(1, 5, 36)
    x_masked = x.clone()
    x_masked[..., 12:24] = 0
    assert not torch.allclose(m.predict(x), m.predict(x_masked))


def test_training_reduces_loss_and_is_seeded(transformer_workbench):
    wb = transformer_workbench
    losses = []
    for _ in range(2):
        torch.manual_seed(123)  # global state must not matter: fit seeds itself
        m = TransformerSurrogate(24, **TINY_NET["transformer"])
        before = evaluate_loss(m, wb.val)
        info = fit(
            m, wb.train, wb.val, TrainConfig(epochs=2, batch_size=16, seed=4), progress=False
        )
        losses.append(info["history"][-1]["val_loss"])
        assert info["best_val_loss"] < before
    assert losses[0] == losses[1]


def test_checkpoint_round_trip_is_weights_only(tmp_path):
    m = BiRNNSurrogate(5, **TINY_NET["birnn"])
    m.save(tmp_path / "m.pt", info={"epochs": 3})
    torch.load(tmp_path / "m.pt", weights_only=True)  # loads under the safe unpickler
    loaded, extra = PoseSurrogate.load(tmp_path / "m.pt")
    assert extra["info"] == {"epochs": 3}
    x = torch.randn(1, 4, 60)
    assert torch.equal(loaded.predict(x), m.predict(x))


def test_training_cache_skips_the_second_training(transformer_workbench, tmp_cache):
    wb = transformer_workbench
    cfg = TrainConfig(epochs=1, batch_size=16)
    (m1, info1), (m2, info2) = (
        train_cached(
            TransformerSurrogate(24, **TINY_NET["transformer"]),
            wb.train,
            wb.val,
            cfg,
        )  # fmt: skip
        for _ in range(2)
    )
    assert not info1["cached"] and info2["cached"]
    x = wb.val.flat[:2]
    assert torch.equal(m1.predict(x), m2.predict(x))
    other = cache_key(m1, wb.train, wb.val, TrainConfig(epochs=2, batch_size=16))
    assert other != info1["key"]


def test_initialisation_is_seeded_whatever_the_global_rng():
    from surrogates.model import build_surrogate

    torch.manual_seed(1)
    a = build_surrogate("birnn", 4, seed=3, **TINY_NET["birnn"])
    state = torch.random.get_rng_state()
    torch.manual_seed(99)
    b = build_surrogate("birnn", 4, seed=3, **TINY_NET["birnn"])
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    c = build_surrogate("birnn", 4, seed=4, **TINY_NET["birnn"])
    assert not all(torch.equal(p, q) for p, q in zip(a.parameters(), c.parameters()))
    torch.manual_seed(1)
    build_surrogate("birnn", 4, seed=3, **TINY_NET["birnn"])
    assert torch.equal(torch.random.get_rng_state(), state)  # the global stream is untouched


def test_interrupted_training_resumes_to_the_same_weights(transformer_workbench, tmp_path):
    from surrogates.model import build_surrogate

    wb = transformer_workbench
    cfg = TrainConfig(epochs=4, batch_size=16, seed=2, patience=10)
    whole = build_surrogate("transformer", 24, seed=1, **TINY_NET["transformer"])
    info_whole = fit(whole, wb.train, wb.val, cfg, progress=False)

    ckpt = tmp_path / "run.partial.pt"

    def crash_after_second(epoch, losses):
        if epoch == 1:
            raise KeyboardInterrupt

    first = build_surrogate("transformer", 24, seed=1, **TINY_NET["transformer"])
    with pytest.raises(KeyboardInterrupt):
        fit(
            first,
            wb.train,
            wb.val,
            cfg,
            progress=False,
            checkpoint=ckpt,
            callbacks=[crash_after_second],
        )
    assert ckpt.exists()
    torch.manual_seed(12345)  # whatever happened to the global RNG meanwhile
    resumed = build_surrogate("transformer", 24, seed=1, **TINY_NET["transformer"])
    seen = []
    info = fit(
        resumed,
        wb.train,
        wb.val,
        cfg,
        progress=False,
        checkpoint=ckpt,
        callbacks=[lambda e, _: seen.append(e)],
    )
    assert seen == [2, 3]  # only the epochs that had not finished ran
    assert not ckpt.exists()
    assert [h["val_loss"] for h in info["history"]] == [
        h["val_loss"] for h in info_whole["history"]
    ]
    for p, q in zip(whole.parameters(), resumed.parameters()):
        assert torch.equal(p, q)


def test_the_cosine_schedule_warms_up_peaks_and_decays_to_its_floor():
    from surrogates.training import FLOOR, START, TrainConfig, learning_rate

    flat = TrainConfig(lr=0.01)
    assert {learning_rate(flat, s, 100) for s in (0, 50, 99)} == {0.01}
    cos = TrainConfig(lr=0.01, schedule="cosine")
    rates = [learning_rate(cos, s, 100) for s in range(100)]
    assert rates[0] == pytest.approx(START * 0.01)
    assert max(rates) == pytest.approx(0.01) and rates.index(max(rates)) == 5  # 5 % warm-up
    assert all(a >= b for a, b in zip(rates[5:], rates[6:]))  # then only down
    assert rates[-1] == pytest.approx(FLOOR * 0.01, rel=0.05)
    with pytest.raises(InputError, match="schedule"):
        TrainConfig(schedule="step")
    # the default keeps cache keys of constant-rate trainings as they were
    assert "schedule" not in flat.key_fields() and cos.key_fields()["schedule"] == "cosine"
