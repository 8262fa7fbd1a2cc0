"""The mixture ``focalad/adversarial-v0``: a :class:`FocalADEnv` that draws the scenario per episode from the
registry (envs/registry.py), with a curriculum and a pool of mined adversaries."""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding

from focalad_rl.envs import registry
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.pool_reader import PoolReader


class AdversarialMixtureEnv(FocalADEnv):
    """Draws the scenario per episode: adversarial with ``adversarial_probability`` (types weighted by
    ``scenario_weights``, equal by default), nominal otherwise.

    A training curriculum sets ``curriculum = {"start": p0, "end": p1, "ramp_frames": F, "frames_done": f0}``:
    the probability then rises linearly from p0 to p1 over the first F decision steps *this env instance* takes
    (counted across episodes, starting at f0 so a resumed run continues), replacing ``adversarial_probability``.
    Counting per instance keeps the schedule exact in any collector backend, with no message to the workers.

    ``adversary_pool = {"file": F, "share": s}`` (envs/pool_reader.py): with probability ``p × s`` (p the
    adversarial probability now) an episode replays a pool entry, chosen uniformly by the pool's own RNG, exactly
    as ``focalad/<scenario>-v0`` plays (scenario, seed, parameters); the other adversarial episodes are drawn
    as usual with the remaining probability, so the nominal share stays ``1 - p``. The mixture's own random
    stream continues after a pool episode as if it had not happened.
    """

    POOL_SALT = 0x9001  # the pool's choices get their own stream from the first seed

    def configure(self, config: dict | None) -> None:
        super().configure(config)
        self._curriculum = _check_curriculum(self.config.get("curriculum"))
        self._frames = self._curriculum["frames_done"] if self._curriculum else 0
        pool = self.config["adversary_pool"]
        self._pool = PoolReader(pool["file"]) if pool["file"] and pool["share"] > 0 else None
        self._pool_rng = np.random.default_rng(self.POOL_SALT)
        self._forced: dict | None = None  # the pool entry this episode replays
        self._resume_state = None  # the mixture stream's state to continue from after a pool episode
        weights = self.config.get("scenario_weights") or {name: 1.0 for name in registry.ADVERSARIAL}
        for name, weight in weights.items():
            if name not in registry.ADVERSARIAL:
                raise ValueError(f"env config 'scenario_weights.{name}' is not an adversarial scenario "
                                 f"(known: {', '.join(registry.ADVERSARIAL)})")
            if not isinstance(weight, (int, float)) or not np.isfinite(weight) or weight < 0:
                raise ValueError(f"env config 'scenario_weights.{name}' = {weight!r} must be a number >= 0")
        if sum(weights.values()) <= 0:
            raise ValueError("env config 'scenario_weights' must have a positive total")
        self._weights = weights

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._resume_state is not None:  # a pool episode borrowed the stream: continue where it was
            self.np_random.bit_generator.state = self._resume_state
            self._resume_state = None
        if seed is not None:
            self._pool_rng = np.random.default_rng([int(seed), self.POOL_SALT])
        self._forced = None
        entries = self._pool.current() if self._pool is not None else []
        p = self.adversarial_probability() * self.config["adversary_pool"]["share"]
        if entries and self._pool_rng.random() < p:
            self._forced = entries[int(self._pool_rng.integers(len(entries)))]
        if self._forced is None:
            return super().reset(seed=seed, options=options)
        if seed is not None:  # what gymnasium's reset would have done with it, for the episodes after this one
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._resume_state = self.np_random.bit_generator.state
        user_adversary = self.config["adversary"]
        self.config["adversary"] = dict(self._forced["adversary"])  # read once, while the scene is built
        try:
            return super().reset(seed=self._forced["seed"], options=options)
        finally:
            self.config["adversary"] = user_adversary

    def step(self, action):
        result = super().step(action)
        self._frames += 1
        return result

    def _unpooled_probability(self) -> float:
        """P(adversarial | not a pool episode): the total adversarial share stays ``adversarial_probability``."""
        p = self.adversarial_probability()
        if self._pool is None or not self._pool.entries:
            return p
        pooled = p * self.config["adversary_pool"]["share"]
        return (p - pooled) / (1.0 - pooled) if pooled < 1.0 else 1.0

    def adversarial_probability(self) -> float:
        """The adversarial share now (the curriculum's, when one is set)."""
        c = self._curriculum
        if not c:
            return self.config["adversarial_probability"]
        ramp = min(self._frames / c["ramp_frames"], 1.0) if c["ramp_frames"] > 0 else 1.0
        return c["start"] + ramp * (c["end"] - c["start"])

    def _draw_scenario(self, rng: np.random.Generator) -> registry.Scenario:
        if self._forced is not None:
            return registry.get(self._forced["scenario"])  # draws nothing, as the scenario's own env does
        adversarial = rng.random() < self._unpooled_probability()
        names = list(self._weights)
        probs = np.array([self._weights[n] for n in names], dtype=np.float64)
        choice = names[int(rng.choice(len(names), p=probs / probs.sum()))]  # always drawn: stable RNG stream
        return registry.get(choice if adversarial else "nominal")


def _check_curriculum(curriculum) -> dict | None:
    if curriculum is None:
        return None
    if not isinstance(curriculum, dict) or set(curriculum) != {"start", "end", "ramp_frames", "frames_done"}:
        raise ValueError("env config 'curriculum' must be a dict with start, end, ramp_frames, frames_done; "
                         f"got {curriculum!r}")
    for key in ("start", "end"):
        if not isinstance(curriculum[key], (int, float)) or not 0.0 <= curriculum[key] <= 1.0:
            raise ValueError(f"env config 'curriculum.{key}' = {curriculum[key]!r} is out of range [0, 1]")
    for key in ("ramp_frames", "frames_done"):
        if not isinstance(curriculum[key], int) or curriculum[key] < 0:
            raise ValueError(f"env config 'curriculum.{key}' = {curriculum[key]!r} must be an integer >= 0")
    return dict(curriculum)
