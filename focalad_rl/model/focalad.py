"""FocalAD: scene encoder → (ELAI) → parallel motion planner, as one module eating scene TensorDicts."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import nn

from focalad_rl.lane_relation import lane_relation
from focalad_rl.model.config import ModelConfig
from focalad_rl.model.decoder import MotionPlanner
from focalad_rl.model.elai import ABSENT_SCORE, ELAI, ELAIOutput
from focalad_rl.model.encoder import SceneEncoder

#: keys of FocalAD's output TensorDict (batch_size = the scene's)
OUTPUT_KEYS = ("plan_traj", "plan_logits", "motion_traj", "motion_logits", "scores", "topk_index", "topk_valid",
               "alpha", "h_ego_prime", "c_ego", "topk_aggregate", "topk_tokens", "topk_motion", "ego_feature",
               "agent_features", "agents_present", "agent_motion")


class FocalAD(nn.Module):
    """The FocalAD planner.

    ``forward(scene)`` reads only the observation keys of the scene contract (agents, agents_valid, ego_hist,
    ego_status, map, map_valid) and returns a TensorDict with the scene's batch size; for batch [B], N agents,
    k = top_k, D = feature_dim:

    ==============  =================  ================================================================
    plan_traj       [B, Kp, 6, 2]      ego plan per mode: ego-frame x, y (m) at t = 0.5 … 3 s
    plan_logits     [B, Kp]            plan mode logits
    motion_traj     [B, N, Km, 12, 2]  agent motion per mode: ego-frame x, y (m) at t = 0.5 … 6 s
    motion_logits   [B, N, Km]         motion mode logits
    scores          [B, N]             ELAI interaction scores; absent agents ABSENT_SCORE (-1e4)
    topk_index      [B, k] int64       selected agent slots, best first
    topk_valid      [B, k] bool        false for padding picks (fewer than k agents present)
    alpha           [B, k]             softmax of the valid top-k scores, 0 elsewhere
    h_ego_prime     [B, D]             h_ego′ = MLP([h_ego ‖ Σ α h^N])
    c_ego           [B, D]             ego interaction context from the MHCA
    topk_aggregate  [B, D]             Σ_topk α_i h_i^N
    topk_tokens     [B, k, D]          h_i^N of the top-k agents, best first (0 for padding picks)
    topk_motion     [B, k, 12, 2]      the top-k agents' most likely motion mode, as motion_traj (0 for padding)
    ego_feature     [B, D]             the encoder's ego token
    agent_features  [B, N, D]          every agent's feature: ELAI's enhanced h^N (the encoder's token without
                                       ELAI); 0 for agents absent from the current frame
    agents_present  [B, N] bool        agent present in the current frame (ELAI's candidates)
    agent_motion    [B, N, 12, 2]      every agent's most likely motion mode, as motion_traj (0 for absent agents)
    ==============  =================  ================================================================

    With ``use_elai=False`` (the no-ELAI baseline) the queries are not refined and the ELAI fields are
    placeholders of the same shapes: scores 0 for present agents (ABSENT_SCORE for absent), topk_index
    0 … k-1, topk_valid all false, alpha / h_ego_prime / c_ego / topk_aggregate / topk_tokens / topk_motion
    zeros, so the FLA loss is 0 and a value head should also read ego_feature to get anything from the baseline.

    Presence: an agent is a key in the encoder if seen in any history frame, and a candidate for ELAI only if
    present in the current frame (it needs a current state for the graph).
    """

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        self.encoder = SceneEncoder(self.config)
        self.elai = ELAI(self.config) if self.config.use_elai else None
        self.planner = MotionPlanner(self.config)

    @property
    def feature_dim(self) -> int:
        """D, the width of h_ego_prime, c_ego, topk_aggregate and ego_feature."""
        return self.config.hidden_dim

    def forward(self, scene: TensorDict) -> TensorDict:
        """Plan for ``scene`` (any batch shape, including unbatched); see the class docstring for the outputs."""
        batch_size = scene.batch_size
        if len(batch_size) != 1:
            scene = scene.reshape(-1)
        agents = scene.get("agents")
        agents_valid = scene.get("agents_valid")
        ego_hist = scene.get("ego_hist")
        ego_status = scene.get("ego_status")
        agents_now, ego_now, present = agents[:, :, -1], ego_hist[:, -1], agents_valid[:, :, -1]
        lane = lane_relation(agents_now, present, ego_status, ego_now[:, 6]) if self.config.lane_features else None
        enc = self.encoder(agents, agents_valid, ego_hist, ego_status, scene.get("map"), scene.get("map_valid"), lane)
        q_motion, q_plan = self.planner.queries(enc.agents, enc.ego)
        if self.elai is not None:
            elai = self.elai(agents_now, present, ego_now, q_motion, q_plan, lane)
            q_motion, q_plan = elai.q_motion, elai.q_plan
            extras = {"scores": elai.scores, "topk_index": elai.topk_index, "topk_valid": elai.topk_valid,
                      "alpha": elai.alpha, "h_ego_prime": elai.h_ego_prime, "c_ego": elai.c_ego,
                      "topk_aggregate": elai.topk_aggregate, "topk_tokens": topk_tokens(elai)}
            agent_features = elai.h_enc
        else:
            extras = self._placeholders(present, enc.ego)
            agent_features = enc.tokens[:, 1:]
        agent_features = agent_features * present.unsqueeze(-1).to(agent_features.dtype)
        traj = self.planner(q_motion, q_plan, enc, agents_now, ego_now, ego_status)
        likeliest = likeliest_motion(traj.motion_traj, traj.motion_logits) * present[..., None, None].to(
            traj.motion_traj.dtype)
        motion = topk_motion(likeliest, extras["topk_index"], extras["topk_valid"])
        out = TensorDict({"plan_traj": traj.plan_traj, "plan_logits": traj.plan_logits,
                          "motion_traj": traj.motion_traj, "motion_logits": traj.motion_logits,
                          **extras, "topk_motion": motion, "ego_feature": enc.ego,
                          "agent_features": agent_features, "agents_present": present, "agent_motion": likeliest},
                         batch_size=scene.batch_size)
        return out if len(batch_size) == 1 else out.reshape(batch_size)

    def _placeholders(self, present: torch.Tensor, ego_feature: torch.Tensor) -> dict[str, torch.Tensor]:
        """ELAI-shaped outputs of the baseline (documented in the class docstring)."""
        b, n = present.shape
        k = min(self.config.top_k, n)
        zeros = ego_feature.new_zeros(b, self.feature_dim)
        return {"scores": ego_feature.new_zeros(b, n).masked_fill(~present, ABSENT_SCORE),
                "topk_index": torch.arange(k, device=present.device).expand(b, k),
                "topk_valid": present.new_zeros(b, k), "alpha": ego_feature.new_zeros(b, k),
                "h_ego_prime": zeros, "c_ego": zeros.clone(), "topk_aggregate": zeros.clone(),
                "topk_tokens": ego_feature.new_zeros(b, k, self.feature_dim)}


def topk_tokens(elai: ELAIOutput) -> torch.Tensor:
    """[B, k, D]: ELAI's enhanced features h^N of its top-k agents, best first, zeroed on padding picks."""
    index = elai.topk_index.unsqueeze(-1).expand(-1, -1, elai.h_enc.shape[-1])
    return elai.h_enc.gather(1, index) * elai.topk_valid.unsqueeze(-1).to(elai.h_enc.dtype)


def likeliest_motion(motion_traj: torch.Tensor, motion_logits: torch.Tensor) -> torch.Tensor:
    """[B, N, T, 2]: the most likely mode of motion_traj [B, N, Km, T, 2] by motion_logits [B, N, Km] (m, ego
    frame)."""
    best = motion_logits.argmax(-1, keepdim=True)  # [B, N, 1]
    modes = best[..., None, None].expand(*best.shape, *motion_traj.shape[-2:])
    return motion_traj.gather(2, modes).squeeze(2)


def topk_motion(likeliest: torch.Tensor, topk_index: torch.Tensor, topk_valid: torch.Tensor) -> torch.Tensor:
    """[B, k, T, 2]: the rows of likeliest [B, N, T, 2] (:func:`likeliest_motion`) for the slots topk_index
    [B, k], best first, zeroed where topk_valid [B, k] is false (m, ego frame)."""
    index = topk_index[..., None, None].expand(*topk_index.shape, *likeliest.shape[-2:])
    return likeliest.gather(1, index) * topk_valid[..., None, None].to(likeliest.dtype)


def make_model(config: ModelConfig | None = None) -> FocalAD:
    """Build FocalAD (FocalAD with ELAI by default; ``ModelConfig(use_elai=False)`` for the baseline)."""
    return FocalAD(config or ModelConfig())
