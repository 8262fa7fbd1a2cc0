"""The prior: keep the fine-tuned policy near the pretrained one, over what is executed.

``kl_coeff · KL(π ‖ π_prior)`` is added to the PPO loss, with π_prior the pretrained policy: the refinement
head as it was before the first update (mean 0: the pretrained plan exactly, and the pretrained mode logits) on
the pretrained network's outputs. The KL is the closed-form KL of the executed choice (mode categorical plus
refinement Gaussian); a KL over all plan waypoints would be mostly about waypoints 2–5, which the tracker never
executes.

With the backbone frozen the prior reads the same cached backbone outputs as the policy, so it costs no backbone
pass. With backbone parts learning, the prior keeps a frozen copy of the pretrained network: its outputs on a
batch's states are computed once per batch (:meth:`RefinementPrior.cache`, under ``"prior"``) and reused by
every epoch.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping

import torch
from tensordict import TensorDict, TensorDictBase

from focalad_rl.algos.actor import backbone_outputs
from focalad_rl.model import FocalAD
from focalad_rl.model.refinement import PlanRefinement, allowed_lanes, policy_kl

PRIOR_KEY = "prior"  # the batch's sub-TensorDict of the frozen network's outputs (when the backbone learns)
PRIOR_CHUNK = 1024  # scenes per no-grad pass of the frozen network


class RefinementPrior:
    """A frozen copy of a refinement head (its log σ included), and of the pretrained network when it learns.

    Args:
        head: the head at the weights to stay near; deep-copied, so later updates do not reach the prior.
        backbone: the pretrained FocalAD when the live one learns (deep-copied, frozen, eval mode); None when the
            live backbone is frozen, so the batch's cached outputs are the prior's too.
    """

    def __init__(self, head: PlanRefinement, backbone: FocalAD | None = None):
        self.head = copy.deepcopy(head).eval()
        self.head.requires_grad_(False)
        self.backbone = None
        if backbone is not None:
            self.backbone = copy.deepcopy(backbone).eval()
            self.backbone.requires_grad_(False)

    @torch.no_grad()
    def distribution(self, cached: Mapping[str, torch.Tensor], lane_mask: torch.Tensor | None = None):
        """The prior at ``cached``; ``lane_mask`` [..., 3]: offer exactly these lanes (a lane-change head)."""
        return self.head.distribution(cached, lane_mask=lane_mask)

    def kl(self, policy, cached: Mapping[str, torch.Tensor],
           mean_std: float | None = None) -> torch.Tensor:
        """[batch] KL(policy ‖ prior) at the states of ``cached`` (the frozen network's outputs: ``td["prior"]``
        when the backbone learns, the batch itself otherwise), nats; differentiable in ``policy`` (``mean_std``:
        see :func:`~focalad_rl.model.executed_distribution.executed_kl`).

        A lane-change prior is offered exactly the policy's lanes. With the map's mask, or a mask on the scene's gaps,
        that is the mask it would compute itself; with a mask on learned gaps its own copy of the gap net is the
        untrained one (it reads every lane as occupied), and a prior with no mass where the policy has some makes the
        KL about 1e4 nats per unit of that mass, which drives every lane change out."""
        lanes = allowed_lanes(policy).detach() if self.head.lane_change else None
        return policy_kl(policy, self.distribution(cached, lanes), mean_std)

    @torch.no_grad()
    def cache(self, states: TensorDictBase) -> None:
        """Write the frozen network's outputs (CACHED_KEYS) on ``states`` (any batch shape, scene keys) into
        ``states["prior"]``."""
        if self.backbone is None:
            raise RuntimeError("RefinementPrior.cache: the prior has no backbone of its own (frozen backbone)")
        flat = states.reshape(-1)
        parts = [backbone_outputs(self.backbone, flat[i:i + PRIOR_CHUNK]) for i in range(0, flat.numel(), PRIOR_CHUNK)]
        merged = {k: torch.cat([p[k] for p in parts]).reshape(*states.shape, *parts[0][k].shape[1:])
                  for k in parts[0]}
        states[PRIOR_KEY] = TensorDict(merged, batch_size=states.shape)

    def state_dict(self) -> dict:
        return self.head.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.head.load_state_dict(state)


def prior_inputs(states: TensorDictBase) -> TensorDictBase:
    """What the prior reads at ``states``: the frozen network's outputs when they were cached, else the states'
    own cached outputs (the backbone is frozen, so they are the same network's)."""
    return states[PRIOR_KEY] if PRIOR_KEY in states.keys() else states  # noqa: SIM118  (a TensorDict has no __contains__)


class AdaptiveKLCoefficient:
    """``kl_coeff``, doubled when the batch's mean prior KL exceeds 1.5 × ``target`` and halved below
    ``target`` / 1.5 (PPO-penalty's rule); fixed when ``target`` is 0."""

    def __init__(self, coeff: float, target: float):
        self.value, self.target = float(coeff), float(target)

    def update(self, measured_kl: float) -> float:
        if self.target > 0 and not math.isnan(measured_kl):  # NaN-safe: a skipped batch changes nothing
            if measured_kl > 1.5 * self.target:
                self.value *= 2.0
            elif measured_kl < self.target / 1.5:
                self.value /= 2.0
        return self.value
