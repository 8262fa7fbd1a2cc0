"""PlanDistribution: the policy over (plan mode k, 6 ego-frame waypoints) with an exact log-probability.

The action is a 13-vector ``[x0, y0, x1, y1, …, x5, y5, k]``: the 12 waypoints the env executes (ego frame,
metres, t = 0.5 … 3 s, the env's action layout) followed by the sampled plan mode k stored as a float. Sampling
draws k ~ Categorical(plan_logits), then waypoints ~ N(plan_k, σ) with a state-independent σ per coordinate,
clamped into the env's action box. Storing k next to the waypoints makes the joint density closed-form:

    log π(a) = log softmax(plan_logits)[k] + Σ_j log N(a_j | plan_k,j, σ_j)

so PPO's ratio under new parameters is exact (no mixture marginal, no re-sampled mode). The clamp only bites
for waypoints outside the env's generous box (-5 … 130 m ahead, ±20 m aside); ``log_prob`` scores the stored,
clamped action with the Gaussian density, the same function at collection and in the loss, so the ratio stays
exact; ``entropy`` and :func:`plan_kl` are those of the unclamped joint.
"""

from __future__ import annotations

import math
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch.distributions import Distribution, constraints, register_kl

from focalad_rl import scene as S
from focalad_rl.action import X_RANGE, Y_RANGE

WAYPOINT_DIM = S.PLAN_STEPS * 2  # 12: x, y per plan step, the env's action
ACTION_DIM = WAYPOINT_DIM + 1  # 13: the waypoints, then the plan mode index as a float
_HALF_LOG_2PI_E = 0.5 * math.log(2 * math.pi * math.e)


def waypoint_box() -> tuple[torch.Tensor, torch.Tensor]:
    """(low [12], high [12]) of the env's action box, m, in the action layout x0, y0, …, x5, y5."""
    low = torch.tensor([X_RANGE[0], Y_RANGE[0]] * S.PLAN_STEPS, dtype=torch.float32)
    high = torch.tensor([X_RANGE[1], Y_RANGE[1]] * S.PLAN_STEPS, dtype=torch.float32)
    return low, high


class PlanDistribution(Distribution):
    """Joint distribution of the plan mode and the waypoints; event shape [13].

    Args:
        plan: [..., Kp, 12] per-mode waypoints (m), the action layout of ``plan_traj`` [..., Kp, 6, 2] flattened.
        logits: [..., Kp] plan mode logits (unnormalised).
        log_std: [..., 12] or [12] log σ per waypoint coordinate (log m).
        low, high: [12] the env's waypoint box (m); samples and modes are clamped into it. Defaults to the env's.
    """

    arg_constraints: ClassVar[dict] = {}  # the parameters are network outputs; shapes are checked in __init__ instead
    support = constraints.real_vector
    has_rsample = False

    def __init__(self, plan: torch.Tensor, logits: torch.Tensor, log_std: torch.Tensor,
                 low: torch.Tensor | None = None, high: torch.Tensor | None = None, validate_args=None):
        if plan.shape[-1] != WAYPOINT_DIM or plan.shape[:-1] != logits.shape:
            raise ValueError(f"PlanDistribution: plan {list(plan.shape)} must be [..., Kp, {WAYPOINT_DIM}] with "
                             f"logits [..., Kp], got logits {list(logits.shape)}")
        if log_std.shape[-1] != WAYPOINT_DIM:
            raise ValueError(f"PlanDistribution: log_std {list(log_std.shape)} must end in {WAYPOINT_DIM}")
        if low is None or high is None:
            low, high = waypoint_box()
        batch_shape = logits.shape[:-1]
        self.plan = plan
        self.logits = logits
        self.log_std = log_std.expand(*batch_shape, WAYPOINT_DIM)
        self.low = low.to(plan)
        self.high = high.to(plan)
        super().__init__(batch_shape, torch.Size([ACTION_DIM]), validate_args=False)

    @property
    def num_modes(self) -> int:
        """Kp, the number of plan modes."""
        return self.logits.shape[-1]

    @property
    def log_mode_probs(self) -> torch.Tensor:
        """[..., Kp] log p(k)."""
        return F.log_softmax(self.logits, dim=-1)

    @property
    def std(self) -> torch.Tensor:
        """[..., 12] σ per waypoint coordinate, m."""
        return self.log_std.exp()

    def _action(self, waypoints: torch.Tensor, mode: torch.Tensor) -> torch.Tensor:
        clamped = torch.maximum(torch.minimum(waypoints, self.high), self.low)  # the env refuses points outside
        return torch.cat([clamped, mode.unsqueeze(-1).to(waypoints.dtype)], dim=-1)

    @staticmethod
    def _select(per_mode: torch.Tensor, mode: torch.Tensor) -> torch.Tensor:
        """[..., Kp, 12] gathered at mode [...] → [..., 12]."""
        index = mode.unsqueeze(-1).unsqueeze(-1).expand(*mode.shape, 1, per_mode.shape[-1])
        return per_mode.gather(-2, index).squeeze(-2)

    @torch.no_grad()
    def sample(self, sample_shape: tuple[int, ...] = ()) -> torch.Tensor:
        """[*sample_shape, ..., 13]: k ~ Categorical(logits), waypoints ~ N(plan_k, σ) clamped into the box."""
        shape = torch.Size(sample_shape) + self.batch_shape
        mode = torch.distributions.Categorical(logits=self.logits).sample(torch.Size(sample_shape))
        centre = self._select(self.plan.expand(*shape, *self.plan.shape[-2:]), mode)
        noise = torch.randn(*shape, WAYPOINT_DIM, dtype=self.plan.dtype, device=self.plan.device)
        return self._action(centre + self.std * noise, mode)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """[...] exact log π(a) = log p(k) + log N(a[:12] | plan_k, σ) for actions ``value`` [..., 13].

        k is read as ``value[..., 12].round()``; a k outside 0 … Kp-1 raises (it cannot come from this policy).
        """
        shape = value.shape[:-1]
        mode = value[..., WAYPOINT_DIM].round().long()
        if (mode < 0).any() or (mode >= self.num_modes).any():
            raise ValueError(f"PlanDistribution.log_prob: plan mode index outside 0 … {self.num_modes - 1}")
        log_pk = self.log_mode_probs.expand(*shape, self.num_modes).gather(-1, mode.unsqueeze(-1)).squeeze(-1)
        centre = self._select(self.plan.expand(*shape, *self.plan.shape[-2:]), mode)
        log_std = self.log_std.expand(*shape, WAYPOINT_DIM)
        z = (value[..., :WAYPOINT_DIM] - centre) / log_std.exp()
        log_normal = (-0.5 * z.square() - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        return log_pk + log_normal

    def entropy(self) -> torch.Tensor:
        """[...] H(k, traj) = H(Categorical) + Σ_j ½ log(2πe σ_j²), nats (of the unclamped joint)."""
        log_p = self.log_mode_probs
        categorical = -(log_p.exp() * log_p).sum(-1)
        return categorical + (self.log_std + _HALF_LOG_2PI_E).sum(-1)

    @property
    def mode(self) -> torch.Tensor:
        """[..., 13] the most likely plan mode's waypoints (clamped) and its index: deterministic evaluation."""
        best = self.logits.argmax(-1)
        return self._action(self._select(self.plan, best), best)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        """What tensordict returns under ``ExplorationType.DETERMINISTIC``: the argmax mode (see :attr:`mode`)."""
        return self.mode


@register_kl(PlanDistribution, PlanDistribution)
def plan_kl(p: PlanDistribution, q: PlanDistribution) -> torch.Tensor:
    """[...] closed-form KL(p ‖ q) of the joint (k, traj), nats:

        KL(Cat_p ‖ Cat_q) + Σ_k p(k) · KL(N(plan_p,k, σ_p) ‖ N(plan_q,k, σ_q))

    with the diagonal-Gaussian KL Σ_j [log σ_q/σ_p + (σ_p² + (μ_p − μ_q)²) / (2 σ_q²) − ½]. Both must have the
    same number of modes (mode k of one is compared with mode k of the other, as the joint requires).
    """
    if p.num_modes != q.num_modes:
        raise ValueError(f"plan_kl: {p.num_modes} vs {q.num_modes} plan modes")
    log_p, log_q = p.log_mode_probs, q.log_mode_probs
    prob_p = log_p.exp()
    categorical = (prob_p * (log_p - log_q)).sum(-1)
    log_std_p, log_std_q = p.log_std.unsqueeze(-2), q.log_std.unsqueeze(-2)  # [..., 1, 12] against the modes
    var_ratio = (2 * (log_std_p - log_std_q)).exp()
    mean_term = (p.plan - q.plan).square() / (2 * (2 * log_std_q).exp())
    gaussian = (log_std_q - log_std_p + 0.5 * var_ratio + mean_term - 0.5).sum(-1)  # [..., Kp]
    return categorical + (prob_p * gaussian).sum(-1)
