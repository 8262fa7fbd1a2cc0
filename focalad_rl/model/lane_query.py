"""LaneQuery: learned queries, one per slot of the side-lane gap reading, attending over every agent FocalAD encodes.

What the PPO head reads of FocalAD otherwise (ELAI's features, its top-k picks, the plan) is about the agents that
matter to the current plan; the car behind in the next lane, the one a lane change must respect, is rarely among
them with any weight. A LaneQuery looks at all present agents instead: one learned query per (lane, side) slot of
:data:`focalad_rl.lane_relation.GAP_NAMES` (own, left, right lane × ahead, behind) attends over the agents'
features (FocalAD's ``agent_features``, ELAI's h^N of every agent) and a learned *empty* token, which is always a
valid key, so a slot with no car in it has something to attend to and a scene with no agent gives finite outputs.

    query = LaneQuery(memory_dim=64 + 4)
    slots = query(memory, present)               # memory [..., N, F], present [..., N] bool → [..., 6, H]
"""

from __future__ import annotations

import torch
from torch import nn

from focalad_rl.lane_relation import GAP_LANES
from focalad_rl.model.attention import MaskedAttention, key_mask
from focalad_rl.model.mlp import MLP

#: one query per lane of GAP_LANES and side (ahead, behind), in the gap reading's order
NUM_SLOTS = 2 * len(GAP_LANES)


class LaneQuery(nn.Module):
    """Cross-attention of :data:`NUM_SLOTS` learned queries over per-agent ``memory`` and one learned empty token.

    Args:
        memory_dim: F, the width of each agent's memory row.
        hidden_dim: H, the width of the keys, values and each slot's output.
        heads: attention heads (H must divide by it).

    ``forward(memory [..., N, F], present [..., N] bool)`` → [..., NUM_SLOTS, H].
    """

    def __init__(self, memory_dim: int, hidden_dim: int = 64, heads: int = 4):
        super().__init__()
        if hidden_dim % heads:
            raise ValueError(f"LaneQuery: hidden_dim={hidden_dim} must divide by heads={heads}")
        self.hidden_dim = hidden_dim
        self.agent = MLP(memory_dim, hidden_dim)
        self.empty = nn.Parameter(torch.zeros(1, 1, hidden_dim))
        self.queries = nn.Parameter(torch.randn(1, NUM_SLOTS, hidden_dim) / hidden_dim ** 0.5)
        self.attention = MaskedAttention(hidden_dim, heads)
        self.norm = nn.LayerNorm(hidden_dim)

    def forward(self, memory: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        batch, (n, width) = memory.shape[:-2], memory.shape[-2:]
        memory, present = memory.reshape(-1, n, width), present.reshape(-1, n).bool()
        rows = memory.shape[0]
        keys = torch.cat([self.empty.expand(rows, 1, -1), self.agent(memory)], dim=1)  # [B, 1 + N, H]
        valid = torch.cat([present.new_ones(rows, 1), present], dim=1)  # the empty token is always a key
        queries = self.queries.expand(rows, -1, -1)
        slots = self.norm(queries + self.attention(queries, keys, key_mask(valid, may_be_empty=False)))
        return slots.reshape(*batch, NUM_SLOTS, self.hidden_dim)
