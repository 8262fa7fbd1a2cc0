"""The PPO actor-critic around FocalAD: a frozen backbone, a refinement head that acts, a value head that judges.

    scene ──► FocalAD (frozen, eval) ──► plan_traj, plan_logits, h_ego′, c_ego, Σα h, ego_feature   (CACHED_KEYS)
                                              │
                       ├──► PlanRefinement ──► ExecutedPlanDistribution ──► choice [1 + R] ──► action [12]
                       └──► ValueMLP (ELAI features) ──► state_value

Why the backbone is frozen: issue #15 measured that a shared, trained backbone moves every plan mode by
0.2–0.8 m (lateral drift → off-road) while PPO's signal concerns only what is executed. Freezing it keeps the
executed trajectory exactly the pretrained plan until the refinement head says otherwise, and makes the PPO
update cheap: the backbone's outputs are computed once at collection, stored in the batch (``CACHED_KEYS``) and
reused by every epoch, the prior and the critic — no backbone pass per minibatch at all.

:func:`collection_policy` is the torchrl module the collector acts with (it samples); deterministic evaluation
goes through :class:`focalad_rl.evaluation.policies.FocalADPolicy`, which applies the same head's mean.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from focalad_rl import scene as S
from focalad_rl.algos.value_head import ValueMLP
from focalad_rl.model import FocalAD
from focalad_rl.model.executed_distribution import ExecutedPlanDistribution, gumbel_noise
from focalad_rl.model.refinement import FEATURE_KEYS, SCENE_INPUTS, PlanRefinement, with_scene_inputs

#: env observation keys the backbone reads (masks arrive as int8 0/1 from the env, bool from datasets)
SCENE_KEYS = S.OBSERVATION_KEYS
#: backbone outputs (and the lanes beside the ego and their gaps, from the scene) stored in the batch at collection,
#: reused by the update
CACHED_KEYS = ("plan_traj", "plan_logits", *FEATURE_KEYS, *SCENE_INPUTS)
CHOICE_KEY = "choice"  # [.., 1 + R]: plan mode, refinement — what PPO's log-prob scores
LOG_PROB_KEY = "choice_log_prob"
ACTION_KEY = "action"  # [.., 12]: the waypoints the env executes
VALUE_KEY = "state_value"
STEP_KEY = "step_count"  # decisions since the episode's reset (torchrl's StepCounter in algos/finetune_env.py)


class FocalADActorCritic(nn.Module):
    """Frozen FocalAD + :class:`PlanRefinement` (actor) + :class:`ValueMLP` on the ELAI features (critic).

    Args:
        model: a pretrained FocalAD; frozen and kept in eval mode (dropout off: it would move the ratio off 1).
        refinement: the policy head (fresh from :func:`make_actor_critic`, or a fine-tuned one).
        value_hidden_dim: hidden width of the value MLP.
    """

    def __init__(self, model: FocalAD, refinement: PlanRefinement, value_hidden_dim: int = 128):
        super().__init__()
        self.model = model.eval()
        self.model.requires_grad_(False)
        self.refinement = refinement
        self.value_head = ValueMLP(model.feature_dim, len(FEATURE_KEYS), value_hidden_dim)

    def train(self, mode: bool = True) -> FocalADActorCritic:
        super().train(mode)
        self.model.eval()  # the frozen backbone never runs with dropout
        return self

    @torch.no_grad()
    def backbone(self, scene: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """{key: tensor} for CACHED_KEYS from scene tensors with batch dims [...] (masks int8 or bool)."""
        fields = S.with_bool_masks({k: scene[k] for k in SCENE_KEYS})
        out = self.model(TensorDict(fields, batch_size=fields["agents"].shape[:-3]))
        return with_scene_inputs({k: out.get(k) for k in CACHED_KEYS if k not in SCENE_INPUTS}, fields)

    def distribution(self, cached: Mapping[str, torch.Tensor]) -> ExecutedPlanDistribution:
        """π(· | s) from the backbone outputs ``cached`` (differentiable in the head's parameters)."""
        return self.refinement.distribution(cached)

    def value(self, cached: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """[...] V(s) in the (normalised) return units the critic is trained in."""
        return self.value_head(*(cached[k] for k in FEATURE_KEYS)).squeeze(-1)

    def actor_parameters(self) -> list[nn.Parameter]:
        """The refinement head's weights (its log σ excluded: it has its own learning rate)."""
        return [p for name, p in self.refinement.named_parameters() if name != "log_std"]


class CollectionPolicy(nn.Module):
    """``forward(*scene tensors, step_count)`` → (*CACHED_KEYS, choice, choice_log_prob, action): sample, execute.

    ``hold_decisions`` M > 1 holds each env's refinement noise ε for M decisions (redrawn when the episode's step
    count is a multiple of M): r = mean(s) + σ·ε still follows the state, but a push to brake lasts M · 0.5 s —
    temporally consistent exploration. ``hold_mode_decisions`` does the same for the categorical (mode and lane)
    choice through held Gumbel noise, k = argmax(logits(s) + g): a sampled lane change lasts long enough to cross
    the lane line. The stored log-prob is π's density at the executed choice, so the ratio at unchanged parameters
    stays 1.
    """

    def __init__(self, actor_critic: FocalADActorCritic, hold_decisions: int = 1, hold_mode_decisions: int = 1):
        super().__init__()
        self.actor_critic = actor_critic
        self.hold_decisions = int(hold_decisions)
        self.hold_mode_decisions = int(hold_mode_decisions)
        self._noise: torch.Tensor | None = None
        self._gumbel: torch.Tensor | None = None

    @staticmethod
    def _held(fresh: torch.Tensor, previous: torch.Tensor | None, step_count: torch.Tensor, every: int
              ) -> torch.Tensor:
        """``fresh`` where the step count is a multiple of ``every`` (or nothing is held yet), else ``previous``."""
        if every <= 1 or previous is None or previous.shape != fresh.shape:
            return fresh
        redraw = (step_count.reshape(*fresh.shape[:-1], 1) % every) == 0
        return torch.where(redraw, fresh, previous)

    @torch.no_grad()
    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        *scene, step_count = inputs
        cached = self.actor_critic.backbone(dict(zip(SCENE_KEYS, scene, strict=True)))
        dist = self.actor_critic.distribution(cached)
        self._noise = self._held(torch.randn_like(dist.mean), self._noise, step_count, self.hold_decisions)
        gumbel = None
        if self.hold_mode_decisions > 1:
            gumbel = self._held(gumbel_noise(dist.logits), self._gumbel, step_count, self.hold_mode_decisions)
            self._gumbel = gumbel
        choice = dist.sample(noise=self._noise, gumbel=gumbel)
        action = self.actor_critic.refinement.waypoints(cached["plan_traj"], choice)
        return (*(cached[k] for k in CACHED_KEYS), choice, dist.log_prob(choice), action)


def collection_policy(actor_critic: FocalADActorCritic, hold_decisions: int = 1, hold_mode_decisions: int = 1
                      ) -> TensorDictModule:
    """The torchrl policy the collector runs: scene keys and the env's step_count in, cached outputs + choice +
    log-prob + action out."""
    return TensorDictModule(CollectionPolicy(actor_critic, hold_decisions, hold_mode_decisions),
                            in_keys=[*SCENE_KEYS, STEP_KEY],
                            out_keys=[*CACHED_KEYS, CHOICE_KEY, LOG_PROB_KEY, ACTION_KEY])


def make_actor_critic(model: FocalAD, dims: tuple[str, ...] = ("acceleration",), init_std=None,
                      hidden_dim: int = 128, value_hidden_dim: int = 128, lane_change: bool = False,
                      lane_change_logit: float = -3.0, gap_features: bool = False,
                      cut_in_features: bool = False, reach_features: bool = False,
                      lane_safety: bool = False) -> FocalADActorCritic:
    """A fresh refinement head (mean 0 and keep-lane argmax: the pretrained plan exactly) and critic around
    ``model``."""
    head = PlanRefinement(model.feature_dim, model.config.plan_modes, dims, hidden_dim, init_std, lane_change,
                          lane_change_logit, gap_features, cut_in_features, reach_features, lane_safety)
    device = next(model.parameters()).device
    return FocalADActorCritic(model, head, value_hidden_dim).to(device)
