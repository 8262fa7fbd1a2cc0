"""Masked multi-head attention that never returns NaN, and the pre-norm block built from it."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from focalad_rl.model.mlp import MLP


class KeyMask(NamedTuple):
    """A key-padding mask prepared once per forward and shared by every layer that attends the same keys.

    attn_mask: [B, 1, 1, S] additive float mask, 0 = attend, -inf = ignore (float so SDPA does not convert a bool
    mask in every layer). nonempty: [B, 1, 1] float, 0 where the row had no valid key (None when every row is
    known to have one, e.g. the ego is always a key).
    """

    attn_mask: torch.Tensor
    nonempty: torch.Tensor | None


def key_mask(key_valid: torch.Tensor, may_be_empty: bool = True) -> KeyMask:
    """Build a :class:`KeyMask` from ``key_valid`` [B, S] bool.

    Softmax over an all-masked row is 0/0 = NaN, and "every agent absent" / "no lane in view" are ordinary
    scenes, so such rows attend to the (ignored) padding and the attention zeroes their result.
    """
    b, s = key_valid.shape
    if not may_be_empty:
        return KeyMask(_additive(key_valid).view(b, 1, 1, s), None)
    any_valid = key_valid.any(-1, keepdim=True)
    return KeyMask(_additive(key_valid | ~any_valid).view(b, 1, 1, s), any_valid.view(b, 1, 1).float())


def _additive(key_valid: torch.Tensor) -> torch.Tensor:
    return torch.where(key_valid, 0.0, float("-inf"))


def split_heads(x: torch.Tensor, parts: int, heads: int) -> tuple[torch.Tensor, ...]:
    """[B, S, parts·D] packed projections → ``parts`` tensors [B, heads, S, D / heads] (one view, one permute)."""
    b, s, width = x.shape
    return x.view(b, s, parts, heads, width // (parts * heads)).permute(2, 0, 3, 1, 4).unbind(0)


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: KeyMask | None) -> torch.Tensor:
    """SDPA on [B, h, Q, d] / [B, h, S, d] heads → [B, Q, h·d] (before the output projection)."""
    out = F.scaled_dot_product_attention(q, k, v, attn_mask=None if mask is None else mask.attn_mask)
    b, heads, q_len, head_dim = out.shape
    return out.transpose(1, 2).reshape(b, q_len, heads * head_dim)


def _zero_empty(out: torch.Tensor, mask: KeyMask | None) -> torch.Tensor:
    return out if mask is None or mask.nonempty is None else out * mask.nonempty


class MaskedAttention(nn.Module):
    """Multi-head cross-attention of ``query`` [B, Q, D] over ``memory`` [B, S, kv_dim] → [B, Q, D]."""

    def __init__(self, dim: int, heads: int, kv_dim: int | None = None):
        super().__init__()
        self.heads = heads
        self.query = nn.Linear(dim, dim)
        self.key_value = nn.Linear(kv_dim or dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, query: torch.Tensor, memory: torch.Tensor, mask: KeyMask | None = None) -> torch.Tensor:
        (q,) = split_heads(self.query(query), 1, self.heads)
        k, v = split_heads(self.key_value(memory), 2, self.heads)
        return _zero_empty(self.out(attend(q, k, v, mask)), mask)


class MaskedSelfAttention(nn.Module):
    """Multi-head self-attention of ``x`` [B, S, D] (one fused q/k/v projection) → [B, S, D]."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, mask: KeyMask | None = None) -> torch.Tensor:
        q, k, v = split_heads(self.qkv(x), 3, self.heads)
        return _zero_empty(self.out(attend(q, k, v, mask)), mask)


def dropout(x: torch.Tensor, p: float, training: bool) -> torch.Tensor:
    """F.dropout, skipped outright in eval mode (a no-op call still costs microseconds at batch 1)."""
    return F.dropout(x, p, training=True) if training and p > 0 else x


class CrossAttentionBlock(nn.Module):
    """Pre-norm residual block: x += Attn(LN(x), memory); x += FFN(LN(x)). x [B, Q, D], memory [B, S, D]."""

    def __init__(self, dim: int, heads: int, ffn_mult: int, dropout: float):
        super().__init__()
        self.norm_attn = nn.LayerNorm(dim)
        self.attn = MaskedAttention(dim, heads)
        self.norm_ffn = nn.LayerNorm(dim)
        self.ffn = MLP(dim, ffn_mult * dim, dim)
        self.dropout = dropout

    def forward(self, x: torch.Tensor, memory: torch.Tensor, mask: KeyMask | None) -> torch.Tensor:
        x = x + dropout(self.attn(self.norm_attn(x), memory, mask), self.dropout, self.training)
        return x + dropout(self.ffn(self.norm_ffn(x)), self.dropout, self.training)
