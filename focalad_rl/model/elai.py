"""Ego-Local-Agents Interactor (paper Sec. 3.1): interaction graph → scores → top-k → query refinement.

    h_i      = Encoder_node([p_i, s_i, θ_i, v_i])              node of agent i (and of the ego, same encoder)
    e_ego,i  = Encoder_edge([Δp_ego,i, Δθ_i, Δv_ego,i])        edge agent i → ego
    c_ego    = MHCA(h_ego, [h_i ‖ e_ego,i], [h_i ‖ e_ego,i])   absent agents masked
    (h_i^enc, s_i) = MLP([h_i ‖ e_ego,i ‖ c_ego])
    I_topk   = top-k of s over present agents,  α = softmax(s) over the present top-k
    Q_motion,i += γ · α_i · h_i^N   (i ∈ I_topk, h^N = h^enc of the selected)
    h_ego'   = MLP([h_ego ‖ Σ_topk α_i h_i^N]),  Q_plan += β · h_ego'
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from focalad_rl.lane_relation import NUM_FEATURES as LANE_RELATION_FEATURES
from focalad_rl.model.attention import MaskedAttention, key_mask
from focalad_rl.model.config import ModelConfig
from focalad_rl.model.inputs import AGENT_FEATURE_SCALE, POSITION_SCALE, SPEED_SCALE
from focalad_rl.model.mlp import MLP
from focalad_rl.scene import AGENT_FEATURES

#: score of an absent agent: finite (safe in losses and logs) and far below any learned score
ABSENT_SCORE = -1e4
EDGE_FEATURES = 6  # Δx, Δy, cos Δθ, sin Δθ, Δvx, Δvy


class ELAIOutput(NamedTuple):
    """What ELAI returns; B batch, N agents, k = top_k, D features.

    q_motion [B, N, ..., D] and q_plan [B, Kp, D]: the refined queries. scores [B, N] (absent: ABSENT_SCORE).
    topk_index [B, k] int64, topk_valid [B, k] bool, alpha [B, k] (0 where not valid, sums to 1 over the valid).
    h_enc [B, N, D] enhanced agent features. topk_aggregate [B, D] = Σ α_i h_i^N. h_ego [B, D] ego node,
    h_ego_prime [B, D], c_ego [B, D] interaction context (0 when no agent is present).
    """

    q_motion: torch.Tensor
    q_plan: torch.Tensor
    scores: torch.Tensor
    topk_index: torch.Tensor
    topk_valid: torch.Tensor
    alpha: torch.Tensor
    h_enc: torch.Tensor
    topk_aggregate: torch.Tensor
    h_ego: torch.Tensor
    h_ego_prime: torch.Tensor
    c_ego: torch.Tensor


def edge_features(agents_now: torch.Tensor, ego_now: torch.Tensor) -> torch.Tensor:
    """Relative state of each agent to the ego, scaled: [B, N, 8], [B, 8] (contract features) → [B, N, 6]."""
    diff = agents_now - ego_now.unsqueeze(-2)  # Δx, Δy, ·, ·, Δvx, Δvy, ·, ·
    ca, sa, ce, se = agents_now[..., 2], agents_now[..., 3], ego_now[..., 2:3], ego_now[..., 3:4]
    # heading difference as (cos, sin) of θ_i − θ_ego: no wrap-around discontinuity
    dtheta = torch.stack([ca * ce + sa * se, sa * ce - ca * se], dim=-1)
    return torch.cat([diff[..., 0:2] / POSITION_SCALE, dtheta, diff[..., 4:6] / SPEED_SCALE], dim=-1)


def select_topk(scores: torch.Tensor, present: torch.Tensor, k: int
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Top-k present agents by score.

    Args:
        scores: [B, N] interaction scores. present: [B, N] bool. k: how many to pick (clipped to N).

    Returns:
        topk_index [B, k] int64 (slots of absent agents fill the tail when fewer than k are present),
        topk_valid [B, k] bool, alpha [B, k]: softmax of the selected scores over the valid ones, 0 elsewhere
        (all zeros when no agent is present).
    """
    k = min(k, scores.shape[-1])
    ranked = torch.where(present, scores, float("-inf"))  # an absent agent can never outrank a present one
    top_scores, topk_index = ranked.topk(k, dim=-1)
    topk_valid = present.gather(-1, topk_index)
    # a row with nothing valid would be softmax(-inf…) = NaN: give it zeros, then mask
    logits = torch.where(topk_valid.any(-1, keepdim=True), top_scores, 0.0)
    alpha = torch.softmax(logits, dim=-1) * topk_valid
    return topk_index, topk_valid, alpha


def topk_weights(topk_index: torch.Tensor, alpha: torch.Tensor, num_agents: int) -> torch.Tensor:
    """α scattered to the selected slots: [B, k] int64, [B, k] → [B, N], 0 outside the top-k.

    With it Eq. 5 and the aggregate Σ_topk α_i h_i^N become dense products over all N agents (fewer ops than
    gathering the top-k rows and scattering them back; the top-k slots are distinct, so scatter is exact).
    """
    return alpha.new_zeros(alpha.shape[0], num_agents).scatter(1, topk_index, alpha)


def refine_queries(q_motion: torch.Tensor, q_plan: torch.Tensor, h_enc: torch.Tensor, weight: torch.Tensor,
                   h_ego_prime: torch.Tensor, gamma: float, beta: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Paper Eqs. 5 and 7.

    Args:
        q_motion: [B, N, D] or [B, N, Km, D] motion queries (all modes of agent i get the same update).
        q_plan: [B, Kp, D] plan queries. h_enc: [B, N, D] enhanced features (h^N are its top-k rows).
        weight: [B, N] α on the top-k slots, 0 elsewhere (:func:`topk_weights`).
        h_ego_prime: [B, D]. gamma, beta: scalars.

    Returns:
        (Q_motion + γ·α_i·h_i^N on the top-k rows, unchanged elsewhere; Q_plan + β·h_ego′).
    """
    update = (gamma * weight).unsqueeze(-1) * h_enc  # [B, N, D]
    update = update.view(*update.shape[:2], *([1] * (q_motion.dim() - 3)), update.shape[-1])
    return q_motion + update, q_plan + beta * h_ego_prime.unsqueeze(-2)


class ELAI(nn.Module):
    """The interactor; see the module docstring for the equations."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        dim = config.hidden_dim
        self.top_k = config.top_k
        self.gamma = config.gamma
        self.beta = config.beta
        self.register_buffer("node_scale", torch.tensor(AGENT_FEATURE_SCALE), persistent=False)
        self.node_encoder = MLP(AGENT_FEATURES, dim)
        self.edge_encoder = MLP(EDGE_FEATURES + (LANE_RELATION_FEATURES if config.lane_features else 0), dim)
        self.interact = MaskedAttention(dim, config.heads, kv_dim=2 * dim)
        self.score_mlp = MLP(3 * dim, dim, dim + 1)
        self.ego_mlp = MLP(2 * dim, dim)

    def forward(self, agents_now: torch.Tensor, present: torch.Tensor, ego_now: torch.Tensor,
                q_motion: torch.Tensor, q_plan: torch.Tensor, lane_relation: torch.Tensor | None = None
                ) -> ELAIOutput:
        """Score, select and refine.

        Args:
            agents_now: [B, N, 8] current-frame agent features (contract units: m, m/s).
            present: [B, N] bool, agent present in the current frame.
            ego_now: [B, 8] the ego's current frame. q_motion: [B, N, D] (or [B, N, Km, D]). q_plan: [B, Kp, D].
            lane_relation: [B, N, 5] (focalad_rl.lane_relation), appended to the edges when configured.
        """
        # one node-encoder call for the ego and the agents: Eq. 1 is the same encoder for both
        nodes = self.node_encoder(torch.cat([ego_now.unsqueeze(1), agents_now], dim=1) / self.node_scale)
        h_ego, h = nodes[:, 0], nodes[:, 1:]
        edges = edge_features(agents_now, ego_now)
        if lane_relation is not None:
            edges = torch.cat([edges, lane_relation], dim=-1)
        kv = torch.cat([h, self.edge_encoder(edges)], dim=-1)  # [B, N, 2D]
        c_ego = self.interact(h_ego.unsqueeze(1), kv, key_mask(present)).squeeze(1)
        enc = self.score_mlp(torch.cat([kv, c_ego.unsqueeze(1).expand(-1, kv.shape[1], -1)], dim=-1))
        h_enc, raw_scores = enc[..., :-1], enc[..., -1]
        scores = torch.where(present, raw_scores, ABSENT_SCORE)
        topk_index, topk_valid, alpha = select_topk(scores, present, self.top_k)
        weight = topk_weights(topk_index, alpha, scores.shape[1])
        topk_aggregate = torch.bmm(weight.unsqueeze(1), h_enc).squeeze(1)  # Σ_topk α_i h_i^N
        h_ego_prime = self.ego_mlp(torch.cat([h_ego, topk_aggregate], dim=-1))
        q_motion, q_plan = refine_queries(q_motion, q_plan, h_enc, weight, h_ego_prime, self.gamma, self.beta)
        return ELAIOutput(q_motion, q_plan, scores, topk_index, topk_valid, alpha, h_enc, topk_aggregate, h_ego,
                          h_ego_prime, c_ego)
