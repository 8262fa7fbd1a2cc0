"""The imitation prior: keep the fine-tuned policy near the pretrained one.

Two regularisers, both added to the PPO loss by the training loop:

* ``kl_coeff · KL(π_new ‖ π_prior)``: the exact KL of the joint (k, traj) against a frozen copy of the pretrained
  policy (:func:`~focalad_rl.algos.plan_distribution.plan_kl`, closed form), averaged over the batch's states;
* ``imitation_coeff · L_imitation``: the pretraining loss of the live model on offline expert batches
  (:func:`auxiliary_imitation_loss`).
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential

from focalad_rl.algos.plan_distribution import PlanDistribution, plan_kl
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.imitation import imitation_loss
from focalad_rl.model import FocalAD


class ImitationPrior:
    """A frozen copy of a policy operator (backbone + plan head, σ included), always in eval mode.

    Args:
        policy: the policy operator (``ActorValueOperator.get_policy_operator()``) at the pretrained weights;
            it is deep-copied, so later updates of ``policy`` do not reach the prior.
    """

    def __init__(self, policy: ProbabilisticTensorDictSequential):
        self.policy = copy.deepcopy(policy).eval()
        self.policy.requires_grad_(False)

    @torch.no_grad()
    def distribution(self, tensordict: TensorDictBase) -> PlanDistribution:
        """The prior's PlanDistribution at the scenes in ``tensordict`` (read only: writes go to a copy)."""
        return self.policy.get_dist(tensordict.copy())


def kl_to_prior(policy: ProbabilisticTensorDictSequential, prior: ImitationPrior, tensordict: TensorDictBase
                ) -> torch.Tensor:
    """[batch] exact KL(π_policy ‖ π_prior) at each state, nats; differentiable in ``policy``'s parameters.

    ``policy.get_dist`` reruns the live backbone on ``tensordict`` (a shallow copy, so the batch is untouched).
    """
    return plan_kl(policy.get_dist(tensordict.copy()), prior.distribution(tensordict))


def auxiliary_imitation_loss(model: FocalAD, batch: TensorDictBase, coeff: float,
                             config: LossConfig | None = None) -> dict[str, torch.Tensor]:
    """``coeff ·`` the imitation loss of the live model on an offline expert batch (scene + futures, batch [B]).

    The model runs in whatever mode it is in (the PPO loop keeps it in eval mode: dropout off).

    Returns:
        {"loss_imitation": coeff · total (for backward), "imitation_total": the unweighted total, detached}.
    """
    losses = imitation_loss(model(batch), batch, config)
    return {"loss_imitation": coeff * losses["total"], "imitation_total": losses["total"].detach()}
