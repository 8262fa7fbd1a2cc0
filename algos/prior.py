"""The prior: keep the fine-tuned policy near the pretrained one, over what is executed.

``kl_coeff · KL(π ‖ π_prior)`` is added to the PPO loss, with π_prior the refinement head as it was before the
first update (mean 0: the pretrained plan exactly, and the pretrained mode logits). Both read the same cached
backbone outputs (the backbone is frozen), so the KL is the closed-form KL of the executed choice — mode
categorical plus refinement Gaussian — and costs no backbone pass. The old prior's KL was 94% about waypoints
2–5, which the tracker never executes (issue #15).

No imitation term: with the backbone frozen the pretraining loss has no trainable parameter left to pull, and
the one it used to include (the plan classifier) pulled mode choice back to a classifier found broken.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping

import torch

from focalad_rl.model.executed_distribution import ExecutedPlanDistribution, executed_kl
from focalad_rl.model.refinement import PlanRefinement


class RefinementPrior:
    """A frozen copy of a refinement head (its log σ included).

    Args:
        head: the head at the weights to stay near; deep-copied, so later updates do not reach the prior.
    """

    def __init__(self, head: PlanRefinement):
        self.head = copy.deepcopy(head).eval()
        self.head.requires_grad_(False)

    @torch.no_grad()
    def distribution(self, cached: Mapping[str, torch.Tensor]) -> ExecutedPlanDistribution:
        return self.head.distribution(cached)

    def kl(self, policy: ExecutedPlanDistribution, cached: Mapping[str, torch.Tensor],
           mean_std: float | None = None) -> torch.Tensor:
        """[batch] KL(policy ‖ prior) at the states of ``cached``, nats; differentiable in ``policy``
        (``mean_std``: see :func:`executed_kl`)."""
        return executed_kl(policy, self.distribution(cached), mean_std)

    def state_dict(self) -> dict:
        return self.head.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.head.load_state_dict(state)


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
