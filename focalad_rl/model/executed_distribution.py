"""ExecutedPlanDistribution: the policy over what the simulator executes — a plan mode and a refinement.

The action PPO (``algos/``) scores is ``choice = [k, r_1, …, r_R]``: the plan mode k (stored as a float) and the refinement
of that mode's plan (:mod:`focalad_rl.model.refinement`: an acceleration in m/s², optionally a lateral offset in
m), both of which change the first 0.5 s the tracker executes. The 12 waypoints handed to the env are a
deterministic function of the (frozen) plan and ``choice``, so they carry no probability of their own:

    log π(choice) = log softmax(logits)[k] + Σ_j log N(r_j | mean_j, σ_j)

With one plan mode the categorical term is log 1 = 0 and the policy is the refinement alone. Samples are clamped
into the refinement box; ``log_prob`` scores the stored, clamped value with the Gaussian density, the same
function at collection and in the loss, so the ratio stays exact; ``entropy`` and :func:`executed_kl` are those
of the unclamped distribution.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_HALF_LOG_2PI_E = 0.5 * math.log(2 * math.pi * math.e)


class ExecutedPlanDistribution:
    """Plan mode × refinement; event [1 + R].

    Args:
        logits: [..., Kp] plan-mode logits.
        mean: [..., R] refinement mean.
        log_std: [R] or [..., R] log σ of the refinement.
        low, high: [R] the refinement box (samples and the mode are clamped into it).
    """

    def __init__(self, logits: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, low: torch.Tensor,
                 high: torch.Tensor):
        if logits.shape[:-1] != mean.shape[:-1] or log_std.shape[-1] != mean.shape[-1]:
            raise ValueError(f"ExecutedPlanDistribution: logits {list(logits.shape)}, mean {list(mean.shape)} and "
                             f"log_std {list(log_std.shape)} do not share batch and refinement dimensions")
        self.logits = logits
        self.mean = mean
        self.log_std = log_std.expand_as(mean)
        self.low, self.high = low.to(mean), high.to(mean)

    @property
    def log_mode_probs(self) -> torch.Tensor:
        """[..., Kp] log p(k)."""
        return F.log_softmax(self.logits, dim=-1)

    def _choice(self, mode: torch.Tensor, refinement: torch.Tensor) -> torch.Tensor:
        clamped = torch.maximum(torch.minimum(refinement, self.high), self.low)
        return torch.cat([mode.unsqueeze(-1).to(refinement.dtype), clamped], dim=-1)

    @torch.no_grad()
    def sample(self, generator: torch.Generator | None = None, noise: torch.Tensor | None = None,
               gumbel: torch.Tensor | None = None) -> torch.Tensor:
        """[..., 1 + R]: k ~ Categorical(logits), r = mean + σ·noise clamped into the box, noise ~ N(0, 1)
        unless given (a caller holding its exploration noise over several decisions passes it). ``gumbel``
        [..., K] (standard Gumbel noise, see :func:`gumbel_noise`) draws k = argmax(logits + gumbel) instead: the
        same categorical, with noise a caller can hold too."""
        if gumbel is not None:
            mode = (self.logits + gumbel).argmax(-1)
        else:
            probs = self.log_mode_probs.exp().reshape(-1, self.logits.shape[-1])
            mode = torch.multinomial(probs, 1, generator=generator).reshape(self.logits.shape[:-1])
        if noise is None:
            noise = torch.randn(self.mean.shape, generator=generator, dtype=self.mean.dtype,
                                device=self.mean.device)
        return self._choice(mode, self.mean + self.log_std.exp() * noise)

    @property
    def noise_size(self) -> int:
        """R: the standard normals one sample draws (a caller holding its noise draws this many)."""
        return self.mean.shape[-1]

    @property
    def deterministic(self) -> torch.Tensor:
        """[..., 1 + R]: the argmax mode and the mean refinement (clamped) — what evaluation executes."""
        return self._choice(self.logits.argmax(-1), self.mean)

    def log_prob(self, choice: torch.Tensor) -> torch.Tensor:
        """[...] exact log π(choice) for ``choice`` [..., 1 + R]; a mode outside 0 … Kp-1 raises."""
        mode = choice[..., 0].round().long()
        if (mode < 0).any() or (mode >= self.logits.shape[-1]).any():
            raise ValueError(f"ExecutedPlanDistribution.log_prob: plan mode outside 0 … {self.logits.shape[-1] - 1}")
        log_pk = self.log_mode_probs.gather(-1, mode.unsqueeze(-1)).squeeze(-1)
        z = (choice[..., 1:] - self.mean) / self.log_std.exp()
        return log_pk + (-0.5 * z.square() - self.log_std - _HALF_LOG_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        """[...] H(k) + Σ_j ½ log(2πe σ_j²), nats."""
        log_p = self.log_mode_probs
        return -(log_p.exp() * log_p).sum(-1) + (self.log_std + _HALF_LOG_2PI_E).sum(-1)


def gumbel_noise(like: torch.Tensor) -> torch.Tensor:
    """Standard Gumbel noise shaped like ``like``: argmax(logits + it) is a draw from Categorical(logits)."""
    uniform = torch.rand_like(like).clamp(1e-10, 1.0 - 1e-7)
    return -torch.log(-torch.log(uniform))


def executed_kl(p: ExecutedPlanDistribution, q: ExecutedPlanDistribution, mean_std: float | None = None
                ) -> torch.Tensor:
    """[...] closed-form KL(p ‖ q) = KL(Cat_p ‖ Cat_q) + Σ_j KL(N(μ_p, σ_p) ‖ N(μ_q, σ_q)), nats.

    ``mean_std`` (refinement units), if given, scores the means' shift (μ_p − μ_q)² / 2σ² at this σ instead of
    σ_q: at an exploration σ of 1 m/s² a 0.05 m/s² shift costs 0.001 nats, yet it adds 6.5% open-loop L2."""
    log_p, log_q = p.log_mode_probs, q.log_mode_probs
    categorical = (log_p.exp() * (log_p - log_q)).sum(-1)
    var_ratio = (2 * (p.log_std - q.log_std)).exp()
    mean_var = (2 * q.log_std).exp() if mean_std is None else mean_std ** 2
    mean_term = (p.mean - q.mean).square() / (2 * mean_var)
    return categorical + (q.log_std - p.log_std + 0.5 * var_ratio + mean_term - 0.5).sum(-1)
