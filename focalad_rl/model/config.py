"""ModelConfig: the typed schema of the FocalAD network (sizes, ELAI switches, scalings)."""

from __future__ import annotations

from dataclasses import dataclass

from focalad_rl.config import ConfigError, param
from focalad_rl.scene import NUM_AGENTS


@dataclass
class ModelConfig:
    """Sizes and switches of :class:`focalad_rl.model.FocalAD`.

    ``use_elai=False`` builds the no-ELAI baseline (a SparseDrive-style parallel planner) from the same code: the
    queries are not refined and the ELAI outputs are placeholders (see :class:`focalad_rl.model.FocalAD`).
    """

    hidden_dim: int = param(64, low=8, high=1024, doc="feature width D of every token and query")
    heads: int = param(4, low=1, high=32, doc="attention heads; must divide hidden_dim")
    encoder_layers: int = param(2, low=0, high=8, doc="scene transformer layers (agent self-attn + map cross-attn)")
    # 0 by default: one layer costs ~0.4 ms at batch 1 and the default must stay under 3 ms (model_speed.py);
    # the ego and agent tokens have already attended the scene in the encoder
    decoder_layers: int = param(0, low=0, high=8,
                                doc="motion-planner layers (plan-mode and agent queries cross-attend the scene)")
    ffn_mult: int = param(2, low=1, high=8, doc="feed-forward width as a multiple of hidden_dim")
    dropout: float = param(0.1, low=0.0, high=0.9, doc="dropout on residual branches (off in eval mode)")
    # false against the copycat failure: with the past ego frames and the measured acceleration the planner learns
    # to continue its own motion, which in closed loop feeds back on itself
    ego_history: bool = param(True, doc="feed the ego's past frames and measured acceleration/yaw rate; false = "
                                        "current speed, lane offset/heading and speed limit only")
    use_elai: bool = param(True, doc="Ego-Local-Agents Interactor on; false gives the no-ELAI baseline")
    top_k: int = param(5, low=1, high=NUM_AGENTS, doc="number of critical neighbours ELAI selects")
    gamma: float = param(1.0, low=0.0, high=100.0, doc="scale of the top-k refinement of the motion queries")
    beta: float = param(1.0, low=0.0, high=100.0, doc="scale of the h_ego' refinement of the plan queries")
    # off by default so checkpoints trained without them load unchanged; on in configs/pretrain.yaml
    lane_features: bool = param(False, doc="feed each agent's relation to the ego's lane (lateral offset, same-lane "
                                           "flag, gap, relative speed, inverse TTC: focalad_rl/lane_relation.py) to "
                                           "the agent encoder and to ELAI's edges")
    plan_attention: bool = param(False, doc="plan queries cross-attend the ego and agent tokens before the plan head "
                                            "(so the plan can read its leader directly)")
    lane_prior: bool = param(False, doc="plans are residuals on 'keep speed, follow your lane' (back to the lane "
                                        "centre within 2 s) instead of on the constant-velocity rollout")
    plan_modes: int = param(6, low=1, high=64, doc="ego plan modes")
    motion_modes: int = param(6, low=1, high=64, doc="agent motion modes")

    def __post_init__(self) -> None:
        if self.hidden_dim % self.heads:  # caught at load time so a bad YAML fails with a one-line message
            raise ConfigError(f"model: hidden_dim={self.hidden_dim} must be divisible by heads={self.heads}")
