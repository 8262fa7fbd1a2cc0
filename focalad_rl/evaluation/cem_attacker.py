"""A held-out attacker: the cross-entropy method (CEM) over a scenario's adversary parameters.

Training never uses it (the online pool of fine-tuning mines with the random search of
:mod:`focalad_rl.evaluation.mining`), so its attack success rate tells whether a policy learned to survive the
adversaries or only the draws its training attacker proposes. Same protocol as the random search: a base episode
(scenario, seed), a budget of B candidate draws, every draw played by the policy and, when the policy fails, by
the certificate; the search stops at the first kept draw (the policy fails, the certificate survives).

The search lives in the normalised space ``t ∈ [0, 1]^D`` of the scenario's D parameters (0 = mild end, 1 = severe
end, ``envs/adversaries.py`` :data:`~focalad_rl.envs.adversaries.PARAMS`). Round 0 samples a Gaussian around the
centre of the severe half of the ranges; after every round of ``population`` draws the Gaussian is refitted to the elites, the most
severe draws seen so far (:func:`severity_key`: kept draws first, then the policy's failures the certificate
did not reject, then the smallest bumper gap the policy left in its path; draws the certificate rejected rank
last, so the search backs off from what no driver survives), smoothed with the previous fit and floored at
``min_std``. Every random number comes from ``np.random.default_rng([seed, budget, scenario index, SALT])``, so
a run is reproducible and two policies mined on the same bases start from the same first round.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from focalad_rl.envs.adversaries import PARAMS
from focalad_rl.scene import SCENARIOS

SALT = 0xCE3A77  # separates the CEM's stream from the random search's and every other use of the base seed
INITIAL_MEAN = 0.75  # the centre of the severe half (difficulty 1.0 draws t in [0.75, 1]): failures live there
INITIAL_STD = 0.25
SMOOTHING = 0.7  # weight of the new fit against the previous one
MIN_STD = 0.05
NO_GAP = 1e3  # m: stands for "nothing in the ego's path" in a severity key


def severity_key(policy: dict[str, Any], certificate: dict[str, Any] | None) -> tuple[int, float]:
    """Sort key of a played draw, most severe first: (rank, bumper gap m).

    rank 0: the policy failed and the certificate survived (a kept draw); 1: the policy survived (then the
    smallest bumper gap ``min_gap_m`` it left in its path orders them); 2: the certificate failed too (rejected:
    no driver is known to survive it).
    """
    if policy["failure"]:
        return (0 if certificate is not None and not certificate["failure"] else 2, 0.0)
    return 1, float(policy.get("min_gap_m", NO_GAP))


class CrossEntropySearch:
    """The CEM proposals of one base episode: ``propose()`` → a draw (parameter name → value), then
    ``observe(policy_outcome, certificate_outcome)`` for it, ``budget`` times at most.

    Args:
        scenario: adversarial scenario (a key of ``PARAMS``).
        seed: the base episode's seed (with budget and scenario it seeds the search).
        budget: candidate draws B of the base episode.
        population: draws per round (default ``max(4, ceil(B / 4))``: two rounds at B = 8, four at B = 32).
        elites: draws the Gaussian is fitted to (default ``max(2, population // 4)``).
    """

    def __init__(self, scenario: str, seed: int, budget: int, population: int | None = None,
                 elites: int | None = None):
        if scenario not in PARAMS:
            raise ValueError(f"CEM attacker: scenario {scenario!r} is not adversarial (known: {', '.join(PARAMS)})")
        if budget < 1:
            raise ValueError(f"CEM attacker: budget = {budget} must be at least 1")
        self.specs = PARAMS[scenario]
        self.budget = int(budget)
        self.population = int(population or max(4, math.ceil(budget / 4)))
        self.elites = int(elites or max(2, self.population // 4))
        if self.population < 2 or not 1 <= self.elites <= self.population:
            raise ValueError(f"CEM attacker: population = {self.population} must be >= 2 and elites = "
                             f"{self.elites} in [1, population]")
        self.rng = np.random.default_rng([int(seed), int(budget), SCENARIOS.index(scenario), SALT])
        dims = len(self.specs)
        self.mean = np.full(dims, INITIAL_MEAN)
        self.std = np.full(dims, INITIAL_STD)
        self.history: list[tuple[np.ndarray, tuple[int, float]]] = []  # (t [D], severity key) per played draw
        self._pending: np.ndarray | None = None

    def propose(self) -> dict[str, float]:
        """The next draw, sampled from the current Gaussian and clipped into the ranges."""
        if len(self.history) >= self.budget:
            raise RuntimeError(f"CEM attacker: the budget of {self.budget} draws is spent")
        if self._pending is not None:
            raise RuntimeError("CEM attacker: observe() the last draw before proposing another")
        t = np.clip(self.rng.normal(self.mean, self.std), 0.0, 1.0)
        self._pending = t
        return {name: round(spec.mild + float(u) * (spec.severe - spec.mild), 6)  # rounded: the file stores what ran
                for (name, spec), u in zip(self.specs.items(), t)}

    def observe(self, policy: dict[str, Any], certificate: dict[str, Any] | None) -> None:
        """Record the outcomes of the last proposed draw; refit after every full round."""
        if self._pending is None:
            raise RuntimeError("CEM attacker: observe() without a proposed draw")
        self.history.append((self._pending, severity_key(policy, certificate)))
        self._pending = None
        if len(self.history) % self.population == 0:
            self._refit()

    def _refit(self) -> None:
        order = sorted(range(len(self.history)), key=lambda i: (self.history[i][1], i))  # ties: the earlier draw
        elite = np.stack([self.history[i][0] for i in order[:self.elites]])  # [elites, D]
        self.mean = SMOOTHING * elite.mean(axis=0) + (1 - SMOOTHING) * self.mean
        self.std = np.maximum(SMOOTHING * elite.std(axis=0) + (1 - SMOOTHING) * self.std, MIN_STD)
