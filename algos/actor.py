"""The PPO actor-critic around FocalAD, as torchrl TensorDict modules with explicit keys.

    scene keys ──► backbone (FocalAD) ──► plan_traj, plan_logits, h_ego_prime, c_ego, topk_aggregate, ego_feature
                          │
                          ├──► policy head: plan_loc, plan_logits, plan_log_std ──► PlanDistribution ──► action,
                          │                                                                        action_log_prob
                          └──► value head (ELAI features) ──► state_value

:func:`make_actor_critic` returns a torchrl ``ActorValueOperator`` (common operator = backbone, policy operator =
:class:`PlanHead` + ``ProbabilisticActor`` over :class:`PlanDistribution`, value operator = the ELAI value
MLP); ``get_policy_operator()`` is the actor for the collector and ``ClipPPOLoss``, ``get_value_operator()`` the
critic. Keep FocalAD in eval mode while collecting and computing the loss: train-mode dropout alone moves the
PPO ratio away from 1. Deterministic evaluation is torchrl's ``set_exploration_type(DETERMINISTIC)``: the
argmax plan mode and its waypoints.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, Composite
from torchrl.modules import ActorValueOperator, ProbabilisticActor

from focalad_rl import scene as S
from focalad_rl.algos.plan_distribution import ACTION_DIM, WAYPOINT_DIM, PlanDistribution, waypoint_box
from focalad_rl.algos.value_head import make_value_operator
from focalad_rl.model import FocalAD

#: env observation keys the backbone reads (masks arrive as int8 0/1 from the env, bool from datasets)
SCENE_KEYS = S.OBSERVATION_KEYS
#: what the backbone writes; the value head reads the last four
BACKBONE_KEYS = ("plan_traj", "plan_logits", "h_ego_prime", "c_ego", "topk_aggregate", "ego_feature")
#: the PlanDistribution parameters the policy head writes
DISTRIBUTION_KEYS = {"plan": "plan_loc", "logits": "plan_logits", "log_std": "plan_log_std"}
ACTION_KEY = "action"
LOG_PROB_KEY = "action_log_prob"
VALUE_KEY = "state_value"
LOG_STD_BOUNDS = (-5.0, 2.0)  # log m: σ between 7 mm and 7.4 m, so entropy bonuses cannot blow σ up


class SceneBackbone(nn.Module):
    """FocalAD as a tensor-in/tensor-out module for ``TensorDictModule``.

    ``forward(agents, agents_valid, ego_hist, ego_status, map, map_valid)`` (any leading batch dims, masks int8
    or bool) returns the FocalAD outputs named by ``out_keys``, in that order.
    """

    def __init__(self, model: FocalAD, out_keys: tuple[str, ...] = BACKBONE_KEYS,
                 detached: tuple[str, ...] = ()):
        super().__init__()
        self.model = model
        self.out_keys = tuple(out_keys)
        self.detached = frozenset(detached)  # outputs the value head reads without training the backbone

    def forward(self, *scene_tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        fields = S.with_bool_masks(dict(zip(SCENE_KEYS, scene_tensors, strict=True)))
        batch = fields["agents"].shape[:-3]
        output = self.model(TensorDict(fields, batch_size=batch))
        return tuple(output.get(key).detach() if key in self.detached else output.get(key) for key in self.out_keys)


class PlanHead(nn.Module):
    """The distribution parameters: plan_traj [..., Kp, 6, 2], plan_logits [..., Kp] → (plan_loc [..., Kp, 12],
    plan_logits [..., Kp], plan_log_std [..., 12]) with a learnable, state-independent log σ (log m) per
    waypoint coordinate, clamped to :data:`LOG_STD_BOUNDS`."""

    def __init__(self, init_log_std: float = math.log(0.3)):
        super().__init__()
        self.log_std = nn.Parameter(torch.full((WAYPOINT_DIM,), float(init_log_std)))

    def forward(self, plan_traj: torch.Tensor, plan_logits: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        plan_loc = plan_traj.flatten(-2)  # x0, y0, …, x5, y5: the env's action layout
        log_std = self.log_std.clamp(*LOG_STD_BOUNDS).expand(*plan_logits.shape[:-1], WAYPOINT_DIM)
        return plan_loc, plan_logits, log_std


def action_spec(plan_modes: int) -> Bounded:
    """The 13-entry action spec :class:`~focalad_rl.algos.action_transform.PlanModeAction` gives the env."""
    low, high = waypoint_box()
    return Bounded(low=torch.cat([low, torch.zeros(1)]), high=torch.cat([high, torch.tensor([plan_modes - 1.0])]),
                   shape=(ACTION_DIM,), dtype=torch.float32)


def make_backbone(model: FocalAD, critic_trains_backbone: bool = False) -> TensorDictModule:
    """The common operator: scene keys → :data:`BACKBONE_KEYS`.

    Unless ``critic_trains_backbone``, the features only the value head reads are detached: a fresh critic's
    gradients would otherwise rewrite the pretrained backbone (and so the actor) even while the actor is frozen.
    """
    out_keys = BACKBONE_KEYS
    detached = () if critic_trains_backbone else ("h_ego_prime", "c_ego", "topk_aggregate", "ego_feature")
    return TensorDictModule(SceneBackbone(model, out_keys, detached), in_keys=list(SCENE_KEYS),
                            out_keys=list(out_keys))


def make_policy_head(plan_modes: int, init_log_std: float = math.log(0.3)) -> ProbabilisticActor:
    """The policy operator: (plan_traj, plan_logits) → PlanDistribution → action [13], action_log_prob."""
    head = TensorDictModule(PlanHead(init_log_std), in_keys=["plan_traj", "plan_logits"],
                            out_keys=list(DISTRIBUTION_KEYS.values()))
    return ProbabilisticActor(head, in_keys=dict(DISTRIBUTION_KEYS), out_keys=[ACTION_KEY],
                              spec=Composite({ACTION_KEY: action_spec(plan_modes)}),
                              distribution_class=PlanDistribution, return_log_prob=True)


def make_actor_critic(model: FocalAD, init_log_std: float = math.log(0.3), value_hidden_dim: int = 128,
                      critic_trains_backbone: bool = False) -> ActorValueOperator:
    """FocalAD + PlanDistribution head + ELAI value head sharing the backbone.

    Args:
        model: a FocalAD (pretrained or fresh); its ``use_elai`` decides the value head's inputs.
        init_log_std: initial log σ of the waypoint noise, log m (log 0.3 m: a lane is ~4 m wide).
        value_hidden_dim: hidden width of the value MLP.

    Returns:
        ``ActorValueOperator``; ``.get_policy_operator()`` writes action [.., 13] and action_log_prob [..],
        ``.get_value_operator()`` writes state_value [.., 1].
    """
    backbone = make_backbone(model, critic_trains_backbone)
    policy_head = make_policy_head(model.config.plan_modes, init_log_std)
    value_head = make_value_operator(model.feature_dim, use_elai=model.config.use_elai,
                                     hidden_dim=value_hidden_dim)
    return ActorValueOperator(backbone, policy_head, value_head)

