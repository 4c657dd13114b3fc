"""The IMUOptimize paper's two architectures, built from torch's own layers.

Sizes and layer layout: docs/reference.md §5.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .layers import FastDropout, FastSelfAttention

N_OUT = 24 * 6  # 24 joints in the 6D rotation representation


def _identity_head(linear: nn.Linear) -> nn.Linear:
    """Start the 6D head at the identity rotation so early training is stable."""
    nn.init.zeros_(linear.weight)
    with torch.no_grad():
        linear.bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0]).repeat(24))
    if not linear.weight.is_meta:  # a meta tensor's normal_ would import torch._dynamo (below)
        linear.weight.data.normal_(0.0, 1e-3)
    return linear


class BiRNN(nn.Module):
    """Linear(in -> hidden) -> bidirectional LSTM -> Linear(2*hidden -> 24*6).

    The paper's model is hidden=1024, layers=2 (42.7 M parameters with a 3x3 head).
    ``causal=True`` makes the LSTM unidirectional (forward in time only): a frame's output
    then depends on it and the frames before it, as live use needs.
    """

    def __init__(
        self,
        n_in: int,
        hidden: int = 128,
        layers: int = 2,
        dropout: float = 0.1,
        causal: bool = False,
    ):
        super().__init__()
        self.embed = nn.Linear(n_in, hidden)
        self.rnn = nn.LSTM(
            hidden,
            hidden,
            num_layers=layers,
            batch_first=True,
            bidirectional=not causal,
            dropout=dropout if layers > 1 else 0.0,
        )
        self.head = _identity_head(nn.Linear(hidden if causal else 2 * hidden, N_OUT))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) -> (B, T, 144)."""
        h, _ = self.rnn(torch.relu(self.embed(x)))
        return self.head(h)


class SinusoidalPositionalEncoding(nn.Module):
    def __init__(self, d_model: int, max_len: int = 4096):
        super().__init__()
        # computed on the CPU whatever the default device (moved with the module): on the
        # "meta" device a run file's check builds networks on, exp and normal_ go through
        # Python reference kernels whose first call imports torch._dynamo, 1.2 s a command
        pos = torch.arange(max_len, device="cpu").unsqueeze(1)
        div = torch.exp(torch.arange(0, d_model, 2, device="cpu") * (-math.log(10000.0) / d_model))
        pe = torch.zeros(max_len, d_model, device="cpu")
        pe[:, 0::2] = torch.sin(pos * div)
        pe[:, 1::2] = torch.cos(pos * div)[:, : d_model // 2]
        self.register_buffer("pe", pe, persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] > self.pe.shape[0]:
            raise ValueError(f"sequence of {x.shape[1]} frames exceeds {self.pe.shape[0]}")
        return x + self.pe[: x.shape[1]]


class Transformer(nn.Module):
    """Linear(in -> d) -> sinusoidal positions -> encoder layers -> Linear(d -> 24*6).

    The paper's model is d=512, 6 layers, 4 heads.  ``causal=True`` masks the attention so
    that a frame attends to itself and earlier frames only.
    """

    def __init__(
        self,
        n_in: int,
        d_model: int = 128,
        layers: int = 3,
        heads: int = 4,
        ff: int = 512,
        dropout: float = 0.1,
        causal: bool = False,
    ):
        super().__init__()
        self.causal = causal
        self.embed = nn.Linear(n_in, d_model)
        self.pos = SinusoidalPositionalEncoding(d_model)
        layer = nn.TransformerEncoderLayer(
            d_model, heads, ff, dropout, batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        # on the CPU, dropout masks from a faster generator and attention without torch's
        # masked-row scan: the same maths, a quarter less time per step (surrogates.layers)
        for enc in self.encoder.layers:
            for name in ("dropout", "dropout1", "dropout2"):
                setattr(enc, name, FastDropout(dropout))
            enc.self_attn = FastSelfAttention.replacing(enc.self_attn)
        self.head = _identity_head(nn.Linear(d_model, N_OUT))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) -> (B, T, 144)."""
        h = self.pos(self.embed(x))
        if self.causal:
            t = x.shape[1]
            # True above the diagonal: frame i may not attend to a later frame j > i
            future = torch.ones(t, t, dtype=torch.bool, device=x.device).triu(1)
            return self.head(self.encoder(h, mask=future, is_causal=True))
        return self.head(self.encoder(h))
