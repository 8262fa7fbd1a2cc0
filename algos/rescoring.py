"""Collision-aware rescoring of the plan modes (SparseDrive-style), off by default.

A plan mode whose ego box overlaps the box of an agent at that agent's most likely predicted position at the
same time step loses ``penalty`` nats of logit. Boxes are axis-aligned in the ego frame (headings ignored: on a
highway every vehicle is within a few degrees of the lane direction), plan step t and motion step t are the
same instant (both 0.5 s apart from t = 0.5 s).
"""

from __future__ import annotations

import torch
from torch import nn

from focalad_rl import scene as S

EGO_LENGTH = 5.0  # m, highway-env's vehicle length
EGO_WIDTH = 2.0  # m, highway-env's vehicle width


def collision_aware_plan_logits(plan_traj: torch.Tensor, plan_logits: torch.Tensor, motion_traj: torch.Tensor,
                                motion_logits: torch.Tensor, agent_size: torch.Tensor, agent_present: torch.Tensor,
                                penalty: float = 10.0, ego_size: tuple[float, float] = (EGO_LENGTH, EGO_WIDTH)
                                ) -> torch.Tensor:
    """Penalise plan modes that collide with the most likely predicted agent positions.

    Args:
        plan_traj: [..., Kp, T, 2] ego plan per mode, ego frame, m (T = 6).
        plan_logits: [..., Kp] plan mode logits.
        motion_traj: [..., N, Km, T', 2] agent motion per mode, ego frame, m (T' >= T).
        motion_logits: [..., N, Km] motion mode logits.
        agent_size: [..., N, 2] agent length, width, m.
        agent_present: [..., N] bool, agents seen in the current frame (others are ignored).
        penalty: logit penalty for a colliding mode, nats.
        ego_size: ego length, width, m.

    Returns:
        [..., Kp] rescored plan logits (unchanged where a mode collides with nobody).
    """
    steps = plan_traj.shape[-2]
    best = motion_logits.argmax(-1)  # [..., N]
    index = best[..., None, None, None].expand(*best.shape, 1, *motion_traj.shape[-2:])
    agent_xy = motion_traj.gather(-3, index).squeeze(-3)[..., :steps, :]  # [..., N, T, 2]
    gap = (plan_traj.unsqueeze(-3) - agent_xy.unsqueeze(-4)).abs()  # [..., Kp, N, T, 2]
    reach = (agent_size + agent_size.new_tensor(ego_size)) / 2  # [..., N, 2] half-extents summed
    overlap = (gap < reach.unsqueeze(-2).unsqueeze(-4)).all(-1)  # [..., Kp, N, T]
    collides = (overlap & agent_present[..., None, :, None]).flatten(-2).any(-1)  # [..., Kp]
    return plan_logits - penalty * collides.to(plan_logits.dtype)


class CollisionAwareRescoring(nn.Module):
    """Tensor module for a ``TensorDictModule``: (plan_traj, plan_logits, motion_traj, motion_logits, agents,
    agents_valid) → rescored plan_logits; agent sizes and presence come from the current history frame."""

    def __init__(self, penalty: float = 10.0):
        super().__init__()
        self.penalty = penalty

    def forward(self, plan_traj: torch.Tensor, plan_logits: torch.Tensor, motion_traj: torch.Tensor,
                motion_logits: torch.Tensor, agents: torch.Tensor, agents_valid: torch.Tensor) -> torch.Tensor:
        length_width = agents[..., -1, S.AGENT_FEATURE_NAMES.index("length"):]
        return collision_aware_plan_logits(plan_traj, plan_logits, motion_traj, motion_logits, length_width[..., :2],
                                           agents_valid[..., -1].bool(), self.penalty)
