"""Training-time layers whose CPU paths are faster than torch's, with the same maths.

Profiling the small Transformer's training step on 2 CPU cores showed ``aten::bernoulli_``
(the dropout masks) taking 38 % of the step: torch's CPU generator produces about 60-100 M
numbers per second, while numpy's PCG64 gives raw 64-bit outputs (four 16-bit draws each) about
15x faster (0.7 ms per million draws against 14 ms for ``bernoulli_``, measured); the
attention's math kernel adds a "safe softmax" (a scan for fully masked rows) that an unmasked
self-attention does not need.  docs/performance.md has the measured figures.

* :class:`FastDropout` draws one 63-bit seed per call from torch's default generator and
  expands it with PCG64, so a run still depends on ``torch.manual_seed`` alone and resumes
  from a saved torch RNG state.
* :class:`FastSelfAttention` is :class:`torch.nn.MultiheadAttention` (same parameters, same
  state dict) whose unmasked self-attention, in training, is written out with a
  :class:`FastDropout` on the attention weights.

Both fall back to torch's own code off the CPU (GPU generators are fast) and in eval mode,
where the encoder layers' fused inference path does not call them.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

__all__ = ["FastDropout", "FastSelfAttention", "attention_as", "dropout_mask"]

#: The drop probability is quantised to this many levels (each mask element is 16 bits).
LEVELS = 1 << 16


def dropout_mask(shape: tuple[int, ...], p: float, dtype: torch.dtype) -> torch.Tensor:
    """A CPU tensor of ``shape``: 0 with probability ``p`` (to 1/65,536), else ``1 / (1 - p)``.

    The seed is one draw from torch's default CPU generator, so the mask is reproducible under
    ``torch.manual_seed`` and advances the generator by a fixed amount per call.
    """
    seed = int(torch.randint(0, 2**63 - 1, (), dtype=torch.int64))
    n = int(np.prod(shape, dtype=np.int64))
    # the generator's raw 64-bit outputs, four 16-bit draws each: 5x faster than its bytes()
    bits = np.random.PCG64(seed).random_raw(-(-n // 4)).view(np.uint16)[:n]
    keep = np.multiply(bits >= round(p * LEVELS), np.float32(1.0 / (1.0 - p)), dtype=np.float32)
    return torch.from_numpy(keep).reshape(shape).to(dtype)


class FastDropout(nn.Dropout):
    """:class:`torch.nn.Dropout` (same ``p``, same scaling) with CPU masks from PCG64.

    A drop-in replacement: it holds no parameters, so checkpoints are unchanged; in eval mode,
    or with ``p == 0``, it is the identity.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if x.device.type != "cpu" or self.p >= 1.0:
            return nn.functional.dropout(x, self.p, True, self.inplace)
        mask = dropout_mask(tuple(x.shape), self.p, x.dtype)
        return x.mul_(mask) if self.inplace else x * mask


def attention_as(mha: nn.MultiheadAttention, cls: type[nn.MultiheadAttention]):
    """``mha`` rebuilt as ``cls`` (:class:`torch.nn.MultiheadAttention` or a subclass) on the
    same parameter storage (no copy); built on the meta device, so no random numbers go to a
    throw-away init."""
    new = cls(
        mha.embed_dim,
        mha.num_heads,
        dropout=mha.dropout,
        bias=mha.in_proj_bias is not None,
        batch_first=mha.batch_first,
        device="meta",
    )
    new.load_state_dict(mha.state_dict(), assign=True)
    return new


class FastSelfAttention(nn.MultiheadAttention):
    """:class:`torch.nn.MultiheadAttention` whose batch-first, unmasked self-attention in
    training on the CPU runs as plain tensor operations with a :class:`FastDropout` on the
    attention weights.  Every other call (masks, cross-attention, eval, other devices,
    attention weights requested) is torch's own."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.weights_dropout = FastDropout(self.dropout)

    @classmethod
    def replacing(cls, mha: nn.MultiheadAttention) -> FastSelfAttention:
        """The same attention as a :class:`FastSelfAttention` (:func:`attention_as`)."""
        return attention_as(mha, cls)

    def forward(self, query, key, value, key_padding_mask=None, need_weights=True, **kwargs):
        plain = (
            self.training
            and query.device.type == "cpu"
            and query is key is value
            and query.dim() == 3
            and self.batch_first
            and self._qkv_same_embed_dim
            and self.in_proj_bias is not None
            and key_padding_mask is None
            and kwargs.get("attn_mask") is None
            and not kwargs.get("is_causal", False)
            and not need_weights
        )
        if not plain:
            return super().forward(
                query,
                key,
                value,
                key_padding_mask=key_padding_mask,
                need_weights=need_weights,
                **kwargs,
            )
        b, t, d = query.shape
        h = self.num_heads
        qkv = nn.functional.linear(query, self.in_proj_weight, self.in_proj_bias)
        q, k, v = qkv.view(b, t, 3, h, d // h).permute(2, 0, 3, 1, 4)  # each (b, h, t, d/h)
        weights = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(d // h), dim=-1)
        out = (self.weights_dropout(weights) @ v).transpose(1, 2).reshape(b, t, d)
        return self.out_proj(out), None
