"""The PPO actor-critic around FocalAD: the network that acts (FocalAD + a refinement head) and a value head.

    scene ──► FocalAD (eval mode) ──► plan_traj, plan_logits, h_ego′, c_ego, Σα h, ego_feature, top-k picks (CACHED_KEYS)
                                              │
                       ├──► PlanRefinement ──► ExecutedPlan/SegmentDistribution ──► choice ──► action [12]
                       └──► ValueMLP (ELAI features) ──► state_value

Which parts learn is ``HeadSpec.train`` (``focalad_rl/model/head_spec.py``): the head, and any of FocalAD's
encoder, ELAI and planner. FocalAD always runs in eval mode (dropout off, so the ratio of an unchanged policy is
1). With the backbone frozen its outputs are computed once at collection, stored in the batch (``CACHED_KEYS``)
and reused by every epoch, the prior and the critic. With backbone parts learning, :meth:`FocalADActorCritic.
features` runs FocalAD inside every minibatch (gradients reach exactly the named parts); the critic reads those
features detached, so only the policy's and the imitation term's gradients shape the backbone.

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
from focalad_rl.model.executed_segment import ExecutedSegmentDistribution
from focalad_rl.model.head_spec import ALL_PARTS, HeadSpec
from focalad_rl.model.refinement import (
    AGENT_KEYS,
    FEATURE_KEYS,
    MOTION_KEY,
    SCENE_INPUTS,
    TOKEN_KEYS,
    PlanRefinement,
    with_scene_inputs,
)

#: env observation keys the backbone reads (masks arrive as int8 0/1 from the env, bool from datasets)
SCENE_KEYS = S.OBSERVATION_KEYS
#: backbone outputs (and the lanes beside the ego and their gaps, from the scene) stored in the batch at collection,
#: reused by the update
CACHED_KEYS = ("plan_traj", "plan_logits", *FEATURE_KEYS, *TOKEN_KEYS, MOTION_KEY, *AGENT_KEYS, *SCENE_INPUTS)
CHOICE_KEY = "choice"  # [.., 1 + R]: plan mode, refinement — what PPO's log-prob scores
LOG_PROB_KEY = "choice_log_prob"
ACTION_KEY = "action"  # [.., 12]: the waypoints the env executes
VALUE_KEY = "state_value"
STEP_KEY = "step_count"  # decisions since the episode's reset (torchrl's StepCounter in algos/finetune_env.py)


def backbone_outputs(model: FocalAD, scene: Mapping[str, torch.Tensor], extra: tuple[str, ...] = ()
                     ) -> dict[str, torch.Tensor]:
    """{key: tensor} for CACHED_KEYS from scene tensors with batch dims [...] (masks int8 or bool): ``model``'s
    outputs the head and the critic read, and the scene readings of :data:`SCENE_INPUTS`; plus the FocalAD
    outputs named in ``extra`` (e.g. ``scores``, for a loss on them)."""
    fields = S.with_bool_masks({k: scene[k] for k in SCENE_KEYS})
    out = model(TensorDict(fields, batch_size=fields["agents"].shape[:-3]))
    keys = [k for k in CACHED_KEYS if k not in SCENE_INPUTS] + list(extra)
    return with_scene_inputs({k: out.get(k) for k in keys}, fields)


def backbone_modules(model: FocalAD) -> dict[str, nn.Module]:
    """FocalAD's trainable stages by :data:`~focalad_rl.model.head_spec.BACKBONE_PARTS` name (no ``elai`` in the
    no-ELAI baseline)."""
    parts = {"encoder": model.encoder, "elai": model.elai, "planner": model.planner}
    return {name: module for name, module in parts.items() if module is not None}


class FocalADActorCritic(nn.Module):
    """FocalAD + :class:`PlanRefinement` (actor) + :class:`ValueMLP` on the ELAI features (critic).

    Args:
        model: a pretrained FocalAD; kept in eval mode (dropout off: it would move the ratio off 1). Only the
            parts ``train`` names get gradients; the rest are frozen.
        refinement: the policy head (fresh from :func:`make_actor_critic`, or a fine-tuned one); its
            ``spec.train`` says which parts learn.
        value_hidden_dim: hidden width of the value MLP.
    """

    def __init__(self, model: FocalAD, refinement: PlanRefinement, value_hidden_dim: int = 128):
        super().__init__()
        self.model = model.eval()
        self.refinement = refinement
        self.value_head = ValueMLP(model.feature_dim, len(FEATURE_KEYS), value_hidden_dim)
        self.trained_parts = refinement.spec.trained_parts()
        stages = backbone_modules(model)
        named = refinement.spec.trained_backbone_parts()
        missing = [p for p in named if p not in stages]
        if missing and ALL_PARTS not in refinement.spec.train:  # `all`: every part this model has
            raise ValueError(f"head.train names {missing[0]!r}, which this FocalAD does not have (use_elai=false "
                             f"has no ELAI); it has {', '.join(stages)}")
        self.model.requires_grad_(False)
        self.learning_parts = {p: stages[p] for p in named if p in stages}
        for module in self.learning_parts.values():
            module.requires_grad_(True)
        self.refinement.requires_grad_("head" in self.trained_parts)

    @property
    def backbone_learns(self) -> bool:
        """True when some FocalAD part learns: the update then runs the backbone inside every minibatch."""
        return bool(self.learning_parts)

    @property
    def scores_learn(self) -> bool:
        """True when ELAI's interaction scores have learning weights behind them (ELAI or the encoder learns, and
        the model has ELAI: without it the scores are constant placeholders)."""
        return self.model.elai is not None and bool({"elai", "encoder"} & set(self.learning_parts))

    def train(self, mode: bool = True) -> FocalADActorCritic:
        super().train(mode)
        self.model.eval()  # the backbone never runs with dropout, learning or not
        return self

    def features(self, scene: Mapping[str, torch.Tensor], extra: tuple[str, ...] = ()) -> dict[str, torch.Tensor]:
        """:func:`backbone_outputs` of this actor's FocalAD: differentiable in the learning backbone parts."""
        return backbone_outputs(self.model, scene, extra)

    @torch.no_grad()
    def backbone(self, scene: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """:meth:`features` without gradients: what collection and the per-batch caches store."""
        return self.features(scene)

    def distribution(self, cached: Mapping[str, torch.Tensor]) -> ExecutedPlanDistribution | ExecutedSegmentDistribution:
        """π(· | s) from the backbone outputs ``cached`` (differentiable in the head's parameters, and in the
        backbone's when ``cached`` comes from :meth:`features`)."""
        return self.refinement.distribution(cached)

    def value(self, cached: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """[...] V(s) in the (normalised) return units the critic is trained in; reads the features detached."""
        return self.value_head(*(cached[k].detach() for k in FEATURE_KEYS)).squeeze(-1)

    def actor_parameters(self) -> list[nn.Parameter]:
        """The refinement head's weights (its log σ excluded: it has its own learning rate)."""
        return [p for name, p in self.refinement.named_parameters() if name != "log_std"]

    def backbone_parameters(self) -> dict[str, list[nn.Parameter]]:
        """{part: its parameters} of the FocalAD parts that learn (empty with the backbone frozen)."""
        return {name: list(module.parameters()) for name, module in self.learning_parts.items()}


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
        fresh = torch.randn(*dist.logits.shape[:-1], dist.noise_size, dtype=dist.logits.dtype,
                            device=dist.logits.device)
        self._noise = self._held(fresh, self._noise, step_count, self.hold_decisions)
        gumbel = None
        if self.hold_mode_decisions > 1:
            gumbel = self._held(gumbel_noise(dist.logits), self._gumbel, step_count, self.hold_mode_decisions)
            self._gumbel = gumbel
        choice = dist.sample(noise=self._noise, gumbel=gumbel)
        action = self.actor_critic.refinement.action(dist, cached["plan_traj"], choice)
        return (*(cached[k] for k in CACHED_KEYS), choice, dist.log_prob(choice), action)


def collection_policy(actor_critic: FocalADActorCritic, hold_decisions: int = 1, hold_mode_decisions: int = 1
                      ) -> TensorDictModule:
    """The torchrl policy the collector runs: scene keys and the env's step_count in, cached outputs + choice +
    log-prob + action out."""
    return TensorDictModule(CollectionPolicy(actor_critic, hold_decisions, hold_mode_decisions),
                            in_keys=[*SCENE_KEYS, STEP_KEY],
                            out_keys=[*CACHED_KEYS, CHOICE_KEY, LOG_PROB_KEY, ACTION_KEY])


def make_actor_critic(model: FocalAD, spec: HeadSpec | None = None, value_hidden_dim: int = 128
                      ) -> FocalADActorCritic:
    """A fresh refinement head built from ``spec`` (mean 0 and keep-lane argmax: the pretrained plan exactly) and
    critic around ``model``; the parts ``spec.train`` names learn."""
    head = PlanRefinement(model.feature_dim, model.config.plan_modes, spec, model.config.top_k)
    device = next(model.parameters()).device
    return FocalADActorCritic(model, head, value_hidden_dim).to(device)
