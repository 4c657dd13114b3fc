"""Surrogates: a network plus the masking convention that lets it run on any candidate.

Masking convention: an absent site's 12 features are zero.  A real sensor never reads an
all-zero rotation matrix, so presence is recoverable from the input itself; an ``any_subset``
surrogate appends that presence indicator (one channel per site) to its input, so the model
knows which sites it is missing.  Captum's ablation (which also writes zeros) therefore agrees
with the masked scorer.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from placement.body.imu import FEATURES_PER_SITE
from placement.body.rotations import rotation_6d_to_matrix
from placement.compute import seeded_cpu_rng
from placement.core.errors import CorruptFileError, IncompatibleError, InputError

from .networks import BiRNN, Transformer


def build_surrogate(arch: str, n_sites: int, *, seed: int = 0, **kwargs: Any) -> PoseSurrogate:
    """A registered surrogate with weights initialised from ``seed`` (global RNG untouched)."""
    from placement.core import registry

    cls = registry.load("surrogate", arch)
    with seeded_cpu_rng(seed):  # modules are built on the CPU
        return cls(n_sites, **kwargs)


class PoseSurrogate(nn.Module):
    """Base class: (B, T, S*12) IMU features -> (B, T, 24, 3, 3) local joint rotations.

    Parameters
    ----------
    n_sites : int
        S, the pool size the model reads.
    size : str
        A key of :attr:`PRESETS` (``"small"``: trains on 2 CPU cores in about a minute;
        ``"paper"``: the published size).
    any_subset : bool
        Whether the model is given the site-presence indicator (train it with random site
        masks: :class:`surrogates.training.TrainConfig` ``any_subset=True``).
    causal : bool
        Whether a frame's pose may depend only on it and earlier frames (live use; the
        search's surrogates are bidirectional).  An architecture that cannot be causal
        refuses it.
    **overrides
        Any network hyper-parameter of the preset.
    """

    arch: ClassVar[str] = ""
    PRESETS: ClassVar[dict[str, dict[str, Any]]] = {}

    #: whether :meth:`build` takes ``causal=True``
    CAUSAL: ClassVar[bool] = False

    def __init__(
        self,
        n_sites: int,
        size: str = "small",
        any_subset: bool = False,
        causal: bool = False,
        **overrides: Any,
    ):
        super().__init__()
        if causal and not self.CAUSAL:
            raise IncompatibleError(f"the {self.arch} surrogate has no causal form")
        if size not in self.PRESETS:
            raise InputError(f"unknown size {size!r} for {self.arch}; sizes: {list(self.PRESETS)}")
        unknown = set(overrides) - set(self.PRESETS[size])
        if unknown:
            raise IncompatibleError(
                f"unknown {self.arch} parameters {sorted(unknown)}; "
                f"known: {sorted(self.PRESETS[size])}"
            )
        self.n_sites = int(n_sites)
        self.any_subset = bool(any_subset)
        self.size = size
        self.causal = bool(causal)
        self.hparams = {**self.PRESETS[size], **overrides}
        n_in = self.n_sites * FEATURES_PER_SITE + (self.n_sites if any_subset else 0)
        self.net = self.build(n_in, **self.hparams, **({"causal": True} if causal else {}))

    def build(self, n_in: int, **hparams: Any) -> nn.Module:
        raise NotImplementedError

    @property
    def config(self) -> dict[str, Any]:
        """Everything needed to rebuild the model (stored in checkpoints and cache keys)."""
        # ``causal`` only when set, so the bidirectional models' cache keys stay as they were
        return {
            "arch": self.arch,
            "n_sites": self.n_sites,
            "size": self.size,
            "any_subset": self.any_subset,
            **({"causal": True} if self.causal else {}),
            **self.hparams,
        }

    @property
    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, S*12) -> (B, T, 24, 3, 3)."""
        if x.ndim != 3 or x.shape[-1] != self.n_sites * FEATURES_PER_SITE:
            raise InputError(
                f"{self.arch} surrogate expects (B, T, {self.n_sites * FEATURES_PER_SITE}) "
                f"features ({self.n_sites} sites x 12); got {tuple(x.shape)}"
            )
        if self.any_subset:
            present = x.unflatten(-1, (self.n_sites, FEATURES_PER_SITE)).abs().sum(-1) > 0
            x = torch.cat((x, present.to(x.dtype)), dim=-1)
        # under autocast the network runs in bf16/fp16; the rotation maths stays in float32
        d6 = self.net(x).float()
        return rotation_6d_to_matrix(d6.unflatten(-1, (24, 6)))

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> torch.Tensor:
        was_training = self.training
        self.eval()
        try:
            return self(x)
        finally:
            self.train(was_training)

    def loss_per_example(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Mean squared error of the 3x3 rotation matrices per example, shape (B,)."""
        return ((self(x) - y) ** 2).mean(dim=(1, 2, 3, 4))

    def save(self, path, **extra: Any) -> None:
        """Write a checkpoint readable with ``torch.load(weights_only=True)``."""
        torch.save({"config": self.config, "state": self.state_dict(), **extra}, path)

    @classmethod
    def load(cls, path, device: str | torch.device = "cpu") -> tuple[PoseSurrogate, dict[str, Any]]:
        """Rebuild a surrogate from :meth:`save`'s checkpoint (safe: weights only) on
        ``device`` (``"auto"`` or a device name), whichever device it was trained on.

        The class is looked up in the registry by the checkpoint's ``arch``, so any
        registered surrogate reloads, whichever class ``load`` is called on.

        Raises
        ------
        CorruptFileError
            When the file is truncated or not a surrogate checkpoint.
        InputError
            When ``device`` is not available here.
        """
        from placement.compute import resolve_device
        from placement.core import registry

        dev = resolve_device(device)

        try:
            ckpt = torch.load(path, weights_only=True, map_location="cpu")
            config = dict(ckpt["config"])
            state = ckpt["state"]
        except Exception as exc:  # torch raises many kinds for a damaged file
            raise CorruptFileError(
                f"{path}: not a readable surrogate checkpoint ({type(exc).__name__}: {exc})"
            ) from None
        arch = config.pop("arch")
        model_cls = registry.load("surrogate", arch)
        model = model_cls(**config)
        model.load_state_dict(state)
        model.to(dev).eval()
        return model, {k: v for k, v in ckpt.items() if k not in ("config", "state")}


def load_checkpoint(path) -> tuple[PoseSurrogate, dict[str, Any]] | None:
    """:meth:`PoseSurrogate.load` (on the CPU) for cache entries: a corrupt file is removed
    with a warning and ``None`` returned, so the caller rebuilds it instead of failing every
    later run."""
    try:
        return PoseSurrogate.load(path)
    except CorruptFileError as exc:
        warnings.warn(f"{exc}; removed it, rebuilding", stacklevel=2)
        Path(path).unlink(missing_ok=True)
        return None


class BiRNNSurrogate(PoseSurrogate):
    """The paper's BiRNN (LSTM).  ``small``: hidden 128; ``paper``: hidden 1024."""

    arch = "birnn"
    CAUSAL = True
    PRESETS = {
        "small": {"hidden": 128, "layers": 2, "dropout": 0.1},
        "paper": {"hidden": 1024, "layers": 2, "dropout": 0.1},
    }

    def build(self, n_in, causal=False, **h):
        return BiRNN(n_in, h["hidden"], h["layers"], h["dropout"], causal=causal)


class TransformerSurrogate(PoseSurrogate):
    """The paper's Transformer encoder.  ``small``: d 64, 2 layers; ``paper``: d 512, 6."""

    arch = "transformer"
    CAUSAL = True
    PRESETS = {
        "small": {"d_model": 64, "layers": 2, "heads": 4, "ff": 256, "dropout": 0.1},
        "paper": {"d_model": 512, "layers": 6, "heads": 4, "ff": 2048, "dropout": 0.1},
    }

    def build(self, n_in, causal=False, **h):
        return Transformer(
            n_in, h["d_model"], h["layers"], h["heads"], h["ff"], h["dropout"], causal=causal
        )
