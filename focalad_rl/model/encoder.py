"""Scene encoder: agent histories, the ego and lane polylines → tokens mixed by a small transformer."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from focalad_rl.lane_relation import NUM_FEATURES as LANE_RELATION_FEATURES
from focalad_rl.model.attention import KeyMask, MaskedAttention, MaskedSelfAttention, dropout, key_mask
from focalad_rl.model.config import ModelConfig
from focalad_rl.model.inputs import AGENT_FEATURE_SCALE, EGO_STATUS_SCALE, MAP_FEATURE_SCALE
from focalad_rl.model.mlp import MLP
from focalad_rl.scene import (
    AGENT_FEATURES,
    EGO_STATUS_FEATURES,
    EGO_STATUS_NAMES,
    HISTORY_FRAMES,
    MAP_FEATURES,
)


class SceneEncoding(NamedTuple):
    """Encoder output, all features D wide.

    tokens: [B, 1 + N, D] the ego token then the agents; token_valid: [B, 1 + N] bool (the ego always true,
    an agent when seen in any history frame). lanes: [B, M, D]; lane_valid: [B, M] bool, any point present.
    """

    tokens: torch.Tensor
    token_valid: torch.Tensor
    lanes: torch.Tensor
    lane_valid: torch.Tensor

    @property
    def ego(self) -> torch.Tensor:
        """[B, D] the ego token."""
        return self.tokens[:, 0]

    @property
    def agents(self) -> torch.Tensor:
        """[B, N, D] the agent tokens."""
        return self.tokens[:, 1:]


class AgentHistoryEncoder(nn.Module):
    """Temporal encoder: the H masked frames of one agent, flattened in time order, through an MLP.

    H = 4 is short enough that one MLP over the stacked frames sees the motion (differences between frames)
    at a fraction of a recurrent net's cost; each frame carries its validity flag and absent frames are zeroed.
    """

    def __init__(self, dim: int, lane_features: bool = False):
        super().__init__()
        self.register_buffer("scale", torch.tensor(AGENT_FEATURE_SCALE), persistent=False)
        extra = LANE_RELATION_FEATURES if lane_features else 0
        self.net = MLP(HISTORY_FRAMES * (AGENT_FEATURES + 1) + extra, dim)

    def forward(self, agents: torch.Tensor, agents_valid: torch.Tensor, lane: torch.Tensor | None = None
                ) -> torch.Tensor:
        """agents [B, N, H, 8] (contract units), agents_valid [B, N, H] bool, lane [B, N, 5] (the current frame's
        lane relation, when configured) → [B, N, D]."""
        valid = agents_valid.unsqueeze(-1).to(agents.dtype)
        frames = torch.cat([agents / self.scale * valid, valid], dim=-1).flatten(-2)
        return self.net(frames if lane is None else torch.cat([frames, lane], dim=-1))


class EgoEncoder(nn.Module):
    """The ego's own token from its history (always present) and its status vector.

    With ``history=False`` the past frames of ``ego_hist`` and the measured acceleration and yaw rate of
    ``ego_status`` are zeroed before the MLP (same weights shape, so checkpoints of both kinds load alike): the
    token then knows only the current speed, lane offset and heading and the speed limit.
    """

    def __init__(self, dim: int, history: bool = True):
        super().__init__()
        self.register_buffer("hist_scale", torch.tensor(AGENT_FEATURE_SCALE), persistent=False)
        self.register_buffer("status_scale", torch.tensor(EGO_STATUS_SCALE), persistent=False)
        keep_frames = torch.ones(HISTORY_FRAMES, 1)
        if not history:
            keep_frames[:-1] = 0.0  # the last frame (now) carries the current speed
        keep_status = torch.ones(EGO_STATUS_FEATURES)
        if not history:
            keep_status[[EGO_STATUS_NAMES.index("acceleration"), EGO_STATUS_NAMES.index("yaw_rate")]] = 0.0
        self.register_buffer("keep_frames", keep_frames, persistent=False)
        self.register_buffer("keep_status", keep_status, persistent=False)
        self.net = MLP(HISTORY_FRAMES * AGENT_FEATURES + EGO_STATUS_FEATURES, dim)

    def forward(self, ego_hist: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
        """ego_hist [B, H, 8], ego_status [B, 6] → [B, D]."""
        hist = ego_hist / self.hist_scale * self.keep_frames
        x = torch.cat([hist.flatten(-2), ego_status / self.status_scale * self.keep_status], dim=-1)
        return self.net(x)


class LanePolylineEncoder(nn.Module):
    """PointNet over each lane's points: shared point MLP, masked max-pool.

    No projection after the pool: every consumer of the lane tokens starts with its own linear key/value map.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("scale", torch.tensor(MAP_FEATURE_SCALE), persistent=False)
        # ends in ReLU so features are >= 0: zeroing absent points then max-pooling equals pooling present ones
        self.points = MLP(MAP_FEATURES, dim, final_relu=True)

    def forward(self, lanes: torch.Tensor, map_valid: torch.Tensor) -> torch.Tensor:
        """lanes [B, M, P, 4], map_valid [B, M, P] bool → [B, M, D] (a lane with no point → 0)."""
        points = self.points(lanes / self.scale) * map_valid.unsqueeze(-1)
        return points.amax(dim=-2)


class EncoderLayer(nn.Module):
    """Pre-norm layer over [ego; agents] tokens: self-attention, cross-attention to lanes, FFN."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        dim = config.hidden_dim
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = MaskedSelfAttention(dim, config.heads)
        self.norm_map = nn.LayerNorm(dim)
        self.map_attn = MaskedAttention(dim, config.heads)
        self.norm_ffn = nn.LayerNorm(dim)
        self.ffn = MLP(dim, config.ffn_mult * dim, dim)
        self.dropout = config.dropout

    def forward(self, tokens: torch.Tensor, token_mask: KeyMask, lanes: torch.Tensor, lane_mask: KeyMask
                ) -> torch.Tensor:
        """tokens [B, 1 + N, D] with their key mask, lanes [B, M, D] with theirs → [B, 1 + N, D]."""
        p, training = self.dropout, self.training
        tokens = tokens + dropout(self.self_attn(self.norm_self(tokens), token_mask), p, training)
        tokens = tokens + dropout(self.map_attn(self.norm_map(tokens), lanes, lane_mask), p, training)
        return tokens + dropout(self.ffn(self.norm_ffn(tokens)), p, training)


class SceneEncoder(nn.Module):
    """Observation tensors of the scene contract → :class:`SceneEncoding`."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        dim = config.hidden_dim
        self.agent_encoder = AgentHistoryEncoder(dim, lane_features=config.lane_features)
        self.ego_encoder = EgoEncoder(dim, history=config.ego_history)
        self.lane_encoder = LanePolylineEncoder(dim)
        self.layers = nn.ModuleList(EncoderLayer(config) for _ in range(config.encoder_layers))
        self.norm = nn.LayerNorm(dim)

    def forward(self, agents: torch.Tensor, agents_valid: torch.Tensor, ego_hist: torch.Tensor,
                ego_status: torch.Tensor, lanes: torch.Tensor, map_valid: torch.Tensor,
                lane_relation: torch.Tensor | None = None) -> SceneEncoding:
        """Contract tensors with batch dim B (see focalad_rl.scene), and the agents' lane relation [B, N, 5] when
        the model is configured with lane features → SceneEncoding."""
        agent_valid = agents_valid.any(-1)
        lane_valid = map_valid.any(-1)
        lane_tokens = self.lane_encoder(lanes, map_valid)
        tokens = torch.cat([self.ego_encoder(ego_hist, ego_status).unsqueeze(1),
                            self.agent_encoder(agents, agents_valid, lane_relation)], dim=1)
        # the ego is always a valid key, so agent self-attention never sees an all-masked row
        token_valid = torch.cat([agent_valid.new_ones(agent_valid.shape[0], 1), agent_valid], dim=1)
        token_mask, lane_mask = key_mask(token_valid, may_be_empty=False), key_mask(lane_valid)
        for layer in self.layers:
            tokens = layer(tokens, token_mask, lane_tokens, lane_mask)
        return SceneEncoding(self.norm(tokens), token_valid, lane_tokens, lane_valid)
