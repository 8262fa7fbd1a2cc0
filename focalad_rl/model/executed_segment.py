"""ExecutedSegmentDistribution: the policy over the executed plan segment itself, for a network that learns.

The tracker follows waypoints 0 and 1 (the first second of the plan, ``envs/tracker.py``) until the next
decision. When only the refinement head learns, the plan is fixed and a refinement r of it (an acceleration, a
lateral offset) identifies the executed segment, so ``ExecutedPlanDistribution`` can score r. When FocalAD
itself learns the plan moves with the weights, and the same r executes another segment: the ratio would compare
densities of two different executed actions. This distribution therefore scores the executed coordinates:

    choice = [c, x0, y0, x1, y1]    c: (plan mode, lane) index; waypoints 0 and 1 (ego frame, m)
    seg | c ~ N(m_c, Σ),   m_c = waypoints 0-1 of mean_plans[c]   (the mode's plan, refined by the head's mean
                                                                     and moved to lane c)
    Σ = Φ diag(σ_r²) Φᵀ + σ_e² I

Φ [4, R] maps each refinement dimension to how it moves the segment (``refinement.refine_plan``'s own effect of one
unit: an acceleration a adds ½ a t² to x at t = 0.5, 1 s; a lateral offset d adds d t / 3 to y), so exploration is the refinement's correlated push as
before, and the small isotropic σ_e makes Σ full rank: the density of a stored segment exists under any weights,
and its gradient reaches the planner through m_c. Samples are post-processed the way the plan is (forward
positions never behind the ego nor decreasing, inside the waypoint box) and the stored, post-processed value is
scored, at collection and in the loss alike. Waypoints 2-5 (which the tracker never follows; it reads the plan's
end only for its stop rule) are the mean plan moved by the executed offset at 1 s, held: a deterministic function
of the weights and the choice, as with the refinement.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from focalad_rl.action import X_RANGE, Y_RANGE

SEGMENT = 2  # waypoints the tracker follows until the next decision (0.5 s and 1.0 s)
_LOG_2PI = math.log(2 * math.pi)


class ExecutedSegmentDistribution:
    """Categorical over C = Kp·L (mode, lane) choices × a Gaussian over the executed segment; event [1 + 4].

    Args:
        logits: [..., C] choice logits.
        mean_plans: [..., C, 6, 2] the mean plan of each choice (ego frame, m).
        log_std: [R] log σ of the refinement dimensions (their units).
        basis: Φ [4, R], how one unit of each refinement dimension moves (x0, y0, x1, y1), m
            (:func:`focalad_rl.model.refinement.segment_basis`).
        segment_std: σ_e, m: the isotropic part of the segment noise.
    """

    def __init__(self, logits: torch.Tensor, mean_plans: torch.Tensor, log_std: torch.Tensor,
                 basis: torch.Tensor, segment_std: float):
        if mean_plans.shape[:-2] != logits.shape or log_std.shape[-1] != basis.shape[-1]:
            raise ValueError(f"ExecutedSegmentDistribution: logits {list(logits.shape)}, mean_plans "
                             f"{list(mean_plans.shape)}, log_std {list(log_std.shape)} and basis "
                             f"{list(basis.shape)} do not match")
        self.logits = logits
        self.mean_plans = mean_plans
        self.means = mean_plans[..., :SEGMENT, :].flatten(-2)  # [..., C, 4]: x0, y0, x1, y1
        self.log_std = log_std
        basis = basis.to(log_std)
        self.basis = basis
        self.segment_std = float(segment_std)
        cov = (basis * (2 * log_std).exp()) @ basis.T + self.segment_std**2 * torch.eye(4).to(log_std)
        self.scale_tril = torch.linalg.cholesky(cov)  # [4, 4], shared by every state and choice

    @property
    def log_mode_probs(self) -> torch.Tensor:
        """[..., C] log p(c)."""
        return F.log_softmax(self.logits, dim=-1)

    def _mean_at(self, index: torch.Tensor) -> torch.Tensor:
        """[..., 4] the segment mean of choice ``index`` [...]."""
        return self.means.gather(-2, index[..., None, None].expand(*index.shape, 1, 4)).squeeze(-2)

    def _choice(self, index: torch.Tensor, segment: torch.Tensor) -> torch.Tensor:
        """[..., 5] the stored choice: forward positions not behind the ego nor decreasing, inside the box."""
        x0 = segment[..., 0].clamp(min=max(0.0, X_RANGE[0]), max=X_RANGE[1])
        x1 = torch.maximum(segment[..., 2], x0).clamp(max=X_RANGE[1])
        y0, y1 = (segment[..., i].clamp(*Y_RANGE) for i in (1, 3))
        return torch.stack([index.to(segment.dtype), x0, y0, x1, y1], dim=-1)

    @torch.no_grad()
    def sample(self, generator: torch.Generator | None = None, noise: torch.Tensor | None = None,
               gumbel: torch.Tensor | None = None) -> torch.Tensor:
        """[..., 5]: c ~ Categorical(logits) (or argmax(logits + ``gumbel``), noise a caller can hold), then the
        segment m_c + Φ σ_r ε_r + σ_e ε_e; ``noise`` [..., R + 4] = (ε_r, ε_e) standard normal unless given."""
        if gumbel is not None:
            index = (self.logits + gumbel).argmax(-1)
        else:
            probs = self.log_mode_probs.exp().reshape(-1, self.logits.shape[-1])
            index = torch.multinomial(probs, 1, generator=generator).reshape(self.logits.shape[:-1])
        if noise is None:
            noise = torch.randn((*self.logits.shape[:-1], self.noise_size), generator=generator,
                                dtype=self.means.dtype, device=self.means.device)
        r = self.basis.shape[-1]
        push = (noise[..., :r] * self.log_std.exp()) @ self.basis.T + self.segment_std * noise[..., r:]
        return self._choice(index, self._mean_at(index) + push)

    @property
    def noise_size(self) -> int:
        """R + 4: the standard normals one sample draws (a caller holding its noise draws this many)."""
        return self.basis.shape[-1] + 4

    @property
    def deterministic(self) -> torch.Tensor:
        """[..., 5]: the argmax choice and its mean segment — what evaluation executes."""
        index = self.logits.argmax(-1)
        return self._choice(index, self._mean_at(index))

    def log_prob(self, choice: torch.Tensor) -> torch.Tensor:
        """[...] exact log π(choice) for ``choice`` [..., 5]; an index outside 0 … C-1 raises."""
        index = choice[..., 0].round().long()
        if (index < 0).any() or (index >= self.logits.shape[-1]).any():
            raise ValueError(f"ExecutedSegmentDistribution.log_prob: choice index outside 0 … "
                             f"{self.logits.shape[-1] - 1}")
        log_pc = self.log_mode_probs.gather(-1, index.unsqueeze(-1)).squeeze(-1)
        diff = choice[..., 1:] - self._mean_at(index)  # [..., 4]
        z = torch.linalg.solve_triangular(self.scale_tril, diff.unsqueeze(-1), upper=False).squeeze(-1)
        log_det = self.scale_tril.diagonal().log().sum()
        return log_pc - 0.5 * z.square().sum(-1) - log_det - 2 * _LOG_2PI

    def entropy(self) -> torch.Tensor:
        """[...] H(c) + ½ log det(2πe Σ), nats."""
        log_p = self.log_mode_probs
        gaussian = 2 * (_LOG_2PI + 1) + self.scale_tril.diagonal().log().sum()
        return -(log_p.exp() * log_p).sum(-1) + gaussian

    def waypoints(self, choice: torch.Tensor) -> torch.Tensor:
        """[..., 12] the env action: the stored segment, then the chosen mean plan moved by the executed offset at
        1 s (held), forward positions non-decreasing, inside the box."""
        index = choice[..., 0].round().long()
        plan = self.mean_plans.gather(-3, index[..., None, None, None].expand(*index.shape, 1,
                                                                              *self.mean_plans.shape[-2:]))
        plan = plan.squeeze(-3)  # [..., 6, 2]
        segment = choice[..., 1:].unflatten(-1, (SEGMENT, 2))
        held = segment[..., -1:, :] - plan[..., SEGMENT - 1:SEGMENT, :]
        out = torch.cat([segment, plan[..., SEGMENT:, :] + held], dim=-2)
        x = torch.cummax(out[..., 0].clamp_min(0.0), dim=-1).values
        out = torch.stack([x, out[..., 1]], dim=-1)
        low, high = out.new_tensor([X_RANGE[0], Y_RANGE[0]]), out.new_tensor([X_RANGE[1], Y_RANGE[1]])
        return torch.maximum(torch.minimum(out, high), low).flatten(-2)


def segment_kl(p: ExecutedSegmentDistribution, q: ExecutedSegmentDistribution, mean_std: float | None = None
               ) -> torch.Tensor:
    """[...] closed-form KL(p ‖ q) = KL(Cat_p ‖ Cat_q) + Σ_c p(c) KL(N(m_p,c, Σ_p) ‖ N(m_q,c, Σ_q)), nats.

    ``mean_std`` (refinement units), if given, scores the means' shift with Σ built from that σ for every
    refinement dimension instead of Σ_q (see :func:`~focalad_rl.model.executed_distribution.executed_kl`)."""
    log_p, log_q = p.log_mode_probs, q.log_mode_probs
    probs = log_p.exp()
    categorical = (probs * (log_p - log_q)).sum(-1)
    lq = q.scale_tril
    cov_p = p.scale_tril @ p.scale_tril.T
    trace = torch.cholesky_solve(cov_p, lq).diagonal().sum()
    log_det = 2 * (lq.diagonal().log().sum() - p.scale_tril.diagonal().log().sum())
    if mean_std is None:
        mean_tril = lq
    else:
        cov = (q.basis * mean_std**2) @ q.basis.T + q.segment_std**2 * torch.eye(4).to(lq)
        mean_tril = torch.linalg.cholesky(cov)
    diff = (p.means - q.means).unsqueeze(-1)  # [..., C, 4, 1]
    mahalanobis = torch.linalg.solve_triangular(mean_tril, diff, upper=False).squeeze(-1).square().sum(-1)
    gaussian = 0.5 * (trace - 4 + log_det) + 0.5 * (probs * mahalanobis).sum(-1)
    return categorical + gaussian
