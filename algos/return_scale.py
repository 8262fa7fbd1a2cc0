"""Return normalisation: rewards divided by the running standard deviation of the discounted return.

PPO's critic regresses returns; ours span −10 … +30 per episode (a crash costs its penalty plus the progress it
forfeits). Scaling rewards by the running std of the discounted return G_t = γ G_{t-1} + r_t (reset when an
episode ends) — the reward scaling of SB3's ``VecNormalize`` and CleanRL's ``NormalizeReward`` — keeps value
targets near unit spread for any reward weights, without shifting them (a shift would change which endings pay).
"""

from __future__ import annotations

import torch


class ReturnScale:
    """Running variance (parallel Welford) of per-env discounted returns.

    Args:
        num_envs: parallel envs (the batch's leading dim).
        gamma: the discount per decision.
    """

    def __init__(self, num_envs: int, gamma: float, epsilon: float = 1e-8):
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.returns = torch.zeros(num_envs, dtype=torch.float64)
        self.count, self.mean, self.var = 0, 0.0, 1.0

    @property
    def std(self) -> float:
        return float(max(self.var, 0.0) ** 0.5 + self.epsilon)

    def update(self, reward: torch.Tensor, done: torch.Tensor) -> None:
        """Accumulate a batch: ``reward``, ``done`` [num_envs, T] (time last), in collection order."""
        seen = []
        for t in range(reward.shape[1]):
            self.returns = self.gamma * self.returns + reward[:, t].double()
            seen.append(self.returns.clone())
            self.returns = torch.where(done[:, t], torch.zeros_like(self.returns), self.returns)
        values = torch.stack(seen).flatten()
        n, batch_mean, batch_var = values.numel(), float(values.mean()), float(values.var(unbiased=False))
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def state_dict(self) -> dict:
        return {"returns": self.returns.clone(), "count": self.count, "mean": self.mean, "var": self.var}

    def load_state_dict(self, state: dict) -> None:
        self.returns = state["returns"].clone().double()
        self.count, self.mean, self.var = int(state["count"]), float(state["mean"]), float(state["var"])
