"""SparseDrive-style parallel motion planner: agent motion queries and ego plan queries decoded together.

The ego's Kp plan queries (learned plan-mode embeddings + the ego feature) and the N agent motion queries (the
agent feature; ELAI's Eq. 5 update is per agent, shared by its modes) cross-attend the scene memory together in
the same layers. Each decoded agent query plus the Km learned motion-mode embeddings then forms the agent's mode
queries, which a head turns into trajectories. Decoding the agent query once instead of each of its Km mode
queries cuts the decoder's rows from N·Km + Kp to N + Kp (6x fewer; the training-throughput budget needs it),
at the price that an agent's modes cannot attend the scene differently, only read it differently in the head.
The heads give per-step residual displacements and a mode logit.
Trajectories are absolute ego-frame positions: start + constant-velocity extrapolation + cumulative residuals,
so an untrained head already outputs a plausible path and training learns only the deviation from it.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from focalad_rl.model.attention import CrossAttentionBlock, key_mask
from focalad_rl.model.config import ModelConfig
from focalad_rl.model.encoder import SceneEncoding
from focalad_rl.model.inputs import STEP_RESIDUAL_SCALE
from focalad_rl.model.mlp import MLP
from focalad_rl.scene import MOTION_STEPS, PLAN_STEPS, POLICY_DT


class Trajectories(NamedTuple):
    """plan_traj [B, Kp, 6, 2] m, plan_logits [B, Kp], motion_traj [B, N, Km, 12, 2] m, motion_logits [B, N, Km]."""

    plan_traj: torch.Tensor
    plan_logits: torch.Tensor
    motion_traj: torch.Tensor
    motion_logits: torch.Tensor


def trajectory_head(dim: int, steps: int) -> MLP:
    """MLP D → D → (steps·2 residuals + 1 logit), last layer scaled down to start near the prior."""
    head = MLP(dim, dim, 2 * steps + 1)
    with torch.no_grad():
        head.fc2.weight.mul_(0.1)
        head.fc2.bias.zero_()
    return head


def rollout(start: torch.Tensor, velocity: torch.Tensor, residuals: torch.Tensor, times: torch.Tensor
            ) -> torch.Tensor:
    """Absolute positions: start + v·t + Σ residuals.

    Args:
        start: [..., 2] m. velocity: [..., 2] m/s (contiguous or viewable). residuals: [..., K, T, 2] per-step, in STEP_RESIDUAL_SCALE
        units. times: [T] s after now. Leading dims of start/velocity broadcast against [..., K].

    Returns:
        [..., K, T, 2] m.
    """
    lead = start.shape[:-1]
    prior = start.view(*lead, 1, 1, 2) + velocity.view(*lead, 1, 1, 2) * times.view(-1, 1)
    return prior + torch.cumsum(residuals * STEP_RESIDUAL_SCALE, dim=-2)


LANE_RETURN_TIME = 2.0  # s in which the lane-following prior returns to the lane centre


def lane_following_prior(ego_now: torch.Tensor, ego_status: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
    """The plan prior "keep your speed and follow your lane": [B, 8], [B, 6], [T] → [B, T, 2] ego-frame m.

    x = v·t; y = the lane centre line (it runs at −lane_heading and passes −lane_offset beside the ego) blended
    in by a smoothstep over LANE_RETURN_TIME. With it an untrained or unsure head steers back into the lane
    instead of holding a drifted heading: the constant-velocity prior extrapolates whatever heading error the
    car has, and imitation data (always centred, always aligned) never teaches the correction.
    """
    speed = torch.linalg.vector_norm(ego_now[:, 4:6], dim=-1, keepdim=True)  # [B, 1]
    x = speed * times  # [B, T]
    lane_y = -ego_status[:, 3:4] - torch.tan(ego_status[:, 4:5]) * x
    u = (times / LANE_RETURN_TIME).clamp(max=1.0)
    return torch.stack([x, lane_y * (3 * u**2 - 2 * u**3)], dim=-1)


class MotionPlanner(nn.Module):
    """Builds the mode queries and decodes (refined) queries into trajectories and logits."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        dim = config.hidden_dim
        # unit-scale embeddings, like the LayerNorm-ed features they are added to, so modes start distinct
        self.motion_modes = nn.Parameter(torch.randn(config.motion_modes, dim))
        self.plan_modes = nn.Parameter(torch.randn(config.plan_modes, dim))
        self.layers = nn.ModuleList(CrossAttentionBlock(dim, config.heads, config.ffn_mult, config.dropout)
                                    for _ in range(config.decoder_layers))
        # the pre-norm layers' output norm; without layers the queries are already normalised tokens + refinements
        self.norm = nn.LayerNorm(dim) if config.decoder_layers else nn.Identity()
        # the plan queries alone read the ego and agent tokens: 6 query rows, cheap even at batch 1
        self.plan_attention = (CrossAttentionBlock(dim, config.heads, config.ffn_mult, config.dropout)
                               if config.plan_attention else None)
        self.lane_prior = config.lane_prior
        self.motion_head = trajectory_head(dim, MOTION_STEPS)
        self.plan_head = trajectory_head(dim, PLAN_STEPS)
        self.register_buffer("motion_times", torch.arange(1, MOTION_STEPS + 1) * POLICY_DT, persistent=False)
        self.register_buffer("plan_times", torch.arange(1, PLAN_STEPS + 1) * POLICY_DT, persistent=False)

    def queries(self, agent_features: torch.Tensor, ego_feature: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """agent_features [B, N, D], ego_feature [B, D] → Q_motion [B, N, D] (per agent), Q_plan [B, Kp, D]."""
        return agent_features, ego_feature.unsqueeze(1) + self.plan_modes

    def forward(self, q_motion: torch.Tensor, q_plan: torch.Tensor, scene: SceneEncoding, agents_now: torch.Tensor,
                ego_now: torch.Tensor, ego_status: torch.Tensor | None = None) -> Trajectories:
        """Decode.

        Args:
            q_motion: [B, N, D]. q_plan: [B, Kp, D]. scene: the encoder output the layers attend (ego, agent and
            lane tokens; the ego is always valid, so no row is empty).
            agents_now: [B, N, 8] and ego_now: [B, 8] current frames (contract units) anchor the rollouts.
            ego_status: [B, 6], read by the lane-following plan prior (``model.lane_prior``).
        """
        kp = q_plan.shape[1]
        x = torch.cat([q_plan, q_motion], dim=1)
        if self.layers:
            memory = torch.cat([scene.tokens, scene.lanes], dim=1)
            mask = key_mask(torch.cat([scene.token_valid, scene.lane_valid], dim=1), may_be_empty=False)
            for layer in self.layers:
                x = layer(x, memory, mask)
            x = self.norm(x)
        q = x[:, :kp]
        if self.plan_attention is not None:
            q = self.plan_attention(q, scene.tokens, key_mask(scene.token_valid, may_be_empty=False))
        plan = self.plan_head(q)
        # mode query = agent + mode embedding; the head's first layer is linear, so project the N agents and the
        # Km embeddings apart and add (N + Km rows instead of N·Km)
        fc1 = self.motion_head.fc1
        hidden = (F.linear(x[:, kp:], fc1.weight, fc1.bias).unsqueeze(2) + F.linear(self.motion_modes, fc1.weight))
        motion = self.motion_head.second(torch.relu(hidden))  # [B, N, Km, 2·12 + 1]
        plan_residuals = plan[..., :-1].unflatten(-1, (PLAN_STEPS, 2))
        if self.lane_prior and ego_status is not None:
            plan_traj = lane_following_prior(ego_now, ego_status, self.plan_times).unsqueeze(1) + torch.cumsum(
                plan_residuals * STEP_RESIDUAL_SCALE, dim=-2)
        else:
            plan_traj = rollout(ego_now[:, 0:2], ego_now[:, 4:6], plan_residuals, self.plan_times)
        motion_traj = rollout(agents_now[..., 0:2], agents_now[..., 4:6],
                              motion[..., :-1].unflatten(-1, (MOTION_STEPS, 2)), self.motion_times)
        return Trajectories(plan_traj, plan[..., -1], motion_traj, motion[..., -1])
